"""Every repository path that README.md and docs/*.md cite exists.

A citation is a path under one of the repository's folders (`fogen/...`, `templates/...`,
`tests/...`, `benchmarks/...`, `examples/...`, `scripts/...`, `docs/...`, `generated/...`,
`.ci/...`) that names a file (it has a file suffix) or a folder (a trailing `/`, or the
whole of an inline-code span), with or without a `#anchor` or a `:line` / `:first-last`
suffix (the file must have that many lines); or a bare module name in inline code
(`emit.py`, `step.c.j2`), which must be the name of a file in one of those folders.
Placeholders (`generated/<name>/`, `templates/*.j2`) and output folders of the commands
shown (`-o DIR`) are not citations. Anchors of docs/method.md are checked by
tests/test_method_doc.py.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from support.helpers import ROOT

DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
FOLDERS = ("fogen", "templates", "tests", "benchmarks", "examples", "scripts", "docs", "generated", ".ci")
SUFFIXES = ("py", "j2", "md", "yaml", "yml", "c", "h", "sh", "json", "toml", "txt", "cmake")
#: paths that exist only in the built wheel: setup.py's package_dir maps them onto these folders
WHEEL_ONLY = {"fogen/templates": "templates", "fogen/examples": "examples"}

_FOLDER = "|".join(re.escape(f) for f in FOLDERS)
_PATH = re.compile(rf"(?<![\w./~$-])((?:{_FOLDER})/[\w./<>*{{}}-]*)(#[\w-]*)?(?::(\d+)(?:-(\d+))?)?")
_BARE = re.compile(r"`([\w-]+\.(?:py|j2|c\.j2|h\.j2))(?::(\d+)(?:-(\d+))?)?`")
_CODE = re.compile(r"`([^`\n]+)`")
_OUTPUT_OPTION = re.compile(r"(?:^|\s)(?:-o|--output|--keep)\s+$")


def cited(text: str) -> list[tuple[int, str, int | None]]:
    """(line number, path, last line cited or None) of every citation in a markdown text."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        spans = {m.start(1): m.group(1) for m in _CODE.finditer(line)}
        for m in _PATH.finditer(line):
            path, last = m.group(1).rstrip("."), m.group(4) or m.group(3)
            whole_span = spans.get(m.start(1)) == m.group(0)
            names_file = re.search(rf"\.(?:{'|'.join(SUFFIXES)})$", path) is not None
            if any(c in path for c in "<>*{}") or _OUTPUT_OPTION.search(line[:m.start(1)]):
                continue
            if names_file or path.endswith("/") or whole_span or last:
                out.append((number, path, int(last) if last else None))
        for m in _BARE.finditer(line):
            out.append((number, m.group(1), int(m.group(3) or m.group(2)) if m.group(2) else None))
    return out


def _basenames() -> set[str]:
    names = set()
    for folder in FOLDERS:
        names |= {p.name for p in (ROOT / folder).rglob("*") if p.is_file() and "__pycache__" not in p.parts}
    return names


def problem(path: str, last: int | None, basenames: set[str]) -> str | None:
    """What is wrong with one citation, None if nothing."""
    if "/" in path:
        target = ROOT / WHEEL_ONLY.get(path.rstrip("/"), path)
        if not target.exists():
            return "no such file or folder"
    else:
        if path not in basenames:
            return "no file of that name in the repository"
        matches = [p for folder in FOLDERS for p in (ROOT / folder).rglob(path)]
        target = matches[0] if len(matches) == 1 else None
    if last is not None:
        if target is None or not target.is_file():
            return f"line {last} of a name that is not one file"
        lines = len(target.read_text(encoding="utf-8", errors="replace").splitlines())
        if last > lines:
            return f"line {last} cited, the file has {lines}"
    return None


def test_the_scan_finds_citations_and_flags_stale_ones():
    text = ("see `fogen/api.py`, `fogen/nope.py:3`, docs/method.md#leakage, `tests/`,\n"
            "`README.md:99999` no, `Makefile` no, `emit.py`, `c_harness.py`, `generated/<name>/`,\n"
            "fogen sweep a.yaml -o generated/tuned, `fogen/api.py:100000`\n")
    found = cited(text)
    assert [(n, p) for n, p, _ in found] == [(1, "fogen/api.py"), (1, "fogen/nope.py"), (1, "docs/method.md"),
                                           (1, "tests/"), (2, "emit.py"), (2, "c_harness.py"), (3, "fogen/api.py")]
    names = _basenames()
    assert [problem(p, last, names) is None for _, p, last in found] == [True, False, True, True, True, False,
                                                                        False]


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_cited_paths_exist(doc):
    names = _basenames()
    found = cited(doc.read_text(encoding="utf-8"))
    stale = [f"{doc.name}:{n}: {p}" + (f":{last}" if last else "") + f": {why}"
             for n, p, last in found if (why := problem(p, last, names))]
    assert not stale, "\n".join(stale)


def test_the_docs_cite_paths():
    assert sum(len(cited(doc.read_text(encoding="utf-8"))) for doc in DOCS) > 100
