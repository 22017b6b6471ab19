"""Second-step rules replayed from stored evidences (benchmarks/selection_replay.py;
docs/diagnosis.md#the-decision-rule), on hand-made diagnoses whose answers are known."""

import json

import pytest

from tests.conftest import benchmark_module


@pytest.fixture(scope="module")
def bench():
    with benchmark_module("selection_replay") as module:
        yield module


def summary(winner, log_bf, pairs, mechanisms, first=None):
    """A diagnosis summary with a first step won by ``winner`` and a pair table."""
    rows = [{"extensions": list(e), "mechanisms": list(m), "delta_log_evidence": d}
            for e, m, d in pairs]  # fmt: skip
    first = first or {winner: log_bf}
    return {"selection_steps": [{"candidate": winner, "accepted": log_bf > 2.0}],
            "candidates": [{"extension": e, "delta_log_evidence": v} for e, v in first.items()],
            "pairs": sorted(rows, key=lambda r: -r["delta_log_evidence"]),
            "mechanisms": mechanisms}  # fmt: skip


# contact separation led alone; soft front + rate hardening tops contact separation
# + rate hardening by 0.1 (truthsim tc_004 on 2026-12-25, rounded)
TIE = summary(
    "contact_separation", 72.5,
    [(("soft_front", "rate_hardening"), ("progressive_stiffness", "quadratic_damping"), 8.9),
     (("contact_separation", "rate_hardening"), ("contact_separation", "quadratic_damping"), 8.8)],
    ["progressive_stiffness", "quadratic_damping"],
    {"contact_separation": 72.5, "soft_front": 68.8, "rate_hardening": 1.0},
)  # fmt: skip


def test_a_tie_keeps_the_winner_and_a_clear_win_does_not(bench):
    assert bench.second_step(TIE, "pairs") == ["progressive_stiffness", "quadratic_damping"]
    assert bench.second_step(TIE, "tie") == ["contact_separation", "quadratic_damping"]
    clear = json.loads(json.dumps(TIE))
    clear["pairs"][1]["delta_log_evidence"] = 6.8  # 2.1 below: beyond the bar
    assert bench.second_step(clear, "tie") == ["progressive_stiffness", "quadratic_damping"]


def test_a_kept_pair_under_the_bar_over_the_single_names_the_winner_alone(bench):
    low = json.loads(json.dumps(TIE))
    low["pairs"][0]["delta_log_evidence"] = 3.0
    low["pairs"][1]["delta_log_evidence"] = 1.5
    assert bench.second_step(low, "pairs") == ["progressive_stiffness", "quadratic_damping"]
    assert bench.second_step(low, "tie") == ["contact_separation"]
    refused = summary("time_offset", 1.5, [], [])
    assert bench.second_step(refused, "tie") == []


def test_the_replay_scores_against_truth_and_refuses_evidences_not_the_runs(bench, tmp_path):
    cars = {"a": (TIE, ["contact_separation"]),
            "b": (summary("time_offset", 1.0, [], []), []),
            "c": (summary("plastic_unloading", 20.0,
                          [(("plastic_unloading", "bottoming_out"),
                            ("plastic_unloading", "bottoming_out"), 5.0)],
                          ["plastic_unloading", "bottoming_out"]),
                  ["plastic_unloading", "bottoming_out"])}  # fmt: skip
    lines = []
    for name, (s, truth) in cars.items():
        (tmp_path / f"{name}.truth.json").write_text(json.dumps({"mechanisms": truth}))
        lines.append(json.dumps({"name": name, "summary": s}))
    runs = tmp_path / "diagnoses.jsonl"
    runs.write_text("\n".join(lines) + "\n")
    out = bench.replay(runs, tmp_path)
    assert out["pairs"]["single_top1"] == 0 and out["tie"]["single_top1"] == 1
    assert out["reduced"]["single_top1"] == 1
    assert out["pairs"]["both_of_two"] == out["tie"]["both_of_two"] == 1
    assert out["pairs"]["false_alarms"] == 0 and out["n"] == 3
    assert [m["name"] for m in out["moved"]] == ["a"]
    # a run whose recorded names neither replay gives is refused
    wrong = json.loads(lines[0])
    wrong["summary"]["mechanisms"] = ["time_offset"]
    runs.write_text(json.dumps(wrong) + "\n")
    with pytest.raises(SystemExit, match="not the run's decision"):
        bench.replay(runs, tmp_path)


def test_a_soft_front_that_separation_alone_matches_gives_way_to_it(bench):
    # the pair's twin clears the bar: contact separation + rate hardening (tc_004)
    assert bench.second_step(TIE, "reduced") == ["contact_separation", "quadratic_damping"]
    # the twin does not clear it: contact separation alone (tc_009: 55.9 against 57.2)
    alone = summary(
        "soft_front", 57.2,
        [(("soft_front", "rate_hardening"), ("progressive_stiffness", "quadratic_damping"), 5.4),
         (("contact_separation", "rate_hardening"), ("contact_separation", "quadratic_damping"),
          -0.0)],
        ["progressive_stiffness", "quadratic_damping"],
        {"soft_front": 57.2, "contact_separation": 55.9, "rate_hardening": 4.1},
    )  # fmt: skip
    assert bench.second_step(alone, "reduced") == ["contact_separation"]
    # separation far below the soft front: the soft front stays
    far = json.loads(json.dumps(alone))
    far["candidates"][1]["delta_log_evidence"] = 50.0
    assert bench.second_step(far, "reduced") == ["progressive_stiffness", "quadratic_damping"]
