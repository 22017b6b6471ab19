"""Uncertainty propagation: parameter draws to pulse metrics and occupant loads.

:func:`propagate` simulates a batch of draws in chunks (:data:`DEFAULT_CHUNK`) and reduces
each trajectory to scalar metrics in one compiled kernel. See
docs/studies.md#metric-definitions for the metric keys and their definitions.
"""

from __future__ import annotations

from collections.abc import Callable

import numba
import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.summary import describe
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.occupant import (
    OCCUPANT_MASS_KG,
    chest_peak_clip,
    chest_row,
    clip_samples,
    olc_row,
    restraint_rates,
)
from bayescrash.signal.grid import TimeGrid

__all__ = [
    "DEFAULT_CHUNK",
    "MEAN_WINDOW_S",
    "METRIC_NAMES",
    "METRIC_UNITS",
    "kept_crush",
    "narrowing",
    "prob_lower",
    "propagate",
    "sensitivity",
    "separation_crush",
    "spread",
]

#: Draws per simulation and kernel call (bounds the histories held at once).
DEFAULT_CHUNK = 256
#: Histories the metrics kernel reads, in its row order.
HISTORY_OUTPUTS: tuple[str, ...] = ("a1", "a2", "v1", "v2", "x1", "x2", "barrier_force")
#: The seed's averaging window (s): 70 to 140 ms.
MEAN_WINDOW_S: tuple[float, float] = (0.070, 0.140)

#: Metrics returned by :func:`propagate`, in kernel column order.
METRIC_NAMES: tuple[str, ...] = (
    "peak_accel_m1_mps2",
    "peak_accel_m2_mps2",
    "mean_accel_m1_mps2",
    "mean_accel_m2_mps2",
    "window_mean_accel_m1_mps2",
    "window_mean_accel_m2_mps2",
    "dynamic_crush_m",
    "time_to_max_crush_s",
    "front_crush_m",
    "rebound_velocity_mps",
    "barrier_force_peak_N",
    "olc_mps2",
    "chest_decel_peak_mps2",
    "chest_clip3ms_mps2",
    "permanent_crush_m",
    "separation_crush_m",
)

#: Units of each metric, for tables.
METRIC_UNITS: dict[str, str] = {
    n: ("s" if n.endswith("_s") else "m" if n.endswith("_m") else "N" if n.endswith("_N")
        else "m/s" if n.endswith("_mps") else "m/s^2")
    for n in METRIC_NAMES
}  # fmt: skip


@numba.njit(cache=True)
def _pulse_row(hist, n, dt, lo, hi, comp, out):  # pragma: no cover - jit
    """Structural metrics of one trajectory into ``out[0:11]`` (one pass)."""
    peak1, peak2, crush, front, fmax = np.inf, np.inf, -np.inf, -np.inf, -np.inf
    sum1, sum2, vmin1, vmin2, vminc = 0.0, 0.0, np.inf, np.inf, np.inf
    mean1, mean2, win1, win2 = 0.0, 0.0, 0.0, 0.0
    k_crush = 0
    reached = False
    for i in range(n):
        a1, a2 = hist[0, i], hist[1, i]
        peak1 = min(peak1, a1)
        peak2 = min(peak2, a2)
        sum1 += a1
        sum2 += a2
        if hist[2, i] < vmin1:
            vmin1, mean1 = hist[2, i], sum1 / (i + 1)
        if hist[3, i] < vmin2:
            vmin2, mean2 = hist[3, i], sum2 / (i + 1)
        if lo <= i < hi:
            win1 += a1
            win2 += a2
        xc = hist[4 + comp, i]
        if xc > crush:
            crush, k_crush = xc, i
        front = max(front, hist[4, i])
        vc = hist[2 + comp, i]
        reached = reached or vc <= 0.0
        vminc = min(vminc, vc)
        fmax = max(fmax, hist[6, i])
    out[0], out[1], out[2], out[3] = peak1, peak2, mean1, mean2
    out[4] = win1 / (hi - lo) if hi > lo else np.nan
    out[5] = win2 / (hi - lo) if hi > lo else np.nan
    out[6], out[7], out[8] = crush, k_crush * dt, front
    out[9] = vminc if reached else np.nan
    out[10] = fmax


