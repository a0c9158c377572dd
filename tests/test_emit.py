"""Emission: determinism, compile cleanliness, numeric agreement with CasADi, writing."""

import re
import subprocess

import numpy as np
import pytest

from support.helpers import ALL_MODIFICATIONS, chain_spec, make_spec, with_modifications
from fogen.codegen.binding import open_library
from fogen.toolchain.cbuild import STRICT_FLAGS, find_cc
from fogen.codegen.emit import emit, write
from fogen.core.symbols import states


x1, x2 = states(2)


@pytest.fixture(scope="module")
def ctrl2():
    from fogen.design.derive import derive
    from fogen.design.model import build_model
    return derive(build_model(chain_spec(2)))


def test_same_controller_same_bytes(ctrl2, controller_of):
    a = emit(ctrl2).files
    b = emit(controller_of(chain_spec(2))).files
    assert a == b


def test_banner_names_template_hash_and_do_not_edit(ctrl2):
    code = emit(ctrl2)
    for name, text in code.files.items():
        if name.endswith(".json"):          # no comments in JSON: the manifest says it in a field
            assert "do not edit" in code.manifest.generator and code.manifest.build_hash == code.build_hash
            continue
        head = "\n".join(text.splitlines()[:4])
        assert "do not edit" in head
        assert re.search(r"template \S+\.j2", head), name
        assert code.build_hash in head


