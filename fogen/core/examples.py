"""The bundled example specs: list them, copy one out (`fogen examples [NAME]`)."""

from __future__ import annotations

import re
from dataclasses import dataclass
from pathlib import Path

from fogen.core.errors import FogenError
from fogen.core.files import create_new
from fogen.core.resources import examples_dir


@dataclass(frozen=True)
class Example:
    name: str            # file name without .yaml
    path: Path
    description: str     # first sentence of the file's first comment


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
        out.append(Example(path.stem, path, describe(path.read_text(encoding="utf-8"))))
    return out


def copy_example(name: str, dest_dir: Path) -> Path:
    """Copy NAME.yaml into dest_dir; never overwrites."""
    stem = name[:-5] if name.endswith(".yaml") else name
    known = {e.name: e for e in examples()}
    if stem not in known:
        raise FogenError(f"no example {name!r} (known: {', '.join(known)}; `fogen examples` lists them)")
    target = dest_dir / f"{stem}.yaml"
    text = known[stem].path.read_text(encoding="utf-8")
    try:
        create_new(target, text)               # no overwrite, even racing; whole or absent
    except FileExistsError:
        raise FogenError(f"{target} already exists: not overwritten (remove it or run elsewhere)") from None
    except OSError as exc:
        raise FogenError(f"cannot write {target}: {exc.strerror or exc}") from None
    return target
