"""The manifest <name>.json says what the C says: a C probe re-declares every
function from the manifest's signature (a mismatch is "conflicting types"),
and checks every size, status and layout macro against the manifest's number."""

import dataclasses
import json
import re

import pytest

from fogen.codegen.emit import emit
from fogen.codegen.manifest import Manifest
from fogen.design.derive import derive
from fogen.design.model import build_model
from fogen.frontend.spec import load_spec
from fogen.toolchain.compilers import STRICT_FLAGS, host_cc
from support.helpers import EXAMPLES, chain_spec, run


def probe_source(m: Manifest) -> str:
    P, real = m.name.upper(), f"{m.name}_real"
    lines = [f'#include "{m.name}.h"', ""]
    for sig in m.functions:
        guard = sig.group == "simulation"
        lines += ([f"#ifndef {P}_NO_SIM"] if guard else []) + [sig.c(m.name, real) + ";"] + (["#endif"] if guard else [])

    def check(macro: str, value: int, tag: str) -> None:
        lines.append(f"typedef char {m.name}_check_{tag}[({macro} == {value}) ? 1 : -1];")

    for key, value in m.sizes.items():
        check(f"{P}_{key}", value, key)
    for key, value in m.status.items():
        check(f"{P}_{key}", value, key)
    for slot in (*m.estimates, *m.theta, *m.gains):
        check(slot.macro, slot.index, slot.macro)
    if m.gains:              # the gains struct is the gain vector, nothing more
        lines.append(f"typedef char {m.name}_check_gains_size[(sizeof({m.name}_gains) == "
                     f"{m.sizes['NGAINS']} * sizeof({real})) ? 1 : -1];")
    return "\n".join(lines) + "\n"


def _runtime(spec):
    return dataclasses.replace(spec, design=dataclasses.replace(spec.design, runtime_gains=True))


@pytest.mark.parametrize("source", ["paper_second_order", "chua_hartley", "chain4",
                                    "paper_second_order_sampled+runtime", "chain4+runtime"])
@pytest.mark.parametrize("precision", ["double", "float"])
def test_manifest_agrees_with_the_header(source, precision, tmp_path):
    """Runtime-gain builds (+runtime) too: their gain layout, ERR_GAINS, set_gains and the drivers'
    extra argument are declared in signatures.py and recorded in the manifest like the rest."""
    name, _, flavour = source.partition("+")
    spec = chain_spec(4) if name == "chain4" else load_spec(EXAMPLES / f"{name}.yaml")
    if flavour:
        spec = _runtime(spec)
    code = emit(derive(build_model(spec)), precision)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    manifest = Manifest.read(tmp_path / f"{code.name}.json")
    assert manifest == code.manifest                       # the JSON round-trips
    assert json.loads(code.files[f"{code.name}.json"])["build_hash"] == code.build_hash
    probe = tmp_path / "probe.c"
    probe.write_text(probe_source(manifest))
    res = run([host_cc(), *STRICT_FLAGS, "-c", probe, "-o", tmp_path / "probe.o", f"-I{tmp_path}"])
    assert res.returncode == 0, res.stderr
    names = {f.name for f in manifest.functions}
    gain_functions = {"gains_default", "check_gains", "set_gains", "get_gains"}
    assert (gain_functions <= names) if flavour else not (gain_functions & names)
    if flavour:
        assert [g.index for g in manifest.gains] == list(range(manifest.sizes["NGAINS"]))
        assert manifest.status["ERR_GAINS"] == 6
        for fn in ("control_law", "control", "adaptive_law"):
            assert "gains" in [p.name for p in manifest.function(fn).params], fn
        for fn in ("sim_init", "smp_init"):
            assert manifest.function(fn).params[-1].kind == "gains", fn
    else:
        assert manifest.gains == () and '"gains"' not in code.files[f"{code.name}.json"]


