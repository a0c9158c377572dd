"""`make demo` (scripts/demo.py) in its --smoke mode (a 3 s horizon): both specs build and
verify, two comparison lines whose numbers are those of the CSVs it writes, one PNG overlay
of u. (tests/test_scripts_smoke.py leaves demo.py's --smoke to this file.)"""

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
    lines = [line for line in r.stdout.splitlines() if "TV(u)/s" in line]
    assert len(lines) == 2 and "paper's design" in lines[0] and "sampled preset" in lines[1]
    png = out / "demo_u_overlay.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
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
