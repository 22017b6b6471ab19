"""The barrier's total force as evidence: summing the load cells, the sign, the observation.

References are independent of the code under test: sums and unit conversions by hand,
and Newton's second law for the whole car (the force the barrier feels is the rate of
change of the car's momentum, ``F = -(m1 a1 + m2 a2)``), which the likelihood never
uses: it predicts the barrier channel from the model's front-element force.
"""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError, RecordingError, UnknownChannelError
from bayescrash.inference.assembly import load_for_channels
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.observations import (
    observation_from_channel,
    observations_from_recording,
    parse_channel_spec,
)
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import Channel, Recording, RecordingMetadata, load_recording
from bayescrash.signal.grid import TimeGrid

GRID = TimeGrid(-0.05, 1e-4, 3000)
VEHICLE = Vehicle(430.0, 1289.0, 15.56)
TOTAL = VEHICLE.m1_kg + VEHICLE.m2_kg
THETA = np.array([1.9e6, 1.48e6, 9.0e4, 5.0e3])


def _force(c: str, values, grid=GRID, t0=None, vehicle_no=0, axis="XG") -> Channel:
    t0 = grid.t0_s if t0 is None else t0
    return Channel(c, values, t0, grid.dt_s, quantity="force", si_units="N", axis=axis,
                   vehicle_no=vehicle_no)  # fmt: skip


def _recording(channels: dict) -> Recording:
    meta = RecordingMetadata(test_mass_kg=TOTAL, impact_speed_mps=VEHICLE.v0_mps, source="t")
    return Recording(channels, meta)


def _pulse() -> np.ndarray:
    t = GRID.times
    return np.where((t >= 0) & (t <= 0.1), 4e5 * np.sin(np.pi * np.clip(t, 0, 0.1) / 0.1), 0.0)


def test_barrier_force_sums_the_barrier_x_cells_only():
    f = _pulse()
    chans = {
        "107": _force("107", 0.5 * f),
        "110": _force("110", 0.3 * f),
        "113": _force("113", 0.2 * f),
        "108": _force("108", 7.0 * f, axis="YG"),  # a moment/side force cell: not summed
        "023": _force("023", 9.0 * f, vehicle_no=1),  # a dummy's femur: not the barrier
        "093": Channel("093", np.zeros(GRID.n_samples), GRID.t0_s, GRID.dt_s, vehicle_no=1),
    }
    total = _recording(chans).barrier_force()
    assert total.id == "barrier" and total.quantity == "force" and total.si_units == "N"
    assert [c.id for c in _recording(chans).barrier_cells()] == ["107", "110", "113"]
    np.testing.assert_allclose(total.values, f, rtol=1e-12, atol=1e-6)
    assert total.t0_s == GRID.t0_s and total.n_samples == GRID.n_samples
    assert _recording(chans).channel("barrier") == total


def test_cells_are_summed_over_the_range_they_all_cover():
    f = _pulse()
    late = _force("110", f[100:], t0=GRID.t0_s + 100 * GRID.dt_s)
    total = _recording({"107": _force("107", f), "110": late}).barrier_force()
    assert total.t0_s == pytest.approx(GRID.t0_s + 100 * GRID.dt_s)
    np.testing.assert_allclose(total.values, 2 * f[100:])


def test_no_cells_and_misaligned_cells_are_errors():
    acc = Channel("093", np.zeros(GRID.n_samples), GRID.t0_s, GRID.dt_s, vehicle_no=1)
    with pytest.raises(UnknownChannelError, match="no barrier load-cell"):
        _recording({"093": acc}).barrier_force()
    off = _force("110", _pulse(), t0=GRID.t0_s + 0.5 * GRID.dt_s)
    with pytest.raises(RecordingError, match="off the other cells' grid"):
        _recording({"107": _force("107", _pulse()), "110": off}).barrier_force()


def test_channel_choice_barrier():
    assert parse_channel_spec("barrier") == ("barrier", "barrier")
    assert parse_channel_spec("Barrier:barrier") == ("barrier", "barrier")
    assert parse_channel_spec("107:barrier") == ("107", "barrier")
    with pytest.raises(InvalidParameterError, match="barrier's"):
        parse_channel_spec("barrier:m2")


