"""Golden files: generated/ holds the emitted C of the bundled examples, and
regenerating must reproduce it byte for byte. Refresh on purpose with
`make regen` or `pytest tests/test_golden.py --update-golden`."""

import pytest

from support.helpers import EXAMPLES, ROOT
from fogen.design.derive import derive
from fogen.codegen.emit import emit, write
from fogen.design.model import build_model
from fogen.frontend.spec import load_spec


GOLDEN = ["paper_second_order", "chua_hartley", "paper_second_order_sampled"]


@pytest.mark.parametrize("name", GOLDEN)
def test_generated_matches_golden(name, update_golden):
    spec = load_spec(str(EXAMPLES / f"{name}.yaml"))
    code = emit(derive(build_model(spec)))
    folder = ROOT / "generated" / spec.name
    if update_golden:
        write(code, folder)
        for stale in set(p.name for p in folder.iterdir()) - set(code.files):
            (folder / stale).unlink()
    # the set of files (SymForce-style directory compare), then their bytes
    assert sorted(p.name for p in folder.iterdir()) == sorted(code.files), \
        f"{folder}: files differ from a fresh build: run `make regen` if intended"
    for file, text in code.files.items():
        path = folder / file
        assert path.exists(), f"{path} missing: run `make regen`"
        assert path.read_text() == text, f"{path} differs from a fresh build: run `make regen` if intended"
