"""How far a named pair's second name goes: the development sets' record and its caveat."""

import itertools
from types import SimpleNamespace

import pytest

from bayescrash.diagnosis.ranking import DEFAULT_MIN_LOG_BF, SECOND_NAME_RECORD, second_name_record
from bayescrash.diagnosis.run import second_name_caveat


def test_the_record_covers_every_pair_the_rule_can_name():
    # rows are contiguous from the bar up, and no row claims more right than named
    assert SECOND_NAME_RECORD[0][0] == DEFAULT_MIN_LOG_BF
    for (_, hi, _, _), (lo, _, _, _) in itertools.pairwise(SECOND_NAME_RECORD):
        assert hi == lo
    assert SECOND_NAME_RECORD[-1][1] == float("inf")
    assert all(0 <= k <= n for _, _, n, k in SECOND_NAME_RECORD)
    # the 41 pairs of the three development runs, 8 second names right
    assert sum(r[2] for r in SECOND_NAME_RECORD) == 41
    assert sum(r[3] for r in SECOND_NAME_RECORD) == 8


@pytest.mark.parametrize(
    ("log_bf", "row"), [(2.0, None), (2.01, 0), (16.0, 0), (16.01, 1), (90.0, 1)]
)
def test_a_log_bayes_factor_falls_in_one_row(log_bf, row):
    got = second_name_record(log_bf)
    assert got == (None if row is None else SECOND_NAME_RECORD[row])


def _ranking(mechanisms, log_bf):
    steps = [{"step": 1, "delta_log_evidence": 25.0}]
    if len(mechanisms) > 1:
        steps.append({"step": 2, "delta_log_evidence": log_bf})
    return SimpleNamespace(mechanisms=list(mechanisms), comparisons=steps)


def test_a_weak_pair_is_told_how_rarely_its_second_name_was_right():
    (text,) = second_name_caveat(_ranking(["soft_front", "quadratic_damping"], 3.21))
    lo, hi, n, k = SECOND_NAME_RECORD[0]
    assert "quadratic damping" in text and "3.2" in text
    assert f"{k} of {n}" in text and f"{lo:g}-{hi:g}" in text


def test_a_strong_pair_gets_the_upper_row():
    (text,) = second_name_caveat(_ranking(["plastic_unloading", "contact_separation"], 24.8))
    _, _, n, k = SECOND_NAME_RECORD[-1]
    assert "contact separation" in text and f"{k} of {n}" in text and "above 16" in text


def test_one_mechanism_has_no_second_name():
    assert second_name_caveat(_ranking(["plastic_unloading"], 0.0)) == []
    assert second_name_caveat(_ranking([], 0.0)) == []


def test_the_record_is_what_the_stored_development_runs_give():
    """SECOND_NAME_RECORD against the rows benchmarks/second_names.py stored (three
    decision_rule.py runs on development sets): recounted here from each car's truth,
    best pair and log Bayes factor, so a change of either shows."""
    import json

    from bayescrash.resources import repo_root

    path = repo_root() / "benchmarks" / "results" / "decision" / "second_names.json"
    if not path.exists():
        pytest.skip("benchmark results are not installed with the package")
    stored = json.loads(path.read_text())
    rows = [r for run in stored["runs"] for r in run["rows"]]
    assert len(stored["runs"]) == 3 and len(rows) == 44 + 44 + 24
    for lo, hi, n, k in SECOND_NAME_RECORD:
        sel = [r for r in rows if r["pair_log_bf"] is not None and lo < r["pair_log_bf"] <= hi]
        assert len(sel) == n
        assert sum(r["pair"][1] in r["truth"] for r in sel) == k
