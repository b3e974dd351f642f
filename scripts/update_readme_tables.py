"""Write the parameter tables (scripts/param_tables.py) into the README, and the options of
temporal evidence into docs/temporal.md, between their markers.

    python scripts/update_readme_tables.py
"""

import re
from pathlib import Path

from param_tables import tables, temporal_table

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
TEMPORAL_DOC = ROOT / "docs" / "temporal.md"
PATTERN = re.compile(r"(<!-- param-tables[^>]*-->\n)(.*?)(<!-- /param-tables -->)", re.S)
TEMPORAL_PATTERN = re.compile(r"(<!-- temporal-options[^>]*-->\n)(.*?)(<!-- /temporal-options -->)",
                              re.S)


def _write(path: Path, pattern: re.Pattern, table: str, marker: str) -> None:
    text = path.read_text()
    if not pattern.search(text):
        raise SystemExit(f"{path.name} has no {marker} markers")
    path.write_text(pattern.sub(lambda m: m.group(1) + table + m.group(3), text))


def main() -> None:
    _write(README, PATTERN, tables(), "param-tables")
    _write(TEMPORAL_DOC, TEMPORAL_PATTERN, temporal_table(), "temporal-options")


if __name__ == "__main__":
    main()