def test_observation_is_the_centre_of_mass_deceleration_whatever_the_cells_sign():
    f = _pulse()
    pos = observation_from_channel(_force("b", f), "barrier", (0.0, 0.15), test_mass_kg=TOTAL)
    neg = observation_from_channel(_force("b", -f), "barrier", (0.0, 0.15), test_mass_kg=TOTAL)
    np.testing.assert_allclose(pos.values, -f / TOTAL)  # a push decelerates the car
    np.testing.assert_allclose(neg.values, pos.values)
    assert pos.gain == pytest.approx(-1.0 / TOTAL) and pos.output == "barrier_force"
    with pytest.raises(InvalidParameterError, match="ID:barrier"):
        observation_from_channel(_force("b", f), "m2", (0.0, 0.15))
    acc = Channel("093", np.ones(GRID.n_samples), GRID.t0_s, GRID.dt_s)
    with pytest.raises(InvalidParameterError, match="only a force channel"):
        observation_from_channel(acc, "barrier", (0.0, 0.15), test_mass_kg=TOTAL)
    with pytest.raises(InvalidParameterError, match="test mass"):
        observation_from_channel(_force("b", f), "barrier", (0.0, 0.15))


@pytest.mark.parametrize("extensions", [(), ("plastic_unloading",)])
def test_predicted_barrier_channel_obeys_the_momentum_balance(extensions):
    """The barrier channel's prediction (from the front-element force) against the
    mass-weighted predictions of the two mass channels (from the accelerations),
    through the same filter, decimation and integration: Newton for the whole car."""
    grid = TimeGrid(-0.02, 2e-4, 900)  # coarse: the set-up of three gp channels stays quick
    model = CrashModel(VEHICLE, list(extensions))
    prior_medians = [
        float(np.median(p.prior.sample(np.random.default_rng(0), 501)))
        for e in model.extensions
        for p in e.parameters
    ]
    theta = np.array([[*THETA, *prior_medians]])
    resp = model.simulate(theta, grid, ("a1", "a2", "barrier_force"))
    rng = np.random.default_rng(0)
    f = resp["barrier_force"][0]
    chans = {
        "095": Channel("095", resp["a1"][0], grid.t0_s, grid.dt_s, vehicle_no=1, senloc="ENGN"),
        "093": Channel("093", resp["a2"][0], grid.t0_s, grid.dt_s, vehicle_no=1),
        "107": _force("107", 0.6 * f + rng.normal(0, 100, grid.n_samples), grid),
        "110": _force("110", 0.4 * f, grid),
    }
    obs = observations_from_recording(_recording(chans), ["95", "93", "barrier"])
    assert [o.mass for o in obs] == ["m1", "m2", "barrier"]
    lik = CrashLikelihood(model, obs, LikelihoodConfig())
    preds, _ = lik.predict(theta)
    for kind in ("acc", "vel"):
        com = (VEHICLE.m1_kg * preds[f"{kind}_095"] + VEHICLE.m2_kg * preds[f"{kind}_093"]) / TOTAL
        scale = np.abs(com).max()
        np.testing.assert_allclose(preds[f"{kind}_barrier"], com, atol=1e-9 * scale)
    # and the noise-free part of the data agrees with it: the cells were the model's force
    resid = lik.channels[2].data - preds["acc_barrier"][0]
    assert np.sqrt(np.mean(resid**2)) < 0.01 * lik.channels[2].scale


def test_ev5_barrier_cells_are_read_and_summed(v10146_path, tmp_path):
    """v10146's own header lists the barrier load cells (curves 107, 110, ...) without
    data; with files written for three of them, ``barrier`` is their sum."""
    folder = tmp_path / "v10146"
    folder.mkdir()
    for name in ("v10146.EV5", "v10146.093"):
        shutil.copy(v10146_path / name, folder / name)
    t = -0.05 + 1e-4 * np.arange(3500)
    force = {107: 1e5 * np.sin(t), 110: 2e4 * np.cos(t), 113: np.full(t.size, 150.0)}
    for curve, values in force.items():
        rows = "\n".join(f"{a:.6f}\t{b:.6f}" for a, b in zip(t, values, strict=True))
        (folder / f"v10146.{curve}").write_text(rows + "\n")
    rec = load_recording(folder, ["93", "barrier"])
    total = rec.barrier_force()
    assert total.comment == "sum of channels 107, 110, 113"
    np.testing.assert_allclose(total.values, sum(force.values()), atol=3e-6)
    obs = observations_from_recording(rec, ["93:m2", "barrier"])
    assert obs[1].gain == pytest.approx(-1.0 / rec.metadata.test_mass_kg)
    # the assembly's path (plausibility checks of the chosen channel and the cells)
    assert load_for_channels(folder, ["93:m2", "barrier"]).barrier_force() == total


def test_a_channel_named_barrier_is_the_barrier_force(tmp_path):
    """A CSV recording's total-force column ``force_n:barrier`` is used as it is."""
    f = _pulse()
    chans = {"barrier": Channel("barrier", -f, GRID.t0_s, GRID.dt_s, quantity="force",
                                si_units="N")}  # fmt: skip
    rec = _recording(chans)
    assert rec.channel("barrier") is rec.channels["barrier"]
    (obs,) = observations_from_recording(rec, ["barrier"])
    np.testing.assert_allclose(obs.values, -f / TOTAL)