@numba.njit(cache=True)
def _metrics_kernel(hist, dt, lo, hi, comp, v0, rates, n_clip, out):  # pragma: no cover - jit
    """All metrics of a chunk of histories (7, n_sets, n) into ``out`` (n_sets, n_metrics).

    ``hist`` rows are :data:`HISTORY_OUTPUTS`: a1, a2, v1, v2, x1, x2, barrier force.
    """
    n = hist.shape[2]
    chest = np.empty(n)
    scratch = np.empty(n)
    for s in range(hist.shape[1]):
        h = hist[:, s, :]
        _pulse_row(h, n, dt, lo, hi, comp, out[s])
        olc, _, _ = olc_row(h[2 + comp], h[4 + comp], dt, v0)
        out[s, 11] = olc
        chest_row(h[comp], dt, rates[s, 0], rates[s, 1], rates[s, 2], chest)
        out[s, 12], out[s, 13] = chest_peak_clip(chest, n_clip, scratch)


def separation_crush(x1: np.ndarray, front_force: np.ndarray) -> np.ndarray:
    """The front's crush when the car leaves the barrier (the front's part of :func:`kept_crush`).

    ``x1`` at the first sample after its maximum where the front force no longer pushes
    (``<= 0``), at the last sample when the front still pushes at the end of the grid.
    A rate-independent structure unloads elastically while it still touches the
    barrier, so the force reaches zero where the structure is free of load: at its
    permanent set. The point is fixed by the pulse (the travel back from the maximum
    crush), whatever unloading law a model uses: an elastic lumped spring, which would
    spring back to zero after leaving the barrier, is read where it leaves; the set of
    ``plastic_unloading`` is reached there when the damper carries no force. The
    diagnosis predicts a recorded car's permanent crush by it and the link's set
    (:func:`kept_crush`); ``permanent_crush_m`` of
    :func:`propagate` is the set of the model's own law, the answer for a design the
    model stands for (docs/diagnosis.md#predicted-quantities).

    Parameters
    ----------
    x1 : ndarray, shape (n_sets, n_samples)
        Front crush (m) on a uniform grid that starts at or before contact.
    front_force : ndarray, shape (n_sets, n_samples)
        Force (N) of the front on the barrier, positive pushing.

    Returns
    -------
    ndarray, shape (n_sets,)
    """
    x1 = np.atleast_2d(np.asarray(x1, dtype=float))
    front_force = np.atleast_2d(np.asarray(front_force, dtype=float))
    if x1.shape != front_force.shape:
        raise InvalidParameterError(
            f"x1 {x1.shape} and front_force {front_force.shape} must have the same shape"
        )
    n, m = x1.shape
    after_max = np.arange(m)[None, :] >= np.argmax(x1, axis=1)[:, None]
    free = after_max & (front_force <= 0.0)
    j = np.where(free.any(axis=1), np.argmax(free, axis=1), m - 1)
    return x1[np.arange(n), j]


def kept_crush(
    model: CrashModel, theta: np.ndarray, x1: np.ndarray, x2: np.ndarray, front_force: np.ndarray
) -> np.ndarray:
    """The crush a tested car keeps: the front's crush at separation plus the link's set.

    :func:`separation_crush` reads the front element where the car leaves the barrier;
    the m1-m2 link adds the set its law keeps (:meth:`CrashModel.link_set`: zero for
    the paper's elastic link, the closure beyond the gap for a bottoming out, whose stop
    stands for structure that crushes). The diagnosis's ``predicted.permanent_crush_m``
    and :func:`propagate`'s ``separation_crush_m`` (docs/diagnosis.md#predicted-quantities).

    Parameters
    ----------
    model : CrashModel
        The model the draws belong to.
    theta : ndarray, shape (n_sets, model.n_parameters)
    x1, x2 : ndarray, shape (n_sets, n_samples)
        Front and compartment displacements (m) on a uniform grid that starts at or
        before contact and runs past separation.
    front_force : ndarray, shape (n_sets, n_samples)
        Force (N) of the front on the barrier, positive pushing.

    Returns
    -------
    ndarray, shape (n_sets,)
    """
    x1 = np.atleast_2d(np.asarray(x1, dtype=float))
    x2 = np.atleast_2d(np.asarray(x2, dtype=float))
    if x2.shape != x1.shape:
        raise InvalidParameterError(f"x2 {x2.shape} must have the shape of x1 {x1.shape}")
    return separation_crush(x1, front_force) + model.link_set(theta, np.max(x2 - x1, axis=1))


