"""The study command line and the paper study's values."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from bayescrash.cli.study import main
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.solvers.linear import simulate_linear
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import write_recording_csv
from bayescrash.signal.grid import TimeGrid
from bayescrash.study.paper import (
    PAPER_MONTE_CARLO,
    T_SETTLED_S,
    record_average,
    sensor_figures,
    table1,
    v10146_metrics,
)
from bayescrash.study.runner import load_study_recording
from bayescrash.study.spec import load_study, study_path


@pytest.fixture(scope="module")
def synthetic_csv(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("rec")
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6))
    theta = np.array([1.9e6, 1.48e6, 9e4, 5e3])
    rec = synthetic_recording(model, theta, np.random.default_rng(5), masses=("m2",))
    csv_path, _ = write_recording_csv(rec, tmp / "pulse.csv")
    return csv_path


def test_quick_synthetic_study_exits_0_and_writes_the_report(
    tmp_path, synthetic_csv, capsys, write_quick_study
):
    study = write_quick_study(tmp_path / "quick.toml", synthetic_csv)
    out = tmp_path / "out"
    assert main(["--study", str(study), "--out", str(out), "--quick", "--seed", "3"]) == 0
    printed = capsys.readouterr().out
    assert f"report: {(out / 'report.html').resolve()}" in printed
    summary = json.loads((out / "summary.json").read_text())
    assert summary["quick"] is True and summary["seed"] == 3
    for name in ("weak_damping", "strong_damping"):
        assert summary[name]["posterior"]["olc_mps2"]["n"] > 0
        assert (out / f"posterior_{name}.nc").is_file()
    assert "QUICK RUN" in (out / "report.html").read_text()


def test_bad_study_file_exits_2_naming_the_key(tmp_path, capsys):
    study = tmp_path / "bad.toml"
    study.write_text('[designs]\ncompare = ["weak_damping", "soft"]\n')
    assert main(["--study", str(study)]) == 2
    err = capsys.readouterr().err
    assert "designs.compare" in err and "strong_stiffness" in err


def test_usage_errors_exit_2(capsys):
    assert main(["no_such_study"]) == 2
    assert "available:" in capsys.readouterr().err
    assert main([]) == 2
    assert main(["damping", "--seed", "x"]) == 2


def test_jobs_reach_every_calibration_of_a_study_and_below_one_exit_2(capsys):
    from bayescrash.cli.study import _spec, build_parser
    from bayescrash.study.calibration_adapter import _settings

    parser = build_parser()
    spec = _spec(parser.parse_args(["damping", "--jobs", "3"]), parser)
    assert spec.sampler["jobs"] == 3
    assert _settings(spec.sampler, quick=True).jobs == 3
    assert _settings(spec.sampler, quick=False).jobs == 3
    assert main(["damping", "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err


def test_help_teaches_with_examples(capsys):
    assert main(["--help"]) == 0
    text = capsys.readouterr().out
    assert "python -m bayescrash.study damping" in text and "exit status" in text


def test_missing_recording_exits_2(tmp_path, capsys):
    study = tmp_path / "s.toml"
    study.write_text('[recording]\npath = "nope.csv"\n[designs]\n'
                     'compare = ["weak_damping", "strong_damping"]\n')  # fmt: skip
    assert main(["--study", str(study), "--quick"]) == 2


# -- the paper study -------------------------------------------------------------------


def test_table1_exact():
    t1 = table1()
    assert t1["mean_crush_mm"] == 366.3
    assert t1["energy_decel_mps2"] == 333.1


def test_paper_sensor_figures_on_the_bundled_recording():
    spec = load_study(study_path("paper"))
    rec = load_study_recording(spec)
    s = sensor_figures(rec, "engine")
    # the reconstruction was built to the paper's -325 and -2574 m/s^2 (see its truth.json)
    assert s["samples_700_1399_mean_mps2"] == pytest.approx(-325.0, abs=1.0)
    assert s["raw_peak_mps2"] == pytest.approx(-2574.0, abs=0.5)
    assert s["samples_700_1399_time_s"] == pytest.approx([0.02, 0.0899])
    assert 0.05 < s["zero_velocity_time_s"] < 0.12


def test_record_average_is_the_exact_time_average():
    veh = Vehicle(424.0, 1272.0, 15.62)
    theta = np.array([[1.9e6, 1.48e6, 87e3, 4e3], [1.0e6, 7.8e5, 3.27e5, 1.6e4]])
    ours = record_average(theta, veh, 0.35)
    grid = TimeGrid(0.0, 1e-4, 3501)
    r = simulate_linear(theta, veh.m1_kg, veh.m2_kg, veh.v0_mps, grid, ("v1", "v2"))
    ref = np.column_stack([r["v1"][:, -1], r["v2"][:, -1]]) - veh.v0_mps
    np.testing.assert_allclose(ours, ref / 0.35, rtol=1e-8)
    # a settled record averages to -v0 / T for both masses: the paper's strong-damping pair
    settled = record_average(theta[1:], veh, T_SETTLED_S)[0]
    assert settled == pytest.approx(-veh.v0_mps / T_SETTLED_S, rel=1e-3)
    assert -veh.v0_mps / T_SETTLED_S == pytest.approx(
        np.mean(PAPER_MONTE_CARLO["strong_damping"]), rel=0.01
    )


def test_v10146_pulse_metrics(v10146_path):
    out = v10146_metrics(v10146_path)
    assert set(out["channels"]) == {"093", "095"}
    for m in out["channels"].values():
        assert m["peak_accel_mps2"] < -300 and 15 < m["delta_v_mps"] < 22


def test_paper_study_without_calibration_exits_0(tmp_path, capsys):
    text = study_path("paper").read_text().replace("calibrate = true", "calibrate = false")
    text = text.replace("prior_draws = 10000", "prior_draws = 300")
    text = text.replace('path = "default"', f'path = "{load_study(study_path("paper")).recording}"')
    study = tmp_path / "paper.toml"
    study.write_text(text)
    assert main(["--study", str(study), "--out", str(tmp_path / "p")]) == 0
    printed = capsys.readouterr().out
    assert "mean crush dx = 366.3 mm" in printed and "333.1 m/s^2" in printed
    summary = json.loads((tmp_path / "p" / "summary.json").read_text())
    assert summary["table1"]["mean_crush_mm"] == 366.3
    rows = {(r["design"], r["definition"]): r for r in summary["monte_carlo"]}
    settled = rows[("strong_damping", "settled")]
    assert settled["m1_mps2"] == pytest.approx(settled["paper_m1_mps2"], abs=0.1)
