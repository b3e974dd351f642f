"""Stage 2: the Weibull intensity threshold (paper Sec. III-B, Eqs. 3, 4, 4b), and the one type
every intensity threshold returns (:class:`IntensityThreshold`).

Fitting and thresholding are separate: :mod:`.weibull` fits, :func:`intensity_threshold`
returns I_th with how it was found, and the caller makes the mask ``intensity < I_th``. No
intensity scale is assumed (0-255, 0-65535 and 0-1 all occur). The ``aerosol`` stage's gate
(:mod:`.intensity_gate`) returns the same type.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from smokeclean.filters.intensity_modes import lowest_mode_split
from smokeclean.filters.weibull import WeibullFit, fit_weibull, weibull_quantile

# The paper's reading: a Weibull of every intensity of the band, I_th = Q(p), p in [0.10, 0.15].
MODEL = "weibull2"
PAPER_QUANTILE = 0.10
# Model "aerosol": I_th is at most this times the upper edge of the lowest mode.
MODE_CAP = 2.0


@dataclass(frozen=True)
class IntensityThreshold:
    """I_th and how it was found; ``threshold`` is None when none is defined.

    ``branch`` names the way (the intensity stage's "aerosol mode", "whole-band fit", "no fit";
    the gate's "constant", "spike", "discrete", "mode", "degenerate", "reference", "paper",
    "quantile"; "fixed" for a configured I_th). ``fit``: the Weibull behind the quantile;
    ``mode_edge``: where the lowest intensity mode ends (None without a separate low mode);
    ``mode_levels``: the histogram bins in that mode; ``grid``: (q, x0) when the intensities sit
    on levels x0 + k q; ``notes``: lines for the report.
    """

    threshold: float | None
    branch: str
    fit: WeibullFit | None = None
    mode_edge: float | None = None
    mode_levels: int = 0
    grid: tuple[float, float] | None = None
    notes: tuple[str, ...] = ()

    def scaled(self, ratio: float) -> float:
        """ratio x I_th; on a quantised grid snapped down to a level edge x0 + q (k + 1/2), so a
        threshold never lands on a level (2 x 0.5 would otherwise take every 1 along)."""
        t = ratio * self.threshold
        if self.grid is None:
            return t
        q, x0 = self.grid
        k = np.floor((t - x0) / q - 0.5 + 1e-9)
        return float(max(x0 + q * (k + 0.5), self.threshold))


def intensity_threshold(values: np.ndarray, *, model: str = MODEL,
                        quantile: float = PAPER_QUANTILE,
                        fallback_quantile: float = PAPER_QUANTILE,
                        mode_cap: float = MODE_CAP) -> IntensityThreshold:
    """I_th = Q(p) of a Weibull fitted to the intensities (paper Eqs. 3, 4, 4b).

    ``weibull2`` / ``weibull3``: 2- or 3-parameter MLE of every value, as the paper reads.
    ``aerosol``: the right-truncated MLE of the lowest intensity mode (the values below the valley
    that bounds it, :func:`~smokeclean.filters.intensity_modes.lowest_mode_split`); I_th =
    Q(``quantile``), at most ``mode_cap`` x the valley. Without a separate low mode it falls back
    to the paper's fit of every value with Q(``fallback_quantile``). Constant or too few values:
    no threshold.
    """
    split = lowest_mode_split(values) if model == "aerosol" else None
    notes = ()
    if model == "aerosol" and split is None:
        notes = (f"no separate low-intensity mode; Weibull fitted to every intensity, "
                 f"I_th = Q({fallback_quantile})",)
        quantile = fallback_quantile
    sample = values if split is None else values[values <= split]
    fit = fit_weibull(sample, three_parameter=model == "weibull3", truncated_above=split)
    if fit is None:
        return IntensityThreshold(None, "no fit", mode_edge=split,
                                  notes=("intensity is constant or too few distinct values; no "
                                         "Weibull fit, skipped",))
    threshold = weibull_quantile(fit, quantile)
    if split is not None:
        threshold = min(threshold, mode_cap * split)
    branch = "aerosol mode" if split is not None else "whole-band fit"
    return IntensityThreshold(threshold, branch, fit, split, notes=notes)
