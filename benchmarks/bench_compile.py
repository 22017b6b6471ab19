"""Benchmark: compiling a diagnosis's extended-model kernels on a new machine.

A diagnosis fits every candidate and every pair of candidates, each an extended model
whose RK4 kernel numba compiles once per machine (docs/solvers.md#compiled-kernels-and-
their-cache). This script starts a fresh Python process with empty kernel and numba
caches, simulates each of those models once, and reports how many models there are,
how many kernels they needed (models differing only in a time offset or a sensor
filter share one) and the wall time of their first calls, against a reference run in
this process: 300 ``scipy.integrate.solve_ivp`` (RK45) solutions of the paper's model
(``bench_solver.time_reference``), timed before and after.

Usage: python benchmarks/bench_compile.py
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import textwrap

from bench_diagnosis import reference_s
from results_io import write_result

_PROBE = textwrap.dedent(
    """
    import itertools, json, time, warnings
    import numpy as np
    from bayescrash.model.crash_model import CrashModel
    from bayescrash.model.physics import candidate_names
    from bayescrash.model.solvers import kernel_cache
    from bayescrash.model.vehicle import Vehicle
    from bayescrash.signal.grid import TimeGrid

    warnings.simplefilter("ignore")
    names = candidate_names()
    combos = [(n,) for n in names] + list(itertools.combinations(names, 2))
    vehicle, grid = Vehicle(430.0, 1290.0, 15.86), TimeGrid(-0.02, 1e-4, 2200)
    base = [5.4e5, 1.0e6, 1.0e4, 2.0e4]
    start = time.perf_counter()
    for combo in combos:
        model = CrashModel(vehicle, combo)
        ext = [float(np.median(p.prior.sample(np.random.default_rng(0), 101)))
               for p in model.parameters[4:]]
        model.simulate(np.array([base + ext]), grid)
    wall = time.perf_counter() - start
    print(json.dumps({"models": len(combos), "kernels": len(kernel_cache._COMPILED),
                      "wall_s": wall}))
    """
)


def cold_compile() -> dict:
    """Run the probe in a new process with empty caches; its JSON line."""
    with tempfile.TemporaryDirectory(prefix="bayescrash-bench-compile-") as tmp:
        env = dict(
            os.environ,
            BAYESCRASH_CACHE_DIR=os.path.join(tmp, "kernels"),
            NUMBA_CACHE_DIR=os.path.join(tmp, "numba"),
            OPENBLAS_NUM_THREADS="1",
        )
        out = subprocess.run(
            [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
        )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    argparse.ArgumentParser(description=__doc__.split("\n\n")[0]).parse_args()
    ref_before = reference_s()
    run = cold_compile()
    ref = 0.5 * (ref_before + reference_s())
    ratio = run["wall_s"] / ref
    print(
        f"{run['models']} models (every candidate and pair), {run['kernels']} kernels compiled "
        f"from empty caches in {run['wall_s']:.1f} s ({run['wall_s'] / run['kernels']:.1f} s "
        f"each); reference (300 solve_ivp RK45 solutions): {ref:.2f} s; {ratio:.1f} x"
    )
    write_result(
        "compile",
        "`bench_compile.py`: first calls of every candidate and pair model from empty "
        "kernel and numba caches (one process)",
        f"{run['wall_s']:.0f} s for {run['kernels']} kernels ({run['models']} models)",
        f"300 solve_ivp RK45 solutions of the paper's model: {ref:.2f} s",
        f"{ratio:.1f} x the reference",
        "once per machine; fewer kernels than models",
        {**run, "reference_s": ref},
    )


if __name__ == "__main__":
    main()
