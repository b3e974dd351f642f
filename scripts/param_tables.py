"""Print the README's parameter tables from the option declarations of every stage.

    python scripts/param_tables.py > /tmp/params.md

The README holds this output between the markers ``<!-- param-tables -->`` and
``<!-- /param-tables -->``; a test checks that they agree.
"""

from dataclasses import fields

from smokeclean.config import PRESETS, SECTIONS, Config
from smokeclean.stages import BY_NAME

# Titles of the sections that are not stages.
TITLES = {"input": "What is read from the cloud",
          "range": "Stage 1, range split (paper Sec. III-A)",
          "carve": "Free-space carving of session maps (`map --session ... --carve`)",
          "temporal": "Temporal evidence in `batch` (docs/temporal.md), stage codes 14 and 15",
          "session": "One decision per session in `batch` (docs/sessions.md)"}


def _value(value) -> str:
    if value is None:
        return "null"
    return str(value).lower() if isinstance(value, bool) else str(value)


def _rows(section: str, options) -> list[str]:
    """One table row per declared option of a section (``options``: an instance)."""
    rows = []
    for f in fields(options):
        meta = f.metadata
        choices = f" ({' / '.join(meta['choices'])})" if meta["choices"] else ""
        rows.append(f"| `{section}.{f.name}` | {_value(getattr(options, f.name))} | "
                    f"{meta['unit']} | {meta['eq']} | {meta['doc']}{choices} |")
    return rows


def tables() -> str:
    paper = Config()
    lines = []
    for section in SECTIONS:
        title = BY_NAME[section].title if section in BY_NAME else TITLES[section]
        code = f", stage code {BY_NAME[section].code}" if section in BY_NAME else ""
        lines += [f"#### {title}: `{section}`{code}", "",
                  "| option | default (paper) | unit | eq. | meaning |", "|---|---|---|---|---|"]
        lines += _rows(section, getattr(paper, section)) + [""]
    lines += ["#### Presets", "", "| preset | what it changes from the paper's defaults |",
              "|---|---|"]
    for name, (summary, overrides) in PRESETS.items():
        changes = "; ".join(f"`{s}.{k}: {_value(v)}`" for s, opts in overrides.items()
                            for k, v in opts.items()) or "nothing"
        lines.append(f"| `{name}` | {summary}: {changes} |")
    return "\n".join(lines) + "\n"


def temporal_table() -> str:
    """The options of temporal evidence (docs/temporal.md)."""
    from smokeclean.temporal import TemporalConfig

    lines = ["| option | default | unit | eq. | meaning |", "|---|---|---|---|---|"]
    return "\n".join(lines + _rows(TemporalConfig.SECTION, TemporalConfig())) + "\n"


if __name__ == "__main__":
    print(tables(), end="")
