"""Search the modes of v10146 for a model that gives the crossmember's second hump.

NHTSA test 10146's crossmember 093 decelerates at 19-25 g from 38 to 50 ms and at 36-42
g at 57-65 ms (CFC60), after the engine channel 095 has stopped (docs/diagnosis.md, section on
v10146). A load that grows with the closure of the m1-m2 link (a bottoming out) would
give it; the diagnosis' warm starts never land there. This script fits, with the
diagnosis' own likelihood (channels 95:m1 and 93:m2, the DPD, every default) and its
mode search (``fit_from_parent``), each model below from a grid of starts around such
a law, and reports every end point and the best mode: its log Bayes factor over the
linear model, its parameters, and the model's m2 deceleration (CFC60) at the times the
recording's hump is read, against 093's.

- ``PU+SF+BO``: plastic unloading + soft front + bottoming out (the chain); 36 starts
  (gap 0.15-0.25 m, stop 10-60 k2, c2 15-30 kN s/m, k1 2-4 MN/m).
- ``RAIL+PU+BO``: Kamal's rails (``rail_load_path``) + plastic unloading + bottoming
  out; 16 starts (gap 0.15-0.22 m, stop 10-30 k2, k2 1-3e5 N/m, c2 3-15 kN s/m).
- ``PU+SF``: the diagnosis' final pair, warm-started as the diagnosis does (reference).

    OPENBLAS_NUM_THREADS=1 python benchmarks/v10146_second_hump.py [--only PU+SF+BO]

About 10 min on one core. Writes ``benchmarks/results/evidence/v10146_second_hump.json``.
"""

from __future__ import annotations

import argparse
import datetime
import itertools
import json
import warnings
from pathlib import Path

import numpy as np
from v10146_recording_checks import kinematics

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT.parent / "shared" / "nhtsa" / "v10146"
OUT = ROOT / "benchmarks" / "results" / "evidence" / "v10146_second_hump.json"
CHANNELS = ("95:m1", "93:m2")
#: Times (s) at which m2's CFC60 deceleration is compared with channel 093's.
TIMES_S = (0.020, 0.030, 0.038, 0.045, 0.050, 0.057, 0.065, 0.075, 0.085)
#: Starting values of the parameters no grid varies.
FIXED = {
    "c1": 3e3,
    "unload_ratio": 50.0,
    "soft_depth_m": 0.2,
    "rail_ratio": 0.23,
    "engine_gap_m": 0.2,
    "rail_unload_ratio": 10.0,
    "disc_sd_095": 1.5,
    "disc_time_095": 0.012,
    "disc_sd_093": 0.6,
    "disc_time_093": 0.012,
}
MODELS = {
    "PU+SF+BO": (
        ("plastic_unloading", "soft_front", "bottoming_out"),
        {
            "gap_m": (0.15, 0.2, 0.25),
            "bottoming_ratio": (10.0, 25.0, 60.0),
            "c2": (1.5e4, 3e4),
            "k1": (2e6, 4e6),
            "k2": (2e5,),
        },
    ),
    "RAIL+PU+BO": (
        ("rail_load_path", "plastic_unloading", "bottoming_out"),
        {
            "gap_m": (0.15, 0.22),
            "bottoming_ratio": (10.0, 30.0),
            "k2": (1e5, 3e5),
            "c2": (3e3, 1.5e4),
            "k1": (2e6,),
        },
    ),
}


def m2_profile(fit) -> dict:
    """The model's m2 CFC60 deceleration (g) at :data:`TIMES_S`, its peak and time,
    and the barrier force peak (CFC60) at the mode."""
    from bayescrash.diagnosis.run import barrier_force
    from bayescrash.signal import cfc_filter
    from bayescrash.units import G0

    lik = fit.likelihood
    bf = barrier_force(lik, fit.theta_map[None, : lik.n_model])
    t = bf["times"]
    v2 = np.asarray(bf["response"]["v2"], dtype=float)
    a2 = cfc_filter(np.gradient(v2, lik.dt, axis=1), lik.dt, 60)[0] / G0
    return {
        "m2_g_at": {f"{1e3 * s:.0f} ms": float(a2[np.searchsorted(t, s)]) for s in TIMES_S},
        "m2_peak_g": float(a2.min()),
        "m2_peak_time_s": float(t[a2.argmin()]),
        "barrier_force_peak_N": float(bf["filtered"].max()),
        "barrier_force_peak_time_s": float(t[bf["filtered"].argmax()]),
    }


def recorded_093() -> dict:
    """Channel 093's CFC60 deceleration (g) at :data:`TIMES_S` from contact (the recording
    checks' reading: pre-contact mean removed)."""
    from bayescrash.recordings import load_recording
    from bayescrash.units import G0

    k = kinematics(load_recording(RECORDING, channels=["93"]), ("93",))
    return {f"{1e3 * s:.0f} ms": float(k["a"][np.searchsorted(k["t"], s)] / G0) for s in TIMES_S}


def main(argv=None) -> None:
    from bayescrash.diagnosis.fitting import fit_from_parent
    from bayescrash.diagnosis.ranking import log_bayes_factor
    from bayescrash.diagnosis.run import recording_fitter
    from bayescrash.inference.likelihood import LikelihoodConfig

    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--only", help="comma-separated models of MODELS (default: all)")
    parser.add_argument("--out", type=Path, default=OUT)
    args = parser.parse_args(argv)
    warnings.simplefilter("ignore")
    chosen = args.only.split(",") if args.only else list(MODELS)
    _, make_fit, _ = recording_fitter(
        RECORDING, list(CHANNELS), None, LikelihoodConfig(), np.random.default_rng(0)
    )
    base = make_fit([])
    pu = make_fit(["plastic_unloading"], base)
    pair = make_fit(["plastic_unloading", "soft_front"], pu)
    out = {
        "generated_by": f"python benchmarks/v10146_second_hump.py, {datetime.date.today()}",
        "channels": list(CHANNELS),
        "recorded_093_g_at": recorded_093(),
        "PU+SF (diagnosis' warm start)": {
            "log_bayes_factor": log_bayes_factor(pair, base),
            **m2_profile(pair),
        },
    }
    for label in chosen:
        extensions, grid = MODELS[label]
        lik, space = make_fit.problem(list(extensions))
        ends, best = [], None
        for values in itertools.product(*grid.values()):
            start = {**FIXED, **dict(zip(grid, values, strict=True))}
            fit = fit_from_parent(lik, space, extensions, [{n: start[n] for n in space.names}])
            row = {
                "start": dict(zip(grid, values, strict=True)),
                "log_post": fit.log_post_map,
                "log_bayes_factor": log_bayes_factor(fit, base),
                "mode": dict(zip(space.names, map(float, fit.theta_map), strict=True)),
            }
            ends.append(row)
            print(label, row["start"], f"log BF {row['log_bayes_factor']:.1f}", flush=True)
            if best is None or fit.log_post_map > best[0].log_post_map:
                best = (fit, row)
        out[label] = {"ends": ends, "best": {**best[1], **m2_profile(best[0])}}
        b = out[label]["best"]
        print(
            f"{label}: best log BF {b['log_bayes_factor']:.1f}, m2 peak {b['m2_peak_g']:.0f} g "
            f"at {1e3 * b['m2_peak_time_s']:.0f} ms"
        )
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(out, indent=1) + "\n")
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
