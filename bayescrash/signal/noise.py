"""Autocovariance of a noise record from a fitted autoregression.

The likelihood carries the sensor noise measured before first contact through the
data pipeline; what the integrated velocity sees is the noise's power at low
frequency (its long-run variance, the sum of the autocovariance over all lags). A
sample autocovariance of a short, mean-removed record summed over a lag window is a
poor estimate of it: each lag is biased by about ``-S0 / n`` and the sum carries the
error of every lag (on 50 ms of AR(1) noise with a 1 ms correlation time, about half
the truth in the median and negative on one record in ten). An autoregression of
order ``p``, chosen by AIC and fitted by Yule-Walker, gives an autocovariance that is
positive definite at every length and extends past the record. See
docs/calibration.md#the-pre-contact-noise-estimate.

:func:`departure_time` says by when a channel has left its pre-contact noise
(docs/diagnosis.md#the-decision-rule: a fitted contact later than that is not a
clock fault).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_toeplitz

from bayescrash.errors import InvalidParameterError

#: Highest autoregressive order tried.
MAX_AR_ORDER = 40


@dataclass(frozen=True)
class Autoregression:
    """An AR(p) process ``x_t = sum_j a_j x_{t-j} + e_t``, ``var(e) = innovation_var``.

    Attributes
    ----------
    coefficients : ndarray, shape (p,)
        ``a_1 .. a_p`` (empty for white noise).
    innovation_var : float
        Variance of the innovations ``e_t``.
    """

    coefficients: np.ndarray
    innovation_var: float

    @property
    def order(self) -> int:
        """p."""
        return int(self.coefficients.size)

    @property
    def long_run_variance(self) -> float:
        """``sum_h gamma(h)`` over all lags: ``var(e) / (1 - sum_j a_j)^2``."""
        return self.innovation_var / (1.0 - float(self.coefficients.sum())) ** 2

    def autocovariance(self, n_lags: int) -> np.ndarray:
        """``gamma(0) .. gamma(n_lags)`` of the stationary process, shape (n_lags + 1,).

        Solved from the Yule-Walker equations (``gamma(0..p)`` by a linear solve),
        then the recursion ``gamma(h) = sum_j a_j gamma(h - j)`` for ``h > p``.
        """
        a, p = self.coefficients, self.order
        if p == 0:
            return np.r_[self.innovation_var, np.zeros(n_lags)]
        # unknowns gamma(0..p): gamma(h) - sum_j a_j gamma(|h - j|) = var(e) [h == 0]
        m = np.eye(p + 1)
        for h in range(p + 1):
            for j in range(1, p + 1):
                m[h, abs(h - j)] -= a[j - 1]
        rhs = np.zeros(p + 1)
        rhs[0] = self.innovation_var
        gamma = np.linalg.solve(m, rhs)
        out = np.empty(max(n_lags, p) + 1)
        out[: p + 1] = gamma
        for h in range(p + 1, out.size):
            out[h] = a @ out[h - p : h][::-1]
        return out[: n_lags + 1]


def sample_autocovariance(x: np.ndarray, n_lags: int) -> np.ndarray:
    """Biased (divisor ``n``) autocovariance of ``x`` about its mean, lags 0..n_lags."""
    x = np.asarray(x, dtype=float) - np.mean(x)
    return np.array([x[: x.size - k] @ x[k:] / x.size for k in range(n_lags + 1)])


def fit_autoregression(x: np.ndarray, max_order: int | None = None) -> Autoregression:
    """Yule-Walker AR(p) fit of a noise record, p chosen by AIC.

    Parameters
    ----------
    x : ndarray, shape (n,)
        The record (its mean is removed).
    max_order : int, optional
        Highest order tried; default ``min(MAX_AR_ORDER, n // 10)``.

    Returns
    -------
    Autoregression
        Stationary by construction (Yule-Walker on a biased autocovariance).

    Raises
    ------
    InvalidParameterError
        Fewer than 10 samples, or a constant record.
    """
    x = np.asarray(x, dtype=float)
    n = x.size
    if n < 10:
        raise InvalidParameterError(f"an autoregression needs at least 10 samples, got {n}")
    p_max = min(MAX_AR_ORDER, n // 10) if max_order is None else int(max_order)
    r = sample_autocovariance(x, p_max)
    if not r[0] > 0:
        raise InvalidParameterError("a constant record has no noise to fit")
    best = (n * np.log(r[0]), np.zeros(0), float(r[0]))
    for p in range(1, p_max + 1):
        a = solve_toeplitz(r[:p], r[1 : p + 1])
        s2 = float(r[0] - a @ r[1 : p + 1])
        if not s2 > 0:
            break
        aic = n * np.log(s2) + 2 * p
        if aic < best[0]:
            best = (aic, a, s2)
    return Autoregression(best[1], best[2])


#: :func:`departure_time`: trailing-mean window (s), threshold (sds of that mean before
#: contact), how long it must stay beyond (s), and the end of the reference (s).
DEPARTURE_WINDOW_S = 1.0e-3
DEPARTURE_THRESHOLD = 6.0
DEPARTURE_HOLD_S = 2.0e-3
DEPARTURE_REFERENCE_END_S = -0.01
#: Fewest reference samples :func:`departure_time` accepts.
MIN_REFERENCE_SAMPLES = 100


def departure_time(values: np.ndarray, t0_s: float, dt_s: float) -> float | None:
    """Time (s) by which a channel has left its pre-contact noise, or None.

    The trailing mean over :data:`DEPARTURE_WINDOW_S` of the samples, less their mean
    before :data:`DEPARTURE_REFERENCE_END_S`, first exceeds
    :data:`DEPARTURE_THRESHOLD` times its own sd over that reference and stays beyond
    it for :data:`DEPARTURE_HOLD_S`. A trailing mean crosses after the signal has
    departed, so the channel has certainly left its noise by the time returned (the
    deceleration began up to one window earlier).

    Parameters
    ----------
    values : ndarray, shape (n,)
        Raw samples on the grid ``t0_s + dt_s * arange(n)``.
    t0_s, dt_s : float
        First sample time and interval (s).

    Returns
    -------
    float or None
        None when fewer than :data:`MIN_REFERENCE_SAMPLES` samples precede the
        reference's end, the reference is constant, or the channel never departs.
    """
    x = np.asarray(values, dtype=float)
    t = t0_s + dt_s * np.arange(x.size)
    ref = t < DEPARTURE_REFERENCE_END_S
    w = max(1, round(DEPARTURE_WINDOW_S / dt_s))
    if ref.sum() < MIN_REFERENCE_SAMPLES + w:
        return None
    x = x - x[ref].mean()
    mean = np.convolve(x, np.ones(w) / w)[: x.size]  # mean of the w samples up to each
    sd = mean[ref][w:].std()
    if not sd > 0:
        return None
    beyond = np.abs(mean) > DEPARTURE_THRESHOLD * sd
    hold = max(1, round(DEPARTURE_HOLD_S / dt_s))
    for i in np.flatnonzero(beyond & ~ref):
        if i + hold <= x.size and beyond[i : i + hold].all():
            return float(t[i])
    return None
