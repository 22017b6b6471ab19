"""ISO-MME reader and writer: hand-written files, EV5 round trip, bad input."""

from __future__ import annotations

import dataclasses
import io
import warnings
import zipfile
from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import (
    DataQualityWarning,
    InvalidMetadataError,
    MissingChannelFileError,
    NonFiniteSampleError,
    RecordingError,
    TimeAxisError,
    UnknownChannelError,
    UnknownUnitsError,
)
from bayescrash.recordings import read_ev5
from bayescrash.recordings.isomme import QUOTE_LIMIT, looks_like_isomme, read_isomme
from bayescrash.recordings.isomme_writer import write_isomme
from bayescrash.units import G0

MME = """Data format edition number  :1.6
Laboratory name             :Test lab
Test number                 :T0042
Title                       :Full-width rigid barrier, 56 km/h
Number of test objects      :1
Name of test object 1       :{vehicle}
Velocity test object 1      :{speed}
Mass test object 1          :{mass}
Driver position object 1    :NOVALUE
Comments                    :hand-written test file
"""

CHN = """Data format edition number  :1.6
Number of channels          :3
Name of channel 001         :10SILLLEMI00ACXD / Left sill middle X
Name of channel 002         :10SEATLERE00ACXP / Left rear seat X
Name of channel 003         :11HEAD0000H3ACXA / Driver head X
"""

CHANNEL_HEAD = """Channel code                :{code}
Test object number          :1
Name of the channel         :{name}
Direction                   :X
Channel frequency class     :{cfc}
Unit                        :{unit}
Time of first sample        :{t0}
Sampling interval           :{dt}
Number of samples           :{n}
"""

VALUES = [0.0, -1.5, -3.0, -6.0, -10.0, -12.5, -9.0, -4.0, -1.0, 0.5, 0.25, 0.0]


def channel_text(
    code: str,
    values: list[object] = VALUES,
    *,
    unit: str = "g",
    t0: str = "-0.001",
    dt: str = "0.0001",
    cfc: str = "60",
    name: str = "Left sill middle X",
    n: int | None = None,
) -> str:
    head = CHANNEL_HEAD.format(
        code=code, name=name, cfc=cfc, unit=unit, t0=t0, dt=dt, n=len(values) if n is None else n
    )
    return head + "".join(f"{v}\n" for v in values)


def make_files(**overrides: str) -> dict[str, str]:
    """The text of a small valid ISO-MME test: three channels (the third has no file)."""
    files = {
        "T0042.mme": MME.format(vehicle="Citroën C4", speed="56.3 km/h", mass="1450.5"),
        "Channel/T0042.chn": CHN,
        "Channel/T0042.001": channel_text("10SILLLEMI00ACXD"),
        "Channel/T0042.002": channel_text(
            "10SEATLERE00ACXP",
            [v * 9.80665 for v in VALUES],
            unit="m/s**2",
            name="Left rear seat X",
        ),
    }
    files.update(overrides)
    return files


def write_folder(root: Path, files: dict[str, str], encoding: str = "latin-1") -> Path:
    for name, text in files.items():
        target = root / name
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_bytes(text.encode(encoding))
    return root


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    return write_folder(tmp_path / "T0042", make_files())


def test_reads_metadata_and_channels(folder: Path) -> None:
    assert looks_like_isomme(folder)
    rec = read_isomme(folder)
    meta = rec.metadata
    assert meta.test_number == "T0042"
    assert meta.vehicle == "Citroën C4"  # latin-1 bytes decoded as text, not mojibake
    assert meta.test_mass_kg == 1450.5
    assert meta.impact_speed_mps == pytest.approx(56.3 / 3.6, rel=1e-12)
    assert rec.channel_ids == ("10SILLLEMI00ACXD", "10SEATLERE00ACXP")
    sill = rec.channel("10SILLLEMI00ACXD")
    np.testing.assert_allclose(sill.values, np.array(VALUES) * G0, rtol=1e-15)
    assert (sill.t0_s, sill.dt_s, sill.n_samples) == (-0.001, 0.0001, len(VALUES))
    assert sill.quantity == "acceleration" and sill.si_units == "m/s^2"
    assert sill.source_units == "g" and sill.axis == "X" and sill.senloc == "SILL"
    assert sill.vehicle_no == 1 and sill.attachment == "NA"
    assert sill.location == "Left sill middle X"
    seat = rec.channel("10SEATLERE00ACXP")
    np.testing.assert_allclose(seat.values, sill.values, rtol=1e-15)
    # header lists three channels; the third has no file and is reported, not loaded
    missing = rec.missing_channels()
    assert [m.id for m in missing] == ["11HEAD0000H3ACXA"]
    assert rec.default_channel_id() == "10SILLLEMI00ACXD"


