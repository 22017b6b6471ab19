"""The diagnosis: JSON schema, CLI errors, recovery on concealed cases, the real test."""

import json
from pathlib import Path

import numpy as np
import pytest

from bayescrash.cli.diagnose import main
from bayescrash.diagnosis.fitting import SCORING_SETTINGS
from bayescrash.diagnosis.run import (
    ONSET_DELAY_S,
    ONSET_TIE_NATS,
    diagnose_recording,
    measurement_caveats,
    onset_equivalence_caveat,
    reduced_form_note,
)
from bayescrash.errors import InvalidParameterError
from bayescrash.inference.convergence import RULE
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.jsonutil import to_jsonable
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import write_recording_csv
from bayescrash.signal.iso18571 import grade

DATA = Path(__file__).resolve().parents[2] / "data" / "concealed"
BASE = np.array([1.9e6, 1.5e6, 8.7e4, 4.0e3])


@pytest.fixture(scope="module")
def separation_diagnosis():
    """A clear contact-separation case, two candidates only and no final re-sampling of
    the chosen model's posterior (keeps the test quick; the verdict does not use it)."""
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["contact_separation"])
    rec = synthetic_recording(
        model, BASE, np.random.default_rng(5), masses=("m2",), noise_fraction=0.03, n_samples=2000
    )
    return diagnose_recording(
        rec, seed=1, candidates=("contact_separation", "time_offset"), posterior=SCORING_SETTINGS
    )


def test_json_schema(separation_diagnosis):
    d = to_jsonable(separation_diagnosis.to_json())
    json.dumps(d)  # serialisable
    for key in (
        "verdict",
        "mechanisms",
        "mismatch_windows",
        "baseline",
        "extended",
        "candidates",
        "predicted",
        "evidence",
        "explanation",
    ):
        assert key in d
    # a synthetic recording without a crush profile: acceleration and velocity (gp)
    assert d["evidence"] == ["acceleration", "velocity"]
    assert d["front_decel_bound"]["bound_mps2"] == pytest.approx(150 * 9.80665)
    # the fitted channel leaves its noise after first contact (t = 0 here), within 10 ms
    assert set(d["departure_s"]) == {"m2"} and 0.0 < d["departure_s"]["m2"] < 0.01
    assert set(d["baseline"]) >= {"rmse_mps2", "elpd_loo"}
    assert set(d["extended"]) >= {"rmse_mps2", "elpd_loo", "parameters"}
    # what happened to each fit (floored Laplace directions, refitted modes), as text
    base, final = separation_diagnosis.ranking.baseline, separation_diagnosis.ranking.final
    assert d["baseline"]["notes"] == base.notes and d["extended"]["notes"] == final.notes
    assert all(isinstance(n, str) for n in d["baseline"]["notes"] + d["extended"]["notes"])
    assert set(d["predicted"]) >= {
        "permanent_crush_m",
        "barrier_force_peak_N",
        "barrier_force_peak_time_s",
        "barrier_impulse_Ns",
    }
    for w in d["mismatch_windows"]:
        assert w["start_s"] <= w["end_s"] and isinstance(w["phase"], str)
    for side in ("baseline", "extended"):
        assert set(d[side]["rating"]) == {"acc_m2"}
        for rating in d[side]["rating"].values():
            for key in ("corridor", "phase", "magnitude", "slope", "overall"):
                assert 0.0 <= rating[key] <= 1.0
            assert rating["grade"] == grade(rating["overall"])
    for c in d["candidates"]:
        assert "mechanism" in c and "delta_loglik_map" in c and "delta_log_evidence" in c
    # each candidate form reports as its catalogue mechanism (physics.mechanism_of)
    assert {c["extension"]: c["mechanism"] for c in d["candidates"]} == {
        "contact_separation": "contact_separation", "time_offset": "time_offset"
    }  # fmt: skip
    assert d["extensions"] == ["contact_separation"] == d["mechanisms"]
    assert d["decision_rule"]["criterion"] == "laplace_log_bayes_factor"
    first = d["selection_steps"][0]
    assert first["accepted"] == (first["delta_log_evidence"] > d["decision_rule"]["min_log_bf"])
    # how each posterior was sampled; a mechanism was named, so the baseline is only the
    # "before" reference and got the short scoring caps
    for side in ("baseline", "extended"):
        s = d[side]["sampling"]
        assert s["stopped_by"] in ("converged", "max_steps")
        assert s["n_steps"] <= SCORING_SETTINGS.max_steps
        assert (s["stopped_by"] == "max_steps") == (s["n_steps"] == SCORING_SETTINGS.max_steps)
        # the flag is the package's rule applied to the reported statistics
        rule = (s["rhat_max"] < RULE.rhat_max and s["ess_bulk_min"] > RULE.ess_min
                and s["n_steps"] >= RULE.tau_multiple * max(s["tau"].values()))  # fmt: skip
        assert s["converged"] == rule and (s["reasons"] == []) == rule
        names = d[side]["all_parameters"] if side == "extended" else d[side]["parameters"]
        # every model parameter, and the noise parameters beside them
        assert set(names) < set(s["rhat"]) and {"disc_sd_m2", "disc_time_m2"} <= set(s["rhat"])
    assert d["converged"] == d["extended"]["sampling"]["converged"]
    assert d["rhat_max"] == d["extended"]["sampling"]["rhat_max"]