@pytest.mark.parametrize("precision", ["double", "float"])
def test_strict_compile(ctrl2, tmp_path, precision):
    code = emit(ctrl2, precision)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    proc = subprocess.run([find_cc(), *STRICT_FLAGS, "-O2", "-c", "chain2.c"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr


@pytest.fixture(scope="module")
def ctrl_modified():
    """chain_spec(3) with every deployable modification (docs/method.md#deployable-modifications)."""
    from fogen.design.derive import derive
    from fogen.design.model import build_model
    return derive(build_model(with_modifications(chain_spec(3), name="allmods", **ALL_MODIFICATIONS)))


@pytest.mark.parametrize("precision", ["double", "float"])
def test_strict_compile_with_every_modification(ctrl_modified, tmp_path, precision):
    code = emit(ctrl_modified, precision)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    proc = subprocess.run([find_cc(), *STRICT_FLAGS, "-O2", "-c", "allmods.c"], cwd=tmp_path,
                          capture_output=True, text=True)
    assert proc.returncode == 0 and proc.stderr == "", proc.stderr
    assert "fmin" in code.files["allmods.c"] and "fabs" in code.files["allmods.c"]


@pytest.mark.parametrize("which", ["chain2", "allmods"])
def test_c_matches_casadi_graph(ctrl2, ctrl_modified, which):
    """The printer writes what the CasADi instruction list computes."""
    ctrl = {"chain2": ctrl2, "allmods": ctrl_modified}[which]
    code = emit(ctrl)
    cf = open_library(code)
    rng = np.random.default_rng(0)
    for f in code.functions:
        for _ in range(20):
            args = [rng.uniform(-1, 1) if p.scalar else rng.uniform(-1, 1, p.size) for p in f.inputs]
            got = cf.evaluate(f.name, *args)
            ref = f.function(*[np.atleast_1d(a) for a in args])
            ref = ref if isinstance(ref, (list, tuple)) else [ref]
            for g, r in zip(got, ref):
                np.testing.assert_allclose(g, np.array(r).ravel(), rtol=1e-14, atol=1e-300)


def test_every_exported_symbol_has_the_prefix(ctrl2, tmp_path):
    code = emit(ctrl2)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    subprocess.run([find_cc(), "-std=c99", "-c", "chain2.c"], cwd=tmp_path, check=True)
    nm = subprocess.run(["nm", "-g", "--defined-only", "chain2.o"], cwd=tmp_path,
                        capture_output=True, text=True, check=True).stdout
    names = [line.split()[-1] for line in nm.splitlines() if line.strip()]
    assert names and all(n.startswith("chain2_") for n in names), names


def test_cse_never_worse_than_the_graph_and_the_dag_shares(ctrl2, controller_of):
    """casadi.cse never adds operations; and the derivation's DAG shares what the written-out
    trees repeat: at n = 4 the control law's graph is over 10x smaller than its trees (measured
    17974 tree vs 396 graph operations), a margin that only a loss of sharing would break."""
    for f in emit(ctrl2).functions:
        assert f.ops <= f.ops_graph
    law = next(f for f in emit(controller_of(chain_spec(4))).functions if f.name == "control_law")
    assert law.ops <= law.ops_graph < law.ops_tree / 10


def test_float_build_has_float_literals_only(ctrl2):
    text = re.sub(r"/\*.*?\*/", "", emit(ctrl2, "float").files["chain2.c"], flags=re.S)   # code only
    literals = re.findall(r"(?<![\w.])(\d+\.\d*(?:e[-+]?\d+)?f?|\d+e[-+]?\d+f?)", text)
    assert literals and all(lit.endswith("f") for lit in literals)
    assert re.search(r"\b(exp|sin|cos|sqrt|hypot|fmax)\(", text) is None


def test_sg_is_finite_when_epsilon_underflows(controller_of):
    """t far past 745/a: exp(-a t) = 0 in double, and sg(0, 0) must not be NaN."""
    ctrl = controller_of(make_spec([[x1]], a=10))
    code = emit(ctrl)
    cf = open_library(code)
    est = np.zeros(ctrl.model.n_est)
    for x in (0.0, 1e-300, -1e-310, 0.5):
        (u,) = cf.evaluate("control", 1e4, np.array([x]), 0.0, 0.0, est + 1)
        (dest,) = cf.evaluate("adaptive_law", 1e4, np.array([x]), 0.0, 0.0, est + 1)
        assert np.all(np.isfinite(u)) and np.all(np.isfinite(dest))


def test_write_skips_unchanged_and_is_all_or_nothing(ctrl2, tmp_path, monkeypatch):
    code = emit(ctrl2)
    out = tmp_path / "gen" / "chain2"
    assert len(write(code, out)) == len(code.files) == 7   # .h .c .json Makefile CMakeLists.txt toolchain main
    stamp = {p.name: p.stat().st_mtime_ns for p in out.iterdir()}
    assert write(code, out) == []
    assert {p.name: p.stat().st_mtime_ns for p in out.iterdir()} == stamp
    # a failure while writing leaves the previous files untouched
    import fogen.codegen.output as emit_mod
    changed = emit(ctrl2, "float")
    real_replace = emit_mod.os.replace

    def failing_replace(src, dst):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(emit_mod.os, "replace", failing_replace)
    with pytest.raises(Exception, match="cannot write"):
        write(changed, out)
    monkeypatch.setattr(emit_mod.os, "replace", real_replace)
    assert all((out / n).read_text() == t for n, t in code.files.items())
    assert not [p for p in out.parent.iterdir() if p.name.startswith(".")]


def test_no_sim_macro_leaves_the_simulation_driver_out(ctrl2, tmp_path):
    """Firmware builds with -D<NAME>_NO_SIM: the controller step stays; the
    simulation drivers, their integrator tables (graded start-up, sampled plant)
    and the integrator's next_time go. Public functions: exactly the manifest's."""
    code = emit(ctrl2)
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    public, local = {}, {}
    for flag in ("", "-DCHAIN2_NO_SIM"):
        obj = tmp_path / f"o{len(public)}.o"
        cmd = [find_cc(), *STRICT_FLAGS, "-O0", *([flag] if flag else []), "-c", "chain2.c", "-o", str(obj)]
        proc = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0 and proc.stderr == "", proc.stderr
        nm = subprocess.run(["nm", str(obj)], capture_output=True, text=True, check=True)
        rows = [line.split() for line in nm.stdout.splitlines() if len(line.split()) == 3]
        public[flag] = {n for _, t, n in rows if t == "T"}
        local[flag] = {n for _, t, n in rows if t in "tr"}
    m = code.manifest
    every = {f"chain2_{f.name}" for f in m.functions}
    sim = {f"chain2_{f.name}" for f in m.functions if f.group == "simulation"}
    assert public[""] == every
    assert public["-DCHAIN2_NO_SIM"] == every - sim and "chain2_step" in public["-DCHAIN2_NO_SIM"]
    assert {"chain2_fi_ctrl", "chain2_fi_sim", "chain2_fi_plant", "chain2_fi_next_time"} <= local[""]
    assert "chain2_fi_ctrl" in local["-DCHAIN2_NO_SIM"]
    assert not {"chain2_fi_sim", "chain2_fi_plant", "chain2_fi_next_time"} & local["-DCHAIN2_NO_SIM"]


def test_graded_tables_only_in_simulation_builds(ctrl2, tmp_path):
    """The controller runs with the plain start: the graded start-up tables (and the
    sampled plant's) sit inside the NO_SIM guard, so firmware carries none of them."""
    code = emit(ctrl2)
    text = code.files["chain2.c"]
    tab = text[text.index("static const chain2_hist_real chain2_fi_tab[]"):]
    tab = tab[:tab.index("\n};\n")]
    head, _, guarded = tab.partition("#ifndef CHAIN2_NO_SIM")
    assert "graded start-up" not in head and "graded start-up" in guarded
    assert "h = 0.001" in guarded and "h = 0.001" not in head      # the plant's step h / 10
    assert guarded.rstrip().endswith("#endif")


def _hash_with(tmp_path, mutate=None):
    """build_hash over a copy of fogen's shaping sources, one file changed by `mutate`."""
    import shutil
    from fogen.codegen.emit import build_hash, shaping_sources
    from fogen.design.model import build_model

    package = tmp_path / "fogen"
    for name, src in shaping_sources():
        (package / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src, package / name)
    if mutate:
        mutate(package)
    return build_hash(build_model(chain_spec(2)), "double", "double", package=package)


def test_build_hash_covers_the_printer_source(tmp_path):
    """A change to a file that shapes the output (here the C printer) changes the
    build hash, so `fogen build` regenerates after fogen itself changed."""
    from fogen.codegen.emit import build_hash
    from fogen.design.model import build_model

    base = _hash_with(tmp_path / "a")
    assert base == build_hash(build_model(chain_spec(2)), "double", "double")   # the copy hashes the same

    def edit(package):
        p = package / "codegen" / "cprinter.py"
        p.write_text(p.read_text().replace("PART_SIZE = 400", "PART_SIZE = 399"))

    assert _hash_with(tmp_path / "b", edit) != base

    def edit_flags(package):
        p = package / "toolchain" / "compilers.py"
        p.write_text(p.read_text() + "\nEXTRA_FLAG = 1\n")

    assert _hash_with(tmp_path / "c", edit_flags) != base                 # the Makefile's flags

    def edit_prose(package):          # comments, docstrings and blank lines only
        p = package / "codegen" / "cprinter.py"
        text = p.read_text()
        p.write_text('"""Another module docstring."""\n' + text.split('"""', 2)[2].replace(
            "PART_SIZE = 400", "\n\nPART_SIZE = 400   # a new comment") + "\n# the end\n")

    assert _hash_with(tmp_path / "d", edit_prose) == base                 # prose does not change the code


def test_code_text_keeps_the_code_and_drops_the_prose():
    """code_text: the module's AST with each docstring replaced by `...`, nothing else changed,
    for every shaping source; comments (not # inside strings) and blank lines gone."""
    import ast

    from fogen.codegen.emit import code_text, shaping_sources

    def without_docstrings(tree):
        for node in ast.walk(tree):
            body = getattr(node, "body", None)
            if (isinstance(node, (ast.Module, ast.ClassDef, ast.FunctionDef, ast.AsyncFunctionDef)) and body
                    and isinstance(body[0], ast.Expr) and isinstance(body[0].value, ast.Constant)
                    and isinstance(body[0].value.value, str)):
                body[0] = ast.Expr(ast.Constant(Ellipsis))
        return ast.dump(tree)

    for name, src in shaping_sources():
        text = src.read_text()
        assert ast.dump(ast.parse(code_text(text))) == without_docstrings(ast.parse(text)), name
    sample = 'def f(x):\n    """Doc."""\n\n    return "#not a comment"  # a comment\n'
    assert code_text(sample) == 'def f(x):\n    ...\n    return "#not a comment"\n'


def test_header_opens_with_the_firmware_capsule(ctrl2):
    """The public part comes first: the guide (t, reset, estimates, -lm), the status enum,
    the controller struct and init/step/accessors, before any internal function; every
    prototype line fits in 100 columns."""
    from fogen.codegen.signatures import WIDTH

    code = emit(ctrl2)
    h = code.files["chain2.h"]
    guide = h[:h.index("#include <stdint.h>")]
    for needle in ("chain2_init(&c, CHAIN2_H, est0)", "time since init", "\n * Reset: call chain2_init again",
                   "chain2_estimates(&c, est)", "Link with -lm"):
        assert needle in guide, needle           # each paragraph of the guide on a line of its own
    order = [h.index(s) for s in ("typedef enum", "} chain2_ctrl;", "chain2_status chain2_init(",
                                  "chain2_status chain2_step(", "chain2_status chain2_last_status(", "void chain2_control_law(",
                                  "chain2_sim_init(")]
    assert order == sorted(order)
    for sig in code.manifest.functions:
        for line in sig.wrapped("chain2", "chain2_real").splitlines():
            assert len(line) <= WIDTH, line
    body = [line for line in (h + code.files["chain2.c"]).splitlines()[4:] if not line.startswith(" * Spec")]
    assert max(len(line) for line in body) <= WIDTH


def test_wrap_c_keeps_a_closing_comment_within_the_width():
    """A comment line whose last word plus the closing */ passes the width is broken before
    that word (the long spec names of a real build put such lines in the templates)."""
    from fogen.codegen.signatures import wrap_c

    for width in (40, 60, 100):
        for line in (" * order of a_very_long_prefix_fi_modesum (pointer form: gcc and clang vectorize it "
                     "alike). */", "    /* " + "word " * 30 + "end */"):
            out = wrap_c(line, width).split("\n")
            assert all(len(piece) <= width for piece in out), out
            assert out[-1].endswith("*/") and " ".join(line.replace("*/", "").replace("/*", "").replace(
                " * ", " ").split()) == " ".join(" ".join(out).replace("*/", "").replace("/*", "").replace(
                " * ", " ").replace(" *", " ").split())


def test_intermediates_are_locals_with_derivation_names(ctrl2):
    """control_law: every intermediate a const local, named quantities commented, literals
    in shortest round-trip form; work[] unused (nothing crosses a part)."""
    code = emit(ctrl2, "float")
    c = code.files["chain2.c"]
    body = c[c.index("void chain2_control_law("):c.index("\n}\n", c.index("void chain2_control_law("))]
    assert "work[" not in body.split("{", 1)[1] and code.sizes["WORK_SIZE"] == 1
    assert re.search(r"const chain2_real v\d+ = .*;  /\* z2 \*/", body)
    assert re.search(r"/\* alpha1 \*/", body) and re.search(r"/\* dalpha1/dx1 \*/", body)
    assert "0.00999999978" not in c and "1e-06f" in code.files["chain2.h"]      # G_MIN in float


def test_makefile_flags_come_from_the_registry_and_build_clean(ctrl2, tmp_path):
    """The emitted Makefile's CFLAGS / ARM_CFLAGS are the registry's strict and firmware
    flags (fogen.toolchain.compilers), and `make` / `make cortex-m4` build warning-free."""
    import shutil

    from fogen.toolchain.compilers import C_WARNINGS, CORTEX_M4_CPU, CROSS_CC, FIRMWARE_CODEGEN, WARNINGS

    code = emit(ctrl2)
    mk = code.files["Makefile"]
    assert f"CFLAGS ?= {' '.join(('-std=c99', '-O2', *WARNINGS, *C_WARNINGS))}\n" in mk
    assert f"ARM_CFLAGS ?= {' '.join(('-std=c99', *CORTEX_M4_CPU, *FIRMWARE_CODEGEN, *WARNINGS, *C_WARNINGS))}\n" in mk
    for name, text in code.files.items():
        (tmp_path / name).write_text(text)
    targets = ["all"] + (["cortex-m4"] if shutil.which(CROSS_CC) else [])
    for target in targets:
        proc = subprocess.run(["make", "-s", target, f"CC={find_cc()}"], cwd=tmp_path, capture_output=True, text=True)
        assert proc.returncode == 0 and not proc.stderr.strip(), (target, proc.stdout + proc.stderr)
    assert (tmp_path / "chain2.o").exists()


def test_d_max_clamp_uses_the_law_s_literal_and_no_macro(controller_of):
    """Without runtime gains the history clamp of D_hat (step and simulation) bounds it by
    the literal the law's D_bar = min(max(D_hat, 0), D_max) uses, and the header has no
    D_MAX (or other design) macro to edit apart from the code (issue 19)."""
    from support.helpers import EXAMPLES
    from fogen.frontend.spec import load_spec
    code = emit(controller_of(load_spec(str(EXAMPLES / "paper_second_order_sampled.yaml"))))
    src, hdr = code.files[f"{code.name}.c"], code.files[f"{code.name}.h"]
    law = set(re.findall(r"= fmin\(([^,]+), v\d+\);  /\* D_bar \*/", src))
    clamps = re.findall(r"_fi_clamp\(&\w+, \w->fi_nodes,\s+&\w->fi\[0\]\[0\], [^,]+,\s+0\.0, ([^,]+), ", src)
    assert law == {"20.0"} and clamps == ["20.0", "20.0"]
    assert "_D_MAX" not in hdr + src and "#define PAPER_SECOND_ORDER_SAMPLED_C1" not in hdr


def test_evaluate_takes_the_manifest_inputs_at_their_sizes(ctrl2):
    """Library.evaluate: the inputs of the manifest in order, each array at its exact size."""
    code = emit(ctrl2)
    lib = open_library(code)
    est = np.zeros(code.sizes["NEST"])
    z, alpha = lib.evaluate("errors", np.array([0.5, -0.25]), 0.1, 0.0, est)
    assert z.shape == (2,) and alpha.shape == (1,) and z[0] == 0.5 - 0.1
    with pytest.raises(TypeError, match="takes 4 inputs"):
        lib.evaluate("errors", np.zeros(2), 0.0, 0.0)
    with pytest.raises(ValueError, match="x must have 2 values"):
        lib.evaluate("errors", np.zeros(3), 0.0, 0.0, est)