def test_a_wrong_manifest_is_caught(tmp_path):
    """The probe is a real check: a manifest with one wrong size or signature fails to compile."""
    import dataclasses

    code = emit(derive(build_model(load_spec(EXAMPLES / "paper_second_order.yaml"))))
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    m = code.manifest
    step = m.function("step")
    bad_sig = dataclasses.replace(step, params=step.params[:-1])
    variants = [dataclasses.replace(m, sizes={**m.sizes, "NEST": m.sizes["NEST"] + 1}),
                dataclasses.replace(m, functions=tuple(bad_sig if f.name == "step" else f for f in m.functions))]
    for k, bad in enumerate(variants):
        probe = tmp_path / f"bad{k}.c"
        probe.write_text(probe_source(bad))
        res = run([host_cc(), *STRICT_FLAGS, "-c", probe, "-o", tmp_path / f"bad{k}.o", f"-I{tmp_path}"])
        assert res.returncode != 0


def _design_block(header: str) -> dict[str, str]:
    """name -> value text of the header's comment block of design constants."""
    lines = header.split("\n")
    first = next(k for k, line in enumerate(lines) if line.startswith(("/* Design constants", "/* Default gains")))
    end = next(k for k in range(first, len(lines)) if lines[k] == " */")
    rows = [re.match(r"^ \*     (\w+) = (\{[^}]*\}|\S+)", line) for line in lines[first + 1:end]]
    return {r.group(1): r.group(2) for r in rows if r}


def test_design_constants_agree_with_the_manifest(tmp_path):
    """The header's design constants print the manifest's c, lambda, Gamma, eta, a and eps_min
    in a comment (built into the code: no macro to edit apart from it, issue 19), and its
    macros ALPHA, G_MIN and the sampling period H compile to the manifest's values."""
    code = emit(derive(build_model(load_spec(EXAMPLES / "chua_hartley.yaml"))))
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    m, P = code.manifest, code.name.upper()
    d = m.design
    block = _design_block(code.files[f"{m.name}.h"])
    expect = {**{f"c_{i}": v for i, v in enumerate(d["c"], 1)},
              **{f"lambda_{i}": v for i, v in enumerate(d["lambda"], 1)},
              "eta": d["eta"], "a": d["a"], "eps_min": d["eps_min"]}
    assert {k: float(block[k]) for k in expect} == expect
    for i, G in enumerate(d["Gamma"], 1):
        assert [float(v) for v in block[f"Gamma_{i}"].strip("{ }").split(",")] == [v for row in G for v in row]
    assert not re.search(rf"#define {P}_(C1|ETA|LAMBDA1|GAMMA1|EPS_MIN|D_MAX)\b", code.files[f"{m.name}.h"])
    scalars = {"H": m.h, "ALPHA": m.alpha, "G_MIN": m.g_min}
    lines = [f'#include <stdio.h>\n#include "{m.name}.h"\nint main(void)\n{{']
    lines += [f'    printf("{k} %.17g\\n", (double){P}_{k});' for k in scalars]
    lines += ["    return 0;", "}"]
    (tmp_path / "design.c").write_text("\n".join(lines) + "\n")
    exe = tmp_path / "design"
    res = run([host_cc(), *STRICT_FLAGS, f"-I{tmp_path}", tmp_path / "design.c", "-o", exe])
    assert res.returncode == 0, res.stderr
    got = dict(line.split() for line in run([exe]).stdout.splitlines())
    for k, v in scalars.items():
        assert float(got[k]) == v, k


def test_reference_differentiator_is_declared_for_firmware():
    """<name>_ref_* (D^alpha r on the target) are in the manifest as firmware functions
    (group controller: not left out by NO_SIM; the probe above checks their C
    declarations), smp_run_ref in the simulation group, with the struct kind "ref"."""
    code = emit(derive(build_model(load_spec(EXAMPLES / "paper_second_order.yaml"))))
    m = code.manifest
    groups = {f.name: f.group for f in m.functions}
    assert {groups[n] for n in ("ref_init", "ref_step", "ref_beyond_horizon", "ref_size")} == {"controller"}
    assert groups["smp_run_ref"] == "simulation"
    assert [p.kind for p in m.function("ref_step").params] == ["ref", "real"] and m.function("ref_step").returns == "real"
    assert m.sizes["REF_WINDOW"] >= 1 and m.sizes["REF_MODES"] >= 1
