"""The selection logic of rank_mechanisms on fits whose evidence is set by hand."""

from types import SimpleNamespace

import numpy as np
import pytest

from bayescrash.diagnosis import ranking
from bayescrash.diagnosis.fitting import SCORING_SETTINGS, CandidateFit
from bayescrash.diagnosis.modes import LaplaceEvidence
from bayescrash.diagnosis.ranking import DecisionRule, rank_mechanisms
from bayescrash.inference.sampler import SamplerSettings

#: Caps the tests pass for the baseline when it is the reported model.
LONG = SamplerSettings(min_steps=800, chunk=400, max_steps=2400)


def _own_name(name):
    """Each made-up candidate is a mechanism of its own."""
    return name


class _Lik:
    """Stands in for a CrashLikelihood: one channel whose terms sum to ``loglik``."""

    def __init__(self, loglik):
        self.loglik = loglik

    def pointwise(self, theta):
        return {"acc_m2": np.full((1, 4), self.loglik / 4)}


def _fit(extensions, log_z, loglik):
    space = SimpleNamespace(from_unconstrained=lambda u: (u, 0.0), n_dim=4 + len(extensions))
    ev = LaplaceEvidence(log_z, loglik - 1.0, 0.0, 0)
    return CandidateFit(tuple(extensions), _Lik(loglik), space, np.zeros(1), loglik - 1.0,
                        loglik, evidence=ev)  # fmt: skip


def _make_fit(table):
    """``make_fit`` over a table ``extensions -> log evidence`` (loglik = log_z + 2)."""

    def make_fit(extensions, parent=None):
        log_z = table[tuple(extensions)]
        return _fit(extensions, log_z, log_z + 2.0)

    return make_fit


@pytest.fixture
def sampled(monkeypatch):
    """Record which fits are sampled, and with which caps, instead of running MCMC."""
    calls = []

    def fake(fit, rng, settings=None):
        calls.append((fit.label, settings))
        return fit

    monkeypatch.setattr(ranking, "sample_and_score", fake)
    # made-up fits have no density to find valleys in: two fits of a model are one
    # mode, the higher kept (merge_fits itself: tests/diagnosis/test_modes.py)
    monkeypatch.setattr(
        ranking, "merge_fits", lambda a, b: a if a.log_post_map >= b.log_post_map else b
    )
    return calls


def test_largest_bayes_factor_wins_and_a_second_must_clear_the_bar_too(sampled):
    table = {(): 0.0, ("a",): 10.0, ("b",): 4.0, ("c",): -3.0,
             ("a", "b"): 11.0, ("a", "c"): 20.0, ("b", "c"): 5.0}  # fmt: skip
    r = rank_mechanisms(_make_fit(table), ["a", "b", "c"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), baseline_settings=LONG,
                        mechanism_of=_own_name)  # fmt: skip
    assert r.verdict == "a" and r.mechanisms == ["a", "c"]
    assert [c["delta_log_evidence"] for c in r.comparisons] == [10.0, 10.0]
    assert [c["against"] for c in r.comparisons] == ["linear", "a"]
    assert [c["model"] for c in r.comparisons] == ["a", "a+c"]
    assert r.comparisons[0]["delta_loglik_by_evidence"] == {"acc_m2": pytest.approx(10.0)}
    # an accepted model is sampled by the caller; the baseline, now only the "before"
    # reference, gets the short caps
    assert sampled == [("linear", SCORING_SETTINGS)]
    rows = r.candidate_table()
    assert [row["extension"] for row in rows] == ["a", "b", "c"]


def test_every_pair_is_listed_against_the_best_single_best_first(sampled):
    table = {(): 0.0, ("a",): 10.0, ("b",): 4.0, ("c",): -3.0,
             ("a", "b"): 11.0, ("a", "c"): 20.0, ("b", "c"): 5.0}  # fmt: skip
    r = rank_mechanisms(_make_fit(table), ["a", "b", "c"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), mechanism_of=_own_name)  # fmt: skip
    assert [row["extensions"] for row in r.pairs] == [["a", "c"], ["a", "b"], ["b", "c"]]
    # over the best single (a, log evidence 10), not over the linear model
    assert [row["delta_log_evidence"] for row in r.pairs] == [10.0, 1.0, -5.0]
    assert r.pairs[0]["delta_log_evidence"] == r.comparisons[1]["delta_log_evidence"]
    assert r.pairs[1]["mechanisms"] == ["a", "b"]


