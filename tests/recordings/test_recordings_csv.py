"""CSV + JSON sidecar reader and writer."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import DataQualityWarning, UnknownChannelError
from bayescrash.recordings import (
    Channel,
    Recording,
    RecordingMetadata,
    load_recording,
    read_recording_csv,
    write_recording_csv,
)
from bayescrash.units import G0

N = 40
DT = 1e-4
T0 = -0.002


def write_case(folder: Path, columns: dict[str, list], sidecar: dict, name="case") -> Path:
    """Write ``name.csv`` (``time_s`` first, printed with 6 decimals) and ``name.json``."""
    csv_path = folder / f"{name}.csv"
    n = max(len(v) for v in columns.values())
    times = [f"{T0 + i * DT:.6f}" for i in range(n)]
    lines = [",".join(["time_s", *columns])]
    for i in range(n):
        cells = [str(v[i]) if i < len(v) else "" for v in columns.values()]
        lines.append(",".join([times[i], *cells]))
    csv_path.write_text("\n".join(lines) + "\n")
    (folder / f"{name}.json").write_text(json.dumps(sidecar))
    return csv_path


SIDE = {"test_mass_kg": 1500, "impact_speed_mps": 15.0}
WAVE = [round(float(np.sin(i / 5.0)), 6) for i in range(N)]


@pytest.fixture(scope="module")
def ev5(v10146_path: Path) -> Recording:
    with pytest.warns(DataQualityWarning, match="096"):
        return load_recording(v10146_path)


def test_v10146_round_trip_is_identical(ev5: Recording, tmp_path: Path) -> None:
    csv_path, json_path = write_recording_csv(ev5, tmp_path / "v10146")
    assert (csv_path.name, json_path.name) == ("v10146.csv", "v10146.json")
    back = load_recording(csv_path)
    assert list(back.channels) == list(ev5.channels)
    for cid, chan in ev5.channels.items():
        other = back.channel(cid)
        assert np.array_equal(other.values, chan.values)
        assert np.array_equal(other.time, chan.time)
        assert (other.t0_s, other.dt_s) == (chan.t0_s, chan.dt_s)
        assert other == chan
    assert back.channel("096").n_samples == 1170
    assert back.metadata == ev5.metadata
    assert back.listings == ev5.listings
    assert back.default_channel_id() == "093"
    assert back == ev5


def test_accel_g_is_converted(tmp_path: Path) -> None:
    rec = read_recording_csv(write_case(tmp_path, {"accel_g": WAVE}, SIDE))
    chan = rec.channel("accel")
    np.testing.assert_array_equal(chan.values, np.array(WAVE) * G0)
    assert (chan.quantity, chan.si_units, chan.source_units) == ("acceleration", "m/s^2", "g")
    assert chan.t0_s == pytest.approx(T0, abs=1e-12)
    assert chan.dt_s == pytest.approx(DT, rel=1e-9)
    assert rec.metadata.title == "case"
    assert rec.metadata.source == str(tmp_path / "case.csv")


def test_multiple_channels_and_default(tmp_path: Path) -> None:
    columns = {"accel_mps2:engine": WAVE[:20], "accel_g:tunnel": WAVE, "force_n:barrier": WAVE}
    rec = read_recording_csv(write_case(tmp_path, columns, SIDE))
    assert list(rec.channels) == ["engine", "tunnel", "barrier"]
    assert rec.channel("engine").n_samples == 20
    assert rec.channel("tunnel").n_samples == N
    assert rec.channel("barrier").quantity == "force"
    # no axis information: the first acceleration channel not on the front of the car
    assert rec.default_channel_id() == "tunnel"
    assert rec.with_channels(["engine"]).default_channel_id() == "engine"
    assert all(listing.present for listing in rec.listings)
    sub = read_recording_csv(tmp_path / "case.csv", channels=["tunnel"])
    assert list(sub.channels) == ["tunnel"]
    with pytest.raises(UnknownChannelError, match=r"'nope'.*engine, tunnel"):
        read_recording_csv(tmp_path / "case.csv", channels=["nope"])


def test_impact_speed_kmh_and_optional_keys(tmp_path: Path) -> None:
    side = {
        "test_mass_kg": 1500,
        "impact_speed_kmh": 56,
        "m1_kg": 500,
        "m2_kg": 1000,
        "sensor_mass": "M1",
        "static_crush_mm": 420,
        "filter": "cfc180",
        "title": "sled",
        "source": "lab",
        "unknown_key": {"ignored": True},
    }
    meta = read_recording_csv(write_case(tmp_path, {"accel_mps2": WAVE}, side)).metadata
    assert meta.impact_speed_mps == 56 / 3.6
    assert (meta.m1_kg, meta.m2_kg, meta.sensor_mass) == (500.0, 1000.0, "m1")
    np.testing.assert_array_equal(meta.static_crush_mm, [420.0])
    assert (meta.filter, meta.title, meta.source) == ("CFC180", "sled", "lab")


def test_sensor_mass_mapping(tmp_path: Path) -> None:
    side = {**SIDE, "sensor_mass": {"engine": "m1"}}
    columns = {"accel_mps2:engine": WAVE, "accel_mps2:seat": WAVE}
    meta = read_recording_csv(write_case(tmp_path, columns, side)).metadata
    assert meta.sensor_mass_for("engine") == "m1"
    assert meta.sensor_mass_for("seat") == "m2"


def test_written_csv_of_plain_recording_round_trips(tmp_path: Path) -> None:
    values = np.random.default_rng(1).normal(size=50) * 300.0
    chan = Channel("accel", values, 0.0125, 1 / 12800)
    mapping = {"accel": "m1"}
    meta = RecordingMetadata(test_mass_kg=1234.5, impact_speed_mps=13.9, sensor_mass=mapping)
    rec = Recording({"accel": chan}, meta)
    csv_path, _ = write_recording_csv(rec, tmp_path / "plain.csv")
    assert csv_path.read_text().splitlines()[0] == "time_s,accel_mps2"
    back = read_recording_csv(csv_path)
    assert back.channels == rec.channels
    assert back.metadata.sensor_mass == {"accel": "m1"}
    assert back.channel("accel") == chan


def test_valid_until_in_sidecar_truncates(tmp_path: Path) -> None:
    side = {**SIDE, "channels": {"accel": {"valid_until_s": 0.0005}}}
    path = write_case(tmp_path, {"accel_mps2": WAVE}, side)
    with pytest.warns(DataQualityWarning, match=r"channel accel.*dropped t = 0\.0006"):
        rec = read_recording_csv(path)
    assert rec.channel("accel").time[-1] == pytest.approx(0.0005)
