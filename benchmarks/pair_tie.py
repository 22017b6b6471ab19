"""The pair step's tie rule, replayed on the stored evidences of concealed-study runs.

The diagnosis' second step (docs/diagnosis.md#the-decision-rule) weighs the pair of
highest evidence against the first step's winner, even when that pair leaves the
winner out and beats the best pair that keeps it by a hair. This script replays, from
each car's stored ``selection_steps`` (the first step's winner) and ``pairs`` (every
pair's log Bayes factor over the best single), two second steps at the bar of 2.0:

- ``best``: the pair of highest evidence (the diagnosis until 2026-12-25);
- ``tie``: the best pair that keeps the winner, unless a pair without it is higher by
  at least the bar (then that pair, as ``best``).

and scores both against the cars' truth files (single-mechanism top-1, false alarms,
both and at least one of two), as the concealed study does. No fit is repeated: the
evidences are those the runs computed.

Development runs only: the rule was fixed on ``data/truth-dev/concealed`` (truthsim
seed 77) and ``data/concealed-dev`` (make_concealed seed 101)::

    python -m bayescrash.study concealed data/truth-dev/concealed --short-final --out A
    python benchmarks/pair_tie.py --run A/diagnoses.jsonl data/truth-dev/concealed
        [--run ...] [--out benchmarks/results/decision/pair_tie_dev.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path

BAR = 2.0


def second_step(summary: dict, rule: str, bar: float = BAR) -> list[str]:
    """The mechanisms a diagnosis names under ``rule`` (``"best"`` or ``"tie"``)."""
    from bayescrash.model.physics import mechanism_of

    steps = summary.get("selection_steps") or []
    if not steps or not steps[0]["accepted"]:
        return []
    winner = steps[0]["candidate"]
    pairs = summary.get("pairs") or []
    if not pairs:
        return [mechanism_of(winner)]
    top = pairs[0]  # best evidence first (ranking.pair_rows)
    if rule == "tie":
        kept = [p for p in pairs if winner in p["extensions"]]
        if kept and not top["delta_log_evidence"] - kept[0]["delta_log_evidence"] > bar:
            top = kept[0]
    if top["delta_log_evidence"] > bar:
        return list(top["mechanisms"])
    return [mechanism_of(winner)]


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
    """Both rules on one run: tallies and the cars whose names differ."""
    from bayescrash.diagnosis.concealed import true_mechanisms

    per_rule = {"best": [], "tie": []}
    moved = []
    for line in diagnoses.read_text().splitlines():
        car = json.loads(line)
        truth = true_mechanisms(json.loads((set_dir / f"{car['name']}.truth.json").read_text()))
        names = {rule: second_step(car["summary"], rule) for rule in per_rule}
        if names["best"] != car["summary"]["mechanisms"]:
            raise SystemExit(
                f"{car['name']}: the replayed 'best' rule names {names['best']}, the run "
                f"{car['summary']['mechanisms']}: these evidences are not the run's decision"
            )
        for rule in per_rule:
            per_rule[rule].append((truth, names[rule]))
        if names["best"] != names["tie"]:
            moved.append({"name": car["name"], "truth": truth, **names})
    return {"set": str(set_dir), "n": len(per_rule["best"]),
            **{rule: score(rows) for rule, rows in per_rule.items()}, "moved": moved}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    """Replay both rules on each ``--run DIAGNOSES SET_DIR`` and print the tallies."""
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
        for rule in ("best", "tie"):
            t = run[rule]
            print(f"  {rule:4s}: single {t['single_top1']}/{t['n_single']}, false alarms "
                  f"{t['false_alarms']}/{t['n_none']}, both of two {t['both_of_two']}/"
                  f"{t['n_two']}, at least one {t['at_least_one']}/{t['n_two']}")  # fmt: skip
        for m in run["moved"]:
            print(
                f"    {m['name']}: truth {'+'.join(m['truth']) or 'none'}; "
                f"best {'+'.join(m['best']) or 'none'} -> tie {'+'.join(m['tie']) or 'none'}"
            )
    if args.out:
        stamp = datetime.date.today().isoformat()
        cmd = " ".join(["python benchmarks/pair_tie.py", *sys.argv[1:]] if argv is None else argv)
        args.out.write_text(json.dumps({"generated_by": f"{cmd}, {stamp}", "runs": runs},
                                       indent=1) + "\n")  # fmt: skip
        print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