def test_no_pairs_are_listed_without_a_first_step_verdict_or_with_the_pair_step_off(sampled):
    table = {(): 0.0, ("a",): 10.0, ("b",): 4.0, ("a", "b"): 12.0}
    off = rank_mechanisms(_make_fit(table), ["a", "b"], np.random.default_rng(0),
                          DecisionRule(min_log_bf=3.0), pairs=False,
                          mechanism_of=_own_name)  # fmt: skip
    weak = {(): 0.0, ("a",): 1.0, ("b",): 0.5, ("a", "b"): 12.0}
    none = rank_mechanisms(_make_fit(weak), ["a", "b"], np.random.default_rng(0),
                           DecisionRule(min_log_bf=3.0), mechanism_of=_own_name)  # fmt: skip
    assert off.pairs == [] and none.pairs == [] and none.verdict == "none"


def test_a_second_mechanism_under_the_bar_is_refused(sampled):
    table = {(): 0.0, ("a",): 10.0, ("b",): 4.0, ("a", "b"): 12.9}
    r = rank_mechanisms(_make_fit(table), ["a", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), mechanism_of=_own_name)  # fmt: skip
    assert r.mechanisms == ["a"] and r.final.label == "a"
    assert r.comparisons[1]["accepted"] is False


def test_under_the_bar_the_verdict_is_none_and_the_leader_is_scored(sampled):
    table = {(): 0.0, ("a",): 2.9, ("b",): 1.0}
    r = rank_mechanisms(_make_fit(table), ["a", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), n_scored=1,
                        baseline_settings=LONG,
                        mechanism_of=_own_name)  # fmt: skip
    assert r.verdict == "none" and r.final is r.baseline and r.mechanisms == []
    assert r.comparisons[0]["candidate"] == "a" and r.comparisons[0]["accepted"] is False
    # the baseline is the reported model: the long caps; the leader is scored briefly
    assert [label for label, _ in sampled] == ["linear", "a"]
    assert sampled[0][1] is LONG and sampled[1][1] in (None, SCORING_SETTINGS)


def test_rule_at_its_bar():
    rule = DecisionRule(min_log_bf=3.0)
    assert not rule.accepts(3.0) and rule.accepts(3.01)
    assert rule.posterior_probability() == pytest.approx(1 / (1 + np.exp(-3.0)))


def test_a_baseline_stuck_at_a_local_mode_is_refitted_before_the_decision(sampled):
    """A child that clears the bar only because the baseline's mode search stopped short:
    the baseline refitted from the child's mode is better, and the Bayes factor shrinks."""
    calls = []

    def make_fit(extensions, parent=None):
        calls.append((tuple(extensions), None if parent is None else parent.label))
        if extensions == ():
            # the baseline's own search finds log Z 0; started from a's mode, log Z 8
            log_z = 8.0 if parent is not None and parent.label == "a" else 0.0
        else:
            log_z = {("a",): 10.0, ("b",): 4.0}[tuple(extensions)]
        return _fit(extensions, log_z, log_z + 2.0)

    r = rank_mechanisms(make_fit, ["a", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), baseline_settings=LONG,
                        mechanism_of=_own_name)  # fmt: skip
    assert ((), "a") in calls  # refitted from the leader's mode
    assert r.baseline.log_evidence == 8.0
    assert any("refitted from a" in note for note in r.baseline.notes)
    # against the better baseline a gains 2.0 < 3.0: no mechanism is named
    assert r.verdict == "none" and r.comparisons[0]["delta_log_evidence"] == pytest.approx(2.0)
    # the children were refitted from the new baseline (and kept their better modes)
    assert calls.count((("a",), "linear")) == 2 and r.screened["a"].log_evidence == 10.0