def test_filter_class(folder: Path, tmp_path: Path) -> None:
    assert read_isomme(folder).metadata.filter == "CFC60"
    unfiltered = channel_text("10SEATLERE00ACXP", cfc="NOVALUE")  # letter P: prefiltered only
    mixed = write_folder(tmp_path / "mixed", make_files(**{"Channel/T0042.002": unfiltered}))
    with pytest.warns(DataQualityWarning, match="different filter classes"):
        rec = read_isomme(mixed)
    assert rec.metadata.filter == "none"
    assert read_isomme(mixed, ["10SEAT*"]).metadata.filter == "none"
    assert read_isomme(mixed, ["10SILL*"]).metadata.filter == "CFC60"


def test_wildcards_select_by_iso_code(folder: Path) -> None:
    rec = read_isomme(folder, ["10S???????00ACXP"])
    assert rec.channel_ids == ("10SEATLERE00ACXP",)
    both = read_isomme(folder, ["10????????00ACX?"])
    assert both.channel_ids == ("10SILLLEMI00ACXD", "10SEATLERE00ACXP")
    lower = read_isomme(folder, ["10seatlere00acxp"])
    assert lower.channel_ids == ("10SEATLERE00ACXP",)
    by_number = read_isomme(folder, [2])
    assert by_number.channel_ids == ("10SEATLERE00ACXP",)


def test_mass_suffix_maps_channels(folder: Path) -> None:
    rec = read_isomme(folder, ["10SILLLEMI00ACXD:m1", "10SEATLERE00ACXP:m2"])
    assert rec.metadata.sensor_mass_for("10SILLLEMI00ACXD") == "m1"
    assert rec.metadata.sensor_mass_for("10SEATLERE00ACXP") == "m2"


def test_zip_read_in_memory(tmp_path: Path) -> None:
    buffer = io.BytesIO()
    with zipfile.ZipFile(buffer, "w") as archive:
        for name, text in make_files().items():
            archive.writestr(f"T0042/{name}", text.encode("latin-1"))
    path = tmp_path / "T0042.zip"
    path.write_bytes(buffer.getvalue())
    assert looks_like_isomme(path)
    rec = read_isomme(path, ["10SILL*"])
    assert rec.channel_ids == ("10SILLLEMI00ACXD",)
    assert rec.metadata.vehicle == "Citroën C4"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["T0042.zip"]  # nothing extracted


def test_utf8_text_and_speed_in_mps(tmp_path: Path) -> None:
    files = make_files(**{"T0042.mme": MME.format(vehicle="Škoda Octavia", speed="15.6",
                                                   mass="1300 kg")})  # fmt: skip
    rec = read_isomme(write_folder(tmp_path / "u", files, "utf-8"), ["10SILLLEMI00ACXD"])
    assert rec.metadata.vehicle == "Škoda Octavia"
    assert rec.metadata.impact_speed_mps == 15.6
    assert rec.metadata.test_mass_kg == 1300.0


@pytest.mark.parametrize(
    ("unit", "quantity", "factor"),
    [("g", "acceleration", G0), ("m/s2", "acceleration", 1.0), ("mm", "displacement", 1e-3),
     ("m", "displacement", 1.0), ("km/h", "velocity", 1 / 3.6), ("kN", "force", 1e3),
     ("N", "force", 1.0), ("Nm", "moment", 1.0), ("deg", "angle", np.pi / 180)],
)  # fmt: skip
def test_units_to_si(tmp_path: Path, unit: str, quantity: str, factor: float) -> None:
    files = make_files(**{"Channel/T0042.001": channel_text("10SILLLEMI00ACXD", unit=unit)})
    chan = read_isomme(write_folder(tmp_path / "x", files), ["10SILLLEMI00ACXD"]).channel(
        "10SILLLEMI00ACXD"
    )
    assert chan.quantity == quantity
    np.testing.assert_allclose(chan.values, np.array(VALUES) * factor, rtol=1e-14)


