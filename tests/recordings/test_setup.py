"""The test setup a header states, and the warning when the models do not describe it.

EV5 field positions: docs/conventions.md#ev5-field-positions; the rules:
docs/reliability.md#the-test-setup. The expected values are read off the EV5 text of
NHTSA test 10146 by eye, not from the reader.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import pytest

from bayescrash.cli.calibrate import main as calibrate
from bayescrash.errors import PlausibilityError, PlausibilityWarning
from bayescrash.recordings import ImpactSetup, load_recording
from bayescrash.recordings.plausibility import check_recording, check_setup, setup_record
from bayescrash.report.html import setup_warning


def _load(path: Path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return load_recording(path, channels=["93"])


def _edited_copy(v10146_path: Path, tmp_path: Path, edit) -> Path:
    """v10146's header with ``edit(lines)`` applied, and its channel 093 beside it."""
    out = tmp_path / "v10146"
    out.mkdir(parents=True)
    lines = (v10146_path / "v10146.EV5").read_text().splitlines()
    edit(lines)
    (out / "v10146.EV5").write_text("\n".join(lines) + "\n")
    shutil.copy(v10146_path / "v10146.093", out / "v10146.093")
    return out


def _set_field(lines: list[str], card: str, index: int, value: str, line: int = 0) -> None:
    start = next(i for i, text in enumerate(lines) if text.strip() == f"----- {card} -----")
    fields = lines[start + 1 + line].split("|")
    fields[index] = value
    lines[start + 1 + line] = "|".join(fields)


def test_v10146_header_states_a_head_on_rigid_wall_test(v10146_path):
    setup = _load(v10146_path).metadata.setup
    assert setup == ImpactSetup(
        configuration="VTB",
        test_type="NCA",
        impact_angle_deg=0.0,
        offset_mm=0.0,
        barrier_rigidity="R",
        barrier_shape="LCB",
        barrier_description="ADVANCED RESEARCH LOAD CELL BARRIER",
        pdof_deg=0.0,
        other_vehicle_speeds_kmh=(),
    )
    assert check_setup(setup, "v10146") == []
    record = setup_record(_load(v10146_path).metadata)
    assert record["configuration"] == "VTB" and record["findings"] == []
    assert setup_warning(record) is None


@pytest.mark.parametrize(
    ("card", "index", "value", "words"),
    [
        ("TEST", 8, "VTV", "VTV (vehicle into vehicle)"),
        ("TEST", 15, "285", "impact angle 285 deg"),
        ("TEST", 16, "550", "offset 550 mm"),
        ("BARRIER", 0, "D", "deformable"),
        ("BARRIER", 1, "POL", "pole"),
        ("VEHICLE", 43, "90", "PDOF 90 deg"),
    ],
)
def test_an_edited_header_field_is_read_and_warned_about(
    v10146_path, tmp_path, card, index, value, words
):
    path = _edited_copy(v10146_path, tmp_path, lambda lines: _set_field(lines, card, index, value))
    rec = _load(path)
    found = check_setup(rec.metadata.setup, "rec")
    assert len(found) == 1 and words in found[0].message, found
    with pytest.warns(PlausibilityWarning, match=words.split(" (")[0]):
        check_recording(rec)
    with pytest.raises(PlausibilityError, match=r"\[setup; --strict\]"):
        check_recording(rec, strict=True)
    assert words in setup_warning(setup_record(rec.metadata))


def test_a_second_vehicle_card_is_another_car(v10146_path, tmp_path):
    def add_vehicle(lines: list[str]) -> None:
        at = next(i for i, text in enumerate(lines) if text.strip() == "----- VEHICLE -----")
        second = lines[at + 1].split("|")
        second[0], second[41] = "2", "48.3"
        lines.insert(at + 2, "|".join(second))

    rec = _load(_edited_copy(v10146_path, tmp_path, add_vehicle))
    assert rec.metadata.setup.other_vehicle_speeds_kmh == (48.3,)
    assert rec.metadata.test_mass_kg == 1719.0  # still vehicle 1's
    (found,) = check_setup(rec.metadata.setup, "rec")
    assert "another vehicle (speed 48.3 km/h)" in found.message