def test_clear_case_is_named_and_fit_improves(separation_diagnosis):
    d = separation_diagnosis.to_json()
    assert d["verdict"] == "contact_separation"
    assert d["mechanisms"][0] == "contact_separation"
    assert d["extended"]["rmse_mps2"] < 0.5 * d["baseline"]["rmse_mps2"]
    assert d["extended"]["elpd_loo"] > d["baseline"]["elpd_loo"]
    assert len(d["mismatch_windows"]) >= 1
    assert d["predicted"]["barrier_force_peak_N"] > 0
    assert "contact separation" in d["explanation"]
    assert "Caution" not in d["explanation"]  # no mechanism of the recording named
    # in the field's own terms too: the ISO/TS 18571 overall score rises
    before, after = d["baseline"]["rating"]["acc_m2"], d["extended"]["rating"]["acc_m2"]
    assert after["overall"] > before["overall"]
    assert d["extended"]["same_as_baseline"] is False


def test_the_elastic_front_is_predicted_to_keep_the_crush_it_leaves_the_barrier_with(
    separation_diagnosis,
):
    """Known truth: where the generating model's front leaves the barrier (its law is
    elastic, so the set of its law is zero; the recording cannot show the spring-back
    after separation that a real crushed front does not make)."""
    from bayescrash.propagation.propagate import separation_crush
    from bayescrash.signal.grid import TimeGrid

    pred = separation_diagnosis.to_json()["predicted"]
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["contact_separation"])
    resp = model.simulate(BASE[None, :], TimeGrid(0.0, 1e-4, 3000), ("x1", "barrier_force"))
    truth = separation_crush(resp["x1"], resp["barrier_force"])[0]
    assert truth > 0.3 * resp["x1"].max()
    s = pred["spreads"]["permanent_crush_m"]
    assert s["q05"] <= truth <= s["q95"], (truth, s)
    assert s["q95"] - s["q05"] < 0.2 * truth  # measured 0.155 (short chains, 3 % noise)
    assert pred["permanent_crush_m"] == s["mean"]
    assert pred["spreads"]["law_set_m"]["q95"] == 0.0


