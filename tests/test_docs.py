"""The README's generated parts agree with what generates them."""

from __future__ import annotations

import re
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "scripts"))

from param_tables import tables  # noqa: E402


def test_readme_parameter_tables_are_the_generated_ones():
    readme = (ROOT / "README.md").read_text()
    match = re.search(r"<!-- param-tables[^>]*-->\n(.*?)<!-- /param-tables -->", readme, re.S)
    assert match, "README lost its param-tables markers"
    assert match.group(1) == tables(), "run: python scripts/param_tables.py, paste into README"