def _window_indices(window: tuple[float, float] | None, dt: float, n: int) -> tuple[int, int]:
    """Sample range ``[lo, hi)`` of ``window[0] <= t < window[1]`` on the grid t = i dt."""
    if window is None:
        return 0, 0
    lo = int(np.ceil(window[0] / dt - 1e-9))
    hi = int(np.ceil(window[1] / dt - 1e-9))
    return max(lo, 0), min(hi, n)


def _check_inputs(theta, restraint, n_samples: int, model: CrashModel):
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    n_par = model.n_parameters
    if theta.ndim != 2 or theta.shape[1] != n_par:
        raise InvalidParameterError(
            f"theta must have shape (n_draws, {n_par}) ({', '.join(model.parameter_names)}), "
            f"got {theta.shape}"
        )
    if not np.all(np.isfinite(theta[:, :4]) & (theta[:, :4] > 0)):
        raise InvalidParameterError("every k1, k2, c1, c2 draw must be positive and finite")
    if n_samples < 2:
        raise InvalidParameterError("n_samples must be at least 2")
    if restraint is None:
        restraint = np.tile([100e3, 0.05, 0.35], (theta.shape[0], 1))
    restraint = np.atleast_2d(np.asarray(restraint, dtype=float))
    if restraint.shape != (theta.shape[0], 3):
        raise InvalidParameterError(
            f"restraint must have shape ({theta.shape[0]}, 3), got {restraint.shape}"
        )
    return theta, restraint


def propagate(
    theta: np.ndarray,
    vehicle: Vehicle,
    dt: float,
    n_samples: int,
    compartment: str = "m2",
    restraint: np.ndarray | None = None,
    occupant_mass_kg: float = OCCUPANT_MASS_KG,
    window: tuple[float, float] | None = MEAN_WINDOW_S,
    chunk: int = DEFAULT_CHUNK,
    progress: Callable[[int], None] | None = None,
    model: CrashModel | None = None,
) -> dict[str, np.ndarray]:
    """Pulse metrics and occupant loads of every parameter draw.

    Parameters
    ----------
    theta : ndarray, shape (n_draws, n_parameters)
        Columns ``model.parameter_names`` (``k1, k2, c1, c2`` for the paper's model).
    vehicle : Vehicle
        Masses and impact speed.
    dt : float
        Sample interval (s) of the analysis grid ``t = 0, dt, ..., (n_samples-1) dt``.
    n_samples : int
        Grid length (post-contact samples).
    compartment : {"m1", "m2"}
        The mass whose pulse loads the occupant (and gives crush and rebound).
    restraint : ndarray, shape (n_draws, 3), optional
        Restraint draws (:data:`bayescrash.propagation.occupant.RESTRAINT_COLUMNS`); default a
        fixed mid-range restraint (100 kN/m, 50 mm slack, damping ratio 0.35).
    occupant_mass_kg : float
        Occupant mass (kg).
    window : (float, float) or None
        Window (s) of the ``window_mean_*`` metrics (NaN when None).
    chunk : int
        Draws per kernel call.
    progress : callable, optional
        Called with the number of draws done after each chunk.
    model : CrashModel, optional
        The model the draws belong to (default: the paper's, ``CrashModel(vehicle)``);
        ``theta`` then has its ``parameter_names`` as columns, extensions included.
        Extensions that describe the recording, not the car (time offset, sensor
        filter), are set neutral (:meth:`CrashModel.car_parameters`): every metric is
        of the car, counted from its first contact at t = 0.

    Returns
    -------
    dict of str to ndarray
        :data:`METRIC_NAMES` -> values, each shape (n_draws,).
    """
    if compartment not in ("m1", "m2"):
        raise InvalidParameterError(f"compartment must be 'm1' or 'm2', got {compartment!r}")
    model = model or CrashModel(vehicle)
    theta, restraint = _check_inputs(theta, restraint, int(n_samples), model)
    # the car's motion from its first contact at t = 0, whatever the recording's clock
    # and sensor did (time offset, sensor filter)
    theta = model.car_parameters(theta)
    n, dt = int(n_samples), float(dt)
    grid = TimeGrid(0.0, dt, n)
    lo, hi = _window_indices(window, dt, n)
    rates = restraint_rates(restraint, occupant_mass_kg)
    comp = 0 if compartment == "m1" else 1
    out = np.empty((theta.shape[0], len(METRIC_NAMES)))
    permanent = out[:, METRIC_NAMES.index("permanent_crush_m")]
    separation = out[:, METRIC_NAMES.index("separation_crush_m")]
    step = max(1, int(chunk))
    buffer = np.empty((len(HISTORY_OUTPUTS), step, n)) if model.is_linear else None
    for start in range(0, theta.shape[0], step):
        sl = slice(start, start + step)
        k = theta[sl].shape[0]
        if buffer is not None:  # the exact simulator writes the histories in place
            hist = buffer if k == step else np.empty((len(HISTORY_OUTPUTS), k, n))
            resp = model.simulate(theta[sl], grid, HISTORY_OUTPUTS, out=hist)
        else:
            resp = model.simulate(theta[sl], grid, HISTORY_OUTPUTS)
            hist = np.stack([resp[name] for name in HISTORY_OUTPUTS])
        permanent[sl] = resp.scalars["permanent_crush_m"]
        separation[sl] = kept_crush(model, theta[sl], hist[4], hist[5], hist[6])
        _metrics_kernel(
            hist, dt, lo, hi, comp, model.vehicle.v0_mps, np.ascontiguousarray(rates[sl]),
            clip_samples(dt), out[sl],
        )  # fmt: skip
        if progress is not None:
            progress(min(sl.stop, theta.shape[0]) - start)
    return {name: out[:, j] for j, name in enumerate(METRIC_NAMES)}


