"""The README's generated parts agree with what generates them."""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from param_tables import tables, temporal_table  # noqa: E402
from update_readme_tables import PATTERN, TEMPORAL_PATTERN  # noqa: E402


def test_readme_parameter_tables_are_the_generated_ones():
    match = PATTERN.search((ROOT / "README.md").read_text())
    assert match, "README lost its param-tables markers"
    assert match.group(2) == tables(), "run: python scripts/update_readme_tables.py"


def test_temporal_options_table_is_the_generated_one():
    match = TEMPORAL_PATTERN.search((ROOT / "docs" / "temporal.md").read_text())
    assert match, "docs/temporal.md lost its temporal-options markers"
    assert match.group(2) == temporal_table(), "run: python scripts/update_readme_tables.py"
