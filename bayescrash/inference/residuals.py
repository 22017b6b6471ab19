"""Residual operators of the likelihood: the comparison grid and the filter-and-decimate matrix.

Residual densities are the noise models' (:mod:`bayescrash.inference.noise`). See
docs/calibration.md#likelihood-honest-spreads.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bayescrash.signal import cfc_filter_transpose, parse_cfc


def decimation_step(dt: float, cfc: str | float | None, decimate_s: float | None = None) -> int:
    """Samples per comparison step (>= 1).

    ``decimate_s`` when given, else ``1 / (4 CFC)`` rounded down to a multiple of
    0.5 ms and kept in [0.5, 5] ms (4 ms for CFC60, 1 ms for CFC180, 0.5 ms for
    CFC600/1000; 4 ms without a filter).
    """
    if decimate_s is None:
        value = parse_cfc(cfc)
        target = 0.004 if value is None else 1.0 / (4.0 * float(value))
        decimate_s = float(np.clip(np.floor(target / 5e-4 + 1e-9) * 5e-4, 5e-4, 5e-3))
    return max(1, int(decimate_s / dt + 1e-9))


def filter_operator(
    n: int, dt: float, filters: Sequence[str | float | None], columns: np.ndarray
) -> np.ndarray:
    """Matrix of filtering then keeping ``columns``: ``y[:, columns] = x @ op``.

    Parameters
    ----------
    n : int
        Signal length.
    dt : float
        Sample interval (s).
    filters : sequence of CFC classes
        Applied in order (``None``/``"none"`` entries are skipped).
    columns : ndarray of int, shape (m,)

    Returns
    -------
    ndarray, shape (n, m)
    """
    columns = np.asarray(columns, dtype=int)
    units = np.zeros((columns.size, n))
    units[np.arange(columns.size), columns] = 1.0
    return filtered_functionals(n, dt, filters, units)


def filtered_functionals(
    n: int, dt: float, filters: Sequence[str | float | None], weights: np.ndarray
) -> np.ndarray:
    """Weighted sums of the filtered signal as linear maps of the raw one.

    Column ``j`` of the result ``op`` gives ``weights[j] @ F x == x @ op[:, j]``, with
    ``F = F_k ... F_1`` the filters' matrix; it is ``F_1.T ... F_k.T weights[j]``
    (:func:`~bayescrash.signal.cfc_filter_transpose`), one pass per functional rather
    than one per sample.

    Parameters
    ----------
    n : int
        Signal length.
    dt : float
        Sample interval (s).
    filters : sequence of CFC classes
        Applied in order (``None``/``"none"`` entries are skipped).
    weights : ndarray, shape (m, n)

    Returns
    -------
    ndarray, shape (n, m)
    """
    active = [f for f in filters if parse_cfc(f) is not None]
    weights = np.asarray(weights, dtype=float)
    op = np.empty((n, weights.shape[0]))
    for start in range(0, weights.shape[0], 512):
        rows = weights[start : start + 512]
        for f in reversed(active):
            rows = cfc_filter_transpose(rows, dt, f)
        op[:, start : start + rows.shape[0]] = rows.T
    return op
