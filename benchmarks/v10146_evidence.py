"""Issue 11 acceptance figures on the real NHTSA test v10146 (2018 Camry, 56 km/h).

Four calibrations with the default likelihood (``gp``: measured sensor noise plus a
Gaussian-process discrepancy, velocity evidence) and the mechanism the diagnosis
chose (plastic unloading; ``--extensions`` another set, e.g. Kamal's topology
``rail_load_path,plastic_unloading``):

A. channels 95:m1 + 93:m2 with the static crush (DPD) as evidence;
B. the same without it: the predicted permanent crush against the DPD mean 456 mm;
C. channel 93:m2 alone: the withheld engine channel 095's velocity band (0-100 ms);
D. channel 95:m1 alone: the withheld crossmember channel 093's band.

Also the 90% intervals of k1 and k2 over the prior's, the rebound velocity against
the recording's (channel 093 integrated after CFC60), and the barrier force (peak,
time, impulse; CFC60 as load cells are filtered) with 90% intervals, and the ISO/TS
18571 rating of each fitted channel.

    OMP_NUM_THREADS=1 PYTHONPATH=. python benchmarks/v10146_evidence.py [--only A,B]
        [--extensions rail_load_path,plastic_unloading]

Writes ``benchmarks/results/evidence/v10146.json`` (the default extensions) or
``v10146_<extensions>.json``.
"""

from __future__ import annotations

import argparse
import json
import time
import warnings
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
RECORDING = ROOT.parent / "shared" / "nhtsa" / "v10146"
OUT = ROOT / "benchmarks" / "results" / "evidence" / "v10146.json"
DEFAULT_EXTENSIONS = ("plastic_unloading",)
DPD_MEAN_M = 0.4557
RATING_KEYS = ("overall", "grade", "corridor", "phase", "magnitude", "slope")


def _q(x) -> dict:
    x = np.asarray(x, dtype=float)
    return {
        "mean": float(x.mean()),
        "q05": float(np.quantile(x, 0.05)),
        "q95": float(np.quantile(x, 0.95)),
    }


def recorded_rebound(rec) -> float:
    """Most negative velocity of channel 093 after its zero crossing (CFC60)."""
    from bayescrash.signal import cfc_filter, integrate_velocity

    ch = rec.channel("093")
    acc = cfc_filter(ch.values, ch.dt_s, 60)
    v = integrate_velocity(acc, ch.dt_s, rec.metadata.impact_speed_mps, ch.t0_s)
    t = ch.t0_s + ch.dt_s * np.arange(ch.n_samples)
    zero = np.flatnonzero((t >= 0) & (v <= 0))[0]
    return float(v[zero:].min())


def run_case(channels, static_crush: bool, seed: int, extensions=DEFAULT_EXTENSIONS):
    from bayescrash import calibrate
    from bayescrash.inference.likelihood import LikelihoodConfig

    config = LikelihoodConfig(static_crush=static_crush)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        return calibrate(
            RECORDING, channels, extensions=extensions, seed=seed, likelihood_config=config
        )


def physics(result, rng) -> dict:
    """Permanent crush, rebound and barrier force of the posterior draws.

    The permanent crush is the front's crush when the car leaves the barrier plus the
    link's set, as the diagnosis predicts it (``kept_crush``); ``law_set_m`` the set of
    the model's own front law, which the static-crush term is compared with. Results files written
    before 2026-12-24 hold the law's set as ``permanent_crush_m``.
    """
    from bayescrash.inference.calibrate import posterior_model_draws
    from bayescrash.propagation.propagate import kept_crush
    from bayescrash.signal import cfc_filter
    from bayescrash.signal.grid import TimeGrid

    lik = result.likelihood
    names = lik.parameter_names[: lik.n_model]
    draws = posterior_model_draws(result.idata, names)
    sub = draws[rng.choice(draws.shape[0], min(400, draws.shape[0]), replace=False)]
    grid = TimeGrid(0.0, 1e-4, 3001)
    resp = lik.model.simulate(sub, grid, ("barrier_force", "v1", "v2", "x1", "x2"))
    force = cfc_filter(resp["barrier_force"], 1e-4, 60)
    v = lik.model.vehicle
    v_cg = (v.m1_kg * resp["v1"] + v.m2_kg * resp["v2"]) / v.test_mass_kg
    kept = kept_crush(lik.model, sub, resp["x1"], resp["x2"], resp["barrier_force"])
    return {
        "permanent_crush_m": _q(kept),
        "law_set_m": _q(lik.predicted_crush(resp.scalars, sub.shape[0])),
        "rebound_velocity_cg_mps": _q(v_cg.min(axis=1)),
        "rebound_velocity_m2_mps": _q(resp["v2"].min(axis=1)),
        "barrier_force_peak_N": _q(force.max(axis=1)),
        "barrier_force_peak_time_s": _q(grid.times[force.argmax(axis=1)]),
        "barrier_impulse_Ns": _q(np.trapezoid(np.maximum(resp["barrier_force"], 0), dx=1e-4)),
        "barrier_force_at_contact_N": _q(resp["barrier_force"][:, 0]),
    }


