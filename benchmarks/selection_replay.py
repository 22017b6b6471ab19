"""Second-step rules of the diagnosis, replayed on the stored evidences of concealed-study runs.

Each car of a run's ``diagnoses.jsonl`` holds its first step (``candidates``: every
form's log Bayes factor over the linear model; ``selection_steps``: the winner) and its
pair table (``pairs``: every pair's log Bayes factor over the best single). From them
this script replays, at the bar of 2.0, what each rule would name, without refitting:

- ``pairs``: the pair of highest evidence, kept if it clears the bar over the best
  single (the diagnosis from 2026-12-22 to 2026-12-25);
- ``tie``: the best pair that keeps the first step's winner, unless a pair without it
  is higher by more than the bar (tried 2026-12-25, not adopted);
- ``reduced``: ``pairs``, then a named form is replaced by the candidate it contains
  as a limit (``Extension.reduces_to``: a soft front's contact separation) when that
  candidate alone clears the bar and scores within the bar of it at the first step:
  the pair with it in the form's place when that pair clears the bar over the best
  single, else it alone if the form was the verdict
  (the diagnosis since 2026-12-25, ``ranking._prefer_reduced``;
  docs/diagnosis.md#the-decision-rule).

Each rule is scored against the cars' truth files (single-mechanism top-1, false
alarms, both and at least one of two), as the concealed study does. A run's recorded
names must be what ``pairs`` or ``reduced`` replays (runs before and after the
change), else the evidences are not its decision and the script stops.

Development runs only: the rules are weighed on ``data/truth-dev/concealed`` (truthsim
seed 77) and ``data/concealed-dev`` (make_concealed seed 101)::

    python -m bayescrash.study concealed data/truth-dev/concealed --short-final --out A
    python benchmarks/selection_replay.py --run A/diagnoses.jsonl data/truth-dev/concealed
        [--run ...] [--out benchmarks/results/decision/selection_replay_dev.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

BAR = 2.0


RULES = ("pairs", "tie", "reduced")


def second_step(summary: dict, rule: str, bar: float = BAR) -> list[str]:
    """The mechanisms a diagnosis names under ``rule`` (one of :data:`RULES`)."""
    return [m for _, m in _chosen(summary, rule, bar)]


def _chosen(summary: dict, rule: str, bar: float) -> list[tuple[str, str]]:
    """(extension, mechanism) of the model ``rule`` names, the verdict first."""
    from bayescrash.model.physics import mechanism_of

    steps = summary.get("selection_steps") or []
    if not steps or not steps[0]["accepted"]:
        return []
    winner = steps[0]["candidate"]
    pairs = summary.get("pairs") or []
    chosen = [(winner, mechanism_of(winner))]
    if pairs:
        top = pairs[0]  # best evidence first (ranking.pair_rows)
        if rule == "tie":
            kept = [p for p in pairs if winner in p["extensions"]]
            if kept and not top["delta_log_evidence"] - kept[0]["delta_log_evidence"] > bar:
                top = kept[0]
        if top["delta_log_evidence"] > bar:
            chosen = list(zip(top["extensions"], top["mechanisms"], strict=True))
    if rule == "reduced":
        chosen = _reduced(chosen, summary, pairs, bar)
    return chosen


def _reduced(chosen, summary, pairs, bar):
    """A named form replaced by the candidate it contains when that scores as well alone."""
    from bayescrash.model.physics import mechanism_of, reduced_form

    first = {c["extension"]: c["delta_log_evidence"] for c in summary["candidates"]}
    named = [e for e, _ in chosen]
    for form in named:
        simpler = reduced_form(form)
        if simpler is None or simpler in named or simpler not in first:
            continue
        if not first[simpler] > bar or first[form] - first[simpler] > bar:
            continue
        others = [e for e in named if e != form]
        twin = [p for p in pairs if others and set(p["extensions"]) == {simpler, *others}]
        if twin and twin[0]["delta_log_evidence"] > bar:
            return list(zip(twin[0]["extensions"], twin[0]["mechanisms"], strict=True))
        if form == named[0]:
            return [(simpler, mechanism_of(simpler))]
    return chosen


def score(rows: list[tuple[list[str], list[str]]]) -> dict:
    """Tallies of (truth, named) pairs, the concealed study's definitions."""
    single = [(t, n) for t, n in rows if len(t) == 1]
    none = [(t, n) for t, n in rows if not t]
    multi = [(t, n) for t, n in rows if len(t) > 1]
    return {
        "single_top1": sum(bool(n) and n[0] == t[0] for t, n in single),
        "n_single": len(single),
        "false_alarms": sum(bool(n) for _, n in none),
        "n_none": len(none),
        "both_of_two": sum(set(t) <= set(n) for t, n in multi),
        "at_least_one": sum(bool(set(t) & set(n)) for t, n in multi),
        "n_two": len(multi),
    }


def replay(diagnoses: Path, set_dir: Path) -> dict:
    """Every rule on one run: tallies and the cars whose names differ from ``pairs``'."""
    from bayescrash.diagnosis.concealed import true_mechanisms

    per_rule = {rule: [] for rule in RULES}
    moved = []
    for line in diagnoses.read_text().splitlines():
        car = json.loads(line)
        truth = true_mechanisms(json.loads((set_dir / f"{car['name']}.truth.json").read_text()))
        names = {rule: second_step(car["summary"], rule) for rule in per_rule}
        recorded = car["summary"]["mechanisms"]
        if recorded not in (names["pairs"], names["reduced"]):
            raise SystemExit(
                f"{car['name']}: the run named {recorded}, which neither the 'pairs' rule "
                f"({names['pairs']}) nor the 'reduced' rule ({names['reduced']}) gives: "
                "these evidences are not the run's decision"
            )
        for rule in per_rule:
            per_rule[rule].append((truth, names[rule]))
        if any(names[rule] != names["pairs"] for rule in RULES):
            moved.append({"name": car["name"], "truth": truth, **names})
    return {"set": str(set_dir), "n": len(per_rule["pairs"]),
            **{rule: score(rows) for rule, rows in per_rule.items()}, "moved": moved}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Replay every rule on each ``--run DIAGNOSES SET_DIR`` and print the tallies."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--run", nargs=2, action="append", required=True, metavar=("DIAGNOSES_JSONL", "SET_DIR"),
        help="a concealed study's diagnoses.jsonl and the set it scored",
    )  # fmt: skip
    parser.add_argument("--out", type=Path, help="write the result as JSON here")
    args = parser.parse_args(argv)
    runs = [replay(Path(d), Path(s)) for d, s in args.run]
    for run in runs:
        print(f"{run['set']} ({run['n']} cars)")
        for rule in RULES:
            t = run[rule]
            print(f"  {rule:10s}: single {t['single_top1']}/{t['n_single']}, false alarms "
                  f"{t['false_alarms']}/{t['n_none']}, both of two {t['both_of_two']}/"
                  f"{t['n_two']}, at least one {t['at_least_one']}/{t['n_two']}")  # fmt: skip
        for m in run["moved"]:
            moves = ", ".join(f"{rule} {'+'.join(m[rule]) or 'none'}" for rule in RULES)
            print(f"    {m['name']}: truth {'+'.join(m['truth']) or 'none'}; {moves}")
    if args.out:
        stamp = datetime.date.today().isoformat()
        cmd = " ".join(
            ["python benchmarks/selection_replay.py", *sys.argv[1:]] if argv is None else argv
        )
        args.out.write_text(json.dumps({"generated_by": f"{cmd}, {stamp}", "runs": runs},
                                       indent=1) + "\n")  # fmt: skip
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
