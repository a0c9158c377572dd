"""The README's size table is generated (scripts/size_table.py), as the other generated
pages are: it is what a fresh run writes, wherever the compilers are the ones it names
(other versions give other bytes: the table says which measured it)."""

from __future__ import annotations

import re
import runpy
import shutil

import pytest

from support.helpers import ROOT, require_toolchain

SCRIPT = ROOT / "scripts" / "size_table.py"


@pytest.fixture(scope="module")
def size_table():
    return runpy.run_path(str(SCRIPT), run_name="size_table")        # the module, main() not run


def readme_block(size_table) -> str:
    text = (ROOT / "README.md").read_text()
    found = re.search(re.escape(size_table["BEGIN"]) + r".*?" + re.escape(size_table["END"]), text, re.S)
    assert found, "README.md has no generated size-table block"
    return found.group(0)


def test_the_readme_block_has_a_row_per_example_and_names_its_compilers(size_table):
    block = readme_block(size_table)
    rows = re.findall(r"^\| (\w+) \(n = \d+, \d+ estimates\)((?: \| [^|]+)+) \|$", block, re.M)
    assert [name for name, _ in rows] == list(size_table["EXAMPLES"])
    assert all(len(cells.split(" | ")) == 9 for _, cells in rows)
    assert re.search(r"^Measured with host `.+ [\d.]+` and Cortex-M4F `arm-none-eabi-gcc [\d.]+`\.$", block, re.M)


def test_the_readme_block_is_what_a_fresh_run_writes(size_table):
    """`python scripts/size_table.py --check` (its table against the README's)."""
    require_toolchain()
    if shutil.which("arm-none-eabi-size") is None:
        pytest.skip("arm-none-eabi-size not installed")
    block = readme_block(size_table)
    here = size_table["compilers"]()
    if here not in block:
        recorded = next(line for line in block.splitlines() if line.startswith("Measured with"))
        pytest.skip(f"other compilers here ({here}) than the table's ({recorded}): its bytes are theirs")
    assert size_table["table"]() == block, "the size table is stale: run python scripts/size_table.py"
