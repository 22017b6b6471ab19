"""Benchmark: fleet throughput (tests per minute) at 1 and 2 Dask workers.

Writes N short synthetic CSV recordings (the paper's vehicle class, k1 varied),
then calibrates all of them with ``run_fleet`` on a fresh LocalCluster of one and
of two single-threaded worker processes, each time into an empty output folder, and
prints tests per minute and the scaling ratio (target >= 1.7x on 2 cores). The
wall time includes starting the cluster (a real run pays it too); the sum of the
tasks' own wall times is printed beside it. On a machine shared with other work
the ratio is pessimistic: the load average at the start is recorded.

The default fleet is 20 tests: at about 2.5 s per quick calibration, 10 tests on two
workers last about 20 s, of which the 3-4 s cluster start is a fifth (x1.67 with it,
x1.84 without, 2026-12-20); a real fleet of hundreds amortises it.

Usage: python benchmarks/bench_fleet.py [N_TESTS] [MAX_STEPS]   (defaults 20, 600)
"""

from __future__ import annotations

import os
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from results_io import write_result

from bayescrash.fleet import run_fleet
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import write_recording_csv


def make_recordings(folder: Path, n: int) -> None:
    """``n`` synthetic recordings of 2,000 samples (-50 ms .. 150 ms), k1 varied."""
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86))
    for i in range(n):
        theta = np.array([1.6e6 + 1e5 * i, 1.48e6, 9e4, 5e3])
        rec = synthetic_recording(model, theta, np.random.default_rng(i), ("m2",), n_samples=2000)
        write_recording_csv(rec, folder / f"bench{i:03d}.csv")


def measure(inputs: Path, out: Path, workers: int, options: dict) -> dict:
    """One fleet run into an empty folder; wall time and tests per minute."""
    ready: list[float] = []  # run_fleet echoes the dashboard once the cluster is up
    start = time.perf_counter()
    run = run_fleet(
        [inputs], "calibrate", out, options, workers=workers, progress=False,
        echo=lambda _msg: ready.append(time.perf_counter()),
    )  # fmt: skip
    end = time.perf_counter()
    wall, after_start = end - start, end - ready[0]
    errors = [f"{r['test_id']}: {r['error']}" for r in run.rows if r.get("error")]
    if run.n_run != len(run.rows) or errors:
        raise RuntimeError("every test must run; failed: " + "; ".join(errors))
    task_wall = float(sum(r["wall_s"] for r in run.rows))
    return {
        "workers": workers,
        "tests": len(run.rows),
        "wall_s": wall,
        "task_wall_sum_s": task_wall,
        "tests_per_min": 60.0 * len(run.rows) / wall,
        "cluster_start_s": ready[0] - start,
        "tests_per_min_after_start": 60.0 * len(run.rows) / after_start,
    }


def main() -> None:
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    steps = int(sys.argv[2]) if len(sys.argv) > 2 else 600
    options = {"quick": True, "max_steps": steps, "max_wall_s": 20.0}
    load = os.getloadavg()[0]
    with tempfile.TemporaryDirectory() as tmp:
        inputs = Path(tmp) / "in"
        inputs.mkdir()
        make_recordings(inputs, n)
        results = [measure(inputs, Path(tmp) / f"out{w}", w, options) for w in (1, 2)]
    one, two = results
    ratio = two["tests_per_min"] / one["tests_per_min"]
    ratio_after = two["tests_per_min_after_start"] / one["tests_per_min_after_start"]
    for r in results:
        print(
            f"{r['workers']} worker(s): {r['tests']} tests in {r['wall_s']:.1f} s "
            f"(tasks {r['task_wall_sum_s']:.1f} s) = {r['tests_per_min']:.1f} tests/min; "
            f"cluster start {r['cluster_start_s']:.1f} s, after it "
            f"{r['tests_per_min_after_start']:.1f} tests/min"
        )
    print(
        f"scaling 1 -> 2 workers: x{ratio:.2f} (after cluster start x{ratio_after:.2f}; "
        f"target >= 1.7); load average at start {load:.1f} on {os.cpu_count()} cores"
    )
    write_result(
        "fleet",
        f"`bench_fleet.py`: {n} synthetic calibrations (quick, <= {steps} steps) on a "
        "LocalCluster, cluster start included",
        f"{one['tests_per_min']:.1f} tests/min (1 worker), {two['tests_per_min']:.1f} (2)",
        reference="the same fleet on 1 worker",
        ratio=f"x{ratio:.2f} (x{ratio_after:.2f} after cluster start; load {load:.1f})",
        target=">= x1.7 at 2 workers",
        measured={
            "runs": results,
            "scaling": ratio,
            "scaling_after_start": ratio_after,
            "load_average_at_start": load,
            "cores": os.cpu_count(),
            "options": options,
        },
    )


if __name__ == "__main__":
    main()
