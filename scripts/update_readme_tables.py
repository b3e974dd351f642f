"""Write the parameter tables (scripts/param_tables.py) into the README between its markers.

    python scripts/update_readme_tables.py
"""

import re
from pathlib import Path

from param_tables import tables

README = Path(__file__).resolve().parents[1] / "README.md"
PATTERN = re.compile(r"(<!-- param-tables[^>]*-->\n)(.*?)(<!-- /param-tables -->)", re.S)


def main() -> None:
    text = README.read_text()
    if not PATTERN.search(text):
        raise SystemExit("README.md has no param-tables markers")
    README.write_text(PATTERN.sub(lambda m: m.group(1) + tables() + m.group(3), text))


if __name__ == "__main__":
    main()
