"""How often a named pair's second name is in the car, from decision_rule.py runs.

Reads the JSON that ``benchmarks/decision_rule.py`` writes (every car's first step, its
best pair and that pair's log Bayes factor over the best single, and the truth) for one
or more development runs, and prints

- the record the diagnosis quotes when it names a pair
  (``bayescrash.diagnosis.ranking.SECOND_NAME_RECORD``): per range of the pair's log
  Bayes factor, the pairs named at the first step's bar and how many of their second
  names are in the car;
- for other bars of the second step (the first step's stays), the wrong names (named,
  not in the car), the missed names (in the car, not named) and the right verdicts on
  the single-mechanism cars (docs/diagnosis.md#how-far-a-second-name-goes).

Development runs only (never a report set)::

    python benchmarks/decision_rule.py data/truth-dev/concealed --out A.json
    python benchmarks/decision_rule.py data/truth-dev/concealed --channels primary --out B.json
    python benchmarks/decision_rule.py data/concealed-dev --out C.json
    python benchmarks/second_names.py A.json B.json C.json

The compact rows go to ``benchmarks/results/decision/second_names.json`` (``--out``),
from which ``tests/diagnosis/test_second_name.py`` recomputes the record.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
OUT = ROOT / "benchmarks" / "results" / "decision" / "second_names.json"
#: Bars of the second step read from the runs.
PAIR_BARS = (2.0, 3.0, 5.0, 7.0, 10.0, 14.0, 16.0, 18.0, 20.0, 25.0)


def compact_rows(result: dict) -> list[dict]:
    """Per car of one decision_rule.py result: truth, first step, best pair, its log BF."""
    from bayescrash.model.physics import mechanism_of

    rows = []
    for r in result["rows"]:
        step2 = [s for s in r["selection"]["steps"] if s["step"] == 2]
        pair = [mechanism_of(e) for e in step2[0]["model"].split("+")] if step2 else None
        rows.append(
            {
                "name": r["name"],
                "truth": r["truth"],
                "first_step": r["selection"]["first_step"],
                "pair": pair,
                "pair_log_bf": step2[0]["delta_log_evidence"] if step2 else None,
            }
        )
    return rows


def named(row: dict, pair_bar: float) -> list[str]:
    """What the diagnosis names on one car when the second step's bar is ``pair_bar``."""
    bf = row["pair_log_bf"]
    return row["pair"] if bf is not None and bf > pair_bar else row["first_step"]


def record(rows: list[dict], edges: list[float]) -> list[tuple[float, float, int, int]]:
    """``(lo, hi, pairs named, second name in the car)`` per range ``(lo, hi]`` of edges."""
    out = []
    for lo, hi in itertools.pairwise(edges):
        sel = [r for r in rows if r["pair_log_bf"] is not None and lo < r["pair_log_bf"] <= hi]
        out.append((lo, hi, len(sel), sum(r["pair"][1] in r["truth"] for r in sel)))
    return out


def bar_scores(rows: list[dict], pair_bar: float) -> dict:
    """Wrong and missed names, and right verdicts on single-mechanism cars, at a bar."""
    wrong = missed = verdicts = singles = 0
    for r in rows:
        got, truth = named(r, pair_bar), r["truth"]
        wrong += len(set(got) - set(truth))
        missed += len(set(truth) - set(got))
        if len(truth) == 1:
            singles += 1
            verdicts += bool(got) and got[0] == truth[0]
    return {"wrong": wrong, "missed": missed, "verdicts": verdicts, "n_single": singles}


def main(argv: list[str] | None = None) -> int:
    from bayescrash.diagnosis.ranking import SECOND_NAME_RECORD

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("runs", nargs="+", type=Path, help="decision_rule.py result files")
    ap.add_argument("--out", type=Path, default=OUT)
    args = ap.parse_args(argv)
    missing = [p for p in args.runs if not p.exists()]
    if missing:
        print(f"no such file: {', '.join(map(str, missing))}", file=sys.stderr)
        return 2
    runs = []
    for path in args.runs:
        result = json.loads(path.read_text())
        runs.append({"generated_by": result["generated_by"], "rows": compact_rows(result)})
    every = [r for run in runs for r in run["rows"]]
    edges = [SECOND_NAME_RECORD[0][0]] + [row[1] for row in SECOND_NAME_RECORD]
    rec = record(every, edges)
    print("pair log BF   pairs named   second name in the car")
    for lo, hi, n, k in rec:
        print(f"({lo:g}, {hi:g}]   {n:11d}   {k:6d}")
    print(
        "\npair bar  "
        + "  |  ".join(f"run {i + 1}: wrong missed verdicts" for i in range(len(runs)))
    )
    bars = []
    for bar in PAIR_BARS:
        scores = [bar_scores(run["rows"], bar) for run in runs]
        bars.append({"pair_bar": bar, "runs": scores})
        cells = "  |  ".join(
            f"{s['wrong']:5d} {s['missed']:6d} {s['verdicts']:4d}/{s['n_single']}" for s in scores
        )
        print(f"{bar:8g}  {cells}")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    out = {
        "generated_by": "python benchmarks/second_names.py "
        + " ".join(p.name for p in args.runs)
        + ", "
        + datetime.date.today().isoformat(),
        # (lo, hi, pairs named, second name in the car); hi null: no upper end
        "record": [[lo, None if hi == float("inf") else hi, n, k] for lo, hi, n, k in rec],
        "bars": bars,
        "runs": runs,
    }
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
