"""The concealed study's report: its opening answer is computed from the scores."""

from __future__ import annotations

from bayescrash.report.concealed import answer, write_concealed_report


def _scores() -> dict:
    rows = [
        {"name": "c0", "truth": "plastic_unloading", "verdict": "plastic_unloading",
         "correct": True, "best_candidate": "plastic_unloading", "best_log_bf": 41.0,
         "best_delta_elpd": 30.0, "best_delta_elpd_se": 5.0},
        {"name": "c1", "truth": "time_offset", "verdict": "none", "correct": False},
        {"name": "c2", "truth": "none", "verdict": "sensor_filter", "correct": False},
        {"name": "c3", "truth": "none", "verdict": "none", "correct": True},
    ]  # fmt: skip
    labels = ("none", "plastic_unloading", "time_offset", "sensor_filter")
    confusion = {t: dict.fromkeys(labels, 0) for t in labels}
    for r in rows:
        confusion[r["truth"]][r["verdict"]] += 1
    return {
        "n_recordings": 4, "top1_accuracy": 0.5, "false_alarms": 1, "n_no_mechanism": 2,
        "parameter_coverage": 1.0, "n_parameters_scored": 1, "confusion": confusion,
        "rows": rows,
    }  # fmt: skip


def test_answer_counts_from_the_scores():
    text = answer(_scores())
    assert text.startswith("Asked:")
    assert "2 of 4 verdicts are right" in text and "top-1 accuracy 50%" in text
    assert "1 of 2 recordings with a concealed mechanism are named right" in text
    assert "0 get another mechanism's name" in text
    assert "1 of 2 recordings without one raise a false alarm" in text


def test_report_written(tmp_path):
    paths = write_concealed_report(_scores(), tmp_path)
    md = paths["markdown"].read_text()
    assert "| plastic_unloading | 0 | 1 | 0 | 0 |" in md
    assert "<table>" in paths["html"].read_text()
