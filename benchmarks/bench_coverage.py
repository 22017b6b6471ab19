"""Coverage of the calibration's 90 % credible intervals on synthetic recordings.

Draws true k1, k2, c1, c2 from a design prior, simulates both masses through the
exact model with AR(1) noise, calibrates each recording to convergence and prints
the fraction of 90 % intervals containing the truth, per parameter, with the mean
interval width. Target: 80-97 % for every parameter.

    python benchmarks/bench_coverage.py [--n 50] [--design weak_damping] [--seed 0]
        [--noise ar1|gp|iid] [--no-velocity]   (a variant is printed, not recorded)
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

from results_io import write_result

from bayescrash.cli.options import add_evidence_options, likelihood_config
from bayescrash.inference.coverage import coverage_study
from bayescrash.inference.likelihood import LikelihoodConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--n", type=int, default=50)
    p.add_argument("--design", default="weak_damping")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--json", type=Path, default=None, help="also write the result as JSON")
    add_evidence_options(p)
    args = p.parse_args()
    t0 = time.perf_counter()

    def progress(row: dict) -> None:
        hit = "".join(
            "+" if row[n]["lo"] <= row[n]["truth"] <= row[n]["hi"] else "-"
            for n in ("k1", "k2", "c1", "c2")
        )
        print(
            f"recording {row['index']:3d}: {hit} converged={row['converged']} "
            f"{row['wall_s']:.1f} s",
            flush=True,
        )

    config = likelihood_config(args, cfc=60)
    res = coverage_study(args.n, args.design, args.seed, callback=progress,
                         likelihood_config=config)  # fmt: skip
    print(
        f"\ncoverage of {res['level']:.0%} credible intervals, {res['n']} synthetic "
        f"recordings (design {args.design}, {res['n_converged']} converged), "
        f"{time.perf_counter() - t0:.0f} s"
    )
    print(f"{'parameter':<10}{'covered':>10}{'mean width':>16}{'mean width/truth':>18}")
    for name, row in res["table"].items():
        print(
            f"{name:<10}{row['coverage']:>10.0%}{row['mean_width']:>16.5g}"
            f"{row['mean_rel_width']:>18.3f}"
        )
    ok = all(0.80 <= r["coverage"] <= 0.97 for r in res["table"].values())
    print("target 80-97 %:", "met" if ok else "NOT met")
    cover = ", ".join(f"{n} {r['coverage']:.0%}" for n, r in res["table"].items())
    if config != LikelihoodConfig():
        print("not written to results/coverage.json: that row is the default likelihood's")
        return
    write_result(
        "coverage",
        f"`bench_coverage.py`: {res['n']} synthetic recordings, "
        f"{res['level']:.0%} intervals containing the truth",
        cover,
        target="80-97%",
        measured={"table": res["table"], "n_converged": res["n_converged"]},
    )
    if args.json:
        args.json.write_text(json.dumps(res, indent=2))


if __name__ == "__main__":
    main()
