"""Model-form allowance of predicted quantities, fitted where the truth is known.

A posterior interval of the lumped model's barrier force is as wide as the parameters'
uncertainty; the two-mass force differs from a real front's by more. At the compartment
sensor the prediction reads the recorded pulse, yet the recording is not the structure
(mount, anti-alias filter) and the crush at the end of the rebound is not the crush
after springback; the model's own permanent crush misses the set of a second crush
zone. The allowance widens each reported 90% interval by a split-conformal correction
(conformalized quantile regression) fitted on a development set where the truth is
known, per channel configuration and, where the error depends on the final model's
mechanisms, per stratum of them. See docs/calibration.md#model-form-allowance.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Sequence
from functools import cache

import numpy as np

from bayescrash.inference.likelihood import CrashLikelihood
from bayescrash.recordings import BARRIER
from bayescrash.resources import MODEL_FORM as MODEL_FORM_FILE

__all__ = [
    "MODEL_FORM_FILE",
    "SCALES",
    "STRATA",
    "TARGET_COVERAGE",
    "allowance",
    "allowance_key",
    "channel_configuration",
    "conformal_correction",
    "corrected_interval",
    "correction",
]

#: Coverage the corrected intervals aim at.
TARGET_COVERAGE = 0.9


def _identity(x):
    return x


#: Scale on which each quantity's interval is widened: (forward, inverse). A peak
#: force or deceleration and the OLC err in proportion (log scale); a time, a crush and
#: a speed by an amount (linear; the widened interval does not go below zero). The
#: ``at_sensor.`` quantities are metrics of :mod:`bayescrash.propagation.sensor` at a
#: compartment (``m2``) channel.
SCALES: dict[str, tuple[Callable, Callable]] = {
    "barrier_force_peak_N": (np.log, np.exp),
    "barrier_force_peak_time_s": (_identity, _identity),
    "permanent_crush_m": (_identity, _identity),
    "at_sensor.peak_decel_mps2": (np.log, np.exp),
    "at_sensor.dynamic_crush_m": (_identity, _identity),
    "at_sensor.crush_at_rebound_end_m": (_identity, _identity),
    "at_sensor.rebound_velocity_mps": (_identity, _identity),
    "at_sensor.olc_mps2": (np.log, np.exp),
    "at_sensor.time_zero_velocity_s": (_identity, _identity),
}


def _bottoming_out(mechanisms: Sequence[str]) -> str:
    return "bottoming_out" if "bottoming_out" in mechanisms else "no_bottoming_out"


#: Quantities whose model-form error depends on the final model's mechanisms -> the
#: stratum of a list of mechanisms. Their corrections are fitted and applied per
#: stratum (Mondrian split conformal: the guarantee holds within each). The permanent
#: crush: where a bottoming out is named, the structure crushed on into a second zone
#: whose set the model's elastic second element gives back.
STRATA: dict[str, Callable[[Sequence[str]], str]] = {"permanent_crush_m": _bottoming_out}


def allowance_key(
    quantity: str, configuration: str, mechanisms: Sequence[str] | None = None
) -> str:
    """Key of a correction of ``quantity`` in the table: the channel configuration,
    with ``/<stratum>`` for a quantity of :data:`STRATA` (e.g.
    ``"compartment/bottoming_out"``).

    Raises
    ------
    ValueError
        For a quantity of :data:`STRATA` without the final model's ``mechanisms``.
    """
    if quantity not in STRATA:
        return configuration
    if mechanisms is None:
        raise ValueError(f"the allowance of {quantity} depends on the final model's mechanisms")
    return f"{configuration}/{STRATA[quantity](mechanisms)}"


def conformal_correction(
    lo: np.ndarray, hi: np.ndarray, y: np.ndarray, coverage: float = TARGET_COVERAGE
) -> float:
    """Split-conformal correction of intervals ``[lo, hi]`` for truths ``y``, shape (n,).

    The score of a case is how far its truth lies outside its interval,
    ``max(lo - y, y - hi)`` (negative inside); the correction is the
    ``ceil((n + 1) coverage)``-th smallest score, so that ``[lo - Q, hi + Q]`` covers a
    new case exchangeable with these with probability at least ``coverage``
    (Romano, Patterson and Candes 2019). ``inf`` when there are too few cases.
    """
    lo, hi, y = (np.asarray(a, dtype=float) for a in (lo, hi, y))
    scores = np.sort(np.maximum(lo - y, y - hi))
    k = math.ceil((scores.size + 1) * coverage)
    return float(scores[k - 1]) if k <= scores.size else math.inf


def channel_configuration(likelihood: CrashLikelihood) -> str:
    """What the fit saw: ``"compartment"``, ``"engine"``, ``"compartment+engine"``,
    or ``"barrier"`` when the barrier force itself was fitted."""
    targets = {ch.obs.mass for ch in likelihood.channels}
    if BARRIER in targets:
        return BARRIER
    return "+".join(name for mass, name in (("m2", "compartment"), ("m1", "engine"))
                    if mass in targets)  # fmt: skip


@cache
def _table() -> dict:
    if not MODEL_FORM_FILE.exists():
        return {}
    return json.loads(MODEL_FORM_FILE.read_text())


def allowance(
    quantity: str,
    configuration: str,
    q05: float,
    q95: float,
    mechanisms: Sequence[str] | None = None,
) -> dict | None:
    """The 90% interval ``[q05, q95]`` widened by the fitted correction, or None.

    Parameters
    ----------
    quantity : str
        A key of :data:`SCALES`.
    configuration : str
        :func:`channel_configuration` of the fit.
    q05, q95 : float
        The posterior interval.
    mechanisms : sequence of str, optional
        The final model's catalogue mechanisms; required for a quantity of
        :data:`STRATA`.

    Returns
    -------
    dict or None
        ``q05``, ``q95`` (widened; on the linear scale not below zero), the
        ``correction`` on its ``scale``, the number ``n`` of development cases it was
        fitted on and ``fitted_on`` (their provenance), and ``key`` (the configuration
        and stratum it was fitted for); None when no correction was fitted for them.
    """
    key = allowance_key(quantity, configuration, mechanisms)
    entry = correction(quantity, key)
    if entry is None or not (math.isfinite(q05) and math.isfinite(q95)):
        return None
    q = entry["correction"]
    lo, hi = corrected_interval(quantity, q05, q95, q, q)
    fwd = SCALES[quantity][0]
    return {
        "q05": lo,
        "q95": hi,
        "scale": "log" if fwd is np.log else "linear",
        "key": key,
        **entry,
    }


def corrected_interval(
    quantity: str, q05: float, q95: float, lower: float, upper: float
) -> tuple[float, float]:
    """``[q05, q95]`` moved out by ``lower`` and ``upper`` on ``quantity``'s scale.

    ``[inv(fwd(q05) - lower), inv(fwd(q95) + upper)]`` with the quantity's
    :data:`SCALES` pair; on the linear scale the lower end does not go below zero.
    """
    fwd, inv = SCALES[quantity]
    lo, hi = float(inv(fwd(q05) - lower)), float(inv(fwd(q95) + upper))
    return (max(lo, 0.0) if fwd is _identity else lo), hi


def correction(quantity: str, key: str) -> dict | None:
    """The fitted correction of ``quantity`` under ``key``, or None.

    ``key`` is a channel configuration, with its stratum for a quantity of
    :data:`STRATA` (:func:`allowance_key`).

    Returns
    -------
    dict or None
        The entry: ``correction`` (>= 0: an allowance widens, never narrows), the
        number ``n`` of development cases it was fitted on, ``fitted_on`` (their
        provenance: the entry's own, else the table's) and any further fields it was
        fitted with; None when none was fitted.
    """
    table = _table()
    entry = table.get("corrections", {}).get(quantity, {}).get(key)
    if entry is None or not math.isfinite(entry["correction"]):
        return None
    return {
        **entry,
        "correction": max(float(entry["correction"]), 0.0),
        "n": int(entry["n"]),
        "fitted_on": entry.get("fitted_on", table.get("fitted_on", "")),
    }
