"""Predictions at a recorded sensor (model plus conditioned discrepancy).

References independent of the code under test: discrepancy paths drawn from the
textbook Matern-5/2 velocity kernel on a fine grid and differentiated numerically (not
from the package's derivative blocks); hand-derived kinematics of a constant
deceleration for the metrics.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.noise import ChannelLayout, get_noise_model
from bayescrash.inference.noise.discrepancy import VELOCITY_FLOOR_MPS
from bayescrash.inference.observations import observations_from_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.sensor import SensorKinematics, sensor_kinematics, sensor_metrics
from bayescrash.recordings import load_recording
from bayescrash.signal import cfc_filter

TA = np.arange(0.0, 0.1, 0.004)
TV = np.arange(0.01, 0.1, 0.01)
SENSOR = 0.3
LAYOUT = ChannelLayout(
    "x", 100.0, TA, TV, 0.0, np.diag(np.r_[np.full(TA.size, SENSOR**2), np.zeros(TV.size)])
)
ROOT = Path(__file__).resolve().parents[2]


def matern52(tau, ell):
    u = np.sqrt(5.0) * np.abs(tau) / ell
    return (1 + u + u * u / 3) * np.exp(-u)


def reference_paths(rng, n_paths, amp, ell, h=5e-5, end=0.11):
    """Velocity discrepancy paths with delta_v(0) = 0, and their derivative, on t = 0..end.

    Drawn from the Matern-5/2 velocity kernel alone (Cholesky on a fine grid),
    conditioned on zero at t = 0 by Matheron's rule, and differentiated by central
    differences.
    """
    t = np.arange(-h, end + 2 * h, h)
    k = matern52(t[:, None] - t[None, :], ell)
    chol = np.linalg.cholesky(k + 1e-9 * np.eye(t.size))
    v = amp * (chol @ rng.standard_normal((t.size, n_paths))).T
    i0 = int(np.argmin(np.abs(t)))
    v = v - v[:, [i0]] * matern52(t - t[i0], ell)[None, :]
    a = np.gradient(v, h, axis=1)
    return t, v, a


def test_conditioned_discrepancy_is_calibrated_against_independent_paths():
    """Known truth: the spread of (truth - mean) equals the spread of (draw - mean)."""
    rng = np.random.default_rng(11)
    amp, ell = 0.4, 0.01
    t, v, a = reference_paths(rng, 300, amp, ell)
    idx_a = np.rint(TA / (t[1] - t[0])).astype(int) + 1
    idx_v = np.rint(TV / (t[1] - t[0])).astype(int) + 1
    resid = np.concatenate(
        [a[:, idx_a] + SENSOR * rng.standard_normal((300, TA.size)),
         v[:, idx_v] + VELOCITY_FLOOR_MPS * rng.standard_normal((300, TV.size))],
        axis=1,
    )  # fmt: skip
    query = np.arange(0.002, 0.1, 0.004)  # between the acceleration samples
    idx_q = np.rint(query / (t[1] - t[0])).astype(int) + 1
    gp = get_noise_model("gp").bind(LAYOUT)
    params = {"disc_sd": amp, "disc_time": ell}
    mean, draw = gp.posterior_acceleration(resid, params, query, rng)
    truth = a[:, idx_q]
    err_truth = np.mean((truth - mean) ** 2)
    err_draw = np.mean((draw - mean) ** 2)
    prior_var = amp**2 * 5 / (3 * ell**2)
    # 300 paths x 25 correlated points: the ratio's sampling sd is about 0.05
    assert 0.8 < err_truth / err_draw < 1.25
    # and the data inform: midway between samples 4 ms apart, with a 10 ms time scale,
    # the conditional variance is about a tenth of the prior's (1 without the data)
    assert err_truth < 0.15 * prior_var


def test_discrepancy_draws_follow_the_velocity_samples():
    """Integrated, the conditioned acceleration reproduces the velocity discrepancy."""
    rng = np.random.default_rng(5)
    amp, ell = 0.5, 0.012
    t, v, a = reference_paths(rng, 40, amp, ell)
    h = t[1] - t[0]
    idx_a = np.rint(TA / h).astype(int) + 1
    idx_v = np.rint(TV / h).astype(int) + 1
    resid = np.concatenate([a[:, idx_a], v[:, idx_v]], axis=1)
    query = np.arange(0.0, 0.1 + 1e-12, 5e-4)
    gp = get_noise_model("gp").bind(LAYOUT)
    mean, _ = gp.posterior_acceleration(resid, {"disc_sd": amp, "disc_time": ell}, query, rng)
    dv = np.concatenate(
        [np.zeros((40, 1)), np.cumsum(0.5 * 5e-4 * (mean[:, 1:] + mean[:, :-1]), axis=1)], axis=1
    )
    at_tv = dv[:, np.rint(TV / 5e-4).astype(int)]
    # velocity floor 0.01 m/s, sensor sd 0.3 m/s^2 over 10 ms: a few cm/s at most
    assert np.max(np.abs(at_tv - v[:, idx_v])) < 0.05
    assert np.sqrt(np.mean((at_tv - v[:, idx_v]) ** 2)) < 0.015


def constant_deceleration(accel=300.0, v0=15.0, dt=1e-4, n=3000, t0=-0.02):
    times = t0 + dt * np.arange(n)
    tc = np.clip(times, 0.0, None)
    t_stop = v0 / accel
    tt = np.minimum(tc, t_stop)
    v = v0 - accel * tt
    x = v0 * tt - 0.5 * accel * tt**2
    x = np.where(times < 0, v0 * times, x)
    a = np.where((times >= 0) & (times < t_stop), -accel, 0.0)
    contact = np.array([int(np.ceil(-t0 / dt - 1e-9))])
    return SensorKinematics(times, a[None], v[None], x[None], contact, v0, False, np.zeros(1))


def test_metrics_of_a_constant_deceleration():
    # the vehicle must still be moving when the occupant's restraint phase ends
    # (t2 = 4.6 sqrt(0.13 / A) = 96 ms < v0 / A = 117 ms)
    a, v0 = 300.0, 35.0
    met = sensor_metrics(constant_deceleration(a, v0))
    assert met["peak_decel_mps2"][0] == pytest.approx(a)
    assert met["dynamic_crush_m"][0] == pytest.approx(v0**2 / (2 * a), rel=1e-4)
    assert met["rebound_velocity_mps"][0] == pytest.approx(0.0, abs=1e-9)
    assert met["time_zero_velocity_s"][0] == pytest.approx(v0 / a, abs=2e-4)
    # OLC of a constant deceleration A: A (1 + 0.065 * 2 / 0.47) = A 0.6 / 0.47
    assert met["olc_mps2"][0] == pytest.approx(a * 0.6 / 0.47, rel=2e-3)


@pytest.fixture(scope="module")
def likelihood():
    rec = load_recording(ROOT / "data" / "truth" / "calibration" / "cal_000.csv")
    obs = observations_from_recording(rec, None, (-0.02, 0.2))
    model = CrashModel(Vehicle.from_metadata(rec.metadata))
    return CrashLikelihood(model, obs, LikelihoodConfig())


def test_correction_brings_the_prediction_to_the_recording(likelihood):
    """For any parameter set, model + conditioned discrepancy follows the filtered data."""
    names = likelihood.parameter_names
    theta = np.array([[
        {"k1": 9e5, "k2": 6e5, "c1": 2e4, "c2": 1e4}.get(n.split("_")[0] if n[0] in "kc"
                                                         else "", 0.0) for n in names
    ]])  # fmt: skip
    for i, n in enumerate(names):
        if n.startswith("disc_sd"):
            theta[0, i] = 0.5
        if n.startswith("disc_time"):
            theta[0, i] = 0.008
    theta = np.repeat(theta, 8, axis=0)
    rng = np.random.default_rng(0)
    plain = sensor_kinematics(likelihood, theta, rng, discrepancy=False)
    fixed = sensor_kinematics(likelihood, theta, rng, chain_delay_s=(0.0, 0.0))
    ch = likelihood.channels[0]
    cols = np.rint((ch.times - plain.times[0]) / plain.dt).astype(int)
    rms_plain = np.sqrt(np.mean((plain.accel[:, cols] - ch.data) ** 2))
    rms_fixed = np.sqrt(np.mean((fixed.accel[:, cols] - ch.data) ** 2))
    assert rms_fixed < 0.2 * rms_plain
    # the model alone is the exact simulator's pulse, filtered as the data are
    resp = likelihood.model.simulate(theta[:1, :4], likelihood.sim_grid, ("a2",))
    ref = cfc_filter(resp["a2"], plain.dt, likelihood.config.cfc)[0]
    n = likelihood.sim_grid.n_samples
    inner = slice(200, n - 400)  # away from the end, where the longer record pads differently
    np.testing.assert_allclose(plain.accel[0, inner], ref[inner], atol=1e-6 * np.abs(ref).max())
    # before the discrepancy's reference time nothing is added
    pre = plain.times < ch.noise.layout.t_ref
    np.testing.assert_array_equal(fixed.accel[:, pre], plain.accel[:, pre])


def test_the_peak_is_read_between_the_likelihoods_comparison_points(likelihood, monkeypatch):
    """Known truth: truthsim's CFC60 peak of the structure's acceleration at the sensor.

    The likelihood compares every 4 ms (CFC60); the discrepancy conditioned on those
    samples alone rounds cal_000's peak 6% low, conditioned every 1 ms it reads it.
    """
    import json

    import bayescrash.propagation.sensor as sensor

    truth = json.loads((ROOT / "data" / "truth" / "calibration" / "cal_000.truth.json")
                       .read_text())["peak_compartment_decel_mps2"]  # fmt: skip
    values = {"k1": 9e5, "k2": 6e5, "c1": 2e4, "c2": 1e4}
    theta = np.array([[values.get(n, 0.5 if n.startswith("disc_sd") else 0.008)
                       for n in likelihood.parameter_names]] * 16)  # fmt: skip
    assert likelihood.step * likelihood.dt == pytest.approx(0.004)
    fine = sensor_metrics(sensor_kinematics(likelihood, theta, np.random.default_rng(0)))
    # the recording adds noise, a mount and an anti-alias filter: 0.1-0.2% on this peak
    np.testing.assert_allclose(fine["peak_decel_mps2"], truth, rtol=0.005)
    monkeypatch.setattr(sensor, "CONDITION_STEP_S", 0.004)
    coarse = sensor_metrics(sensor_kinematics(likelihood, theta, np.random.default_rng(0)))
    assert np.median(coarse["peak_decel_mps2"]) < 0.97 * truth


def test_conditioning_likelihood_keeps_the_parameters(likelihood):
    from bayescrash.propagation.sensor import CONDITION_STEP_S, conditioning_likelihood

    fine = conditioning_likelihood(likelihood)
    assert conditioning_likelihood(likelihood) is fine  # built once, for every channel
    assert fine.step * fine.dt == pytest.approx(CONDITION_STEP_S)
    assert fine.parameter_names == likelihood.parameter_names
    assert fine.sim_grid == likelihood.sim_grid
    assert fine.channels[0].data.size > 3.5 * likelihood.channels[0].data.size
    # already fine enough: the same object
    assert conditioning_likelihood(fine) is fine


def test_correction_needs_the_gp_noise_model():
    rec = load_recording(ROOT / "data" / "truth" / "calibration" / "cal_000.csv")
    obs = observations_from_recording(rec, None, (-0.02, 0.2))
    model = CrashModel(Vehicle.from_metadata(rec.metadata))
    lik = CrashLikelihood(model, obs, LikelihoodConfig(noise="ar1"))
    theta = np.array([[9e5, 6e5, 2e4, 1e4] + [1.0] * (len(lik.parameter_names) - 4)])
    with pytest.raises(InvalidParameterError, match="gp noise model"):
        sensor_kinematics(lik, theta, np.random.default_rng(0))
    kin = sensor_kinematics(lik, theta, np.random.default_rng(0), discrepancy=False)
    assert not kin.corrected and kin.accel.shape == kin.velocity.shape


def test_crush_at_the_sensor_counts_from_the_recordings_time_zero():
    """A model contact after time zero: the model alone starts there, the sensor at zero."""
    rec = load_recording(ROOT / "data" / "truth" / "calibration" / "cal_000.csv")
    obs = observations_from_recording(rec, None, (-0.02, 0.2))
    model = CrashModel(Vehicle.from_metadata(rec.metadata), ["time_offset"])
    lik = CrashLikelihood(model, obs, LikelihoodConfig())
    values = {"k1": 9e5, "k2": 6e5, "c1": 2e4, "c2": 1e4, "t_offset_s": 0.004}
    theta = np.array([[values.get(n, 0.5 if n.startswith("disc_sd") else 0.008)
                       for n in lik.parameter_names]])  # fmt: skip
    rng = np.random.default_rng(0)
    plain = sensor_kinematics(lik, theta, rng, discrepancy=False)
    fixed = sensor_kinematics(lik, theta, rng)
    assert plain.times[plain.contact_index[0]] == pytest.approx(0.004, abs=1e-9)
    assert fixed.times[fixed.contact_index[0]] == pytest.approx(0.0, abs=1e-9)


def rebound_pulse(accel=300.0, v0=15.0, v_rebound=3.0, dt=1e-4, n=4000, t0=-0.02):
    """Constant deceleration A from contact until the car moves back at v_rebound, then
    free flight; after 0.25 s a late, faster rearward drift (outside the rebound search)."""
    times = t0 + dt * np.arange(n)
    tc = np.clip(times, 0.0, None)
    t_end = (v0 + v_rebound) / accel
    tt = np.minimum(tc, t_end)
    v = v0 - accel * tt
    x = v0 * tt - 0.5 * accel * tt**2 - v_rebound * (tc - tt)
    late = times > 0.25
    v = np.where(late, v - 1.0, v)
    x = np.where(late, x - 1.0 * (times - 0.25), x)
    x = np.where(times < 0, v0 * times, x)
    a = np.where((times >= 0) & (times < t_end), -accel, 0.0)
    contact = np.array([int(np.ceil(-t0 / dt - 1e-9))])
    return SensorKinematics(times, a[None], v[None], x[None], contact, v0, False, np.zeros(1))


def test_crush_at_the_end_of_the_rebound():
    # hand-worked: x_max = v0^2 / 2A; the push back to -v_r undoes v_r^2 / 2A of it
    a, v0, vr = 300.0, 15.0, 3.0
    met = sensor_metrics(rebound_pulse(a, v0, vr))
    assert met["dynamic_crush_m"][0] == pytest.approx(v0**2 / (2 * a), rel=1e-3)
    assert met["crush_at_rebound_end_m"][0] == pytest.approx((v0**2 - vr**2) / (2 * a), rel=2e-3)
    # the crush and the rebound speed are read before REBOUND_SEARCH_END_S (0.2 s), not
    # at the late drift (an unconditioned discrepancy's wander)
    assert met["rebound_velocity_mps"][0] == pytest.approx(vr, abs=1e-9)


def test_chain_delay_takes_v0_times_delay_off_the_crush(likelihood):
    """A recording that lags the structure by d integrates v0 d of extra crush."""
    names = likelihood.parameter_names
    base = {"k1": 9e5, "k2": 6e5, "c1": 2e4, "c2": 1e4}
    theta = np.array([[base.get(n, 0.5 if n.startswith("disc_sd") else 0.008) for n in names]])
    theta = np.repeat(theta, 4, axis=0)
    d = 2.5e-4  # 2.5 samples at 10 kHz
    none = sensor_kinematics(likelihood, theta, np.random.default_rng(3), chain_delay_s=(0.0, 0.0))
    late = sensor_kinematics(likelihood, theta, np.random.default_rng(3), chain_delay_s=(d, d))
    np.testing.assert_allclose(late.delay_s, d)
    a, b = sensor_metrics(none), sensor_metrics(late)
    v0 = likelihood.model.vehicle.v0_mps
    np.testing.assert_allclose(b["dynamic_crush_m"], a["dynamic_crush_m"] - v0 * d, atol=2e-5)
    t_a, t_b = a["time_zero_velocity_s"], b["time_zero_velocity_s"]
    np.testing.assert_allclose(t_b, t_a - d, atol=1.01e-4)  # to one sample
    np.testing.assert_allclose(b["rebound_velocity_mps"], a["rebound_velocity_mps"], rtol=1e-3)
    np.testing.assert_allclose(b["peak_decel_mps2"], a["peak_decel_mps2"], rtol=1e-3)
    # the default prior spreads the delays over [0, 0.3 ms]
    spread = sensor_kinematics(likelihood, np.repeat(theta[:1], 64, axis=0),
                               np.random.default_rng(4))  # fmt: skip
    assert 0.0 <= spread.delay_s.min() < 0.5e-4 and 2.5e-4 < spread.delay_s.max() <= 3e-4
    with pytest.raises(InvalidParameterError, match="chain_delay_s"):
        sensor_kinematics(likelihood, theta, np.random.default_rng(0), chain_delay_s=(2e-4, 1e-4))


def test_a_sensor_lag_the_recording_does_not_have_leaves_its_kinematics_as_recorded():
    """Known truth: truthsim's kinematics of the structure at cal_000's compartment sensor.

    The recording has no lag; a model that names a 3 ms one (as the diagnosis does
    where a front builds its force slowly) must still predict what the channel shows:
    the discrepancy is fitted against the lagged pulse, so the velocity and crush are
    integrated from it, not from the mass's unlagged motion (a mix of the two clocks
    put this crush 20 mm low).
    """
    path = ROOT / "data" / "truth" / "calibration" / "cal_000.csv"
    rec = load_recording(path)
    truth = json.loads(path.with_suffix(".truth.json").read_text())
    values = {"k1": 9e5, "k2": 6e5, "c1": 2e4, "c2": 1e4, "filter_tau_s": 0.003}

    def metrics(extensions):
        obs = observations_from_recording(rec, None, (-0.02, 0.2))
        model = CrashModel(Vehicle.from_metadata(rec.metadata), extensions)
        lik = CrashLikelihood(model, obs, LikelihoodConfig())
        theta = np.array([[values.get(n, 0.5 if n.startswith("disc_sd") else 0.008)
                           for n in lik.parameter_names]] * 8)  # fmt: skip
        kin = sensor_kinematics(lik, theta, np.random.default_rng(0), chain_delay_s=(0.0, 0.0))
        return {k: float(np.median(v)) for k, v in sensor_metrics(kin).items()}

    plain, lagged = metrics([]), metrics(["sensor_filter"])
    for key, tol in (("peak_decel_mps2", 2.0), ("dynamic_crush_m", 0.003),
                     ("crush_at_rebound_end_m", 0.003), ("rebound_velocity_mps", 0.02),
                     ("olc_mps2", 2.0)):  # fmt: skip
        assert lagged[key] == pytest.approx(plain[key], abs=tol), key
    assert lagged["dynamic_crush_m"] == pytest.approx(truth["dynamic_crush_m"], abs=0.005)
    assert lagged["rebound_velocity_mps"] == pytest.approx(truth["rebound_velocity_mps"], abs=0.1)


def test_occupant_loads_of_a_constant_deceleration_from_each_draws_contact():
    """Hand-worked: an undamped restraint with slack s on a constant deceleration A.

    Free flight to the slack gives a relative speed sqrt(2 A s); the spring then swings
    about its equilibrium (A m / k past the slack), so the largest chest deceleration is
    k/m times the largest stretch: A + sqrt(A^2 + 2 A s k / m). A draw whose contact
    comes later reads its own pulse from its own contact.
    """
    from bayescrash.propagation.sensor import sensor_occupant_loads

    a, v0, k, s, m = 300.0, 35.0, 1.0e5, 0.05, 75.0
    one = constant_deceleration(a, v0)
    late = constant_deceleration(a, v0, t0=-0.03)  # the same pulse, 100 samples later
    kin = SensorKinematics(
        one.times, np.vstack([one.accel, late.accel]), np.vstack([one.velocity, late.velocity]),
        np.vstack([one.displacement, late.displacement]),
        np.r_[one.contact_index, late.contact_index], v0, False, np.zeros(2),
    )  # fmt: skip
    loads = sensor_occupant_loads(kin, np.array([[k, s, 0.0]] * 2), m)
    expected = a + np.sqrt(a**2 + 2 * a * s * k / m)
    np.testing.assert_allclose(loads["chest_decel_peak_mps2"], expected, rtol=2e-3)
    assert loads["chest_clip3ms_mps2"][0] == pytest.approx(loads["chest_clip3ms_mps2"][1])
    assert np.all(loads["chest_clip3ms_mps2"] < loads["chest_decel_peak_mps2"])
    with pytest.raises(InvalidParameterError, match="one row per draw"):
        sensor_occupant_loads(kin, np.array([[k, s, 0.0]]), m)
