"""EV5 reader on the real NHTSA test 10146 (skips when ../shared is absent)."""

from __future__ import annotations

import dataclasses
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import DataQualityWarning, MissingChannelFileError, UnknownChannelError
from bayescrash.recordings import Recording, load_recording, read_ev5
from bayescrash.units import G0

PRESENT = ["093", "094", "095", "096", "097", "098", "099", "100"]


def _load(path: Path, **kwargs) -> Recording:
    with pytest.warns(DataQualityWarning, match=r"channel 096.*0\.067") as record:
        rec = load_recording(path, **kwargs)
    assert all(issubclass(w.category, DataQualityWarning) for w in record)
    assert len(record) == 1, [str(w.message) for w in record]
    return rec


@pytest.fixture(scope="module")
def rec(v10146_path: Path) -> Recording:
    return _load(v10146_path)


def _same_except_source(a: Recording, b: Recording) -> None:
    assert dict(a.channels) == dict(b.channels)
    assert a.listings == b.listings
    assert dataclasses.replace(a.metadata, source="") == dataclasses.replace(b.metadata, source="")


def test_metadata(rec: Recording) -> None:
    meta = rec.metadata
    assert meta.impact_speed_mps == 57.09 / 3.6
    assert meta.test_mass_kg == 1719.0
    assert meta.curb_mass_kg == 1514.0
    np.testing.assert_array_equal(meta.static_crush_mm, [380, 466, 511, 518, 489, 370])
    assert meta.test_number == "10146"
    assert meta.title == "NCAP - 2018 TOYOTA CAMRY LE 4-DOOR SEDAN"
    assert meta.vehicle == "2018 TOYOTA CAMRY LE 4-DOOR SEDAN"
    assert (meta.m1_kg, meta.m2_kg, meta.sensor_mass, meta.filter) == (None, None, "m2", "none")


def test_present_channels(rec: Recording) -> None:
    assert list(rec.channels) == PRESENT
    chans = rec.channels.values()
    assert all(c.quantity == "acceleration" and c.si_units == "m/s^2" for c in chans)
    assert [c.primary for c in rec.channels.values()] == [True] * 6 + [False] * 2


def test_channel_095(rec: Recording, v10146_path: Path) -> None:
    chan = rec.channel("095")
    assert chan.location == "TOP OF ENGINE X"
    assert (chan.senloc, chan.axis, chan.source_units) == ("ENGN", "XG", "G'S")
    assert chan.n_samples == 3500
    assert chan.t0_s == -0.05
    assert chan.dt_s == 1e-4
    raw = np.loadtxt(v10146_path / "v10146.095")
    np.testing.assert_allclose(chan.time, raw[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_array_equal(chan.values, raw[:, 1] * G0)
    assert chan.valid_until_s is None


def test_channel_096_limited(rec: Recording) -> None:
    chan = rec.channel(96)
    assert chan.valid_until_s == pytest.approx(0.067)
    assert chan.time[-1] <= 0.067
    assert chan.n_samples == 1170
    assert chan.location == "BOTTOM OF ENGINE X"
    assert "No valid data after 67ms" in chan.comment


def test_channel_lookup_spellings(rec: Recording) -> None:
    assert rec.channel(93) is rec.channel("93") is rec.channel("093")
    with pytest.raises(UnknownChannelError, match=r"'5'.*093, 094"):
        rec.channel("5")


def test_listings_report_missing_files(rec: Recording) -> None:
    assert len(rec.listings) > 200
    first = rec.listings[0]
    assert (first.id, first.description, first.present) == ("001", "DRIVER HEAD X", False)
    assert first.quantity == "acceleration" and first.status == "AM"
    missing = {m.id for m in rec.missing_channels()}
    assert len(missing) == len(rec.listings) - 8
    assert missing.isdisjoint(PRESENT)
    assert next(e for e in rec.listings if e.id == "096").status == "CF"


def test_default_channel(rec: Recording) -> None:
    assert rec.default_channel_id() == "093"


def test_both_masses_are_suggested_where_an_engine_accelerometer_exists(
    rec: Recording, capsys
) -> None:
    from bayescrash.cli.diagnose import _hint_both_masses
    from bayescrash.inference.observations import both_masses_suggestion
    from bayescrash.resources import default_recording_path

    # SENLOC ENGN (095, engine top) -> m1, beside the default crossmember (093)
    assert both_masses_suggestion(rec) == ["095:m1", "093:m2"]
    # a CSV sidecar's sensor_mass table says the same; one channel: nothing to suggest
    truthsim = Path(__file__).parents[2] / "data" / "truth" / "calibration" / "cal_000.csv"
    assert both_masses_suggestion(load_recording(truthsim)) == ["engine:m1", "body:m2"]
    assert both_masses_suggestion(load_recording(default_recording_path())) is None
    _hint_both_masses(load_recording(truthsim))
    assert "--channel engine:m1 --channel body:m2" in capsys.readouterr().out
    _hint_both_masses(load_recording(default_recording_path()))
    assert capsys.readouterr().out == ""


def test_requesting_listed_channel_without_file(v10146_path: Path) -> None:
    with pytest.raises(MissingChannelFileError, match=r"001.*DRIVER HEAD X"):
        read_ev5(v10146_path, channels=[1])


def test_requesting_unlisted_channel(v10146_path: Path) -> None:
    with pytest.raises(UnknownChannelError, match=r"9999.*093"):
        read_ev5(v10146_path, channels=[9999])


def test_channel_selection_keeps_order(v10146_path: Path, rec: Recording) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sub = load_recording(v10146_path, channels=["95", 93])
    assert list(sub.channels) == ["095", "093"]
    assert sub.channel(95) == rec.channel(95)
    assert sub.listings == rec.listings
    assert rec.with_channels([95, "093"]).channels == sub.channels


def test_ev5_file_path(v10146_path: Path, rec: Recording) -> None:
    _same_except_source(_load(v10146_path / "v10146.EV5"), rec)


@pytest.mark.parametrize("prefix", ["", "v10146/"])
def test_zip_reads_identically(v10146_path: Path, rec: Recording, tmp_path, prefix) -> None:
    archive = tmp_path / "v10146.zip"
    with zipfile.ZipFile(archive, "w", zipfile.ZIP_DEFLATED) as zf:
        for file in sorted(v10146_path.iterdir()):
            zf.write(file, prefix + file.name)
    zipped = _load(archive)
    _same_except_source(zipped, rec)
    assert zipped.metadata.source == str(archive)
