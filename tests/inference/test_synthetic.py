"""Tests of bayescrash.inference.synthetic: noise, ringing, recordings, the linear LS fit."""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.noise import ar1_noise, white_noise
from bayescrash.inference.synthetic import (
    RingingMode,
    SensorNoise,
    bisect_log,
    build_recording,
    fit_linear_ls,
    impact_excitation,
    rms,
    structural_ringing,
    synthetic_recording,
)
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import RecordingMetadata, load_recording, write_recording_csv
from bayescrash.signal.grid import TimeGrid


def _lag1(x: np.ndarray) -> float:
    return float(np.corrcoef(x[1:], x[:-1])[0, 1])


def test_white_noise_rms_and_no_correlation():
    x = white_noise(np.random.default_rng(0), 100_000, 7.5)
    assert rms(x) == pytest.approx(7.5, rel=0.02)
    assert abs(_lag1(x)) < 0.02


@pytest.mark.parametrize("rho", [0.3, 0.7, 0.95])
def test_ar1_noise_rms_and_lag1(rho):
    x = ar1_noise(np.random.default_rng(1), 200_000, 12.0, rho)
    assert rms(x) == pytest.approx(12.0, rel=0.05)
    assert _lag1(x) == pytest.approx(rho, abs=0.02)


def test_ar1_is_stationary_from_the_first_sample():
    rng = np.random.default_rng(2)
    first = np.array([ar1_noise(rng, 5, 3.0, 0.9)[0] for _ in range(4000)])
    assert first.std() == pytest.approx(3.0, rel=0.05)


def test_noise_model_checks_and_is_deterministic():
    model = SensorNoise("ar1", 5.0, 0.5)
    a = model.sample(np.random.default_rng(3), 100)
    b = model.sample(np.random.default_rng(3), 100)
    assert np.array_equal(a, b)
    assert model.as_dict() == {"kind": "ar1", "rms_mps2": 5.0, "rho": 0.5}
    with pytest.raises(ValueError):
        SensorNoise("pink", 1.0)
    with pytest.raises(ValueError):
        ar1_noise(np.random.default_rng(0), 10, 1.0, 1.0)


def test_ringing_decays_and_adds_no_velocity():
    dt = 1e-4
    u = np.zeros(4000)
    u[100:104] = -1000.0
    mode = RingingMode(300.0, 0.05)
    ring = structural_ringing(u, dt, [mode])
    early = np.abs(ring[100:300]).max()
    late = np.abs(ring[2000:]).max()
    assert late < 1e-3 * early
    # envelope decays like exp(-zeta w t)
    t1, t2 = 0.01, 0.02
    a1 = np.abs(ring[100 + int(t1 / dt) : 100 + int(t1 / dt) + 40]).max()
    a2 = np.abs(ring[100 + int(t2 / dt) : 100 + int(t2 / dt) + 40]).max()
    expected = np.exp(-mode.zeta * 2 * np.pi * mode.freq_hz * (t2 - t1))
    assert a2 / a1 == pytest.approx(expected, rel=0.15)
    assert abs(ring.sum() * dt) < 1e-9 * early  # integrates to no net velocity change


def test_ringing_frequency():
    dt = 1e-4
    u = np.zeros(8192)
    u[0:4] = 1.0
    ring = structural_ringing(u, dt, [RingingMode(420.0, 0.02)])
    freqs = np.fft.rfftfreq(u.size, dt)
    assert freqs[np.argmax(np.abs(np.fft.rfft(ring)))] == pytest.approx(420.0, abs=5.0)


def test_impact_excitation_is_deterministic_and_local():
    grid = TimeGrid(-0.05, 1e-4, 2000)
    t = grid.times
    force = np.where((t > 0) & (t < 0.08), np.sin(np.pi * t / 0.08), 0.0)
    kw = dict(impact_amplitude=-300.0, event_rate_hz=300.0, event_amplitude=-800.0)
    a = impact_excitation(np.random.default_rng(5), grid, force, **kw)
    b = impact_excitation(np.random.default_rng(5), grid, force, **kw)
    assert np.array_equal(a, b)
    assert np.all(a[t < 0] == 0.0) and np.all(a[t > 0.081] == 0.0)
    assert a.min() < -300.0


def test_recording_round_trip(tmp_path):
    grid = TimeGrid(-0.05, 1e-4, 600)
    rng = np.random.default_rng(7)
    values = white_noise(rng, grid.n_samples, 3.0) - 100.0
    meta = RecordingMetadata(
        test_mass_kg=1500.0, impact_speed_mps=15.0, m1_kg=400.0, m2_kg=1100.0,
        sensor_mass="m1", static_crush_mm=np.array([300.0, 310.0]), title="t", source="s",
    )  # fmt: skip
    rec = build_recording(grid, {"accel": values}, meta)
    csv_path, _ = write_recording_csv(rec, tmp_path / "x.csv")
    back = load_recording(csv_path)
    assert back.channel("accel").values.tobytes() == values.tobytes()
    assert back.channel("accel").t0_s == -0.05 and back.channel("accel").dt_s == 1e-4
    assert back.metadata.sensor_mass == "m1" and back.metadata.m1_kg == 400.0
    with pytest.raises(ValueError):
        build_recording(grid, {"accel": values[:-1]}, meta)


def test_linear_fit_recovers_a_noisy_linear_pulse():
    from bayescrash.model.crash_model import CrashModel

    grid = TimeGrid(-0.01, 1e-4, 1500)
    vehicle = Vehicle(400.0, 1200.0, 15.0)
    truth = np.array([2.0e6, 1.5e6, 1.2e5, 1.0e4])
    clean = CrashModel(vehicle).simulate(truth[None, :], grid, ("a2",))["a2"][0]
    noisy = clean + white_noise(np.random.default_rng(8), grid.n_samples, 5.0)
    fit = fit_linear_ls(noisy, grid, vehicle, "m2", [truth * 1.5])
    assert fit.rmse_mps2 / 5.0 == pytest.approx(1.0, abs=0.05)


def test_bisect_log():
    p = bisect_log(lambda q: q**2, 9.0, 1e-3, 1e3)
    assert p == pytest.approx(3.0, rel=1e-8)


def test_a_synthetic_record_that_ends_before_contact_is_refused():
    """500 samples of 0.1 ms from t0 = -50 ms end before contact: a clear error, not a
    NaN noise level."""
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6))
    with pytest.raises(InvalidParameterError, match="ends before contact"):
        synthetic_recording(
            model, np.array([2e6, 1.5e6, 1e5, 1e4]), np.random.default_rng(0), n_samples=500
        )
