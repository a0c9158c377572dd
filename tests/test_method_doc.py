"""docs/method.md is the document the product cites: every `docs/method.md#<anchor>`
in the repository, and every in-page link of the document, names one of its
headings; nothing cites the notes file outside the repository."""

from __future__ import annotations

import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
METHOD = ROOT / "docs" / "method.md"
SCANNED = ("README.md", "docs", "fogen", "templates", "tests", "examples", "generated")
SUFFIXES = {".md", ".py", ".j2", ".yaml", ".c", ".h", ".txt", ""}
OUTSIDE_NOTES = "NOTES" + ".md"


def _slug(heading: str) -> str:
    """GitHub's heading anchor: lower case, punctuation dropped, spaces to hyphens."""
    text = heading.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def _anchors() -> list[str]:
    lines = METHOD.read_text(encoding="utf-8").splitlines()
    return [_slug(m.group(1)) for line in lines if (m := re.match(r"#{1,6} (.+)", line))]


def _repo_files():
    for name in SCANNED:
        path = ROOT / name
        files = [path] if path.is_file() else sorted(p for p in path.rglob("*") if p.is_file())
        for f in files:
            if f.suffix in SUFFIXES and "__pycache__" not in f.parts:
                yield f


def test_headings_have_distinct_anchors():
    anchors = _anchors()
    assert len(anchors) == len(set(anchors)), sorted(a for a in anchors if anchors.count(a) > 1)


def test_every_cited_anchor_exists():
    anchors = set(_anchors())
    cited = {}
    for f in _repo_files():
        for anchor in re.findall(r"docs/method\.md#([\w\-]+)", f.read_text(encoding="utf-8", errors="replace")):
            cited.setdefault(anchor, f.relative_to(ROOT).as_posix())
    assert cited, "nothing cites docs/method.md"
    missing = {a: where for a, where in cited.items() if a not in anchors}
    assert not missing, missing


def test_in_page_links_resolve():
    anchors = set(_anchors())
    links = set(re.findall(r"\]\(#([\w\-]+)\)", METHOD.read_text(encoding="utf-8")))
    assert links and not links - anchors, sorted(links - anchors)


def test_nothing_cites_the_outside_notes():
    hits = [f.relative_to(ROOT).as_posix() for f in _repo_files()
            if OUTSIDE_NOTES in f.read_text(encoding="utf-8", errors="replace")]
    assert not hits, hits
