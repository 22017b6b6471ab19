"""Scoring of concealed-set diagnoses against both truth-file formats.

The truth files here are written by hand (no generator involved): one in the
``data/concealed`` format (``"mechanism"``) and three in the truthsim format of
``data/truth`` (``"mechanisms"``, a list that may hold two names).
"""

import json

import pytest

from bayescrash.diagnosis.concealed import confusion_markdown, score, true_mechanisms


def _summary(verdict, mechanisms, candidates=()):
    return {
        "verdict": verdict,
        "mechanisms": list(mechanisms),
        "candidates": [
            {"mechanism": c, "delta_log_evidence": 6.0, "delta_elpd": 5.0, "delta_elpd_se": 1.0}
            for c in candidates
        ],
        "extended": {"parameters": {"unload_ratio": {"q05": 2.0, "q95": 9.0}}},
        "wall_s": 1.0,
    }


@pytest.fixture
def set_dir(tmp_path):
    truths = {
        "old_pu": {"mechanism": "plastic_unloading", "mechanism_parameters": {"unload_ratio": 5}},
        "ts_none": {"mechanisms": []},
        "ts_cs": {"mechanisms": ["contact_separation"]},
        "ts_pair": {"mechanisms": ["plastic_unloading", "contact_separation"]},
        "ts_pair2": {"mechanisms": ["bottoming_out", "time_offset"]},
    }
    for name, truth in truths.items():
        (tmp_path / f"{name}.truth.json").write_text(json.dumps(truth))
    return tmp_path


def test_true_mechanisms_reads_both_formats():
    assert true_mechanisms({"mechanism": "none"}) == []
    assert true_mechanisms({"mechanism": "time_offset"}) == ["time_offset"]
    assert true_mechanisms({"mechanisms": ["a", "b"]}) == ["a", "b"]
    assert true_mechanisms({"mechanisms": []}) == []


def test_score_separates_single_and_two_mechanism_cases(set_dir):
    results = [
        {"name": "old_pu", "summary": _summary("plastic_unloading", ["plastic_unloading"])},
        {"name": "ts_none", "summary": _summary("bottoming_out", ["bottoming_out"])},
        {"name": "ts_cs", "summary": _summary("none", [])},
        {
            "name": "ts_pair",
            "summary": _summary("plastic_unloading", ["plastic_unloading", "contact_separation"]),
        },
        {"name": "ts_pair2", "summary": _summary("time_offset", ["time_offset"])},
    ]
    s = score(results, set_dir)
    assert s["n_recordings"] == 3  # the pairs are not in the confusion matrix
    assert s["top1_accuracy"] == pytest.approx(1 / 3)
    assert s["n_single_mechanism"] == 2
    assert s["top1_single_mechanism"] == pytest.approx(1 / 2)
    assert s["false_alarms"] == 1 and s["n_no_mechanism"] == 1
    assert s["confusion"]["none"]["bottoming_out"] == 1
    assert s["confusion"]["contact_separation"]["none"] == 1
    assert s["n_multi_mechanism"] == 2
    assert s["both_found"] == 1 and s["any_found"] == 2
    assert s["parameter_coverage"] == 1.0 and s["n_parameters_scored"] == 1
    text = confusion_markdown(s)
    assert "both found in 1/2, at least one in 2/2" in text
    assert "parameter coverage 100% (1 parameters)" in text


def test_a_set_without_parameter_truths_says_so(set_dir):
    """The truthsim sets name no candidate parameters: no 'nan%' in the table."""
    results = [{"name": "ts_cs", "summary": _summary("contact_separation", ["contact_separation"])}]
    s = score(results, set_dir)
    assert s["n_parameters_scored"] == 0
    text = confusion_markdown(s)
    assert "parameter coverage not scored" in text and "nan" not in text
    from bayescrash.report.concealed import answer

    assert "parameter coverage is not scored" in answer(s)