def test_strict_calibration_refuses_an_offset_test_before_any_work(v10146_path, tmp_path, capsys):
    path = _edited_copy(v10146_path, tmp_path, lambda lines: _set_field(lines, "TEST", 16, "-600"))
    out = tmp_path / "out"
    assert calibrate([str(path), "--channel", "93", "--strict", "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "offset -600 mm" in err and "Traceback" not in err


@pytest.mark.parametrize(
    ("setup", "n_findings"),
    [
        (ImpactSetup(), 0),  # a header that states nothing is not judged
        (ImpactSetup(configuration="UNK", barrier_rigidity="R"), 0),
        (ImpactSetup(impact_angle_deg=355.0, pdof_deg=5.0), 0),  # 5 deg: still head on
        (ImpactSetup(impact_angle_deg=354.0), 1),
        (ImpactSetup(pdof_deg=-6.0), 1),
        (ImpactSetup(impact_angle_deg=360.0, offset_mm=-100.0), 0),
        (ImpactSetup(offset_mm=101.0), 1),
        (ImpactSetup(configuration="ITV", barrier_rigidity="D", impact_angle_deg=270.0), 3),
    ],
)
def test_the_rules_at_their_bounds(setup, n_findings):
    assert len(check_setup(setup, "rec")) == n_findings
    assert check_setup(None, "rec") == []


def test_a_csv_sidecar_may_state_the_setup_and_round_trips_it(v10146_path, tmp_path):
    from bayescrash.errors import InvalidMetadataError
    from bayescrash.recordings import write_recording_csv

    rec = _load(v10146_path)
    csv, side = write_recording_csv(rec, tmp_path / "r.csv")
    assert load_recording(csv).metadata.setup == rec.metadata.setup
    text = side.read_text()
    # what a user would write by hand: a vehicle-into-vehicle test at 15 degrees
    side.write_text(
        text.replace('"configuration": "VTB"', '"configuration": "vtv"').replace(
            '"impact_angle_deg": 0.0', '"impact_angle_deg": 15'
        )
    )
    setup = load_recording(csv).metadata.setup
    assert (setup.configuration, setup.impact_angle_deg) == ("VTV", 15.0)
    assert len(check_setup(setup, "r")) == 2
    side.write_text(text.replace('"offset_mm"', '"ofset_mm"'))
    with pytest.raises(InvalidMetadataError, match=r"unknown key.*ofset_mm"):
        load_recording(csv)
    side.write_text(text.replace('"offset_mm": 0.0', '"offset_mm": "wide"'))
    with pytest.raises(InvalidMetadataError, match=r"setup\.offset_mm must be a number"):
        load_recording(csv)


def test_an_all_zero_crush_profile_is_read_as_not_measured(v10146_path, tmp_path):
    from bayescrash.errors import DataQualityWarning

    def zero_dpd(lines: list[str]) -> None:
        for index in range(47, 53):  # DPD1..DPD6, 0-based positions
            _set_field(lines, "VEHICLE", index, "0")

    path = _edited_copy(v10146_path, tmp_path, zero_dpd)
    with pytest.warns(DataQualityWarning, match=r"DPD1\.\.DPD6 are all 0 mm, read as not measured"):
        rec = load_recording(path, channels=["93"])
    assert rec.metadata.static_crush_mm.size == 0
    # one zero among measured points is a measurement (an unbent corner) and is kept
    path = _edited_copy(
        v10146_path, tmp_path / "one", lambda lines: _set_field(lines, "VEHICLE", 47, "0")
    )
    assert list(_load(path).metadata.static_crush_mm) == [0, 466, 511, 518, 489, 370]


def test_the_fleet_table_shows_the_configuration_and_the_findings(v10146_path, tmp_path):
    """EV5's code for v10146; an ISO-MME copy whose header calls it an ODB test."""
    import dataclasses

    from bayescrash.fleet.tasks import _recording_columns
    from bayescrash.recordings.isomme import read_isomme
    from bayescrash.recordings.isomme_writer import write_isomme

    rec = _load(v10146_path)
    row = _recording_columns(rec, None)
    assert (row["test_configuration"], row["setup_findings"]) == ("VTB", "")
    odb = dataclasses.replace(
        rec, metadata=dataclasses.replace(rec.metadata, setup=ImpactSetup(stated_as="ODB 40%"))
    )
    row = _recording_columns(read_isomme(write_isomme(odb, tmp_path / "iso")), None)
    assert row["test_configuration"] == "ODB 40%"
    assert "a partial overlap, a deformable barrier" in row["setup_findings"]


def test_a_sidecar_may_state_the_header_words_and_the_impact_side(v10146_path, tmp_path):
    from bayescrash.recordings import write_recording_csv

    csv, side = write_recording_csv(_load(v10146_path), tmp_path / "r.csv")
    text = side.read_text()
    assert '"stated_as": ""' in text and '"impact_side": null' in text
    side.write_text(
        text.replace('"stated_as": ""', '"stated_as": "Side MDB"').replace(
            '"impact_side": null', '"impact_side": "ri"'
        )
    )
    setup = load_recording(csv).metadata.setup
    assert (setup.stated_as, setup.impact_side) == ("Side MDB", "RI")
    assert len(check_setup(setup, "r")) == 2  # the words; the side
