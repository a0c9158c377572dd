"""Where fogen's data files are: the C templates and the bundled example specs.

One place for the lookup, so every stage finds them the same way from a
checkout (`templates/`, `examples/` at the top of the repository) and from an
installed wheel (shipped as package data; see pyproject.toml).
"""

from __future__ import annotations

from pathlib import Path

_PACKAGE = Path(__file__).resolve().parent.parent        # .../fogen
_CHECKOUT = _PACKAGE.parent                              # the repository, in a checkout


def templates_dir() -> Path:
    """The folder of the Jinja C templates."""
    return _CHECKOUT / "templates"


def examples_dir() -> Path:
    """The folder of the bundled example specs."""
    return _CHECKOUT / "examples"
