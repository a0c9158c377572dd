"""What the size report (fogen.checks.report) reads back from a compiled object: the
call graph among its own functions (gcc -fcallgraph-info; `find_cycle` refuses
recursion), its sections (`size -B -d`), its symbols with their sizes (`nm -S`) and the
stack qualifier of each frame (.su file); `_run` runs those tools and turns a failure
into a FogenError.
"""

from __future__ import annotations

import re
import subprocess
from collections.abc import Sequence
from pathlib import Path

from fogen.checks.report_types import Sections
from fogen.core.errors import FogenError

_CI_EDGE = re.compile(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"')


def callgraph_info(ci: Path) -> dict[str, set[str]]:
    """caller -> callees from gcc -fcallgraph-info (VCG); `file.c:name` of a
    static function becomes `name`."""
    graph: dict[str, set[str]] = {}
    for a, b in _CI_EDGE.findall(ci.read_text(errors="replace")):
        graph.setdefault(a.rsplit(":", 1)[-1], set()).add(b.rsplit(":", 1)[-1])
    return graph


def find_cycle(graph: dict[str, set[str]] | dict[str, tuple[str, ...]]) -> list[str] | None:
    """A call cycle (recursion) as [f, g, ..., f], or None."""
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(f: str) -> list[str] | None:
        state[f] = 1
        path.append(f)
        for g in graph.get(f, ()):
            if state.get(g) == 1:
                return path[path.index(g):] + [g]
            if g not in state and (c := visit(g)):
                return c
        path.pop()
        state[f] = 2
        return None

    for f in list(graph):
        if f not in state and (c := visit(f)):
            return c
    return None


def _run(cmd: Sequence[str]) -> str:
    try:
        proc = subprocess.run(list(cmd), capture_output=True, text=True, stdin=subprocess.DEVNULL)
    except FileNotFoundError as exc:
        raise FogenError(f"{cmd[0]} not found (needed for the size report)") from exc
    if proc.returncode != 0:
        raise FogenError(f"failed: {' '.join(cmd)}\n{(proc.stdout + proc.stderr).strip()}")
    return proc.stdout


def berkeley_size(tool: str, obj: Path) -> Sections:
    """text/data/bss of an object from `size -B -d` (binutils)."""
    out = _run([tool, "-B", "-d", str(obj)])
    for line in out.splitlines():
        parts = line.split()
        if len(parts) >= 3 and all(p.isdigit() for p in parts[:3]):
            return Sections(*(int(p) for p in parts[:3]))
    raise FogenError(f"cannot parse `{tool} -B -d {obj}`:\n{out}")


def _nm(tool: str, obj: Path) -> dict[str, tuple[str, int]]:
    """symbol -> (nm type letter, size in bytes; 0 if unknown)."""
    out = _run([tool, "-S", str(obj)])
    symbols: dict[str, tuple[str, int]] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[0] == "U":
            symbols[parts[1]] = ("U", 0)
        elif len(parts) == 4:
            symbols[parts[3]] = (parts[2], int(parts[1], 16))
        elif len(parts) == 3:
            symbols[parts[2]] = (parts[1], 0)
    return symbols


def _su_kinds(su: Path) -> dict[str, str]:
    kinds = {}
    for line in su.read_text(errors="replace").splitlines():
        fields = line.split("\t")
        if len(fields) >= 3:
            kinds[fields[0].rsplit(":", 1)[-1]] = fields[2].strip()
    return kinds
