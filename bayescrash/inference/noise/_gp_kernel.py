"""Compiled log density of the ``gp`` noise model: covariance, Cholesky and solve in one pass.

The numpy reference is :meth:`bayescrash.inference.noise.discrepancy.GPDiscrepancy.covariance`;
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


@numba.njit(cache=True)
def gp_terms(resid, times, is_acc, t_ref, base, amp, ell, jitter):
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
    for s in range(n_sets):
        a2 = amp[s] * amp[s]
        el = ell[s]
        for i in range(m):
            g[i] = _kern(times[i], is_acc[i], t_ref, False, el)
        for i in range(m):
            for j in range(i + 1):
                k = _kern(times[i], is_acc[i], times[j], is_acc[j], el) - g[i] * g[j]
                cov[i, j] = a2 * k + base[i, j]
            cov[i, i] += jitter * (1.0 + cov[i, i])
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
