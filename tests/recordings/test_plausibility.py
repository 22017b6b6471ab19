"""Plausibility checks on hand-made recordings (bayescrash/recordings/plausibility.py)."""

from __future__ import annotations

import dataclasses
import warnings

import numpy as np
import pytest

from bayescrash.errors import PlausibilityError, PlausibilityWarning
from bayescrash.recordings import write_recording_csv
from bayescrash.recordings.plausibility import (
    check_clipping,
    check_metadata,
    check_recording,
    check_velocity_change,
    findings,
)
from bayescrash.recordings.recording import Channel, Recording, RecordingMetadata
from bayescrash.units import G0

V0 = 15.0


def _pulse(scale: float = 1.0, n: int = 1500, dt: float = 1e-4) -> Channel:
    """A half-sine deceleration that removes 1.1 v0 between 0 and 0.1 s (m/s^2)."""
    t = -0.01 + dt * np.arange(n)
    duration = 0.1
    peak = 1.1 * V0 * np.pi / (2 * duration)
    a = np.where((t >= 0) & (t <= duration), -peak * np.sin(np.pi * t / duration), 0.0)
    return Channel("accel", scale * a, -0.01, dt)


def _rec(chan: Channel, **meta) -> Recording:
    m = RecordingMetadata(test_mass_kg=meta.pop("mass", 1500.0), impact_speed_mps=V0, **meta)
    return Recording({chan.id: chan}, m)


def _checks(rec: Recording) -> list[str]:
    return [f.check for f in findings(rec)]


def test_a_plausible_pulse_passes():
    assert _checks(_rec(_pulse())) == []


def test_g_labelled_mps2_and_mps2_labelled_g():
    assert _checks(_rec(_pulse(1 / G0))) == ["units"]
    assert _checks(_rec(_pulse(G0))) == ["units"]


def test_sign_flip_and_far_velocity_change():
    assert _checks(_rec(_pulse(-1.0))) == ["sign"]
    assert _checks(_rec(_pulse(3.5))) == ["velocity_change"]
    chan = _pulse()
    msg = check_velocity_change(chan, 0.001 / 3.6, "rec")[0].message  # 0.001 km/h
    assert "channel accel" in msg and "t = -0.01 .. 0.1399 s" in msg


def test_constant_huge_values_are_caught():
    chan = dataclasses.replace(_pulse(), values=np.full(1500, 1e30))
    assert {"magnitude", "sign"} <= set(_checks(_rec(chan)))


def test_clipping_at_the_sensor_range():
    chan = _pulse()
    clipped = dataclasses.replace(chan, values=np.maximum(chan.values, -150.0))
    found = check_clipping(clipped, "rec")
    assert len(found) == 1 and "clipped" in found[0].message and "t = " in found[0].message
    assert check_clipping(chan, "rec") == []


def test_mass_speed_and_crush_ranges():
    meta = RecordingMetadata(test_mass_kg=1e-6, impact_speed_mps=V0, static_crush_mm=[1e9])
    assert [f.check for f in check_metadata(meta, "rec")] == ["mass", "crush"]


def test_warning_by_default_error_under_strict():
    rec = _rec(_pulse(-1.0))
    with pytest.warns(PlausibilityWarning, match="sign looks flipped"):
        check_recording(rec)
    with pytest.raises(PlausibilityError, match="--strict"):
        check_recording(rec, strict=True)


def test_cli_warns_and_strict_exits_2(tmp_path, capsys):
    from bayescrash.cli.calibrate import main as calibrate

    path, _ = write_recording_csv(_rec(_pulse(-1.0)), tmp_path / "flip.csv")
    out = tmp_path / "out"
    code = calibrate([str(path), "--strict", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and "--strict" in err and "sign" in err and not out.exists()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        from bayescrash.inference.assembly import load_for_channels

        load_for_channels(path)
    assert any(issubclass(w.category, PlausibilityWarning) for w in caught)


def _plausibility(caught) -> list[str]:
    return [str(w.message) for w in caught if issubclass(w.category, PlausibilityWarning)]


def test_recording_objects_are_checked_once(tmp_path):
    """A Recording passed in through the API is checked like a path, and warns once."""
    from bayescrash.inference.assembly import assemble, load_for_channels

    rec = _rec(_pulse(-1.0))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        assert load_for_channels(rec) is rec
        load_for_channels(rec)  # the same object again: no second warning
        load_for_channels(rec, ["accel"])
    found = _plausibility(caught)
    assert len(found) == 1 and "sign looks flipped" in found[0]
    # a path: read, checked once, and the recording it gives is not checked again
    path, _ = write_recording_csv(rec, tmp_path / "flip.csv")
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        problem = assemble(path)
        load_for_channels(problem.recording)
    assert len(_plausibility(caught)) == 1
    # a copy is another object: checked again; under -W error (--strict) it raises
    copy = dataclasses.replace(rec)
    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        with pytest.raises(PlausibilityWarning, match="sign"):
            load_for_channels(copy)
        with pytest.raises(PlausibilityWarning, match="sign"):
            load_for_channels(copy)  # a check that raised is not recorded as done


def test_recording_object_checks_only_the_chosen_channels():
    from bayescrash.inference.assembly import load_for_channels

    good, bad = _pulse(), dataclasses.replace(_pulse(-1.0), id="flip")
    rec = Recording({"accel": good, "flip": bad}, _rec(good).metadata)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_for_channels(rec, ["accel:m2"])
    assert _plausibility(caught) == []
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        load_for_channels(rec, ["flip:m2"])
    assert len(_plausibility(caught)) == 1 and "channel flip" in _plausibility(caught)[0]


def test_api_calibrate_strict_on_a_recording_object():
    from bayescrash.inference.calibrate import calibrate

    with warnings.catch_warnings():
        warnings.simplefilter("error", PlausibilityWarning)
        with pytest.raises(PlausibilityWarning, match="sign"):
            calibrate(_rec(_pulse(-1.0)), quick=True)