def test_predictions_at_the_sensor_cover_the_generating_model(separation_diagnosis):
    """Known truth: the pulse of the model that made the recording, at its m2 sensor."""
    from bayescrash.signal import cfc_filter
    from bayescrash.signal.grid import TimeGrid

    d = to_jsonable(separation_diagnosis.to_json())
    block = d["predicted"]["at_sensor"]["acc_m2"]
    assert block["mass"] == "m2"
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["contact_separation"])
    grid = TimeGrid(0.0, 1e-4, 3000)
    resp = model.simulate(BASE[None, :], grid, ("a2", "v2", "x2"))
    truth = {
        "dynamic_crush_m": resp["x2"].max(),
        "rebound_velocity_mps": max(0.0, -resp["v2"].min()),
        "peak_decel_mps2": -cfc_filter(resp["a2"], 1e-4, "CFC60").min(),
    }
    for key, value in truth.items():
        s = block[key]
        assert s["q05"] <= value <= s["q95"], (key, value, s)
        # and informative: 3 % noise pins these within a few per cent
        assert s["q95"] - s["q05"] < 0.1 * value, (key, s)
    # the occupant on that pulse, through the default restraint priors: the spread is
    # the restraint's, so its quantiles are those of the generating pulse's loads
    from bayescrash.propagation.occupant import RestraintPriors, chest_metrics

    restraint = RestraintPriors().sample(np.random.default_rng(7), 4000)
    pulse = np.repeat(cfc_filter(resp["a2"], 1e-4, "CFC60"), restraint.shape[0], axis=0)
    ref = chest_metrics(pulse, 1e-4, restraint)["chest_decel_peak_mps2"]
    occ = block["occupant"]
    assert set(occ["restraint"]) == {"stiffness_npm", "slack_m", "damping_ratio", "mass_kg"}
    chest = occ["chest_decel_peak_mps2"]
    assert chest["n"] >= 100
    for q in ("q05", "q50", "q95"):  # 200 draws: q05 and q95 to 1.5% (1 sd), q50 to 0.7%
        assert chest[q] == pytest.approx(np.quantile(ref, float(q[1:]) / 100), rel=0.04), q
    assert occ["chest_clip3ms_mps2"]["q50"] < chest["q50"]


