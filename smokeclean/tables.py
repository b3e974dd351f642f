"""Plain-text output shared by reports, evaluations and benchmarks: markdown tables and
JSON-safe values. Strings only; the CLI decides where they go."""

from __future__ import annotations

import numpy as np


def markdown_table(header: list[str], rows: list[list[str]], numeric: list[bool]) -> str:
    """An aligned markdown table; ``numeric`` columns are right-aligned (``--:``)."""
    widths = [max(len(h), *(len(r[i]) for r in rows)) if rows else len(h)
              for i, h in enumerate(header)]

    def line(cells):
        return "| " + " | ".join(c.rjust(w) if num else c.ljust(w)
                                 for c, w, num in zip(cells, widths, numeric)) + " |"

    sep = "|" + "|".join(("-" * (w + 1) + ":") if num else ("-" * (w + 2))
                         for w, num in zip(widths, numeric)) + "|"
    return "\n".join([line(header), sep] + [line(r) for r in rows])


def json_safe(value):
    """A copy JSON can hold: numpy scalars to Python, NaN and infinities to None."""
    if isinstance(value, dict):
        return {str(k): json_safe(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [json_safe(v) for v in value]
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, float) and not np.isfinite(value):
        return None
    return value
