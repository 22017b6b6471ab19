"""Calibrate the baseline car once, then compare designs as changes of it (common draws).

:func:`run_changes` serves both the ``[changes]`` section of a design study and a
``kind = "sweep"`` study (a sweep is a list of variants, one per grid point). See
docs/studies.md#baseline--changes and docs/studies.md#sweeps.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bayescrash.inference.checkpoint import Checkpoint
from bayescrash.inference.designs import get_design
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import Recording
from bayescrash.signal.grid import TimeGrid
from bayescrash.study.calibration_adapter import PosteriorOutcome, calibrate_design
from bayescrash.study.changes import (
    CommonDraws,
    Variant,
    common_draws,
    load_names,
    paired,
    propagate_variant,
    variance_split,
)
from bayescrash.study.spec import StudySpec

__all__ = ["ChangesResult", "VariantResult", "extrapolation", "run_changes"]

#: The baseline itself, a variant that changes nothing.
BASELINE = Variant("baseline", description="the calibrated car as tested")


@dataclass(eq=False)
class VariantResult:
    """One design (or sweep point) on the common draws.

    Attributes
    ----------
    variant : Variant
    metrics : dict of str to ndarray, shape (n_cars, n_restraint)
        Every :data:`METRIC_NAMES` metric.
    paired : dict
        Load -> :func:`bayescrash.study.changes.paired` against the baseline.
    split : dict
        Load -> :func:`bayescrash.study.changes.variance_split`.
    extrapolation : dict
        :func:`extrapolation` (how far the change leaves the tested conditions).
    """

    variant: Variant
    metrics: dict[str, np.ndarray]
    paired: dict[str, dict[str, float]]
    split: dict[str, dict[str, float]]
    extrapolation: dict[str, Any]

    @property
    def name(self) -> str:
        """Variant name."""
        return self.variant.name


@dataclass(eq=False)
class ChangesResult:
    """The baseline calibration and every variant on the same draws.

    Attributes
    ----------
    posterior : PosteriorOutcome
        The one baseline calibration.
    model : CrashModel
        The calibrated model (vehicle as tested).
    common : CommonDraws
    baseline : VariantResult
        The unchanged car (its ``paired`` entries are all exactly zero).
    variants : list of VariantResult
    loads : tuple of str
        The loads compared.
    timings : dict of str to float
    """

    posterior: PosteriorOutcome
    model: CrashModel
    common: CommonDraws
    baseline: VariantResult
    variants: list[VariantResult]
    loads: tuple[str, ...]
    timings: dict[str, float] = field(default_factory=dict)

    def variant(self, name: str) -> VariantResult:
        """The result of the variant called ``name``."""
        for v in self.variants:
            if v.name == name:
                return v
        raise KeyError(name)


def extrapolation(
    variant: Variant, vehicle: Vehicle, metrics: dict, baseline: dict
) -> dict[str, Any]:
    """How far a variant leaves what the test exercised.

    The linear lumped model's k and c are constants fitted to one pulse at one speed:
    a change of speed or mass moves the crush and the deceleration beyond the range
    the test informed. Reported: speed, mass and kinetic-energy ratios, and the share
    of draws whose dynamic crush exceeds the baseline's 95 % quantile.

    Parameters
    ----------
    variant : Variant
    vehicle : Vehicle
        The car as tested.
    metrics, baseline : dict of str to ndarray
        The variant's and the baseline's metrics on the common draws.

    Returns
    -------
    dict
        ``speed_ratio``, ``mass_ratio``, ``energy_ratio``, ``p_crush_beyond_tested``
        and a one-line ``statement``.
    """
    speed = variant.impact_speed_mps or vehicle.v0_mps
    s_ratio = speed / vehicle.v0_mps
    m_ratio = (vehicle.test_mass_kg + variant.payload_kg) / vehicle.test_mass_kg
    e_ratio = m_ratio * s_ratio**2
    crush = metrics["dynamic_crush_m"].ravel()
    tested = float(np.nanquantile(baseline["dynamic_crush_m"], 0.95))
    beyond = float(np.mean(crush[np.isfinite(crush)] > tested))
    if variant.changes_conditions:
        statement = (
            f"Extrapolated: {e_ratio:.2f} x the tested kinetic energy (speed x{s_ratio:.3f}, "
            f"mass x{m_ratio:.3f}); {100 * beyond:.0f}% of draws crush beyond the range the "
            f"test exercised (the baseline's 95% crush, {tested * 1e3:.0f} mm). The lumped "
            "model's k and c were fitted at one speed and are taken as speed- and "
            "crush-independent: the prediction is only as good as that assumption (a real "
            "front structure crushes progressively, it is not a linear spring)."
        )
    else:
        statement = (
            f"Same test conditions; {100 * beyond:.0f}% of draws crush beyond the range the "
            f"test exercised (the baseline's 95% crush, {tested * 1e3:.0f} mm)."
        )
    return {"speed_ratio": s_ratio, "mass_ratio": m_ratio, "energy_ratio": e_ratio,
            "p_crush_beyond_tested": beyond, "tested_crush_q95_m": tested,
            "statement": statement}  # fmt: skip


def _result(variant, metrics, base_metrics, loads, vehicle) -> VariantResult:
    pair = {m: paired(metrics[m], base_metrics[m], m) for m in loads}
    split = {m: variance_split(metrics[m]) for m in loads}
    extra = extrapolation(variant, vehicle, metrics, base_metrics)
    return VariantResult(variant, metrics, pair, split, extra)


def run_changes(
    spec: StudySpec,
    variants: Sequence[Variant],
    recording: Recording,
    grid: TimeGrid,
    seed: int,
    quick: bool,
    step: Callable[[str], None],
    checkpoint: Checkpoint | None = None,
) -> ChangesResult:
    """Calibrate the baseline car once and propagate every variant on common draws.

    Parameters
    ----------
    spec : StudySpec
        Its ``baseline_car`` says how the baseline is calibrated and sampled.
    variants : sequence of Variant
        The designs (``spec.changes``) or the sweep points.
    recording : Recording
    grid : TimeGrid
        Analysis grid from t = 0.
    seed : int
        Study seed: the calibration's seed and the streams of the common draws and of
        each change's uncertainty derive from it.
    quick : bool
        Short sampler run and ``quick_draws`` car draws.
    step : callable
        Receives a progress line per step.
    checkpoint : Checkpoint, optional
        The baseline sampler's checkpoint.

    Returns
    -------
    ChangesResult
    """
    car = spec.baseline_car
    sampler = {**spec.sampler, **(spec.sampler_quick if quick else {})}
    t0 = time.perf_counter()
    step(f"calibrating the baseline car once (prior {car.prior!r}, noise {car.noise!r})")
    post = calibrate_design(
        recording, spec.channel_choices(), get_design(car.prior), sampler, seed, quick,
        spec.fit_window_s, checkpoint, car.extensions, car.noise,
    )  # fmt: skip
    status = "converged" if post.converged else "NOT CONVERGED"
    print(f"    {status}: R-hat max {post.rhat_max:.4f}, bulk ESS min {post.ess_bulk_min:.0f}, "
          f"{post.wall_s:.1f} s", file=sys.stderr, flush=True)  # fmt: skip
    timings = {"baseline_calibration": time.perf_counter() - t0}
    model = CrashModel(Vehicle.from_metadata(recording.metadata), car.extensions)
    n_cars = car.quick_draws if quick else car.draws
    common = common_draws(post.draws, n_cars, car.restraint_per_car, spec.restraint, seed)
    loads = load_names(spec.compartment)
    t0 = time.perf_counter()
    n_sims = common.n_cars * common.n_restraint
    step(f"propagating {len(variants) + 1} designs on common draws: {common.n_cars} cars x "
         f"{common.n_restraint} restraints ({n_sims} simulations each)")  # fmt: skip

    def run(v: Variant) -> dict[str, np.ndarray]:
        return propagate_variant(common, v, post.parameter_names, model, grid, spec.compartment,
                                 spec.restraint.mass_kg, spec.mean_window_s, seed)  # fmt: skip

    base_metrics = run(BASELINE)
    vehicle = model.vehicle
    baseline = _result(BASELINE, base_metrics, base_metrics, loads, vehicle)
    results = [_result(v, run(v), base_metrics, loads, vehicle) for v in variants]
    timings["propagation"] = time.perf_counter() - t0
    return ChangesResult(post, model, common, baseline, results, loads, timings)
