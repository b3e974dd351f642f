"""Point colours for pictures, in the paper's style: environment dark on a white page, smoke red.

Every function returns an (N, 3) float64 array of RGB in [0, 1]. Pure numpy.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

BACKGROUND = (1.0, 1.0, 1.0)
ENVIRONMENT = (0.12, 0.12, 0.12)
SMOKE = (0.86, 0.08, 0.08)

#: Colours of the pipeline's stages, by stage name. Code 0 ("kept") is the environment.
STAGE_COLORS: dict[str, tuple[float, float, float]] = {
    "kept": ENVIRONMENT,
    "beyond_r_max": (0.55, 0.55, 0.55),
    "intensity": SMOKE,
    "doscor": (1.00, 0.55, 0.00),
    "sg": (0.58, 0.20, 0.75),
    "ror2d": (0.10, 0.45, 0.85),
    "ror": (0.10, 0.45, 0.85),
    "sor": (0.00, 0.62, 0.55),
    "dror": (0.85, 0.70, 0.00),
    "dsor": (0.60, 0.35, 0.15),
    "lior": (0.95, 0.40, 0.60),
    "lidror": (0.40, 0.60, 0.10),
}

#: Simulated clouds' ``label`` field: 0 environment, 1 aerosol, 2 small object.
LABEL_NAMES = {0: "environment", 1: "aerosol", 2: "small object"}
LABEL_COLORS: dict[int, tuple[float, float, float]] = {
    0: ENVIRONMENT,
    1: SMOKE,
    2: (0.10, 0.45, 0.85),
}

# For stage names and labels without a fixed colour; none of these is red or near-black.
_SPARE = [(0.00, 0.62, 0.55), (0.85, 0.70, 0.00), (0.60, 0.35, 0.15), (0.95, 0.40, 0.60),
          (0.40, 0.60, 0.10), (0.30, 0.75, 0.93), (0.50, 0.50, 0.00), (0.70, 0.70, 0.90)]


def uniform_colors(n: int, color=ENVIRONMENT) -> np.ndarray:
    """``n`` points of one colour."""
    return np.tile(np.asarray(color, dtype=np.float64), (int(n), 1))


def normalise_intensity(intensity: np.ndarray, low_pct: float = 1.0,
                        high_pct: float = 99.0) -> np.ndarray:
    """Intensities mapped to [0, 1] between two percentiles, so any sensor's scale works.

    Values outside the percentiles are clipped. A constant field, or one with no finite value, maps
    to 0.5; NaN values map to 0.5 too.
    """
    values = np.asarray(intensity, dtype=np.float64).reshape(-1)
    out = np.full(values.shape, 0.5)
    finite = np.isfinite(values)
    if not finite.any():
        return out
    low, high = np.percentile(values[finite], [low_pct, high_pct])
    if not high > low:
        return out
    out[finite] = np.clip((values[finite] - low) / (high - low), 0.0, 1.0)
    return out


def intensity_colors(intensity: np.ndarray, light: float = 0.62, dark: float = 0.0) -> np.ndarray:
    """Greys from the percentile-normalised intensity: strong returns dark, weak ones light grey.

    The lightest grey (``light``) stays clearly darker than the white background.
    """
    t = normalise_intensity(intensity)
    grey = light + (dark - light) * t
    return np.repeat(grey[:, None], 3, axis=1)


def environment_colors(n: int, intensity: np.ndarray | None = None) -> np.ndarray:
    """The environment: by intensity when given, else uniformly dark."""
    if intensity is None:
        return uniform_colors(n, ENVIRONMENT)
    return intensity_colors(intensity)


def smoke_colors(n: int) -> np.ndarray:
    """Smoke: uniformly red."""
    return uniform_colors(n, SMOKE)


def stage_name_map(stage_names) -> dict[int, str]:
    """Stage code -> name from a mapping, or from a sequence (code = position)."""
    if isinstance(stage_names, Mapping):
        return {int(k): str(v) for k, v in stage_names.items()}
    return dict(enumerate(str(n) for n in stage_names))


def stage_palette(stage_names) -> dict[int, tuple[float, float, float]]:
    """One colour per stage code: 0 (kept) dark, a named stage :data:`STAGE_COLORS` or a spare."""
    palette, spare = {}, iter(_SPARE * 4)
    for code, name in sorted(stage_name_map(stage_names).items()):
        if code == 0:
            palette[code] = ENVIRONMENT
        elif name in STAGE_COLORS:
            palette[code] = STAGE_COLORS[name]
        else:
            palette[code] = next(spare, (0.5, 0.5, 0.5))
    return palette


def _table(palette: dict[int, tuple], fallback) -> list[tuple]:
    """A palette keyed by code as a list indexed by code (gaps get ``fallback``)."""
    return [palette.get(k, fallback) for k in range(max(palette, default=-1) + 1)]


def _by_code(codes: np.ndarray, palette: list, fallback) -> np.ndarray:
    codes = np.asarray(codes).reshape(-1)
    if codes.size and not np.issubdtype(codes.dtype, np.integer):
        rounded = np.rint(np.nan_to_num(codes.astype(np.float64), nan=-1.0))
        codes = rounded.astype(np.int64)
    codes = codes.astype(np.int64, copy=False)
    table = np.asarray(palette, dtype=np.float64).reshape(-1, 3)
    out = np.tile(np.asarray(fallback, dtype=np.float64), (len(codes), 1))
    valid = (codes >= 0) & (codes < len(table))
    out[valid] = table[codes[valid]]
    return out


def stage_colors(stage: np.ndarray, stage_names) -> np.ndarray:
    """Colours from the pipeline's per-point stage codes (0 kept, k removed by ``stage_names[k]``).

    Codes outside ``stage_names`` are grey.
    """
    grey = (0.5, 0.5, 0.5)
    return _by_code(stage, _table(stage_palette(stage_names), grey), grey)


def label_palette(labels) -> dict[int, tuple[float, float, float]]:
    """Colour per label value present: :data:`LABEL_COLORS`, then spare colours."""
    palette, spare = {}, iter(_SPARE * 4)
    for value in sorted(int(v) for v in labels):
        palette[value] = LABEL_COLORS.get(value) or next(spare, (0.5, 0.5, 0.5))
    return palette


def label_colors(label: np.ndarray) -> tuple[np.ndarray, list[tuple[str, tuple]]]:
    """Colours from a ``label`` field and the legend entries (name, colour) of the labels
    present."""
    values = np.rint(np.nan_to_num(np.asarray(label, dtype=np.float64).reshape(-1),
                                   nan=-1.0)).astype(np.int64)
    present = np.unique(values)
    palette = label_palette(present[present >= 0])
    colors = _by_code(values, _table(palette, (0.5, 0.5, 0.5)), (0.5, 0.5, 0.5))
    legend = [(LABEL_NAMES.get(k, f"label {k}"), palette[k]) for k in sorted(palette)]
    return colors, legend


def stage_legend(stage: np.ndarray | None, stage_names) -> list[tuple[str, tuple]]:
    """Legend entries (name, colour) of the stages, only those present when ``stage`` is given."""
    names = stage_name_map(stage_names)
    palette = stage_palette(names)
    if stage is None:
        present = sorted(names)
    else:
        present = [int(k) for k in np.unique(np.asarray(stage).astype(np.int64)) if int(k) in names]
    return [(names[k], palette[k]) for k in present]