# -- spreads and comparisons ------------------------------------------------------------


def spread(x: np.ndarray) -> dict[str, float]:
    """Summary of a metric's draws: :func:`bayescrash.inference.summary.describe`."""
    return describe(x)


def narrowing(prior: dict[str, float], posterior: dict[str, float]) -> dict[str, float]:
    """How much the data narrowed a spread: posterior/prior sd and 90 % width ratios."""
    width_prior = prior["q95"] - prior["q05"]
    width_post = posterior["q95"] - posterior["q05"]
    return {
        "sd_ratio": _ratio(posterior["sd"], prior["sd"]),
        "width90_ratio": _ratio(width_post, width_prior),
    }


def _ratio(a: float, b: float) -> float:
    return float(a / b) if np.isfinite(a) and np.isfinite(b) and b > 0 else float("nan")


def sensitivity(posteriors: dict[str, dict[str, float]]) -> dict[str, float | str]:
    """Prior sensitivity of one metric: how far its posterior moves between designs.

    Parameters
    ----------
    posteriors : dict
        Design name -> posterior :func:`spread` of the metric (same data, different
        priors).

    Returns
    -------
    dict
        ``max_shift_sd``: the largest ``|mean_i - mean_j| / sqrt((sd_i^2 + sd_j^2) / 2)``
        over design pairs (0: the data alone decide; >> 1: the prior decides), the
        pair it belongs to, and ``max_shift`` in the metric's units.
    """
    names = list(posteriors)
    best = {"max_shift_sd": 0.0, "max_shift": 0.0, "pair": ""}
    for i, a in enumerate(names):
        for b in names[i + 1 :]:
            pa, pb = posteriors[a], posteriors[b]
            shift = abs(pa["mean"] - pb["mean"])
            pooled = np.sqrt(0.5 * (pa["sd"] ** 2 + pb["sd"] ** 2))
            z = float(shift / pooled) if pooled > 0 else (0.0 if shift == 0 else float("inf"))
            if not np.isfinite(best["max_shift_sd"]) or z >= best["max_shift_sd"]:
                best = {"max_shift_sd": z, "max_shift": float(shift), "pair": f"{a} vs {b}"}
    return best


def prob_lower(candidate: np.ndarray, reference: np.ndarray) -> float:
    """``P(X_candidate < X_reference)`` for independent draws, over all pairs (ties 1/2).

    Parameters
    ----------
    candidate, reference : ndarray, shape (n,) and (m,)
        Independent draws of the two quantities (NaN dropped).
    """
    a = np.sort(np.asarray(reference, dtype=float)[np.isfinite(reference)])
    b = np.asarray(candidate, dtype=float)[np.isfinite(candidate)]
    if a.size == 0 or b.size == 0:
        return float("nan")
    above = a.size - np.searchsorted(a, b, side="right")
    ties = np.searchsorted(a, b, side="right") - np.searchsorted(a, b, side="left")
    return float((above.sum() + 0.5 * ties.sum()) / (a.size * b.size))