def widths(result, rng) -> dict:
    """90% interval width of k1, k2 and its ratio to the prior's."""
    space = result.space
    prior = space.sample_prior(rng, 200_000)
    post = result.summary["parameters"]
    out = {}
    for name in ("k1", "k2", "c1", "c2"):
        j = space.index(name)
        pw = float(np.quantile(prior[:, j], 0.95) - np.quantile(prior[:, j], 0.05))
        w = post[name]["q95"] - post[name]["q05"]
        out[name] = {"posterior_90": [post[name]["q05"], post[name]["q95"]], "ratio": w / pw}
    return out


def band(result, rec, withheld: str, rng) -> dict:
    from bayescrash.inference.calibrate import posterior_model_draws
    from bayescrash.inference.observations import observations_from_recording
    from bayescrash.propagation.withheld import withheld_velocity_band

    lik = result.likelihood
    draws = posterior_model_draws(result.idata, lik.parameter_names[: lik.n_model])
    obs = observations_from_recording(rec, [withheld])[0]
    vb = withheld_velocity_band(lik.model, draws, obs, rng)
    return vb.as_dict()


def main() -> None:
    from bayescrash import load_recording

    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--only", default="A,B,C,D")
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--extensions", default=",".join(DEFAULT_EXTENSIONS))
    p.add_argument("--out", default=None, help="JSON file (merged with what it holds)")
    args = p.parse_args()
    extensions = tuple(args.extensions.split(","))
    rec = load_recording(RECORDING)
    if args.out:
        out = Path(args.out)
    elif extensions == DEFAULT_EXTENSIONS:
        out = OUT
    else:
        out = OUT.with_name(f"v10146_{'+'.join(extensions)}.json")
    results = json.loads(out.read_text()) if out.exists() else {}
    results["recorded"] = {"rebound_m2_mps": recorded_rebound(rec), "dpd_mean_m": DPD_MEAN_M}
    cases = {
        "A": (["95:m1", "93:m2"], True, None),
        "B": (["95:m1", "93:m2"], False, None),
        "C": (["93:m2"], False, "95:m1"),
        "D": (["95:m1"], False, "93:m2"),
    }
    for key in args.only.split(","):
        channels, crush, withheld = cases[key]
        start = time.perf_counter()
        res = run_case(channels, crush, args.seed, extensions)
        rng = np.random.default_rng(args.seed)
        entry = {
            "channels": channels,
            "static_crush": crush,
            "extensions": list(extensions),
            "wall_s": time.perf_counter() - start,
            "converged": res.summary["converged"],
            "n_steps": res.summary["n_steps"],
            "widths": widths(res, rng),
            "physics": physics(res, rng),
            "rating": {
                name: {k: r[k] for k in RATING_KEYS} for name, r in res.summary["rating"].items()
            },
            "noise": {c["id"]: c["noise"] for c in res.summary["channels"]},
            "sensor_sd_precontact": {
                c["id"]: c["sensor_sd_precontact_mps2"] for c in res.summary["channels"]
            },
        }
        if withheld:
            entry["withheld"] = {"channel": withheld, **band(res, rec, withheld, rng)}
        results[key] = entry
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_text(json.dumps(results, indent=1) + "\n")
        print(key, json.dumps(entry, indent=1), flush=True)


if __name__ == "__main__":
    main()
