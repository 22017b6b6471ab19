"""Baseline + changes and sweeps: paired differences on common draws (issue 12).

The calibration is replaced by a fixed posterior (the machinery is the subject here,
not the sampler); every expected value is computed independently of the code under
test (direct propagation of the chosen draws, hand-made variance components).
"""

from __future__ import annotations

import numpy as np
import pytest

import bayescrash.study.baseline as baseline_module
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.paper import PARAMETER_NAMES
from bayescrash.propagation.occupant import RestraintPriors
from bayescrash.propagation.propagate import propagate
from bayescrash.signal.grid import TimeGrid
from bayescrash.study.calibration_adapter import PosteriorOutcome
from bayescrash.study.changes import (
    DesignChange,
    Variant,
    common_draws,
    paired,
    propagate_variant,
    stream,
    variance_split,
)
from bayescrash.study.spec import parse_study

GRID = TimeGrid(0.0, 2e-4, 751)  # 0..150 ms, coarse enough to be fast
SEED = 11


@pytest.fixture(scope="module")
def posterior():
    """A fixed 'posterior': 60 distinct draws around a typical pulse."""
    rng = np.random.default_rng(4)
    base = np.array([1.9e6, 1.48e6, 9e4, 5e3])
    return base * np.exp(0.08 * rng.standard_normal((60, 4)))


@pytest.fixture(scope="module")
def model(paper_vehicle):
    return CrashModel(paper_vehicle)


def _run(common, variant, model):
    return propagate_variant(common, variant, PARAMETER_NAMES, model, GRID, "m2", 75.0,
                             (0.07, 0.14), SEED)  # fmt: skip


def test_a_change_of_one_gives_exactly_zero_paired_difference(posterior, model):
    common = common_draws(posterior, 25, 3, RestraintPriors(), SEED)
    base = _run(common, Variant("baseline"), model)
    same = _run(common, Variant("same", (DesignChange("c1", "scale", 1.0),)), model)
    for metric, values in base.items():
        np.testing.assert_array_equal(same[metric], values, err_msg=metric)
        p = paired(same[metric], values, metric)
        assert (p["mean"], p["sd"], p["q05"], p["q95"]) == (0.0, 0.0, 0.0, 0.0), metric
        assert p["p_improvement"] == 0.0 and p["p_worse"] == 0.0


def test_common_draws_are_the_chosen_posterior_rows_and_restraints(posterior, model):
    common = common_draws(posterior, 20, 2, RestraintPriors(), SEED)
    idx = stream(SEED, "cars").choice(posterior.shape[0], size=20, replace=False)
    np.testing.assert_array_equal(common.indices, idx)
    np.testing.assert_array_equal(common.theta, posterior[idx])
    got = _run(common, Variant("baseline"), model)
    # independent: each (car, restraint) pair propagated on its own
    for i in (0, 7, 19):
        for j in (0, 1):
            one = propagate(posterior[idx[i]][None], model.vehicle, GRID.dt_s, GRID.n_samples,
                            "m2", common.restraint[i, j][None], 75.0, (0.07, 0.14))  # fmt: skip
            for m in ("olc_mps2", "chest_decel_peak_mps2", "dynamic_crush_m"):
                assert got[m][i, j] == pytest.approx(one[m][0], rel=1e-12), m


def test_a_change_moves_only_its_target_and_adding_a_design_changes_no_other(posterior, model):
    common = common_draws(posterior, 15, 2, RestraintPriors(), SEED)
    stiff = Variant("stiff", (DesignChange("k1", "scale", 2.0, 0.1),))
    both = Variant("both", (DesignChange("k1", "scale", 2.0, 0.1), DesignChange("c2", "set", 8e3)))
    from bayescrash.study.changes import apply_variant

    a = apply_variant(common.theta, PARAMETER_NAMES, stiff, SEED)
    b = apply_variant(common.theta, PARAMETER_NAMES, both, SEED)
    np.testing.assert_array_equal(a[:, 1:], common.theta[:, 1:])  # k2, c1, c2 untouched
    np.testing.assert_array_equal(a[:, 0], b[:, 0])  # the k1 change's own stream is shared
    assert np.all(b[:, 3] == 8e3)
    ratio = a[:, 0] / common.theta[:, 0] / 2.0
    assert 0.0 < np.std(np.log(ratio)) < 0.2  # its own +/- 10 % uncertainty, per car draw


