"""Exact, batched simulator for the paper's linear model.

Propagates the state with ``Phi = expm(A dt)`` on a uniform grid, exact up to rounding.
See docs/solvers.md#exact-linear-simulator.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numba
import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.model.paper import state_matrices, validate_theta
from bayescrash.model.solvers.expm4 import _matmul_into, expm_batched, expm_small
from bayescrash.model.solvers.response import OUTPUT_NAMES, Response, output_codes
from bayescrash.signal.grid import TimeGrid


def _broadcast_sets(name: str, value: float | np.ndarray, n_sets: int) -> np.ndarray:
    if isinstance(value, float | int):  # the common case, checked without arrays
        if not (math.isfinite(value) and value > 0):
            raise InvalidParameterError(f"{name} must be positive and finite, got {value!r}")
        return np.full(n_sets, float(value))
    arr = np.asarray(value, dtype=float)
    if arr.ndim > 1 or (arr.ndim == 1 and arr.size not in (1, n_sets)):
        raise InvalidParameterError(f"{name} must be a scalar or have shape ({n_sets},)")
    arr = np.broadcast_to(arr.reshape(-1) if arr.ndim else arr, (n_sets,)).astype(float)
    if not np.all(np.isfinite(arr) & (arr > 0)):
        raise InvalidParameterError(f"{name} must be positive and finite, got {value!r}")
    return arr


def _broadcast_time(value: float | np.ndarray, n_sets: int) -> np.ndarray:
    if isinstance(value, float | int):
        if not math.isfinite(value):
            raise InvalidParameterError("t_contact must be finite")
        return np.full(n_sets, float(value))
    arr = np.asarray(value, dtype=float)
    arr = arr.copy() if arr.shape == (n_sets,) else np.broadcast_to(arr, (n_sets,)).copy()
    if not np.all(np.isfinite(arr)):
        raise InvalidParameterError("t_contact must be finite")
    return arr


def contact_samples(grid: TimeGrid, t_contact: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """First sample at or after contact and its time since contact, per set.

    A sample within ``1e-9 dt`` before contact counts as contact, so printed grids
    such as ``-0.0500 + 500 * 1e-4`` land exactly on it despite rounding.

    Returns
    -------
    n0 : ndarray of int64, shape (n_sets,)
        ``n_samples`` when contact is after the last sample.
    t_first : ndarray, shape (n_sets,)
        ``t[n0] - t_contact`` (0 when snapped to contact).
    """
    rel = (t_contact - grid.t0_s) / grid.dt_s
    n0 = np.clip(np.ceil(rel - 1e-9), 0, grid.n_samples).astype(np.int64)
    t_first = grid.t0_s + n0 * grid.dt_s - t_contact
    t_first = np.where(np.abs(t_first) <= 1e-9 * grid.dt_s, 0.0, np.maximum(t_first, 0.0))
    return n0, t_first


def propagators(a: np.ndarray, dt: float) -> np.ndarray:
    """One-step propagators ``Phi = expm(A dt)``.

    Parameters
    ----------
    a : ndarray, shape (n_sets, 4, 4)
        State matrices.
    dt : float
        Step (s).

    Returns
    -------
    ndarray, shape (n_sets, 4, 4)
    """
    return expm_batched(a, dt)


@numba.njit(cache=True)
def _matrix_power_into(p, power, out):  # pragma: no cover - jit
    """``out = p ** power`` for a 4x4 matrix by binary exponentiation (power >= 1)."""
    base = p.copy()
    tmp = np.empty((4, 4))
    out[:, :] = np.eye(4)
    while power > 0:
        if power & 1:
            _matmul_into(out, base, tmp)
            out[:, :] = tmp
        power >>= 1
        if power:
            _matmul_into(base, base, tmp)
            base[:, :] = tmp


@numba.njit(cache=True)
def _output_rows(a_s, k1, c1, codes, rows):  # pragma: no cover - jit
    """Rows r with output = r . y for each requested output code; rows (n_out, 4)."""
    for j in range(codes.shape[0]):
        c = codes[j]
        for i in range(4):
            rows[j, i] = 0.0
        if c < 4:
            rows[j, c] = 1.0
        elif c < 6:
            for i in range(4):
                rows[j, i] = a_s[c - 2, i]
        else:
            rows[j, 0] = k1
            rows[j, 2] = c1


@numba.njit(cache=True)
def _precontact(v0, times, t_contact, n0, codes, s, out):  # pragma: no cover - jit
    """Before contact: x = v0 (t - t_contact), v = v0, a = 0, barrier force 0."""
    for j in range(codes.shape[0]):
        c = codes[j]
        for n in range(n0):
            if c < 2:
                out[j, s, n] = v0 * (times[n] - t_contact)
            elif c < 4:
                out[j, s, n] = v0
            else:
                out[j, s, n] = 0.0


@numba.njit(cache=True)
def _propagate_kernel(a, k1, c1, v0, times, dt, t_contact, n0, t_first, codes, block, out):
    # pragma: no cover - jit
    """Exact response on the grid, written into ``out`` (n_out, n_sets, n_samples).

    Rather than stepping ``y <- Phi y`` sample by sample (a latency-bound chain),
    each block of ``block`` samples is ``y(t_b + k dt) = Phi^k y(t_b)``: the rows
    ``r Phi^k`` are precomputed once per set, so every output sample is an
    independent 4-term dot product (vectorisable), and only one ``Phi^block``
    step per block is sequential.
    """
    n_sets = a.shape[0]
    n_samples = times.shape[0]
    n_out = codes.shape[0]
    phi = np.empty((4, 4))
    phi_block = np.empty((4, 4))
    start = np.empty((4, 4))
    rows = np.empty((n_out, 4))
    g = np.empty((n_out, 4, block))
    for s in range(n_sets):
        _precontact(v0[s], times, t_contact[s], n0[s], codes, s, out)
        if n0[s] >= n_samples:
            continue
        a_s = a[s]
        expm_small(a_s * dt, phi)
        _matrix_power_into(phi, block, phi_block)
        _output_rows(a_s, k1[s], c1[s], codes, rows)
        for j in range(n_out):
            for i in range(4):
                g[j, i, 0] = rows[j, i]
        for k in range(1, block):
            for j in range(n_out):
                g0, g1, g2, g3 = g[j, 0, k - 1], g[j, 1, k - 1], g[j, 2, k - 1], g[j, 3, k - 1]
                for i in range(4):
                    g[j, i, k] = g0 * phi[0, i] + g1 * phi[1, i] + g2 * phi[2, i] + g3 * phi[3, i]
        # state at the first sample after contact: expm(A t_first) [0, 0, v0, v0]
        y0, y1, y2, y3 = 0.0, 0.0, v0[s], v0[s]
        if t_first[s] != 0.0:
            expm_small(a_s * t_first[s], start)
            y0 = (start[0, 2] + start[0, 3]) * v0[s]
            y1 = (start[1, 2] + start[1, 3]) * v0[s]
            y2 = (start[2, 2] + start[2, 3]) * v0[s]
            y3 = (start[3, 2] + start[3, 3]) * v0[s]
        base = n0[s]
        while base < n_samples:
            m = min(block, n_samples - base)
            for j in range(n_out):
                for k in range(m):
                    out[j, s, base + k] = (
                        g[j, 0, k] * y0 + g[j, 1, k] * y1 + g[j, 2, k] * y2 + g[j, 3, k] * y3
                    )
            p = phi_block
            z0 = p[0, 0] * y0 + p[0, 1] * y1 + p[0, 2] * y2 + p[0, 3] * y3
            z1 = p[1, 0] * y0 + p[1, 1] * y1 + p[1, 2] * y2 + p[1, 3] * y3
            z2 = p[2, 0] * y0 + p[2, 1] * y1 + p[2, 2] * y2 + p[2, 3] * y3
            z3 = p[3, 0] * y0 + p[3, 1] * y1 + p[3, 2] * y2 + p[3, 3] * y3
            y0, y1, y2, y3 = z0, z1, z2, z3
            base += block


#: Samples per block of the power kernel (64 measured fastest on this machine).
BLOCK_SAMPLES = 64


def simulate_linear(
    theta: np.ndarray,
    m1: float | np.ndarray,
    m2: float | np.ndarray,
    v0: float | np.ndarray,
    grid: TimeGrid,
    outputs: Sequence[str] = OUTPUT_NAMES,
    out: np.ndarray | None = None,
    t_contact: float | np.ndarray = 0.0,
) -> Response:
    """Simulate a batch of barrier impacts of the paper's model, exactly.

    Parameters
    ----------
    theta : ndarray, shape (n_sets, 4) or (4,)
        Parameter sets, columns ``k1, k2, c1, c2`` (SI).
    m1, m2 : float or ndarray, shape (n_sets,)
        Masses (kg).
    v0 : float or ndarray, shape (n_sets,)
        Impact speed (m/s, positive).
    grid : TimeGrid
        Uniform sample times; may start before contact (t < 0).
    outputs : sequence of str
        Which histories to return (names from ``OUTPUT_NAMES``); fewer outputs
        means less memory traffic.
    out : ndarray, shape (n_outputs, n_sets, n_samples), optional
        A buffer to write into, for hot loops that call the simulator repeatedly
        with the same shapes; the returned histories are views of it.
    t_contact : float or ndarray, shape (n_sets,)
        Time of first contact on the grid's clock (s); 0 by convention, other
        values model a recording whose time zero is not first contact.

    Returns
    -------
    Response
        ``histories[name]`` of shape (n_sets, n_samples) for each requested output.
    """
    theta = validate_theta(theta)
    n_sets = theta.shape[0]
    m1 = _broadcast_sets("m1", m1, n_sets)
    m2 = _broadcast_sets("m2", m2, n_sets)
    v0 = _broadcast_sets("v0", v0, n_sets)
    codes = output_codes(outputs)
    a = state_matrices(theta, m1, m2)
    times = grid.times
    n0, t_first = contact_samples(grid, _broadcast_time(t_contact, n_sets))
    shape = (codes.size, n_sets, grid.n_samples)
    if out is None:
        out = np.empty(shape)
    elif out.shape != shape or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise InvalidParameterError(f"out must be a C-contiguous float64 array of shape {shape}")
    _propagate_kernel(
        a,
        theta[:, 0].copy(),
        theta[:, 2].copy(),
        v0,
        times,
        grid.dt_s,
        _broadcast_time(t_contact, n_sets),
        n0,
        t_first,
        codes,
        BLOCK_SAMPLES,
        out,
    )
    histories = {name: out[i] for i, name in enumerate(outputs)}
    return Response(grid=grid, histories=histories)
