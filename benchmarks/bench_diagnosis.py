"""Benchmark: diagnosis wall time, one recording or the median over a set.

Runs ``diagnose_recording`` (baseline + every candidate form + every pair of mechanisms + the
final model's longer run) on each recording in turn, in one process, and prints the
wall time of each stage, then the median over the recordings against the targets:
under 3 minutes per diagnosis (issue 11) and a median under 30 s on the
truth-simulator sets (issue 15). The reference is a fixed piece of work that owes
nothing to bayescrash: 300 ``scipy.integrate.solve_ivp`` (RK45) solutions of the
paper's model, timed in the same process before and after the diagnoses; the ratio
(diagnosis median / reference) compares runs on machines of different speed or load.
Kernels come from the on-disk cache (docs/solvers.md); run it once first on a new
machine, or pass --cold to clear the cache and time compilation.

Usage: python benchmarks/bench_diagnosis.py [RECORDING_OR_FOLDER ...] [--n N]
(default: the first 5 recordings of data/truth/concealed, seed 0)
"""

from __future__ import annotations

import argparse
import itertools
import os
import shutil
import statistics
import time
import warnings
from pathlib import Path

import numpy as np
from results_io import write_result

from bayescrash.cli.options import usable_cores
from bayescrash.model.physics import candidate_names
from bayescrash.signal.grid import TimeGrid

ROOT = Path(__file__).resolve().parents[1]
DEFAULT = ROOT / "data" / "truth" / "concealed"


def recordings(paths: list[Path], n: int) -> list[Path]:
    """The recordings named, folders expanded to their first ``n`` CSV files."""
    out: list[Path] = []
    for p in paths:
        out.extend(sorted(p.glob("*.csv"))[:n] if p.is_dir() else [p])
    return out


def _relative(path: Path) -> str:
    """``path`` relative to the repository when inside it (for the README table)."""
    try:
        return str(path.resolve().relative_to(ROOT))
    except ValueError:
        return str(path)


def reference_s(n: int = 300) -> float:
    """Wall time (s) of ``n`` RK45 solutions of the paper's model over 0-150 ms.

    ``bench_solver.time_reference``, the solver benchmark's own reference, at the
    paper's weak-damping design.
    """
    from bench_solver import PAPER_MEANS, time_reference

    theta = np.tile(PAPER_MEANS, (n, 1))
    return n * time_reference(theta, TimeGrid(0.0, 1e-4, 1500), "RK45")


def one(path: Path, jobs: int) -> dict:
    """Diagnose one recording with ``jobs`` processes (fits, walkers); stage wall times."""
    from bayescrash.diagnosis.run import diagnose_recording

    stamps: list[tuple[float, str]] = []
    start = time.perf_counter()

    def progress(message: str) -> None:
        stamps.append((time.perf_counter() - start, message))

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = diagnose_recording(path, seed=0, progress=progress, jobs=jobs)
    total = time.perf_counter() - start
    stamps.append((total, "done"))
    stages = [(msg, t1 - t0) for (t0, msg), (t1, _) in itertools.pairwise(stamps)]
    ranking = result.ranking
    n_sampled = sum(fit.chain is not None for fit in ranking.screened.values()) + 1
    n_sampled += (
        ranking.final is not ranking.baseline and ranking.final.label not in ranking.screened
    )
    return {
        "recording": path.name,
        "wall_s": total,
        "verdict": result.verdict,
        "mechanisms": result.mechanisms,
        "mcmc_runs": n_sampled,
        "baseline_steps": int(ranking.baseline.chain.n_steps),
        "baseline_stopped_by": ranking.baseline.chain.stopped_by,
        "stages": stages,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("paths", nargs="*", type=Path, default=[DEFAULT])
    parser.add_argument("--n", type=int, default=5, help="recordings per folder (default 5)")
    parser.add_argument("--cold", action="store_true", help="clear the kernel cache first")
    parser.add_argument(
        "--jobs",
        type=int,
        default=usable_cores(),
        help="processes that fit the candidates and pairs and share the walkers, as "
        "`diagnose --jobs` (default: every usable core, as the command)",
    )
    args = parser.parse_args()
    if args.cold:
        from bayescrash.model.solvers.kernel_cache import cache_dir

        shutil.rmtree(cache_dir(), ignore_errors=True)
    load = os.getloadavg()[0]
    ref_before = reference_s()
    runs = []
    for path in recordings(args.paths, args.n):
        r = one(path, args.jobs)
        runs.append(r)
        for msg, dt in r["stages"]:
            print(f"  {dt:7.1f} s  {msg}")
        print(
            f"{r['recording']}: {r['wall_s']:.1f} s, verdict {r['verdict']}, "
            f"{r['mcmc_runs']} MCMC runs, baseline {r['baseline_steps']} steps "
            f"({r['baseline_stopped_by']})",
            flush=True,
        )
    walls = [r["wall_s"] for r in runs]
    median = statistics.median(walls)
    ref = 0.5 * (ref_before + reference_s())
    print(
        f"median {median:.1f} s over {len(runs)} (min {min(walls):.1f}, max {max(walls):.1f}); "
        f"targets: < 30 s median {'MET' if median < 30 else 'NOT MET'}, "
        f"< 180 s each {'MET' if max(walls) < 180 else 'NOT MET'}\n"
        f"reference (300 solve_ivp RK45 solutions): {ref:.2f} s; "
        f"median diagnosis = {median / ref:.1f} x the reference"
    )
    names = ", ".join(sorted({_relative(p) for p in args.paths}))
    write_result(
        "diagnosis",
        f"`bench_diagnosis.py`: median of {len(runs)} diagnoses ({names}; baseline + "
        f"{len(candidate_names())} candidate forms + pairs + final run; "
        f"{args.jobs} process{'es' if args.jobs > 1 else ''})",
        f"{median:.0f} s",
        reference=f"300 solve_ivp RK45 solutions of the paper's model: {ref:.2f} s",
        ratio=f"{median / ref:.1f} x the reference",
        target="< 30 s median, < 180 s each",
        measured={
            "median_s": median,
            "reference_s": ref,
            "runs": runs,
            "cold_cache": args.cold,
            "jobs": args.jobs,
            "load_average_at_start": load,
        },
    )


if __name__ == "__main__":
    main()
