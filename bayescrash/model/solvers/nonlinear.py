"""Compiled, batched integrator for the paper's model with physics extensions.

Fixed-step RK4 with the extensions' force hooks, one compiled kernel per combination of
extensions (:mod:`bayescrash.model.solvers.kernel_cache`).
See docs/solvers.md#nonlinear-integrator.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bayescrash.model.solvers.kernel_cache import kernel_for
from bayescrash.model.solvers.linear import contact_samples
from bayescrash.model.solvers.response import OUTPUT_NAMES, Response, output_codes
from bayescrash.signal.grid import TimeGrid

#: Largest internal RK4 step (s); the step is further bounded by MAX_LAMBDA_DT over
#: each set's fastest rate. Tests: agreement with the exact solver to ~1e-9 of the
#: peak and with solve_ivp to 1e-4 of the peak through the laws' kinks.
MAX_INTERNAL_STEP_S = 1.0e-4

#: Largest ``|lambda| dt`` allowed per internal step, with ``lambda`` a bound on the
#: model's fastest rate including the extensions' stiffening (RK4 is stable to 2.8;
#: at 0.05 it agrees with solve_ivp to 1e-4 of the peak on the stiffest tested laws).
MAX_LAMBDA_DT = 0.05

#: Cap on internal steps per output step (for parameter sets at their bounds).
MAX_SUBSTEPS = 400


def fastest_rate(model, theta: np.ndarray, m1: np.ndarray, m2: np.ndarray) -> np.ndarray:
    """Bound on the fastest rate of the extended model (1/s), shape (n_sets,).

    ``sqrt(k1'/m1 + k2'/m1 + k2'/m2) + (c1' + c2)/m1 + c2/m2`` (a Gershgorin-type
    bound on the eigenvalues of A) with the stiffness and damping the extensions
    can add (:meth:`Extension.stiffening`): ``k1' = k1 f1``, ``k2' = k2 f2``,
    ``c1' = c1 + dc1``.
    """
    k1, k2, c1, c2 = (theta[:, i] for i in range(4))
    f1, f2, dc1 = np.ones_like(k1), np.ones_like(k1), np.zeros_like(k1)
    for ext in model.extensions:
        front, link, damping = ext.stiffening(
            theta[:, model.extension_slices()[ext.name]], model.vehicle.v0_mps
        )
        f1, f2, dc1 = f1 * front, f2 * link, dc1 + damping
    k1, k2, c1 = k1 * f1, k2 * f2, c1 + dc1
    return np.sqrt(k1 / m1 + k2 / m1 + k2 / m2) + (c1 + c2) / m1 + c2 / m2


def substeps(dt_out: float, max_step: float, rate: np.ndarray) -> np.ndarray:
    """Internal RK4 steps per output step, per set: step <= max_step and MAX_LAMBDA_DT / rate."""
    step = np.minimum(max_step, MAX_LAMBDA_DT / rate)
    n = np.ceil(dt_out / step - 1e-9).astype(np.int64)
    return np.clip(n, 1, MAX_SUBSTEPS)


def simulate_extended(
    model,
    theta: np.ndarray,
    grid: TimeGrid,
    outputs: Sequence[str] = OUTPUT_NAMES,
    max_step: float = MAX_INTERNAL_STEP_S,
    t_contact: float | np.ndarray = 0.0,
) -> Response:
    """Simulate a batch of an extended model's parameter vectors.

    Parameters
    ----------
    model : CrashModel
        Supplies the vehicle and the active extensions.
    theta : ndarray, shape (n_sets, n_parameters)
        Full parameter vectors (base then extension parameters).
    grid : TimeGrid
    outputs : sequence of str
    max_step : float
        Largest internal integration step (s).
    t_contact : float or ndarray, shape (n_sets,)
        Time of first contact on the grid's clock (s).

    Returns
    -------
    Response
        Histories (n_sets, n_samples) and scalars ``permanent_crush_m`` (the crush
        the front keeps once unloaded, from the extensions' history variables) and
        ``rebound_velocity_mps`` (the most negative centre-of-mass velocity on the
        grid; positive means the car had not rebounded by the end of the grid).
    """
    theta = np.ascontiguousarray(model.check_theta(theta))
    n_sets = theta.shape[0]
    v = model.vehicle
    m1 = np.full(n_sets, v.m1_kg)
    m2 = np.full(n_sets, v.m2_kg)
    v0 = np.full(n_sets, v.v0_mps)
    h_init = np.concatenate([e.history_init() for e in model.extensions] + [np.zeros(0)])
    codes = output_codes(outputs)
    times = grid.times
    t_contact = np.broadcast_to(np.asarray(t_contact, dtype=float), (n_sets,)).copy()
    n0, t_first = contact_samples(grid, t_contact)
    out = np.empty((codes.size, n_sets, grid.n_samples))
    h_final = np.empty((n_sets, h_init.size))
    vcg_min = np.empty(n_sets)
    kernel = kernel_for(model)
    n_sub = substeps(grid.dt_s, max_step, fastest_rate(model, theta, m1, m2))
    kernel(
        theta,
        m1,
        m2,
        v0,
        h_init,
        times,
        grid.dt_s,
        t_contact,
        n0,
        t_first,
        n_sub,
        codes,
        out,
        h_final,
        vcg_min,
    )
    histories = {name: out[i] for i, name in enumerate(outputs)}
    return Response(
        grid=grid,
        histories=histories,
        scalars={
            "permanent_crush_m": permanent_crush(model, theta, h_final),
            "rebound_velocity_mps": vcg_min,
        },
    )


def permanent_crush(model, theta: np.ndarray, h_final: np.ndarray) -> np.ndarray:
    """The largest of the extensions' permanent sets, shape (n_sets,).

    An elastic front (the paper's model) recovers fully: zero. Extensions that
    keep a permanent set report it from their final history variables, each as the
    crush the unloaded front keeps by that extension's law, measured from contact (a
    set of plastic unloading already includes a soft front's depth), so the front's
    set is the largest of them, not their sum.
    """
    total = np.zeros(theta.shape[0])
    h_off = 0
    slices = model.extension_slices()
    for ext in model.extensions:
        h = h_final[:, h_off : h_off + ext.n_history]
        total = np.maximum(total, ext.permanent_crush(h, theta[:, slices[ext.name]]))
        h_off += ext.n_history
    return total
