"""fogen's YAML files and the bundled examples: what a file is (`file_kind`), list the
examples, copy one out (`fogen examples [NAME]`).

A file's kind is told by a top-level key only that kind has:

    phi        a plant spec           fogen build FILE, fogen simulate FILE, ...
    sampling   a sweep config         fogen sweep SPEC --over FILE
    search     a tuning space         fogen tune SPEC --space FILE
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from fogen.core.errors import FogenError
from fogen.core.files import create_new
from fogen.core.resources import examples_dir


@dataclass(frozen=True)
class FileKind:
    key: str             # the top-level key that marks it
    name: str            # spec | sweep config | tuning space
    use: str             # how a command takes it


FILE_KINDS = (FileKind("phi", "spec", "fogen build FILE"),
              FileKind("sampling", "sweep config", "fogen sweep SPEC --over FILE"),
              FileKind("search", "tuning space", "fogen tune SPEC --space FILE"))


def file_kind(data: Any) -> FileKind | None:
    """The kind of a YAML file from its top-level mapping (None: not one of fogen's)."""
    if isinstance(data, dict):
        return next((kind for kind in FILE_KINDS if kind.key in data), None)
    return None


def not_a(expected: str, data: Any) -> str | None:
    """The message for a file of another kind than `expected` (None: it may be one)."""
    kind = file_kind(data)
    if kind is None or kind.name == expected:
        return None
    article = "an" if expected[0] in "aeiou" else "a"
    return (f"this is a {kind.name} (top-level key `{kind.key}`), not {article} {expected}: "
            f"it is used as `{kind.use}`")


@dataclass(frozen=True)
class Example:
    name: str            # file name without .yaml
    path: Path
    description: str     # first sentence of the file's first comment
    kind: FileKind


def describe(text: str) -> str:
    """The first sentence of the leading comment block (its unindented lines)."""
    words = []
    for line in text.splitlines():
        if not line.startswith("#"):
            break
        body = line[1:]
        if not body.strip() or body.startswith("   "):      # blank comment line, or an indented formula
            if words:
                break
            continue
        words.append(body.strip())
    joined = " ".join(words)
    m = re.search(r"(?<=[.!?])\s", joined)
    first = joined[: m.start()] if m else joined
    return first[:-1] if first.endswith(":") else first


def examples() -> list[Example]:
    out = []
    for path in sorted(examples_dir().glob("*.yaml")):
        text = path.read_text(encoding="utf-8")
        kind = file_kind(yaml.safe_load(text)) or FILE_KINDS[0]      # the bundled files are fogen's own
        out.append(Example(path.stem, path, describe(text), kind))
    return out


def find_example(name: str) -> Example:
    """The bundled example NAME (or NAME.yaml); FogenError naming the known ones."""
    stem = name[:-5] if name.endswith(".yaml") else name
    known = {e.name: e for e in examples()}
    if stem not in known:
        raise FogenError(f"no example {name!r} (known: {', '.join(known)}; `fogen examples` lists them)")
    return known[stem]


def example_path(name: str) -> Path:
    """The bundled example NAME.yaml (a spec, sweep config or tuning space), wherever fogen
    is installed: fogen.load_spec(fogen.example_path("paper_second_order"))."""
    return find_example(name).path


def copy_example(name: str, dest_dir: Path) -> Path:
    """Copy NAME.yaml into dest_dir; never overwrites."""
    source = example_path(name)
    target = dest_dir / source.name
    try:
        create_new(target, source.read_text(encoding="utf-8"))   # no overwrite, even racing; whole or absent
    except FileExistsError:
        raise FogenError(f"{target} already exists: not overwritten (remove it or run elsewhere)") from None
    except OSError as exc:
        raise FogenError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target
