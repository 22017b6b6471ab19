"""Second step of the diagnosis: every pair of mechanisms against forward selection.

For every recording of SET_DIR with a ``NAME.truth.json`` this fits, at the modes and
with the diagnosis' own set-up (seed 0, default channels, no MCMC), the linear model,
every candidate (first step, parent refit included) and every pair of candidates of
two different mechanisms, each warm-started from its stronger member's mode. From the
same table it then scores two second steps at the bar of 2.0:

- ``forward``: the pair containing the first step's winner with the highest evidence,
  kept if it clears the bar over the winner (the diagnosis until 2026-12-22);
- ``pairs``: the pair with the highest evidence of all, kept if it clears the bar over
  the best single; the verdict is its member that was stronger alone (the diagnosis
  since 2026-12-22, docs/diagnosis.md#the-decision-rule).

A development-set tool: the choice was made on ``data/truth-dev/concealed`` (truthsim
seed 77) and ``data/concealed-dev`` (make_concealed seed 101), never on a scored set.

Usage: python benchmarks/pair_step.py SET_DIR [SET_DIR ...] [--jobs 2] [--out FILE]
(one JSON line per recording, resumable; the scores are printed per set).
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

BAR = 2.0


def tabulate_one(path: str) -> dict:
    """Log Bayes factors over the linear model of every single and every pair."""
    from bayescrash.diagnosis.ranking import DecisionRule, _settle_parent
    from bayescrash.diagnosis.run import recording_fitter
    from bayescrash.inference.likelihood import LikelihoodConfig
    from bayescrash.model.physics import candidate_names, mechanism_of

    warnings.simplefilter("ignore")
    start = time.perf_counter()
    _, make_fit, _ = recording_fitter(
        path, None, None, LikelihoodConfig(), np.random.default_rng(0)
    )
    base = make_fit((), None)
    names = list(candidate_names())
    singles = {n: make_fit((n,), base) for n in names}
    base, singles = _settle_parent(make_fit, base, singles, DecisionRule(BAR), lambda _: None)
    single = {n: singles[n].log_evidence - base.log_evidence for n in names}
    pair = {}
    for a, b in itertools.combinations(names, 2):
        if mechanism_of(a) == mechanism_of(b):
            continue
        first, second = (a, b) if single[a] >= single[b] else (b, a)
        fit = make_fit((first, second), singles[first])
        pair[f"{first}+{second}"] = fit.log_evidence - base.log_evidence
    return {"path": path, "single": single, "pair": pair, "wall_s": time.perf_counter() - start}


def forward(row: dict) -> list[str]:
    """Forward selection from the first step's winner."""
    single = row["single"]
    best = max(single, key=single.get)
    if single[best] <= BAR:
        return []
    with_best = {k: v for k, v in row["pair"].items() if best in k.split("+")}
    if with_best:
        top = max(with_best, key=with_best.get)
        if with_best[top] - single[best] > BAR:
            return [best, *(m for m in top.split("+") if m != best)]
    return [best]


def pairs(row: dict) -> list[str]:
    """The best pair of all, against the best single."""
    single = row["single"]
    best = max(single, key=single.get)
    if single[best] <= BAR:
        return []
    if row["pair"]:
        top = max(row["pair"], key=row["pair"].get)
        if row["pair"][top] - single[best] > BAR:
            return sorted(top.split("+"), key=lambda m: -single[m])
    return [best]


def score(rows: list[dict], rule) -> dict:
    """Top-1, false alarms, both and at least one of two, in catalogue mechanisms.

    The counting is the decision rule benchmark's (``decision_rule.selection_scores``).
    """
    from decision_rule import selection_scores, truth_of

    from bayescrash.model.physics import mechanism_of

    scored = [
        {
            "truth": truth_of(Path(row["path"])),
            "selection": {"rule": [mechanism_of(e) for e in rule(row)]},
        }
        for row in rows
    ]
    return selection_scores(scored, "rule")


def main(argv: list[str] | None = None) -> int:
    """Tabulate every recording of the sets (resumable), then print both rules' scores."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("sets", nargs="+", type=Path, help="development set folders")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument(
        "--out", type=Path, default=Path("benchmarks/results/decision/pair_step_dev.jsonl")
    )
    args = parser.parse_args(argv)
    done = {}
    if args.out.exists():
        done = {r["path"]: r for r in map(json.loads, args.out.read_text().splitlines())}
    paths = [
        str(p)
        for d in args.sets
        for p in sorted(d.glob("*.csv"))
        if p.with_suffix(".truth.json").exists()
    ]
    todo = [p for p in paths if p not in done]
    args.out.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.jobs) as pool, args.out.open("a") as fh:
        for k, row in enumerate(pool.map(tabulate_one, todo), 1):
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            done[row["path"]] = row
            name = Path(row["path"]).name
            print(f"[{k}/{len(todo)}] {name} {row['wall_s']:.0f} s", file=sys.stderr)
    for d in args.sets:
        rows = [done[p] for p in paths if Path(p).parent == d]
        for name, rule in (("forward", forward), ("pairs", pairs)):
            s = score(rows, rule)
            print(
                f"{d} {name:8s} top-1 {s['top1_single']}/{s['n_single']}  false alarms "
                f"{s['false_alarms']}/{s['n_none']}  both of two {s['both_of_two']}/"
                f"{s['n_double']}  at least one {s['one_of_two']}/{s['n_double']}"
            )
    return 0


if __name__ == "__main__":
    sys.exit(main())
