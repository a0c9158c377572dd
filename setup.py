"""Package layout only (metadata: pyproject.toml).

The C templates and the example specs stay at the top of the repository
(templates/, examples/) and ship inside the package as fogen/templates and
fogen/examples; fogen.core.resources finds them in either place. fogen/py.typed
marks the package as typed (PEP 561).
"""

from setuptools import find_packages, setup

DATA = {"fogen.templates": "templates", "fogen.examples": "examples"}

setup(
    packages=find_packages(include=["fogen", "fogen.*"]) + sorted(DATA),
    package_dir=DATA,
    package_data={"fogen": ["py.typed"], "fogen.templates": ["*.j2", "fmu/*.j2"], "fogen.examples": ["*.yaml"]},
)
