"""Stage 2: Weibull intensity threshold (paper Sec. III-B, Eqs. 3, 4, 4b).

Fitting and thresholding are separate: :func:`fit_weibull` returns parameters,
:func:`weibull_quantile` returns I_th, and the caller makes the mask ``intensity < I_th``.
No intensity scale is assumed (0-255, 0-65535 and 0-1 all occur).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Above this many distinct values the fit uses evenly spaced order statistics of the sample
# (its empirical quantiles), which keeps a 30k-point fit at a few milliseconds.
MAX_FIT_VALUES = 4096


@dataclass(frozen=True)
class WeibullFit:
    """Weibull parameters: shape gamma, scale alpha, location mu (paper Eq. 3), and n, the number
    of values the fit stands for."""

    shape: float
    scale: float
    location: float
    n: int

    def pdf(self, x: np.ndarray) -> np.ndarray:
        """P(x; alpha, gamma, mu) = gamma/alpha ((x-mu)/alpha)^(gamma-1) exp(-((x-mu)/alpha)^gamma).
        """
        y = np.clip((np.asarray(x, dtype=np.float64) - self.location) / self.scale, 0, None)
        with np.errstate(divide="ignore", invalid="ignore"):
            p = self.shape / self.scale * y ** (self.shape - 1) * np.exp(-(y**self.shape))
        return np.where(np.isfinite(p), p, 0.0)


@dataclass(frozen=True)
class IntensityThreshold:
    """I_th and how it was found; ``threshold`` is None when no fit is defined.

    ``branch`` names the way it was found: "aerosol mode" (truncated fit of the lowest mode),
    "whole-band fit" (the paper's fit of every value) or "no fit".
    """

    threshold: float | None
    fit: WeibullFit | None
    lowest_mode_upper: float | None  # model "aerosol": the valley that bounds the aerosol mode
    branch: str
    note: str = ""


def intensity_threshold(values: np.ndarray, *, model: str = "weibull2", quantile: float = 0.10,
                        fallback_quantile: float = 0.10, mode_cap: float = 2.0
                        ) -> IntensityThreshold:
    """I_th = Q(p) of a Weibull fitted to the intensities (paper Eqs. 3, 4, 4b).

    ``weibull2`` / ``weibull3``: 2- or 3-parameter MLE of every value, as the paper reads.
    ``aerosol``: the right-truncated MLE of the lowest intensity mode (the values below the valley
    that bounds it, :func:`lowest_mode_split`); I_th = Q(``quantile``), at most ``mode_cap`` x the
    valley. Without a separate low mode it falls back to the paper's fit of every value with
    Q(``fallback_quantile``). Constant or too few values: no threshold.
    """
    from smokeclean.filters.intensity_gate import lowest_mode_split  # it imports this module

    split = lowest_mode_split(values) if model == "aerosol" else None
    note = ""
    if model == "aerosol" and split is None:
        note = (f"no separate low-intensity mode; Weibull fitted to every intensity, "
                f"I_th = Q({fallback_quantile})")
        quantile = fallback_quantile
    sample = values if split is None else values[values <= split]
    fit = fit_weibull(sample, three_parameter=model == "weibull3", truncated_above=split)
    if fit is None:
        return IntensityThreshold(None, None, split, "no fit", "intensity is constant or too few "
                                  "distinct values; no Weibull fit, skipped")
    threshold = weibull_quantile(fit, quantile)
    if split is not None:
        threshold = min(threshold, mode_cap * split)
    branch = "aerosol mode" if split is not None else "whole-band fit"
    return IntensityThreshold(threshold, fit, split, branch, note)


def weibull_quantile(fit: WeibullFit, p: float) -> float:
    """Q(p; alpha, gamma) = mu + alpha (-ln(1 - p))^(1/gamma) (paper Eq. 4b; mu = 0 for 2-param)."""
    return float(fit.location + fit.scale * (-np.log1p(-p)) ** (1.0 / fit.shape))


def _fit_values(values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct values and their counts, or evenly spaced order statistics for many distinct
    ones."""
    unique, counts = np.unique(values, return_counts=True)
    if len(unique) <= MAX_FIT_VALUES:
        return unique, counts.astype(np.float64)
    ordered = np.sort(values)
    picks = ordered[((np.arange(MAX_FIT_VALUES) + 0.5) * len(ordered) / MAX_FIT_VALUES).astype(int)]
    return picks, np.ones(MAX_FIT_VALUES)


def _mle_two_param(x: np.ndarray, w: np.ndarray) -> tuple[float, float, float]:
    """Weighted 2-parameter MLE on x > 0: (shape, scale, log-likelihood).

    The shape solves  sum w x^k ln x / sum w x^k - 1/k - mean_w(ln x) = 0  (monotone in k);
    then scale = (mean_w x^k)^(1/k).
    """
    top = x.max()
    u = x / top  # in (0, 1]: no overflow in u^k
    log_u = np.log(u)
    n = w.sum()
    mean_log = (w * log_u).sum() / n

    def score(k: float) -> float:
        uk = w * u**k
        return (uk * log_u).sum() / uk.sum() - 1.0 / k - mean_log

    from scipy.optimize import brentq

    lo, hi = 0.02, 200.0
    if score(hi) < 0:
        k = hi
    elif score(lo) > 0:
        k = lo
    else:
        k = brentq(score, lo, hi, xtol=1e-6, rtol=1e-8)
    scale_u = ((w * u**k).sum() / n) ** (1.0 / k)
    loglik = n * (np.log(k) - k * np.log(scale_u)) + (k - 1) * (w * log_u).sum() - n
    loglik -= n * np.log(top)  # Jacobian of the rescaling x = top u
    return float(k), float(scale_u * top), float(loglik)


def _mle_right_truncated(x: np.ndarray, w: np.ndarray, limit: float, start: tuple[float, float]
                         ) -> tuple[float, float]:
    """2-parameter MLE of a Weibull observed only below ``limit``: (shape, scale).

    log L = sum w [ln k - ln a + (k-1) ln(x/a) - (x/a)^k] - n ln F(limit), F the Weibull cdf.
    """
    from scipy.optimize import minimize

    n = w.sum()
    top = limit
    u = x / top

    def negative_loglik(params: np.ndarray) -> float:
        k, a = np.exp(params)
        z = u / a
        log_cdf = np.log(-np.expm1(-(1.0 / a) ** k))
        return -((w * (np.log(k / a) + (k - 1) * np.log(z) - z**k)).sum() - n * log_cdf)

    shape0, scale0 = start
    result = minimize(negative_loglik, np.log([shape0, scale0 / top]), method="Nelder-Mead",
                      options={"xatol": 1e-6, "fatol": 1e-9, "maxiter": 2000})
    k, a = np.exp(result.x)
    return float(k), float(a * top)


def fit_weibull(values: np.ndarray, *, three_parameter: bool = False,
                truncated_above: float | None = None) -> WeibullFit | None:
    """Maximum-likelihood Weibull fit of ``values`` (paper Eqs. 3, 4); None when undefined.

    ``truncated_above``: the values are the part of a Weibull sample below this limit (the rest
    is hidden among other returns); the fit is the right-truncated MLE of the whole distribution,
    2-parameter, and ``n`` the estimated size of the whole sample, len(values) / F(limit).

    Undefined (None): fewer than 3 finite values, or all values equal (constant or all zero).
    2-parameter (mu = 0): zeros, where the log-likelihood is -inf, count as half the smallest
    positive value. 3-parameter: mu is chosen in [0, min(x)) by maximising the profile
    likelihood with the shape held >= 1 (below 1 the likelihood is unbounded as mu -> min(x)).
    """
    x = np.asarray(values, dtype=np.float64)
    x = x[np.isfinite(x)]
    if len(x) < 3 or x.min() == x.max():
        return None
    if x.min() < 0:  # a shifted scale (the limit with it); intensities below zero are rare
        if truncated_above is not None:
            truncated_above -= x.min()
        x = x - x.min()
    positive = x[x > 0]
    x = np.where(x > 0, x, positive.min() / 2)
    support, weights = _fit_values(x)
    if truncated_above is not None:
        shape, scale = _mle_right_truncated(support, weights, truncated_above,
                                            _mle_two_param(support, weights)[:2])
        seen = -np.expm1(-((truncated_above / scale) ** shape))  # F(limit)
        return WeibullFit(shape, scale, 0.0, int(round(len(x) / max(seen, 1e-12))))
    if not three_parameter:
        shape, scale, _ = _mle_two_param(support, weights)
        return WeibullFit(shape, scale, 0.0, len(x))
    from scipy.optimize import minimize_scalar

    lowest = support.min()
    span = support.max() - lowest

    def negative_profile(mu: float) -> float:
        k, _, loglik = _mle_two_param(support - mu, weights)
        return -loglik if k >= 1 else np.inf

    best_mu = 0.0
    if lowest > 1e-9 * span:
        upper = lowest - 1e-6 * span
        result = minimize_scalar(negative_profile, bounds=(0.0, upper), method="bounded",
                                 options={"xatol": 1e-4 * span})
        if np.isfinite(result.fun) and result.fun < negative_profile(0.0):
            best_mu = float(result.x)
    shape, scale, _ = _mle_two_param(support - best_mu, weights)
    return WeibullFit(shape, scale, best_mu, len(x))
