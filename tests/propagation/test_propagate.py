"""Propagation: the fused kernel against a direct loop, and the spread statistics."""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.model.solvers.linear import simulate_linear
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.occupant import RestraintPriors, chest_metrics
from bayescrash.propagation.propagate import (
    METRIC_NAMES,
    narrowing,
    prob_lower,
    propagate,
    sensitivity,
    spread,
)
from bayescrash.signal import pulse_metrics
from bayescrash.signal.grid import TimeGrid

VEH = Vehicle(424.0, 1272.0, 15.62)
DT, N = 1e-4, 2001


def first_free_crush(x1: np.ndarray, force: np.ndarray) -> float:
    """Reference of separation_crush, one trajectory by a loop."""
    for i in range(int(np.argmax(x1)), x1.size):
        if force[i] <= 0.0:
            return float(x1[i])
    return float(x1[-1])


def draws(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.column_stack(
        [
            rng.normal(1.9e6, 2e5, n),
            rng.normal(1.48e6, 1.5e4, n),
            rng.normal(87e3, 1e4, n),
            np.abs(rng.normal(4e3, 1.5e3, n)) + 100,
        ]
    )


def direct(theta, restraint, compartment="m2"):
    """Reference: one draw at a time through simulate_linear and pulse_metrics."""
    rows = []
    for th, r in zip(theta, restraint, strict=True):
        resp = simulate_linear(th[None], VEH.m1_kg, VEH.m2_kg, VEH.v0_mps, TimeGrid(0, DT, N))
        c = "a2" if compartment == "m2" else "a1"
        p1 = pulse_metrics(resp["a1"][0], DT, VEH.v0_mps, window=(0.07, 0.14))
        p2 = pulse_metrics(resp["a2"][0], DT, VEH.v0_mps, window=(0.07, 0.14))
        pc = p2 if compartment == "m2" else p1
        chest = chest_metrics(resp[c][0], DT, r)
        rows.append({
            "peak_accel_m1_mps2": p1.peak_accel_mps2, "peak_accel_m2_mps2": p2.peak_accel_mps2,
            "mean_accel_m1_mps2": p1.mean_accel_contact_mps2,
            "mean_accel_m2_mps2": p2.mean_accel_contact_mps2,
            "window_mean_accel_m1_mps2": p1.mean_accel_window_mps2,
            "window_mean_accel_m2_mps2": p2.mean_accel_window_mps2,
            "dynamic_crush_m": pc.dynamic_crush_m, "time_to_max_crush_s": pc.dynamic_crush_time_s,
            "front_crush_m": resp["x1"][0].max(), "rebound_velocity_mps": pc.rebound_velocity_mps,
            "barrier_force_peak_N": resp["barrier_force"][0].max(), "olc_mps2": pc.olc_mps2,
            "chest_decel_peak_mps2": chest["chest_decel_peak_mps2"][0],
            "chest_clip3ms_mps2": chest["chest_clip3ms_mps2"][0],
            "permanent_crush_m": 0.0,  # the linear model is elastic
            "separation_crush_m": first_free_crush(resp["x1"][0], resp["barrier_force"][0]),
        })  # fmt: skip
    return {k: np.array([r[k] for r in rows]) for k in rows[0]}


@pytest.mark.parametrize("compartment", ["m2", "m1"])
def test_propagate_matches_direct_loop(compartment):
    theta = draws(6)
    restraint = RestraintPriors().sample(np.random.default_rng(2), 6)
    ours = propagate(theta, VEH, DT, N, compartment, restraint)
    ref = direct(theta, restraint, compartment)
    assert set(ours) == set(METRIC_NAMES)
    for k in METRIC_NAMES:
        # pulse_metrics integrates the acceleration (trapezoid); we use the exact
        # simulated kinematics, hence the looser tolerance on integrated metrics.
        integrated = ("dynamic_crush_m", "rebound_velocity_mps", "olc_mps2")
        tol = 5e-4 if k in integrated else 1e-9
        atol = 1.5 * DT if k == "time_to_max_crush_s" else 1e-9  # a flat maximum may shift
        np.testing.assert_allclose(ours[k], ref[k], rtol=tol, atol=atol, err_msg=k)


def test_chunking_does_not_change_results():
    theta = draws(7, seed=3)
    a = propagate(theta, VEH, DT, 1001, chunk=2)
    b = propagate(theta, VEH, DT, 1001)
    for k in METRIC_NAMES:
        np.testing.assert_array_equal(a[k], b[k])


def test_propagate_rejects_bad_input():
    with pytest.raises(InvalidParameterError):
        propagate(np.ones((3, 3)), VEH, DT, N)
    with pytest.raises(InvalidParameterError):
        propagate(-draws(2), VEH, DT, N)
    with pytest.raises(InvalidParameterError):
        propagate(draws(2), VEH, DT, N, compartment="m3")


def test_spread_and_narrowing():
    x = np.arange(1, 101, dtype=float)
    s = spread(np.append(x, np.nan))
    assert s["n"] == 100 and s["mean"] == 50.5 and s["q50"] == 50.5
    assert s["q05"] == pytest.approx(np.quantile(x, 0.05))
    half = spread(x / 2)
    r = narrowing(s, half)
    assert r["sd_ratio"] == pytest.approx(0.5) and r["width90_ratio"] == pytest.approx(0.5)


def test_prob_lower_and_sensitivity_hand_cases():
    assert prob_lower(np.array([0.0, 1.0]), np.array([2.0, 3.0])) == 1.0
    assert prob_lower(np.array([1.0]), np.array([1.0])) == 0.5
    assert prob_lower(np.array([1.0, 3.0]), np.array([2.0])) == 0.5
    s = sensitivity({"a": {"mean": 0.0, "sd": 1.0}, "b": {"mean": 2.0, "sd": 1.0}})
    assert s["max_shift_sd"] == pytest.approx(2.0) and s["pair"] == "a vs b"


def test_posteriors_with_extensions_reach_occupant_loads():
    """Propagation goes through CrashModel.simulate, so extended draws propagate too."""
    from bayescrash.model.crash_model import CrashModel

    theta = draws(4, seed=5)
    linear = propagate(theta, VEH, DT, N)
    # plastic unloading at its neutral ratio (1: elastic) is the paper's model
    plastic = CrashModel(VEH, ["plastic_unloading"])
    neutral = propagate(np.c_[theta, np.ones(4)], VEH, DT, N, model=plastic)
    for k in ("peak_accel_m2_mps2", "dynamic_crush_m", "olc_mps2"):
        np.testing.assert_allclose(neutral[k], linear[k], rtol=1e-4)
    # a stiff unloading path keeps the crush and cuts the rebound
    stiff = propagate(np.c_[theta, np.full(4, 20.0)], VEH, DT, N, model=plastic)
    assert np.all(np.isfinite(stiff["olc_mps2"]))
    assert np.all(np.abs(stiff["rebound_velocity_mps"]) < np.abs(linear["rebound_velocity_mps"]))
    with pytest.raises(InvalidParameterError, match="unload_ratio"):
        propagate(theta, VEH, DT, N, model=plastic)


def test_predictions_of_the_car_ignore_the_recordings_clock_and_sensor():
    """A time offset or a sensor filter changes the recording, not the car.

    Before ``CrashModel.car_parameters``, a contact 12 ms late on the recording's clock
    left the vehicle 0.19 m behind the occupant at t = 0, so the OLC's free flight was
    over at the first sample.
    """
    from bayescrash.model.crash_model import CrashModel

    theta = draws(4, seed=7)
    linear = propagate(theta, VEH, DT, N)
    model = CrashModel(VEH, ["time_offset", "sensor_filter"])
    late = np.c_[theta, np.full(4, 0.012), np.full(4, 0.004)]
    early = np.c_[theta, np.full(4, -0.008), np.full(4, 0.0)]
    for extended in (propagate(late, VEH, DT, N, model=model),
                     propagate(early, VEH, DT, N, model=model)):  # fmt: skip
        for k in ("olc_mps2", "chest_decel_peak_mps2", "peak_accel_m2_mps2",
                  "dynamic_crush_m", "time_to_max_crush_s", "rebound_velocity_mps"):  # fmt: skip
            np.testing.assert_allclose(extended[k], linear[k], rtol=1e-9, err_msg=k)
    # the recording's view keeps them: the simulated pulse starts 12 ms late and lags
    grid = TimeGrid(0.0, DT, N)
    seen = model.simulate(late[:1], grid, ("a2",))["a2"][0]
    assert np.all(seen[: int(0.011 / DT)] == 0.0)
    car = model.car_parameters(late)
    np.testing.assert_array_equal(car[:, :4], theta)
    np.testing.assert_array_equal(car[:, 4:], 0.0)
    assert late[0, 4] == 0.012  # a copy
