"""The Weibull distribution of intensities (paper Eqs. 3, 4, 4b): one fit type, its quantile,
and the two estimators the thresholds use.

* :func:`fit_weibull`: maximum likelihood of exact values, 2- or 3-parameter, or right-truncated
  (the lowest part of a sample, the rest hidden among other returns);
* :func:`fit_binned_weibull`: interval-censored maximum likelihood of a histogram, truncated or
  not (integer counts with ties and exact zeros, where an MLE of exact values is pulled by the
  ties).

Both return a :class:`WeibullFit`; :func:`weibull_quantile` is I_th = Q(p). No intensity scale
is assumed (0-255, 0-65535 and 0-1 all occur).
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


def fit_binned_weibull(edges: np.ndarray, counts: np.ndarray, truncated: bool = True
                       ) -> WeibullFit | None:
    """Interval-censored 2-parameter Weibull MLE of binned values, or None.

    Bin j holds n_j values in [e_j, e_j+1). ``truncated``: the sample is the part of a Weibull
    below e_J (the upper edge), log L = sum_j n_j ln[(F(e_j+1) - F(e_j)) / F(e_J)]; otherwise
    the last bin is open, [e_J-1, inf), and nothing is renormalised. F(x) = 1 - exp(-(x/a)^k).
    Maximised on a log-spaced grid of (k, a) refined three times around the best cell (global,
    no starting point; the truncated likelihood can be flat). Undefined (None) with fewer than
    3 occupied bins: two bin shares cannot fix a shape and a scale under truncation. ``n`` of
    the fit is the size of the whole sample it stands for: sum n_j / F(e_J) when truncated, else
    sum n_j.
    """
    occupied = counts > 0
    if occupied.sum() < 3:
        return None
    top = edges[-1]
    e = edges / top
    n = counts[occupied]

    def loglik(log_k: np.ndarray, log_a: np.ndarray) -> np.ndarray:
        k, a = np.exp(log_k)[..., None], np.exp(log_a)[..., None]
        with np.errstate(all="ignore"):
            cdf = -np.expm1(-(e / a) ** k)
            if truncated:
                share = np.diff(cdf, axis=-1)[..., occupied] / cdf[..., -1:]
            else:
                cdf = np.concatenate([cdf[..., :-1], np.ones_like(cdf[..., -1:])], axis=-1)
                share = np.diff(cdf, axis=-1)[..., occupied]
            value = (n * np.log(share)).sum(axis=-1)
        return np.where(np.isfinite(value), value, -np.inf)

    log_k, log_a = np.log(0.1), np.log(0.01)
    step_k, step_a = (np.log(20.0) - log_k) / 24, (np.log(100.0) - log_a) / 24
    centre_k, centre_a = log_k + 12 * step_k, log_a + 12 * step_a
    for _ in range(4):
        ks = centre_k + step_k * np.arange(-12, 13)
        As = centre_a + step_a * np.arange(-12, 13)
        grid = loglik(ks[:, None], As[None, :])
        if not np.isfinite(grid).any():
            return None
        i, j = np.unravel_index(np.argmax(grid), grid.shape)
        centre_k, centre_a = ks[i], As[j]
        step_k, step_a = step_k / 6, step_a / 6
    shape, scale = float(np.exp(centre_k)), float(np.exp(centre_a) * top)
    seen = -np.expm1(-((top / scale) ** shape)) if truncated else 1.0  # F(e_J)
    return WeibullFit(shape, scale, 0.0, int(round(counts.sum() / max(seen, 1e-12))))