def test_not_isomme(tmp_path: Path) -> None:
    assert not looks_like_isomme(tmp_path / "absent")
    (tmp_path / "empty").mkdir()
    assert not looks_like_isomme(tmp_path / "empty")
    (tmp_path / "bad.zip").write_bytes(b"not a zip")
    assert not looks_like_isomme(tmp_path / "bad.zip")
    with pytest.raises(RecordingError, match=r"expected exactly one \.mme"):
        read_isomme(tmp_path / "empty")


# ------------------------------------------------------------------ bad input


def read_bad(tmp_path: Path, channels: list[str] | None = None, **overrides: str) -> None:
    read_isomme(write_folder(tmp_path / "bad", make_files(**overrides)), channels)


def test_missing_channel_file(tmp_path: Path) -> None:
    with pytest.raises(MissingChannelFileError, match=r"11HEAD0000H3ACXA.*absent"):
        read_bad(tmp_path, ["11HEAD????H3ACXA"])


def test_missing_chn_file(tmp_path: Path) -> None:
    files = make_files()
    del files["Channel/T0042.chn"]
    with pytest.raises(MissingChannelFileError, match="chn"):
        read_isomme(write_folder(tmp_path / "nochn", files))


def test_unknown_channel(tmp_path: Path) -> None:
    with pytest.raises(UnknownChannelError, match="10SILLLEMI00ACXD"):
        read_bad(tmp_path, ["10FORA????00ACXP"])


def test_unknown_unit(tmp_path: Path) -> None:
    text = channel_text("10SILLLEMI00ACXD", unit="furlong/fortnight")
    with pytest.raises(UnknownUnitsError, match="furlong"):
        read_bad(tmp_path, ["10SILL*"], **{"Channel/T0042.001": text})


def test_unknown_speed_unit(tmp_path: Path) -> None:
    mme = MME.format(vehicle="x", speed="35 mph", mass="1450")
    with pytest.raises(UnknownUnitsError, match="mph"):
        read_bad(tmp_path, **{"T0042.mme": mme})


def test_novalue_sample(tmp_path: Path) -> None:
    values: list[object] = list(VALUES)
    values[4] = "NOVALUE"
    text = channel_text("10SILLLEMI00ACXD", values)
    with pytest.raises(
        NonFiniteSampleError, match=r"NOVALUE samples: 1 sample\(s\) between t = -0\.0006 s"
    ):
        read_bad(tmp_path, ["10SILL*"], **{"Channel/T0042.001": text})


def test_novalue_sampling_interval(tmp_path: Path) -> None:
    text = channel_text("10SILLLEMI00ACXD", dt="NOVALUE")
    with pytest.raises(TimeAxisError, match="'Sampling interval' is NOVALUE"):
        read_bad(tmp_path, ["10SILL*"], **{"Channel/T0042.001": text})


def test_novalue_mass(tmp_path: Path) -> None:
    mme = MME.format(vehicle="x", speed="56 km/h", mass="NOVALUE")
    with pytest.raises(InvalidMetadataError, match="Mass test object 1"):
        read_bad(tmp_path, **{"T0042.mme": mme})


def test_impossible_speed(tmp_path: Path) -> None:
    mme = MME.format(vehicle="x", speed="560 km/h", mass="1450")
    with pytest.raises(InvalidMetadataError, match="impossible"):
        read_bad(tmp_path, **{"T0042.mme": mme})


def test_non_numeric_sample_is_quoted_briefly(tmp_path: Path) -> None:
    junk = "x" * 5000
    values: list[object] = [*VALUES[:3], junk, *VALUES[4:]]
    text = channel_text("10SILLLEMI00ACXD", values)
    with pytest.raises(RecordingError, match="non-numeric sample") as info:
        read_bad(tmp_path, ["10SILL*"], **{"Channel/T0042.001": text})
    assert len(str(info.value)) < QUOTE_LIMIT + 300
    assert "5000 chars" in str(info.value)


