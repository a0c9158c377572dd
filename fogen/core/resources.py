"""Where fogen's data files are: the C templates and the bundled example specs.

One place for the lookup, so every stage finds them the same way:

  * an installed wheel ships them inside the package, as fogen/templates and
    fogen/examples (setup.py maps the repository's folders there), found with
    importlib.resources;
  * a checkout (also `pip install -e .`, whose finder maps only the Python
    packages) has them at the top of the repository, templates/ and examples/.
"""

from __future__ import annotations

from functools import lru_cache
from importlib import resources
from pathlib import Path

from fogen.core.errors import FogenError


@lru_cache(maxsize=None)
def data_dir(name: str) -> Path:
    """The folder `name` (templates, examples): inside the installed package, else the checkout's."""
    shipped = resources.files("fogen") / name
    if isinstance(shipped, Path) and shipped.is_dir():
        return shipped
    checkout = Path(str(resources.files("fogen"))).resolve().parent / name
    if checkout.is_dir():
        return checkout
    raise FogenError(f"fogen's {name}/ folder is missing (looked in {shipped} and {checkout}): "
                     "the installation is incomplete; reinstall fogen")


def templates_dir() -> Path:
    """The folder of the Jinja C templates."""
    return data_dir("templates")


def examples_dir() -> Path:
    """The folder of the bundled example specs."""
    return data_dir("examples")