@pytest.fixture
def fake_calibration(monkeypatch, posterior):
    """The baseline calibration replaced by the fixed posterior."""
    calls = []

    def fake(*args, **kwargs):
        calls.append(args)
        return PosteriorOutcome("default", posterior, None, True, 1.0, 1000.0, 0.0, "test")

    monkeypatch.setattr(baseline_module, "calibrate_design", fake)
    return calls


def _spec(extra: dict, tmp_path):
    data = {"baseline": {"quick_draws": 16, "restraint_per_car": 3},
            "propagation": {"horizon_s": 0.15}, **extra}  # fmt: skip
    return parse_study(data, "t", tmp_path)


def test_sweep_middle_point_equals_the_single_change(
    fake_calibration, make_pulse, tmp_path, posterior
):
    rec = make_pulse(1)
    sweep = _spec({"study": {"kind": "sweep"}, "sweep": {"factors": [
        {"targets": ["c1"], "from": 1.0, "to": 4.0, "points": 3, "rel_sd": 0.1}]}},
        tmp_path)  # fmt: skip
    single = _spec({"changes": {"c1x2": {"c1": {"scale": 2.0, "rel_sd": 0.1}},
                                "first": {"k2": {"scale": 0.5}}}}, tmp_path)  # fmt: skip
    assert sweep.sweep.factors[0].values == (1.0, 2.0, 4.0)
    run = baseline_module.run_changes
    rs = run(sweep, sweep.sweep.variants(), rec, GRID, SEED, True, lambda s: None)
    rc = run(single, single.changes, rec, GRID, SEED, True, lambda s: None)
    np.testing.assert_array_equal(rs.common.indices, rc.common.indices)
    mid, one = rs.variants[1], rc.variant("c1x2")
    for m in one.metrics:
        np.testing.assert_array_equal(mid.metrics[m], one.metrics[m], err_msg=m)
    assert mid.paired == one.paired
    # the first point (c1 x 1 +/- 10 %) differs from the car only by the change's uncertainty
    assert rs.variants[0].paired["olc_mps2"]["sd"] > 0
    assert len(fake_calibration) == 2  # one calibration per study, not per design


def test_variance_split_recovers_known_components():
    rng = np.random.default_rng(0)
    car = 2.0 * rng.standard_normal((4000, 1))
    restraint = 1.0 * rng.standard_normal((4000, 4))
    s = variance_split(100.0 + car + restraint)
    assert s["var_car"] == pytest.approx(4.0, rel=0.06)
    assert s["var_restraint"] == pytest.approx(1.0, rel=0.03)
    assert s["car_share"] == pytest.approx(0.8, abs=0.02)
    assert s["car_share"] + s["restraint_share"] == pytest.approx(1.0)


def test_olc_spread_is_all_car_and_chest_spread_has_a_restraint_part(posterior, model):
    common = common_draws(posterior, 30, 3, RestraintPriors(), SEED)
    got = _run(common, Variant("baseline"), model)
    olc = variance_split(got["olc_mps2"])
    assert olc["var_restraint"] < 1e-12 * olc["var_car"]  # rounding only
    assert olc["car_share"] == pytest.approx(1.0, abs=1e-12)
    chest = variance_split(got["chest_decel_peak_mps2"])
    assert chest["var_restraint"] > 0 and 0 < chest["restraint_share"] < 1


def test_paired_improvement_sense():
    base = np.array([[-400.0, -410.0], [-420.0, -430.0]])
    softer = base + np.array([[10.0, 10.0], [10.0, -5.0]])  # 3 of 4 decelerate less
    p = paired(softer, base, "peak_accel_m2_mps2")
    assert p["p_improvement"] == 0.75 and p["p_worse"] == 0.25 and p["mean"] == 6.25
    q = paired(-softer, -base, "olc_mps2")  # loads: lower is better
    assert q["p_improvement"] == 0.75