def test_a_refit_that_does_not_raise_the_posterior_leaves_the_baseline(sampled):
    calls = []

    def make_fit(extensions, parent=None):
        calls.append((tuple(extensions), None if parent is None else parent.label))
        log_z = {(): 0.0, ("a",): 10.0, ("b",): 4.0, ("a", "b"): 11.0}[tuple(extensions)]
        # a refit gains 0.4 of log posterior: under PARENT_REFIT_MIN_GAIN
        gain = 0.4 if parent is not None and parent.label != "linear" else 0.0
        fit = _fit(extensions, log_z, log_z + 2.0)
        fit.log_post_map += gain
        return fit

    r = rank_mechanisms(make_fit, ["a", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=3.0), mechanism_of=_own_name)  # fmt: skip
    assert r.verdict == "a" and r.baseline.log_evidence == 0.0
    assert calls.count(((), "a")) == 1  # one refit tried, not adopted
    assert not r.baseline.notes


def test_no_pair_holds_two_forms_of_one_mechanism(sampled):
    # "a2" is another form of mechanism "a": the pairs are a+b and a2+b only
    table = {(): 0.0, ("a",): 10.0, ("a2",): 9.0, ("b",): 1.0, ("a", "b"): 12.5,
             ("a2", "b"): 11.0}  # fmt: skip
    tried = []
    make = _make_fit(table)

    def make_fit(extensions, parent=None):
        tried.append(tuple(extensions))
        return make(extensions, parent)

    r = rank_mechanisms(make_fit, ["a", "a2", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=2.0), baseline_settings=LONG,
                        mechanism_of=lambda n: n.rstrip("2"))  # fmt: skip
    assert r.verdict == "a" and r.mechanisms == ["a", "b"]
    assert ("a", "a2") not in tried and ("a2", "a") not in tried
    assert ("a", "b") in tried and ("a2", "b") in tried


def test_a_pair_that_only_works_together_beats_a_stand_in_single(sampled):
    """b and c explain little alone (c less than the linear model) but much together:
    forward selection from the winner a would never reach b+c."""
    table = {(): 0.0, ("a",): 5.0, ("b",): 1.0, ("c",): -6.0,
             ("a", "b"): 6.0, ("a", "c"): 5.5, ("b", "c"): 12.0}  # fmt: skip
    parents = {}
    make = _make_fit(table)

    def make_fit(extensions, parent=None):
        parents.setdefault(tuple(extensions), None if parent is None else parent.label)
        return make(extensions, parent)

    r = rank_mechanisms(make_fit, ["a", "b", "c"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=2.0), baseline_settings=LONG,
                        mechanism_of=_own_name)  # fmt: skip
    # the stronger single of the pair first: it is the verdict
    assert r.mechanisms == ["b", "c"] and r.verdict == "b" and r.final.label == "b+c"
    assert parents[("b", "c")] == "b"  # warm-started from its stronger member
    # the pair is weighed against the best single, not against its own member
    step = r.comparisons[1]
    assert (step["model"], step["against"], step["accepted"]) == ("b+c", "a", True)
    assert step["delta_log_evidence"] == pytest.approx(7.0)


def test_a_pair_must_clear_the_bar_over_the_best_single_not_its_own_member(sampled):
    # b+c gains 8 over b but only 1.5 over a: refused
    table = {(): 0.0, ("a",): 10.5, ("b",): 4.0, ("c",): 3.0,
             ("a", "b"): 11.0, ("a", "c"): 9.0, ("b", "c"): 12.0}  # fmt: skip
    r = rank_mechanisms(_make_fit(table), ["a", "b", "c"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=2.0), mechanism_of=_own_name)  # fmt: skip
    assert r.mechanisms == ["a"] and r.verdict == "a"
    assert r.comparisons[1]["model"] == "b+c" and r.comparisons[1]["accepted"] is False