def test_too_few_samples_warns_with_time_range(tmp_path: Path) -> None:
    text = channel_text("10SILLLEMI00ACXD", VALUES, n=20)
    with pytest.warns(DataQualityWarning, match=r"12 samples but 'Number of samples' is 20"):
        read_bad(tmp_path, ["10SILL*"], **{"Channel/T0042.001": text})


# ------------------------------------------------------------------ writer


def test_round_trip_hand_built(folder: Path, tmp_path: Path) -> None:
    rec = read_isomme(folder, ["10SILLLEMI00ACXD"])
    out = write_isomme(rec, tmp_path / "copy.zip")
    back = read_isomme(out)
    assert dict(back.channels) == dict(rec.channels)
    assert dataclasses.replace(back.metadata, source=rec.metadata.source) == rec.metadata


def test_writer_refuses_to_overwrite(folder: Path, tmp_path: Path) -> None:
    rec = read_isomme(folder, ["10SILLLEMI00ACXD"])
    with pytest.raises(RecordingError, match="not overwritten"):
        write_isomme(rec, folder)


def test_round_trip_ev5(v10146_path: Path, tmp_path: Path) -> None:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", DataQualityWarning)  # channel 096 ends at 67 ms
        ev5 = read_ev5(v10146_path)
    for target in (tmp_path / "iso", tmp_path / "iso.zip"):
        back = read_isomme(write_isomme(ev5, target))
        assert back.channel_ids == ev5.channel_ids
        for cid, chan in ev5.channels.items():
            np.testing.assert_array_equal(back.channels[cid].values, chan.values)
            assert back.channels[cid] == chan, cid
        assert dataclasses.replace(back.metadata, source=ev5.metadata.source) == ev5.metadata
        assert back.default_channel_id() == ev5.default_channel_id()
        present = [(m.id, m.description, m.quantity, m.units) for m in ev5.listings if m.present]
        assert [(m.id, m.description, m.quantity, m.units) for m in back.listings] == present
    # the ISO codes the writer built select the same channels by wildcard
    x_on_floor = read_isomme(tmp_path / "iso", ["10FL??????0?ACXP"])
    assert x_on_floor.channel_ids == ("093", "094", "099", "100")


def test_channel_file_without_final_line_end_warns(tmp_path: Path) -> None:
    """The CSV and EV5 rule: a last line without line end may be a value cut short."""
    from bayescrash.errors import PlausibilityWarning

    cut = channel_text("10SILLLEMI00ACXD")
    files = make_files(**{"Channel/T0042.001": cut.rstrip("\n")[:-1]})
    root = write_folder(tmp_path / "T0042", files)
    with pytest.warns(PlausibilityWarning, match=r"T0042\.001: line \d+, the last, has no line"):
        read_isomme(root, ["10SILLLEMI00ACXD"])


# ----------------------------------------------------------------------------- test setup
# The ISO header's own fields for how the test was run (docs/isomme.md#the-test-setup).
# Expected values are written here from the header text, not taken from the reader.


def _with_setup_fields(**fields: str) -> str:
    """The hand-written header with ``Name :value`` lines added before its comment."""
    extra = "".join(f"{name.replace('_', ' '):<28}:{value}\n" for name, value in fields.items())
    head = MME.format(vehicle="Citroën C4", speed="56.3 km/h", mass="1450.5")
    return head.replace("Comments", extra + "Comments", 1)


def _setup_of(tmp_path: Path, **fields: str):
    files = make_files(**{"T0042.mme": _with_setup_fields(**fields)})
    return read_isomme(write_folder(tmp_path / "T0042", files)).metadata.setup


def test_a_header_without_setup_fields_states_no_setup(folder: Path) -> None:
    assert read_isomme(folder).metadata.setup is None  # its Title is not judged