def test_a_study_with_both_sections_keeps_the_literal_keys(
    fake_calibration, tmp_path, make_pulse, write_quick_study, capsys
):
    import json

    from bayescrash.cli.study import main
    from bayescrash.recordings.csvio import write_recording_csv

    csv_path, _ = write_recording_csv(make_pulse(3), tmp_path / "pulse.csv")
    study = write_quick_study(tmp_path / "both.toml", csv_path)
    study.write_text(
        study.read_text()
        + """
[baseline]
noise = "ar1"
quick_draws = 30
restraint_per_car = 2
[changes.stiffer]
k1 = { scale = 1.5 }
[changes.same]
c2 = { scale = 1.0 }
"""
    )
    out = tmp_path / "out"
    assert main(["--study", str(study), "--out", str(out), "--quick", "--seed", "1"]) == 0
    summary = json.loads((out / "summary.json").read_text())
    for design in ("weak_damping", "strong_damping"):  # the conventions' keys, unchanged
        for stage in ("prior", "posterior"):
            for m in ("peak_accel_m1_mps2", "peak_accel_m2_mps2", "mean_accel_m1_mps2",
                      "mean_accel_m2_mps2", "olc_mps2"):  # fmt: skip
                assert set(summary[design][stage][m]) >= {"mean", "sd", "q05", "q95"}
    same = summary["changes"]["same"]["paired"]
    assert all(p["mean"] == 0 and p["q05"] == 0 and p["q95"] == 0 for p in same.values())
    stiffer = summary["changes"]["stiffer"]["paired"]["peak_accel_m2_mps2"]
    assert stiffer["p_worse"] > 0.9  # stiffer springs, harder pulse: an independent physics fact
    assert len(summary["baseline_car"]["car_indices"]) == 30
    html = (out / "report.html").read_text()
    assert "Baseline + changes" in html and "literal comparison" in html
    assert (out / "tables" / "paired.csv").is_file() and (out / "fig_paired.png").is_file()
    assert "P(improvement)" in capsys.readouterr().out


def test_an_extension_parameter_change_gives_permanent_crush(posterior, paper_vehicle):
    model = CrashModel(paper_vehicle, ["plastic_unloading"])
    elastic = np.column_stack([posterior, np.ones(posterior.shape[0])])  # unload_ratio 1
    common = common_draws(elastic, 8, 1, RestraintPriors(), SEED)
    names = model.parameter_names

    def run(v):
        return propagate_variant(common, v, names, model, GRID, "m2", 75.0, (0.07, 0.14), SEED)

    base = run(Variant("baseline"))
    plastic = run(Variant("plastic", (DesignChange("unload_ratio", "set", 5.0),)))
    assert np.all(base["permanent_crush_m"] == 0.0)
    # the unloading line from the maximum front crush x1_max reaches zero at x1_max (1 - 1/5)
    np.testing.assert_allclose(
        plastic["permanent_crush_m"], 0.8 * plastic["front_crush_m"], rtol=0.02
    )
    p = paired(plastic["permanent_crush_m"], base["permanent_crush_m"], "permanent_crush_m")
    assert p["p_worse"] == 1.0 and p["mean"] > 0.1


def test_a_two_factor_sweep_writes_its_report(fake_calibration, make_pulse, tmp_path):
    import json

    from bayescrash.recordings.csvio import write_recording_csv
    from bayescrash.report.study import write_study_report
    from bayescrash.study.runner import run_study

    csv_path, _ = write_recording_csv(make_pulse(5), tmp_path / "pulse.csv")
    factors = [{"targets": ["c1"], "from": 0.5, "to": 2.0, "points": 3},
               {"targets": ["k1", "k2"], "from": 0.8, "to": 1.25, "points": 2}]  # fmt: skip
    spec = _spec({"study": {"kind": "sweep"}, "recording": {"path": str(csv_path)},
                  "sweep": {"factors": factors}}, tmp_path)  # fmt: skip
    result = run_study(spec, seed=SEED, quick=True, step=lambda s: None)
    paths = write_study_report(result, tmp_path / "out")
    summary = json.loads(paths["summary"].read_text())
    assert summary["designs"] == [] and summary["sweep"]["shape"] == [3, 2]
    points = summary["sweep"]["points"]
    assert [p["factor_values"] for p in points[:2]] == [[0.5, 0.8], [0.5, 1.25]]
    # softer springs (0.8) give a lower OLC than stiffer ones (1.25) at the same c1, draw by draw
    assert points[0]["paired"]["olc_mps2"]["mean"] < points[1]["paired"]["olc_mps2"]["mean"]
    html = paths["html"].read_text()
    assert html.count("data:image/png;base64,") >= 2 and "Sweep on the calibrated car" in html
    assert (tmp_path / "out" / "tables" / "sweep.csv").is_file()