def test_report_lists_the_fit_notes(separation_diagnosis, tmp_path):
    from bayescrash.report.diagnosis import write_report

    summary = to_jsonable(separation_diagnosis.to_json())
    summary["baseline"]["notes"] = ["mode refitted from contact_separation's: -10.0 -> -4.0"]
    write_report(separation_diagnosis, summary, tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "Fit note, linear (paper): mode refitted from contact_separation's" in md


def test_json_and_report_list_the_pairs_weighed(separation_diagnosis, tmp_path):
    from bayescrash.report.diagnosis import write_report

    summary = to_jsonable(separation_diagnosis.to_json())
    # two candidates of two mechanisms: one pair, the second step's comparison
    (row,) = summary["pairs"]
    assert row["extensions"] == ["contact_separation", "time_offset"]
    step = summary["selection_steps"][1]
    assert step["model"] == "contact_separation+time_offset"
    assert row["delta_log_evidence"] == pytest.approx(step["delta_log_evidence"])
    write_report(separation_diagnosis, summary, tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "the 1 best of 1 pairs fitted" in md
    assert "| contact_separation + time_offset |" in md


def test_json_and_report_list_the_final_models_modes(separation_diagnosis, tmp_path):
    from bayescrash.diagnosis.modes import LaplaceEvidence, PosteriorMode
    from bayescrash.report.diagnosis import write_report

    summary = to_jsonable(separation_diagnosis.to_json())
    (only,) = summary["extended"]["modes"]  # one mode: weight 1, the fit's own evidence
    final = separation_diagnosis.ranking.final
    assert only["weight"] == 1.0 and only["log_evidence"] == final.log_evidence
    assert only["parameters"]["k1"] == pytest.approx(final.theta_map[0])
    # a second mode 1 nat lighter: weights 1 : e^-1, the evidence their sum
    top = final.modes[0]
    other = PosteriorMode(top.u + 0.5, LaplaceEvidence(top.log_z - 1.0, top.log_post - 2.0, 0.0, 0))
    final.modes = (top, other)
    try:
        summary = to_jsonable(separation_diagnosis.to_json())
    finally:
        final.modes = (top,)
    weights = [m["weight"] for m in summary["extended"]["modes"]]
    assert weights == pytest.approx([1 / (1 + np.exp(-1)), np.exp(-1) / (1 + np.exp(-1))])
    write_report(separation_diagnosis, summary, tmp_path)
    md = (tmp_path / "report.md").read_text()
    assert "Posterior modes of" in md and "0.731" in md


def test_report_says_how_each_posterior_was_sampled(separation_diagnosis, tmp_path):
    from bayescrash.report.diagnosis import write_report

    summary = to_jsonable(separation_diagnosis.to_json())
    write_report(separation_diagnosis, summary, tmp_path)
    md = (tmp_path / "report.md").read_text()
    table = md.split("How each posterior was sampled", 1)[1]
    rows = [line for line in table.splitlines() if line.startswith("| linear (paper) |")]
    base = summary["baseline"]["sampling"]
    assert rows and rows[0].split(" | ")[1:3] == [str(base["n_steps"]), base["stopped_by"]]
    assert ("did NOT CONVERGE" in md) == (not summary["converged"])
    assert "Channel acc_m2 (m2): the model plus the discrepancy" in md
    # the damper's contact step is named when it is half the peak or more (here c1 v0
    # = 1.36 MN at contact, the data's linear pulse)
    spreads = summary["predicted"]["spreads"]
    step = spreads["barrier_force_at_contact_N"]["mean"]
    assert step == pytest.approx(BASE[2] * 15.6, rel=0.25)
    named = step >= 0.5 * spreads["barrier_force_peak_N"]["mean"]
    assert named and "the Kelvin damper's c1 v0 step" in md
    # the bundled model-form corrections (fitted on the development set) widen the
    # barrier force's and the permanent crush's intervals of a compartment-channel fit,
    # the crush's by the stratum of the final model (no bottoming out named here)
    widened = summary["predicted"]["model_form"]
    assert set(widened) == {"barrier_force_peak_N", "barrier_force_peak_time_s",
                            "permanent_crush_m"}  # fmt: skip
    for name, w in widened.items():
        assert w["q05"] <= spreads[name]["q05"] and w["q95"] >= spreads[name]["q95"]
        assert w["n"] >= 20 and w["correction"] >= 0
    assert "bottoming_out" not in separation_diagnosis.mechanisms
    assert widened["permanent_crush_m"]["key"] == "compartment/no_bottoming_out"
    assert widened["barrier_force_peak_N"]["key"] == "compartment"
    assert "with the model-form allowance" in md and "compartment/no_bottoming_out" in md
    # and the compartment sensor's metrics, in their own block
    block = summary["predicted"]["at_sensor"]["acc_m2"]
    assert {"peak_decel_mps2", "crush_at_rebound_end_m", "olc_mps2"} <= set(block["model_form"])
    for name, w in block["model_form"].items():
        assert w["q05"] <= block[name]["q05"] and w["q95"] >= block[name]["q95"]
        assert w["n"] >= 20 and w["correction"] >= 0
    # the permanent crush's allowance is centimetres (the front springs back after the
    # rebound), the peak's a fraction of a per cent (the recording is read at 1 ms)
    crush = block["model_form"]["crush_at_rebound_end_m"]
    assert 0.02 < crush["correction"] < 0.3 and crush["scale"] == "linear"
    assert 0 < block["model_form"]["peak_decel_mps2"]["correction"] < 0.01
    assert "q95 with allowance" in md
    assert "Occupant on the predicted compartment pulse" in md


def test_cli_bad_input(tmp_path, capsys):
    assert main([str(tmp_path / "missing.csv")]) == 2
    assert "not found" in capsys.readouterr().err
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,accel_mps2\n0,1\n")
    assert main([str(bad)]) == 2  # no sidecar
    assert main([str(bad), "--jobs", "0"]) == 2
    assert "--jobs must be at least 1" in capsys.readouterr().err
    assert main(["--help"]) == 0
    assert "examples" in capsys.readouterr().out


def test_cli_writes_json(tmp_path, capsys):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6))
    rec = synthetic_recording(
        model, BASE, np.random.default_rng(2), masses=("m2",), noise_fraction=0.03, n_samples=1500
    )
    csv, _ = write_recording_csv(rec, tmp_path / "clean.csv")
    assert main([str(csv), "--out", str(tmp_path / "out"), "--no-report"]) == 0
    d = json.loads((tmp_path / "out" / "diagnosis.json").read_text())
    assert d["verdict"] == "none" and d["mechanisms"] == []
    # the linear model is the reported one: sampled with the long caps, and the
    # command says so when its sampler did not converge
    assert d["extended"]["same_as_baseline"] is True
    assert d["extended"]["sampling"] == d["baseline"]["sampling"]
    assert d["baseline"]["sampling"]["n_steps"] > SCORING_SETTINGS.max_steps
    assert ("NOT CONVERGED" in capsys.readouterr().out) == (not d["converged"])


