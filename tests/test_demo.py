"""`make demo` (scripts/demo.py) in its --smoke mode (a 3 s horizon): both specs build and
verify, two comparison lines whose numbers are those of the CSVs it writes, one PNG overlay
of u, x1 against r and z1 (three panels). (tests/test_scripts_smoke.py leaves demo.py's --smoke to this file.)"""

from __future__ import annotations

import re
import subprocess
import sys

import numpy as np

from fogen.simulation.metrics import last_quarter, max_abs, total_variation_rate
from fogen.simulation.simulate import read_csv
from support.helpers import ROOT


def test_demo_smoke(tmp_path):
    out = tmp_path / "demo"
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), "--smoke", "-o", str(out)],
                       capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("verify passed") == 2
    lines = [line for line in r.stdout.splitlines() if "TV(u)/s (last quarter)" in line]     # the comparison lines
    assert len(lines) == 2 and "paper's design" in lines[0] and "sampled preset" in lines[1]
    png = out / "demo_overlay.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert f"wrote {png}" in r.stdout
    for line, name in zip(lines, ("paper_second_order_tracking", "paper_second_order_sampled")):
        cols, data = read_csv(out / f"{name}.csv")
        t, u = data[:, cols.index("t")], data[:, cols.index("u")]
        lq = last_quarter(t)
        tv = float(re.search(r"TV\(u\)/s \(last quarter\)\s+(\S+),", line).group(1))
        sup = float(re.search(r"sup\|u\|\s+(\S+),", line).group(1))
        assert np.isclose(tv, total_variation_rate(t[lq], u[lq]), rtol=1e-3)
        assert np.isclose(sup, max_abs(u), rtol=1e-3)
        assert (out / name / f"{name}.c").is_file()


def test_demo_rejects_a_bad_horizon(tmp_path):
    r = subprocess.run([sys.executable, str(ROOT / "scripts" / "demo.py"), "-o", str(tmp_path), "--t-end", "-1"],
                       capture_output=True, text=True, stdin=subprocess.DEVNULL)
    assert r.returncode == 2 and "--t-end" in r.stderr


def test_demo_overlay_draws_u_x1_against_r_and_z1(tmp_path):
    """The overlay's panels: u, x1 of both runs with r, abs z1 of both runs (log scale), each
    line the CSV column it names."""
    sys.path.insert(0, str(ROOT / "scripts"))
    try:
        import demo
    finally:
        sys.path.remove(str(ROOT / "scripts"))
    from matplotlib.figure import Figure

    from fogen.simulation.simulate import SimulationResult

    t = np.linspace(0.0, 3.0, 301)
    cols = ["t", "x1", "x2", "u", "r", "dr", "d", "z1", "z2", "alpha1", "D"]
    runs = []
    for k in (1, 2):
        data = np.column_stack([t, k * np.sin(t), 0 * t, k * np.cos(t), np.sin(0.5 * t), 0 * t, 0 * t,
                                k * np.sin(t) - np.sin(0.5 * t) + 1e-3, 0 * t, 0 * t, 0 * t])
        runs.append(SimulationResult(name=f"r{k}", columns=cols, data=data, n=2, est_names=["D"]))
    drawn = {}
    real_savefig = Figure.savefig

    def keep(fig, path, **kw):
        drawn["fig"] = fig
        return real_savefig(fig, path, **kw)

    Figure.savefig = keep
    try:
        demo.overlay(runs, tmp_path / "o.png")
    finally:
        Figure.savefig = real_savefig
    axes = drawn["fig"].axes
    assert [ax.get_ylabel().split()[0] for ax in axes] == ["u", "x1,", "abs"] and demo.PANELS == ("u", "x1", "z1")
    u_lines, x_lines, z_lines = (ax.get_lines() for ax in axes)
    for k, res in enumerate(runs):
        assert np.array_equal(u_lines[k].get_ydata(), res.column("u"))
        assert np.array_equal(x_lines[k].get_ydata(), res.column("x1"))
        assert np.allclose(z_lines[k].get_ydata(), np.abs(res.column("z1")))
    assert x_lines[-1].get_label() == "r" and np.array_equal(x_lines[-1].get_ydata(), runs[-1].column("r"))
    assert axes[2].get_yscale() == "log"
