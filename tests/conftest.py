"""pytest options and fixtures; helpers live in tests/support/helpers.py."""

from __future__ import annotations

import pytest
from hypothesis import settings

from fogen.design.derive import derive
from fogen.design.model import build_model

# Property tests draw the same examples on every run and machine (no random seed, no example
# database): a test's result, and its running time, must not depend on the draw of the day.
settings.register_profile("fogen", derandomize=True, database=None)
settings.load_profile("fogen")

def pytest_addoption(parser):
    parser.addoption("--update-golden", action="store_true",
                     help="rewrite generated/ from the examples instead of comparing")


@pytest.fixture
def update_golden(request) -> bool:
    return request.config.getoption("--update-golden")


@pytest.fixture
def controller_of():
    return lambda spec: derive(build_model(spec))