def test_without_the_second_step_no_pair_is_fitted(sampled):
    table = {(): 0.0, ("a",): 5.0, ("b",): 1.0, ("a", "b"): 20.0}
    tried = []
    make = _make_fit(table)

    def make_fit(extensions, parent=None):
        tried.append(tuple(extensions))
        return make(extensions, parent)

    r = rank_mechanisms(make_fit, ["a", "b"], np.random.default_rng(0),
                        DecisionRule(min_log_bf=2.0), pairs=False,
                        mechanism_of=_own_name)  # fmt: skip
    assert r.mechanisms == ["a"] and len(r.comparisons) == 1
    assert all(len(t) < 2 for t in tried)


def _reduces(name):
    """Made-up forms: ``s`` (a soft front) contains ``c`` (a contact separation)."""
    return "c" if name == "s" else None


def _rank_reduced(table, candidates):
    """The selection over made-up candidates, each its own mechanism, ``s`` containing ``c``."""
    return rank_mechanisms(_make_fit(table), candidates, np.random.default_rng(0),
                           DecisionRule(min_log_bf=2.0), mechanism_of=_own_name,
                           reduced_form=_reduces)  # fmt: skip


def test_a_form_not_decisively_better_than_the_candidate_it_contains_gives_way(sampled):
    # s leads c by 1.3 alone (tc_009); s+q is the best pair, c+q does not clear the bar
    table = {(): 0.0, ("s",): 57.2, ("c",): 55.9, ("q",): 4.1,
             ("s", "c"): 57.4, ("s", "q"): 62.6, ("c", "q"): 57.2}  # fmt: skip
    r = _rank_reduced(table, ["s", "c", "q"])
    assert r.mechanisms == ["c"] and r.verdict == "c" and r.final.label == "c"
    step = r.comparisons[-1]
    assert (step["replaces"], step["replaced_model"], step["accepted"]) == ("s", "s+q", True)
    assert step["delta_log_evidence"] == pytest.approx(55.9 - 57.2)
    # its pair twin clears the bar over the best single: it is named with it (tc_004)
    table[("c", "q")] = 60.0
    r = _rank_reduced(table, ["s", "c", "q"])
    assert r.mechanisms == ["c", "q"] and r.final.label == "c+q"
    assert r.comparisons[-1]["delta_log_evidence"] == pytest.approx(60.0 - 57.2)


def test_a_form_decisively_better_than_the_candidate_it_contains_stays(sampled):
    table = {(): 0.0, ("s",): 44.1, ("c",): 40.2, ("q",): 1.0,
             ("s", "c"): 44.5, ("s", "q"): 44.0, ("c", "q"): 41.0}  # fmt: skip
    r = _rank_reduced(table, ["s", "c", "q"])
    assert r.mechanisms == ["s"] and not any("replaces" in c for c in r.comparisons)


def test_the_registry_says_which_form_contains_which():
    from bayescrash.model.physics import reduced_form

    assert reduced_form("soft_front") == "contact_separation"
    assert reduced_form("plastic_unloading") is None
    assert reduced_form("not_registered") is None


def test_a_form_named_second_stays_when_its_twin_pair_fails_and_so_does_a_weak_limit(sampled):
    # p wins; p+s clears the bar; s and c are close alone, but p+c does not clear it
    table = {(): 0.0, ("p",): 20.0, ("s",): 3.0, ("c",): 2.5,
             ("p", "s"): 25.0, ("p", "c"): 21.0, ("s", "c"): 4.0}  # fmt: skip
    r = _rank_reduced(table, ["p", "s", "c"])
    assert r.mechanisms == ["p", "s"] and not any("replaces" in c for c in r.comparisons)
    # the twin clears it: p + c
    table[("p", "c")] = 24.0
    r = _rank_reduced(table, ["p", "s", "c"])
    assert r.mechanisms == ["p", "c"]
    # a contained candidate that does not clear the bar alone replaces nothing
    table[("c",)] = 1.5
    r = _rank_reduced(table, ["p", "s", "c"])
    assert r.mechanisms == ["p", "s"]
