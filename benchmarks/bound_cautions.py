"""How often the verdict's bound caution fires, and on which cars, from concealed studies.

``bayescrash.diagnosis.run.bound_caveat`` cautions when an extension parameter's 90%
interval reaches within ``BOUND_SHARE`` of its physical range of a bound that is not
its neutral value (docs/diagnosis.md#the-verdicts-cautions). This script applies the
same rule to the final models of one or more concealed-study runs (their
``diagnoses.jsonl``: each car's ``extended.parameters`` with ``q05`` and ``q95``, and
its truth beside the recording) and prints, per run, the cars it would caution, their
truth and verdict, so the rate on cars whose verdict is right and wrong can be read.

Development runs only (never a report set)::

    python -m bayescrash.study concealed data/truth-dev/concealed --short-final --out A
    python benchmarks/bound_cautions.py --run A/diagnoses.jsonl data/truth-dev/concealed
        [--run ...] [--out benchmarks/results/decision/bound_cautions_dev.json]
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
from pathlib import Path


def cautions(summary: dict) -> list[dict]:
    """The parameters of a diagnosis' final model against a non-neutral bound."""
    from bayescrash.diagnosis.run import bounds_reached
    from bayescrash.model.physics import get_extension

    specs = {p.name: p for e in summary["extensions"] for p in get_extension(e).parameters}
    stats = summary["extended"]["parameters"]
    names = list(stats)
    reached = bounds_reached([specs[n] for n in names], [stats[n]["q05"] for n in names],
                             [stats[n]["q95"] for n in names])  # fmt: skip
    return [{"parameter": spec.name, "side": side,
             "bound": spec.upper if side == "upper" else spec.lower, "q05": lo, "q95": hi}
            for spec, side, lo, hi in reached]  # fmt: skip


def truth_of(set_dir: Path, name: str) -> list[str]:
    """The mechanisms hidden in a case (truthsim's list, or data/concealed's one name)."""
    t = json.loads((set_dir / f"{name}.truth.json").read_text())
    found = t.get("mechanisms", t.get("mechanism", []))
    found = [found] if isinstance(found, str) else list(found)
    return [m for m in found if m != "none"]


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--run", nargs=2, action="append", required=True, type=Path,
                   metavar=("DIAGNOSES_JSONL", "SET_DIR"),
                   help="a concealed study's diagnoses.jsonl and the cases it scored")  # fmt: skip
    p.add_argument("--out", type=Path, default=None)
    args = p.parse_args(argv)
    result = {"generated_by": "python benchmarks/bound_cautions.py "
              + " ".join(f"--run {r} {s}" for r, s in args.run)
              + f" ({datetime.date.today().isoformat()})", "runs": []}  # fmt: skip
    for run, set_dir in args.run:
        rows = [json.loads(line) for line in run.read_text().splitlines() if line.strip()]
        cars = []
        for r in rows:
            s = r["summary"]
            truth = truth_of(set_dir, r["name"])
            right = s["verdict"] in truth if truth else s["verdict"] == "none"
            cars.append({"name": r["name"], "truth": truth, "verdict": s["verdict"],
                         "mechanisms": s["mechanisms"], "right": right,
                         "cautions": cautions(s)})  # fmt: skip
        hit = [c for c in cars if c["cautions"]]
        print(f"{run}: {len(hit)} of {len(cars)} final models cautioned "
              f"({sum(c['right'] for c in hit)} of them with the verdict right; "
              f"{sum(c['right'] for c in cars)} right in all)")  # fmt: skip
        for c in hit:
            what = ", ".join(
                f"{k['parameter']} {k['side']} {k['bound']:g} [{k['q05']:.3g}, {k['q95']:.3g}]"
                for k in c["cautions"]
            )
            print(f"  {c['name']}: truth {'+'.join(c['truth']) or 'none'}, verdict "
                  f"{'+'.join(c['mechanisms']) or 'none'} ({'right' if c['right'] else 'wrong'}):"
                  f" {what}")  # fmt: skip
        result["runs"].append({"run": str(run), "set": str(set_dir), "n": len(cars),
                               "n_cautioned": len(hit), "cars": cars})  # fmt: skip
    if args.out:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(result, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
