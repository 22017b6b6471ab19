"""Compiled log density of the ``gp`` noise model: covariance, Cholesky and solve in one pass.

The numpy reference is :func:`bayescrash.inference.noise.discrepancy.matern52_blocks`;
tests check the two agree. See docs/calibration.md#sensor-noise-and-model-discrepancy.
"""

from __future__ import annotations

import math

import numba
import numpy as np

_SQRT5 = math.sqrt(5.0)
_LOG_SQRT_2PI = 0.5 * math.log(2.0 * math.pi)


@numba.njit(cache=True, inline="always")
def _kern(ti, ai, tj, aj, ell):
    """Unit Matern-5/2 covariance of (delta_a or delta_v)(ti) with (..)(tj)."""
    tau = ti - tj
    u = _SQRT5 * abs(tau) / ell
    e = math.exp(-u)
    if ai and aj:
        return (5.0 / (3.0 * ell * ell)) * (1.0 + u - u * u) * e
    if ai:
        return -(5.0 * tau / (3.0 * ell * ell)) * (1.0 + u) * e
    if aj:
        return (5.0 * tau / (3.0 * ell * ell)) * (1.0 + u) * e
    return (1.0 + u + u * u / 3.0) * e


#: Resolution (s) at which two sample-time differences count as the same lag.
LAG_RESOLUTION_S = 1e-12

# reassociation lets numba vectorise the Cholesky's dot products (about 2x); NaN and
# infinity semantics are kept (no "nnan"/"ninf"), the positive-definiteness test needs them
_FAST = {"reassoc", "contract", "nsz", "arcp"}


def lag_table(times: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distinct signed lags ``t_i - t_j`` (j <= i) and each pair's index into them.

    Parameters
    ----------
    times : ndarray, shape (m,)

    Returns
    -------
    taus : ndarray, shape (n_lags,)
        One representative lag (s) per distinct value (to :data:`LAG_RESOLUTION_S`).
    lag : ndarray of int64, shape (m, m)
        ``taus[lag[i, j]]`` is ``t_i - t_j`` for ``j <= i`` (upper triangle unused).
    """
    t = np.asarray(times, dtype=float)
    tau = t[:, None] - t[None, :]
    key = np.round(tau / LAG_RESOLUTION_S).astype(np.int64)
    lower = np.tril(np.ones(tau.shape, dtype=bool))
    _, first, inverse = np.unique(key[lower], return_index=True, return_inverse=True)
    lag = np.zeros(tau.shape, dtype=np.int64)
    lag[lower] = inverse
    return np.ascontiguousarray(tau[lower][first]), lag


@numba.njit(cache=True, inline="always", fastmath=_FAST)
def _fill_lower(cov, times, is_acc, t_ref, base, a2, el, jitter, taus, lag, g, kt):
    """Lower triangle of one set's covariance into ``cov`` (m, m); ``g``, ``kt`` scratch."""
    m = times.shape[0]
    for i in range(m):
        g[i] = _kern(times[i], is_acc[i], t_ref, False, el)
    for q in range(taus.shape[0]):
        kt[0, q] = _kern(taus[q], True, 0.0, True, el)
        kt[1, q] = _kern(taus[q], True, 0.0, False, el)
        kt[2, q] = _kern(taus[q], False, 0.0, True, el)
        kt[3, q] = _kern(taus[q], False, 0.0, False, el)
    for i in range(m):
        row = 0 if is_acc[i] else 2
        for j in range(i + 1):
            k = kt[row + (0 if is_acc[j] else 1), lag[i, j]]
            cov[i, j] = a2 * (k - g[i] * g[j]) + base[i, j]
        cov[i, i] += jitter * (1.0 + cov[i, i])


@numba.njit(cache=True, fastmath=_FAST)
def gp_covariance(times, is_acc, t_ref, base, amp, ell, jitter, taus, lag):
    """Full covariances of the ``gp`` model, shape (n_sets, m, m) (arguments as gp_terms)."""
    m = times.shape[0]
    n_sets = amp.shape[0]
    out = np.empty((n_sets, m, m))
    g = np.empty(m)
    kt = np.empty((4, taus.shape[0]))
    for s in range(n_sets):
        cov = out[s]
        _fill_lower(
            cov, times, is_acc, t_ref, base, amp[s] * amp[s], ell[s], jitter, taus, lag, g, kt
        )
        for i in range(m):
            for j in range(i):
                cov[j, i] = cov[i, j]
    return out


@numba.njit(cache=True, fastmath=_FAST)
def gp_terms(resid, times, is_acc, t_ref, base, amp, ell, jitter, taus, lag):
    """Sequential conditional log densities of the ``gp`` model.

    Parameters
    ----------
    resid : ndarray, shape (n_sets, m)
    times : ndarray, shape (m,)
    is_acc : ndarray of bool, shape (m,)
        True for acceleration samples, False for velocity samples.
    t_ref : float
        Time at which the velocity discrepancy is zero.
    base : ndarray, shape (m, m)
        Covariance without the discrepancy (sensor noise and floors).
    amp, ell : ndarray, shape (n_sets,)
        Discrepancy amplitude (m/s) and time scale (s).
    jitter : float
        Relative diagonal jitter.
    taus, lag : ndarray
        :func:`lag_table` of ``times``: the kernel is evaluated once per distinct lag
        (about 2 m of them on a uniform grid instead of m^2 / 2 pairs).

    Returns
    -------
    ndarray, shape (n_sets, m)
        ``log p(r_i | r_<i)``; NaN rows where the covariance is not positive definite.
    """
    n_sets, m = resid.shape
    out = np.empty((n_sets, m))
    cov = np.empty((m, m))
    g = np.empty(m)
    z = np.empty(m)
    kt = np.empty((4, taus.shape[0]))
    for s in range(n_sets):
        _fill_lower(
            cov, times, is_acc, t_ref, base, amp[s] * amp[s], ell[s], jitter, taus, lag, g, kt
        )
        ok = True
        # in-place Cholesky (lower triangle)
        for j in range(m):
            d = cov[j, j]
            for k in range(j):
                d -= cov[j, k] * cov[j, k]
            if not d > 0.0:
                ok = False
                break
            d = math.sqrt(d)
            cov[j, j] = d
            for i in range(j + 1, m):
                v = cov[i, j]
                for k in range(j):
                    v -= cov[i, k] * cov[j, k]
                cov[i, j] = v / d
        if not ok:
            for i in range(m):
                out[s, i] = np.nan
            continue
        for i in range(m):
            v = resid[s, i]
            for k in range(i):
                v -= cov[i, k] * z[k]
            z[i] = v / cov[i, i]
            out[s, i] = -0.5 * z[i] * z[i] - math.log(cov[i, i]) - _LOG_SQRT_2PI
    return out