def test_report_answer_mentions_the_two_mechanism_cases(set_dir):
    from bayescrash.report.concealed import answer

    results = [
        {"name": "ts_cs", "summary": _summary("contact_separation", ["contact_separation"])},
        {"name": "ts_pair", "summary": _summary("plastic_unloading", ["plastic_unloading"])},
    ]
    text = answer(score(results, set_dir))
    assert "Of 1 recordings with two concealed mechanisms, both are named in 0" in text
    assert "at least one in 1." in text


def test_a_failed_diagnosis_is_a_listed_miss(set_dir, monkeypatch):
    """A recording whose diagnosis raises is scored as wrong, named under ``errors``,
    and the runner goes on to the next recording."""
    import bayescrash.diagnosis.concealed as concealed
    import bayescrash.diagnosis.run as run

    def broken(path, **kwargs):
        raise RuntimeError("no finite start")

    monkeypatch.setattr(run, "diagnose_recording", broken)
    failed = concealed._diagnose_one(
        (str(set_dir / "ts_cs.csv"), 0, False, False, "primary", False)
    )
    assert failed["summary"]["verdict"] == "error"
    ok = {"name": "old_pu", "summary": _summary("plastic_unloading", ["plastic_unloading"])}
    s = score([ok, failed], set_dir)
    assert s["n_recordings"] == 2 and s["top1_accuracy"] == 0.5
    assert s["errors"] == [
        {"name": "ts_cs", "truth": "contact_separation", "error": "RuntimeError: no finite start"}
    ]
    assert sum(sum(row.values()) for row in s["confusion"].values()) == 1


def _write_csv(folder, name, sensor_mass):
    """A two-channel CSV recording with a hand-written sidecar (no generator)."""
    rows = ["time_s,accel_g:body,accel_g:engine,accel_g:spare"]
    rows += [f"{-0.01 + 0.001 * i:.4f},0.0,0.0,0.0" for i in range(40)]
    (folder / f"{name}.csv").write_text("\n".join(rows) + "\n")
    side = {"test_mass_kg": 1500.0, "impact_speed_kmh": 56.0, "sensor_mass": sensor_mass}
    (folder / f"{name}.json").write_text(json.dumps(side))
    return folder / f"{name}.csv"


def test_mapped_channels_lists_the_accelerometers_the_sidecar_assigns(tmp_path):
    from bayescrash.diagnosis.concealed import mapped_channels

    table = _write_csv(tmp_path, "pair", {"body": "m2", "engine": "m1"})
    assert mapped_channels(table) == ["body:m2", "engine:m1"]  # the spare has no mass
    single = _write_csv(tmp_path, "single", "m2")
    assert mapped_channels(single) is None  # one mass for all: the primary channel


def test_run_concealed_rejects_an_unknown_channel_selection(set_dir, tmp_path):
    from bayescrash.diagnosis.concealed import run_concealed
    from bayescrash.errors import BayescrashInputError

    _write_csv(set_dir, "ts_cs", {"body": "m2"})
    with pytest.raises(BayescrashInputError, match="channels must be one of"):
        run_concealed(set_dir, tmp_path / "out", 0, 1, None, channels="both")


def test_the_contact_bound_reaches_every_diagnosis(set_dir, tmp_path, monkeypatch):
    """``run_concealed(contact_bound=True)`` diagnoses each recording with the bound,
    and the study's mode says so; without it, each without."""
    import bayescrash.diagnosis.run as run
    from bayescrash.diagnosis.concealed import run_concealed

    seen = []

    def record(path, **kwargs):
        seen.append(kwargs["contact_bound"])
        raise RuntimeError("not diagnosed in this test")

    monkeypatch.setattr(run, "diagnose_recording", record)
    _write_csv(set_dir, "ts_cs", {"body": "m2"})
    _write_csv(set_dir, "ts_none", "m2")
    bounded = run_concealed(set_dir, tmp_path / "a", 0, 1, None, contact_bound=True)
    n = len(seen)
    assert n == 2 and all(seen) and bounded["mode"].endswith(", first contact bounded")
    free = run_concealed(set_dir, tmp_path / "b", 0, 1, None)
    assert len(seen) == 2 * n and not any(seen[n:])
    assert "bounded" not in free["mode"]