def test_cli_final_steps_caps_the_reported_run(tmp_path, capsys):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6))
    rec = synthetic_recording(
        model, BASE, np.random.default_rng(2), masses=("m2",), noise_fraction=0.03, n_samples=1500
    )
    csv, _ = write_recording_csv(rec, tmp_path / "clean.csv")
    assert main([str(csv), "--final-steps", "100", "--no-report"]) == 2
    assert "--final-steps must be at least 800" in capsys.readouterr().err
    out = tmp_path / "out"
    assert main([str(csv), "--out", str(out), "--no-report", "--final-steps", "900"]) == 0
    d = json.loads((out / "diagnosis.json").read_text())
    assert d["verdict"] == "none"
    # the reported (here the linear) model's run: past the scoring caps, within the new cap
    assert SCORING_SETTINGS.max_steps < d["baseline"]["sampling"]["n_steps"] <= 900


#: Mechanisms the current rule names on fewer than 2 of their 3 concealed cases
#: (docs/concealed_results.md, Bayes-factor section: 1/3 each); open in issue 11.
_KNOWN_MISSES = {"quadratic_damping"}


@pytest.mark.slow
@pytest.mark.parametrize(
    "name",
    [
        pytest.param(n, marks=pytest.mark.xfail(reason="1/3 named (issue 11)", strict=True))
        if n in _KNOWN_MISSES
        else n
        for n in sorted(
            {json.loads(p.read_text())["mechanism"] for p in DATA.glob("*.truth.json")} - {"none"}
        )
    ],
)
def test_each_mechanism_recovered_on_a_concealed_case(name):
    """Every case of the mechanism is diagnosed; at least 2 of its 3 are named right.

    The target of issue 11 (85% on the whole set) asks at least this of every
    mechanism. Under the Bayes-factor rule (docs/concealed_results.md) plastic
    unloading and contact separation are named on 3/3, time offset, progressive
    stiffness and sensor filter on 2/3, quadratic damping on 1/3 (strict xfail: the
    test says so when it is fixed). Bottoming out was 1/3 until 2026-12-21 and is 2/3
    since 2026-12-22 (concealed_010, a close call, now named right).
    """
    cases = [
        p
        for p in sorted(DATA.glob("*.truth.json"))
        if json.loads(p.read_text())["mechanism"] == name
    ]
    assert len(cases) == 3
    verdicts = []
    for truth in cases:
        csv = truth.with_name(truth.name.replace(".truth.json", ".csv"))
        verdicts.append(
            diagnose_recording(csv, seed=0, pairs=False, posterior=SCORING_SETTINGS).verdict
        )
    assert verdicts.count(name) >= 2, verdicts


@pytest.mark.slow
def test_real_nhtsa_test(v10146_path):
    """v10146 (docs/diagnosis.md): plastic unloading, decided by the static crush.

    Physical expectations, not the code's own output: the measured DPD mean permanent
    crush is 456 mm (issue 11 asks 25%), and an elastic model predicts none of it.
    """
    d = diagnose_recording(v10146_path, channels=["95:m1", "93:m2"], seed=0)
    out = d.to_json()
    assert out["mechanisms"][0] == "plastic_unloading"
    first = out["selection_steps"][0]
    assert first["delta_log_evidence"] > out["decision_rule"]["min_log_bf"]
    by = first["delta_loglik_by_evidence"]
    assert max(by, key=by.get) == "static_crush"
    assert 0.75 * 0.456 < out["predicted"]["permanent_crush_m"] < 1.25 * 0.456


