"""The package layout shows the pipeline: stage folders in pipeline order, and
every import of fogen code points to the same or a lower layer (never up).

    core -> fractional, toolchain -> frontend -> design -> codegen -> simulation
         -> checks, fmu -> study, sweep -> api -> cli
"""

import ast
from pathlib import Path

import pytest

from support.helpers import ROOT

PACKAGE = ROOT / "fogen"
LAYERS = {          # layer number of each stage folder / top-level module
    "core": 0,
    "fractional": 1, "toolchain": 1,
    "frontend": 2,
    "design": 3,
    "codegen": 4,
    "simulation": 5,
    "checks": 6, "fmu": 6,
    "study": 7, "sweep": 7,
    "api": 8,
    "cli": 9, "__main__": 10,
    "__init__": 9,          # the public package namespace re-exports the API
}
#: fractional and toolchain are independent libraries of the same layer; so are checks and fmu
INDEPENDENT = {("fractional", "toolchain"), ("toolchain", "fractional"), ("checks", "fmu"), ("fmu", "checks")}


def _stage(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _imports(path: Path) -> list[tuple[str, int]]:
    tree = ast.parse(path.read_text(), str(path))
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            out.append((node.module, node.lineno))
        elif isinstance(node, ast.ImportFrom) and node.level > 0:
            out.append(("<relative>", node.lineno))
        elif isinstance(node, ast.Import):
            out += [(alias.name, node.lineno) for alias in node.names]
    return [(m, line) for m, line in out if m == "<relative>" or m == "fogen" or m.startswith("fogen.")]


def _modules():
    for path in sorted(PACKAGE.rglob("*.py")):
        rel = path.relative_to(ROOT).with_suffix("")
        yield ".".join(rel.parts), path


def test_every_module_sits_in_a_known_stage():
    unknown = {_stage(m) for m, _ in _modules()} - set(LAYERS)
    assert not unknown, f"modules outside the stage folders: {unknown}"


@pytest.mark.parametrize("module,path", list(_modules()), ids=lambda v: str(v) if isinstance(v, str) else "")
def test_imports_only_go_down(module, path):
    own = _stage(module)
    bad = []
    for target, line in _imports(path):
        if target == "<relative>":
            bad.append(f"{path.name}:{line}: relative import (use absolute fogen.* imports)")
            continue
        if target == "fogen":        # `from fogen import __version__`
            continue
        other = _stage(target)
        if other == own:
            continue
        if LAYERS[other] > LAYERS[own] or (LAYERS[other] == LAYERS[own] and (own, other) not in INDEPENDENT):
            bad.append(f"{path.name}:{line}: {own} imports {target} ({other} is not below {own})")
    assert not bad, "\n".join(bad)


def test_fractional_and_toolchain_do_not_import_each_other():
    for module, path in _modules():
        own = _stage(module)
        if own in ("fractional", "toolchain"):
            other = "toolchain" if own == "fractional" else "fractional"
            assert not [t for t, _ in _imports(path) if _stage(t) == other], path


def test_readme_tree_lists_the_stages_in_layer_order():
    """The README's package tree names every stage folder, in layer order (documentation
    that matches the code)."""
    text = (ROOT / "README.md").read_text()
    tree = text[text.index("    fogen/\n"):]
    tree = tree[:tree.index("\n\n")]
    listed = [line.split()[0].rstrip("/").removesuffix(".py") for line in tree.splitlines()[1:]]
    stages = {p.name for p in PACKAGE.iterdir() if p.is_dir() and (p / "__init__.py").exists()}
    assert stages <= set(listed), f"stage folders missing from the README tree: {stages - set(listed)}"
    assert [LAYERS[name] for name in listed] == sorted(LAYERS[name] for name in listed)
