"""The v10146 study: a real NHTSA EV5 test as the baseline car (skips without ../shared)."""

from __future__ import annotations

import json

import pytest
import tomllib

from bayescrash.cli.study import main
from bayescrash.report.study import write_study_report
from bayescrash.study.runner import run_study
from bayescrash.study.spec import parse_study, study_path


def test_v10146_study_runs_from_its_file(v10146_path, tmp_path):
    path = study_path("v10146")
    data = tomllib.loads(path.read_text())
    assert data["recording"]["path"] == "repo:../shared/nhtsa/v10146"
    # the study machinery is the subject: a short AR(1) run on few draws
    data["recording"]["path"] = str(v10146_path)
    data["baseline"].update(noise="ar1", quick_draws=40, restraint_per_car=2)
    data["sampler"]["quick"] = {"n_starts": 1, "min_steps": 100, "chunk": 100,
                                "max_steps": 200, "max_wall_s": 3.0}  # fmt: skip
    spec = parse_study(data, "v10146", path.parent)
    result = run_study(spec, seed=2, quick=True, step=lambda s: None)
    paths = write_study_report(result, tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())
    assert summary["channels"] == {"95": "m1", "93": "m2"}
    assert summary["vehicle"]["v0_mps"] == pytest.approx(57.09 / 3.6, rel=1e-3)  # CLSSPD
    assert summary["baseline_car"]["extensions"] == ["plastic_unloading"]
    assert summary["baseline_car"]["loads"]["permanent_crush_m"]["q05"] > 0  # not elastic
    chest = summary["baseline_car"]["loads"]["chest_decel_peak_mps2"]
    assert 0 < chest["q05"] < chest["mean"] < chest["q95"]
    assert set(summary["changes"]) == {"strong_damping", "strong_stiffness", "speed_64kmh",
                                       "payload_150kg"}  # fmt: skip
    fast = summary["changes"]["speed_64kmh"]
    assert fast["extrapolation"]["speed_ratio"] > 1.1
    html = paths["html"].read_text()
    assert "chest deceleration peak" in html and "90% interval" in html
    assert "data:image/png;base64," in html


def test_a_missing_recording_override_exits_2(tmp_path, capsys):
    code = main(["v10146", "--recording", str(tmp_path / "absent"), "--quick",
                 "--out", str(tmp_path / "out")])  # fmt: skip
    assert code == 2
    assert "absent" in capsys.readouterr().err