@pytest.mark.slow
def test_plastic_unloading_rates_higher_than_linear():
    """A synthetic plastic-unloading pulse: the diagnosed model's ISO 18571 score beats the
    linear one's (measured: 0.972 against 0.967, both "excellent": the unloading tail is
    small beside the loading pulse, so the gain is small but consistent in every sub-score).
    """
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["plastic_unloading"])
    rec = synthetic_recording(
        model, np.r_[BASE, 6.0], np.random.default_rng(5), masses=("m2",),
        noise_fraction=0.03, n_samples=2500,
    )  # fmt: skip
    d = diagnose_recording(rec, seed=1, candidates=("plastic_unloading",), pairs=False)
    out = d.to_json()
    assert out["verdict"] == "plastic_unloading"
    before, after = out["baseline"]["rating"]["acc_m2"], out["extended"]["rating"]["acc_m2"]
    assert after["overall"] > before["overall"]
    for key in ("corridor", "phase", "magnitude", "slope"):
        assert after[key] >= before[key]


def test_caveats_for_a_late_onset():
    """A late contact or a lag within a front's own onset delay is flagged; an early one is not."""
    late = measurement_caveats(["time_offset"], {"t_offset_s": 0.003})
    assert len(late) == 1 and "3.0 ms after the recording's zero" in late[0]
    assert measurement_caveats(["time_offset"], {"t_offset_s": -0.003}) == []
    assert measurement_caveats(["time_offset"], {"t_offset_s": ONSET_DELAY_S + 1e-4}) == []
    lag = measurement_caveats(["plastic_unloading", "sensor_filter"], {"filter_tau_s": 0.0025})
    assert len(lag) == 1 and "2.5 ms sensor lag" in lag[0]
    both = {"t_offset_s": 0.002, "filter_tau_s": 0.001}
    assert len(measurement_caveats(["sensor_filter", "time_offset"], both)) == 2
    assert measurement_caveats(["plastic_unloading"], both) == []


def test_a_contact_after_the_visible_onset_is_called_impossible():
    """A fitted contact later than the recording's departure from its noise is no clock fault."""
    after = measurement_caveats(["time_offset"], {"t_offset_s": 0.0077}, departure_s=0.0032)
    assert len(after) == 1 and "left its pre-contact noise by 3.2 ms" in after[0]
    assert "cannot decelerate before it touches" in after[0]
    # before the departure: the onset caution of a late contact, as without one
    before = measurement_caveats(["time_offset"], {"t_offset_s": 0.003}, departure_s=0.0045)
    assert before == measurement_caveats(["time_offset"], {"t_offset_s": 0.003})
    assert "pre-contact noise" not in before[0]
    assert measurement_caveats(["plastic_unloading"], {"t_offset_s": 0.0077}, 0.0032) == []


@pytest.mark.slow
def test_a_truthsim_rate_effect_is_named_quadratic_damping(tmp_path):
    """The independent truth simulator's Cowper-Symonds rate effect (its concealed set,
    seed 1, first case; not a set the bar was fixed on) is named ``quadratic_damping``
    through its rate-hardening form; the ``v|v|`` damper does not fit it, and before the
    form existed a time offset was named on such cars."""
    from truthsim.sets import generate

    generate("concealed", 1, tmp_path, limit=1, verbose=False)
    truth = json.loads((tmp_path / "tc_000.truth.json").read_text())
    assert truth["mechanisms"] == ["quadratic_damping"]
    d = diagnose_recording(
        tmp_path / "tc_000.csv", seed=0, posterior=SCORING_SETTINGS,
        candidates=("time_offset", "quadratic_damping", "rate_hardening"),
    ).to_json()  # fmt: skip
    assert d["verdict"] == "quadratic_damping" and d["extensions"][0] == "rate_hardening"
    bf = {c["extension"]: c["delta_log_evidence"] for c in d["candidates"]}
    assert bf["rate_hardening"] > bf["time_offset"] + 2.0 and bf["quadratic_damping"] < 2.0