def test_an_offset_deformable_test_is_read_and_warned_about(tmp_path: Path) -> None:
    from bayescrash.recordings.plausibility import check_setup

    setup = _setup_of(
        tmp_path,
        Type_of_the_test="FRONTAL",
        Subtype_of_the_test="ODB 40%",
        Impact_side_test_object_1="fr",
        Velocity_test_object_2="0",  # a fixed object listed as test object 2
    )
    assert setup.stated_as == "FRONTAL / ODB 40%"
    assert (setup.impact_side, setup.other_vehicle_speeds_kmh) == ("FR", ())
    (finding,) = check_setup(setup, "T0042")
    assert "a partial overlap, a deformable barrier" in finding.message


def test_a_full_width_rigid_wall_test_gets_no_finding(tmp_path: Path) -> None:
    from bayescrash.recordings.plausibility import check_setup

    setup = _setup_of(
        tmp_path, Type_of_the_test="FRONTAL", Subtype_of_the_test="FULL WIDTH RIGID BARRIER 100%"
    )
    assert setup.stated_as == "FRONTAL / FULL WIDTH RIGID BARRIER 100%"
    assert check_setup(setup, "T0042") == []


def test_a_moving_partner_and_a_side_impact_are_findings(tmp_path: Path) -> None:
    from bayescrash.recordings.plausibility import check_setup

    setup = _setup_of(
        tmp_path,
        Type_of_the_test="MPDB",
        Velocity_test_object_2="50 km/h",
        Impact_side_test_object_1="LE",
    )
    assert setup.other_vehicle_speeds_kmh == pytest.approx((50.0,), rel=1e-9)
    messages = [f.message for f in check_setup(setup, "T0042")]
    assert len(messages) == 3
    assert "another vehicle (speed 50 km/h)" in messages[0]
    assert "a moving barrier or another vehicle" in messages[1]
    assert "impact side of the tested car is LE" in messages[2]


@pytest.mark.parametrize(
    ("stated", "kinds"),
    [
        ("Driver-side small overlap 25%", ["a partial overlap"]),
        ("Side pole 32 km/h", ["a pole", "a side impact"]),
        ("Frontal 30 deg angled barrier", ["an oblique impact"]),
        ("Rear impact", ["a rear impact"]),
        ("Sled", ["a sled test"]),
        ("NCAP frontal rigid barrier, 56 km/h", []),
        ("100% overlap", []),
        ("Full overlap frontal, driver side camera", []),
    ],
)
def test_the_words_a_header_uses_for_its_test(stated: str, kinds: list[str]) -> None:
    from bayescrash.recordings.plausibility import stated_test_kinds

    assert stated_test_kinds(stated) == kinds


def test_an_unreadable_partner_speed_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(InvalidMetadataError, match="Velocity test object 2 is not a number"):
        _setup_of(tmp_path, Velocity_test_object_2="fast")


def test_the_writer_states_the_setup_in_iso_fields_too(tmp_path: Path) -> None:
    from bayescrash.recordings import ImpactSetup

    rec = read_isomme(write_folder(tmp_path / "T0042", make_files()), ["10SILLLEMI00ACXD"])
    setup = ImpactSetup(stated_as="FRONTAL / ODB 40%", impact_side="FR", offset_mm=-250.0)
    rec = dataclasses.replace(rec, metadata=dataclasses.replace(rec.metadata, setup=setup))
    out = write_isomme(rec, tmp_path / "copy")
    assert read_isomme(out).metadata.setup == setup  # the bayescrash comment: exact
    mme = next(out.glob("*.mme"))
    text = mme.read_bytes().decode("latin-1")  # the writer's encoding keeps "Citroën"
    assert "Type of the test            :FRONTAL / ODB 40%" in text
    assert "Impact side test object 1   :FR" in text
    # what another tool's copy without the bayescrash comments gives: the ISO fields
    kept = [line for line in text.splitlines(True) if "bayescrash.setup" not in line]
    mme.write_bytes("".join(kept).encode("latin-1"))
    foreign = read_isomme(out).metadata.setup
    assert (foreign.stated_as, foreign.impact_side, foreign.offset_mm) == (
        "FRONTAL / ODB 40%",
        "FR",
        None,
    )
