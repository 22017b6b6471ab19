"""Benchmark: the compiled CFC filter and what the front-deceleration bound costs.

Runs in one process on this machine (one core) and prints milliseconds per call for
- CFC60 filtering of a batch of 20 model histories of 2,601 samples (a 10 kHz grid,
  the size of one log-density batch of the diagnosis): bayescrash's compiled
  forward-backward recursion (``cfc_filter``) against scipy's ``filtfilt`` (same
  coefficients and padding) and against the dense filter-and-sample operator
  (2,601 x 221, one column per 1 ms) the likelihood multiplied by before;
- the log density of the same 20 parameter sets with the front-deceleration bound
  and without it, on the first recording of ``data/truth/concealed`` (compartment
  channel, paper's model), so the bound's share of a log-density call is measured.

Target: the compiled filter faster than both references (it replaced the operator
product in the likelihood's hot path for the diagnosis' speed, issue 11).

Usage: python benchmarks/bench_filter.py [--repeats 300]
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np
from results_io import write_result
from scipy.signal import filtfilt

from bayescrash.diagnosis.run import recording_fitter
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.residuals import filter_operator
from bayescrash.signal import cfc_coefficients, cfc_filter

RECORDING = Path(__file__).resolve().parents[1] / "data" / "truth" / "concealed" / "tc_000.csv"


def per_call_ms(fn, repeats: int) -> float:
    """Best of three runs of ``repeats`` calls, in ms per call."""
    fn()
    best = np.inf
    for _ in range(3):
        t = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - t) / repeats)
    return 1e3 * best


def filter_timings(repeats: int) -> dict:
    n, dt = 2601, 1e-4
    x = np.random.default_rng(0).normal(size=(20, n)).cumsum(axis=1)
    cols = np.arange(200, 200 + 221 * 10, 10)
    b, a = cfc_coefficients(dt, 60)
    pad = int(np.ceil(10 / (np.sqrt(0.5) * 2 * np.pi * 2.0775 * 60) / dt))
    op = filter_operator(n, dt, [60], cols)
    ours = cfc_filter(x, dt, 60)[:, cols]
    err = np.abs(ours - filtfilt(b, a, x, axis=-1, padtype="odd", padlen=pad)[:, cols]).max()
    assert err < 1e-10 * np.abs(ours).max() and np.allclose(x @ op, ours, atol=1e-8)
    return {
        "compiled_ms": per_call_ms(lambda: cfc_filter(x, dt, 60)[:, cols], repeats),
        "filtfilt_ms": per_call_ms(
            lambda: filtfilt(b, a, x, axis=-1, padtype="odd", padlen=pad)[:, cols], repeats
        ),
        "operator_ms": per_call_ms(lambda: x @ op, repeats),
    }


def bound_timings(repeats: int) -> dict:
    liks = {}
    for bound in (True, False):
        _, fitter, _ = recording_fitter(
            str(RECORDING),
            None,
            None,
            LikelihoodConfig(front_decel_bound=bound),
            np.random.default_rng(0),
        )
        liks[bound], space = fitter.problem(())
    theta = space.sample_prior(np.random.default_rng(1), 20)
    return {
        "with_bound_ms": per_call_ms(lambda: liks[True].loglike(theta), repeats),
        "without_bound_ms": per_call_ms(lambda: liks[False].loglike(theta), repeats),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=300, help="calls per timing run")
    args = parser.parse_args()
    f = filter_timings(args.repeats)
    b = bound_timings(args.repeats // 3)
    share = 1.0 - b["without_bound_ms"] / b["with_bound_ms"]
    print(
        f"CFC60 of 20 x 2,601 samples: compiled {f['compiled_ms']:.3f} ms, scipy filtfilt "
        f"{f['filtfilt_ms']:.3f} ms (x{f['filtfilt_ms'] / f['compiled_ms']:.1f}), dense "
        f"operator {f['operator_ms']:.3f} ms (x{f['operator_ms'] / f['compiled_ms']:.1f})"
    )
    print(
        f"log density of 20 sets ({RECORDING.name}, paper's model): with the bound "
        f"{b['with_bound_ms']:.3f} ms, without {b['without_bound_ms']:.3f} ms: the bound "
        f"is {100 * share:.0f}% of a call"
    )
    write_result(
        "filter",
        "`bench_filter.py`: CFC60 of a 20 x 2,601 batch (one log-density batch at 10 kHz); "
        "the front-deceleration bound's share of a log-density call",
        f"{f['compiled_ms']:.3f} ms; bound {100 * share:.0f}% of a call",
        f"scipy filtfilt {f['filtfilt_ms']:.3f} ms; dense operator {f['operator_ms']:.3f} ms",
        f"x{f['filtfilt_ms'] / f['compiled_ms']:.1f}, x{f['operator_ms'] / f['compiled_ms']:.1f}",
        "> x1 against both",
        {**f, **b, "bound_share": share},
    )


if __name__ == "__main__":
    main()