def test_fits_in_worker_processes_equal_the_fits_in_this_one():
    """ModeFitter.many with 2 processes gives the serial modes and evidences, bit for bit
    (each fit is deterministic; the workers are forks of this process)."""
    from bayescrash.diagnosis.run import recording_fitter

    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["contact_separation"])
    rec = synthetic_recording(
        model, BASE, np.random.default_rng(5), masses=("m2",), noise_fraction=0.03, n_samples=2000
    )
    _, serial, _ = recording_fitter(rec, None, None, None, np.random.default_rng(0), jobs=1)
    _, parallel, _ = recording_fitter(rec, None, None, None, np.random.default_rng(0), jobs=2)
    base = serial((), None)
    requests = [((name,), base) for name in ("contact_separation", "time_offset")]
    one, two = serial.many(requests), parallel.many(requests)
    for a, b in zip(one, two, strict=True):
        assert a.extensions == b.extensions and b.likelihood is not a.likelihood
        np.testing.assert_array_equal(a.u_map, b.u_map)
        assert (a.log_post_map, a.loglik_map, a.log_evidence) == (
            b.log_post_map,
            b.loglik_map,
            b.log_evidence,
        )
        assert a.notes == b.notes
    # the parent's own process refits them alike: the likelihood it rebuilt is the same
    assert float(two[0].likelihood.loglike(two[0].theta_map[None, :])[0]) == one[0].loglik_map
    assert one[0].log_evidence - base.log_evidence > 2.0  # the generating mechanism clears


@pytest.mark.parametrize("jobs", [0, -2])
def test_mode_fitter_refuses_fewer_than_one_process(jobs):
    """Like SamplerSettings and SplitDensity, the fitter refuses a number of processes
    below one instead of quietly fitting in this one."""
    from bayescrash.diagnosis.run import recording_fitter

    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), [])
    rec = synthetic_recording(model, BASE, np.random.default_rng(5), masses=("m2",))
    with pytest.raises(InvalidParameterError, match="jobs must be at least 1"):
        recording_fitter(rec, None, None, None, np.random.default_rng(0), jobs=jobs)


def test_a_soft_front_and_a_late_clock_in_a_tie_are_both_reported():
    """Within ONSET_TIE_NATS the other onset explanation is named; beyond it, not."""
    tie = {"time_offset": 39.4, "soft_front": 39.7, "plastic_unloading": 3.0}
    note = onset_equivalence_caveat(["soft_front"], tie)
    assert len(note) == 1 and "time offset explains the accelerations as well" in note[0]
    assert "+39.4 against +39.7" in note[0]
    other = onset_equivalence_caveat(["time_offset"], tie)
    assert len(other) == 1 and "progressive stiffness (as soft front)" in other[0]
    apart = {"time_offset": 30.0, "soft_front": 30.0 + ONSET_TIE_NATS + 0.1}
    assert onset_equivalence_caveat(["soft_front"], apart) == []
    assert onset_equivalence_caveat(["plastic_unloading"], tie) == []  # neither named
    assert onset_equivalence_caveat(["soft_front", "time_offset"], tie) == []  # both named
    assert onset_equivalence_caveat(["soft_front"], {"soft_front": 5.0}) == []  # one tried


def test_a_contact_separation_named_in_a_soft_fronts_place_is_explained():
    """truthsim tc_009 (a contact separation): 55.9 alone against the soft front's 57.2."""
    first = {"soft_front": 57.2, "contact_separation": 55.9, "rate_hardening": 4.1}
    steps = [{"step": 1, "candidate": "soft_front"},
             {"step": 2, "candidate": "rate_hardening"},
             {"step": 3, "candidate": "contact_separation", "replaces": "soft_front"}]  # fmt: skip
    (note,) = reduced_form_note(steps, first)
    assert "contact separation is named in place of progressive stiffness (as soft front)" in note
    assert "+55.9 against +57.2" in note
    assert reduced_form_note(steps[:2], first) == []  # nothing replaced
