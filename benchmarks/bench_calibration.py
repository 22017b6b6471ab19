"""Default calibration of one recording vs a naive reference, in the same run.

Ours: ``calibrate(recording)`` with every default (CFC60, 4 ms decimation, ``gp``
noise with velocity and static crush, least-squares seed, emcee DE moves, automatic
run length) to convergence (R-hat < 1.01, bulk ESS > 400 for every parameter).
Reference: the paper's method coded plainly - emcee (stretch moves, one walker at a time) with
``scipy.integrate.solve_ivp`` (RK45) per walker and an independent-Gaussian
likelihood on every raw sample, run for a bounded wall time from the same seed
point; its ESS comes from ``arviz.ess`` on the second half of its chains.

Uses the bundled default recording when it exists, else a synthetic recording with
known truth. Targets: converged in < 60 s; >= 50x the reference's ESS per second.

    python benchmarks/bench_calibration.py [--naive-seconds 60] [--jobs N] [--seeds K]

``--jobs`` (default every usable core, as ``calibrate``'s command line) is the most
processes that share the walkers of our run; the run keeps one where its first calls
find that faster (docs/calibration.md#parallel-walkers), and each line says how many it
kept. The reference runs in one.
``--seeds K`` (default 8) also calibrates seeds ``seed + 1 ... seed + K - 1`` and prints
their wall times, steps and median: where the convergence rule first holds is the
seed's (and the arithmetic's round-off's) draw, so one seed's time can double or halve
with no change in speed (docs/calibration.md#benchmark).
"""

from __future__ import annotations

import argparse
import time
import warnings

import emcee
import numpy as np
from results_io import write_result
from scipy.integrate import solve_ivp

from bayescrash.cli.options import usable_cores
from bayescrash.inference.calibrate import calibrate
from bayescrash.inference.convergence import az
from bayescrash.inference.designs import get_design
from bayescrash.inference.sampler import SamplerSettings
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import load_recording
from bayescrash.resources import default_recording_path

TRUTH = np.array([1.9e6, 1.48e6, 9.0e4, 5.0e3])


def _recording():
    path = default_recording_path()
    if path.exists():
        return load_recording(path), f"bundled {path}"
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86))
    rec = synthetic_recording(model, TRUTH, np.random.default_rng(2024), masses=("m2",))
    return rec, f"synthetic (truth k1,k2,c1,c2 = {TRUTH.tolist()})"


def _naive_log_prob(obs, vehicle, prior_space):
    """The paper's method coded plainly: RK45 per walker, iid Gaussian on raw samples."""
    t = obs.grid.times
    post = t >= 0
    y_obs = obs.values
    m1, m2, v0 = vehicle.m1_kg, vehicle.m2_kg, vehicle.v0_mps
    row = 0 if obs.mass == "m1" else 1

    def log_prob(u):
        k1, k2, c1, c2, sigma = np.exp(u)
        lp = prior_space.log_prior(np.array([[k1, k2, c1, c2]]))[0] + u[:4].sum()
        if not np.isfinite(lp):
            return -np.inf

        def rhs(_t, y):
            x1, x2, v1, v2 = y
            a1 = (-(k1 + k2) * x1 + k2 * x2 - (c1 + c2) * v1 + c2 * v2) / m1
            a2 = (k2 * x1 - k2 * x2 + c2 * v1 - c2 * v2) / m2
            return [v1, v2, a1, a2]

        sol = solve_ivp(rhs, (0.0, t[-1]), [0, 0, v0, v0], t_eval=t[post], rtol=1e-6, atol=1e-9)
        if not sol.success:
            return -np.inf
        acc = np.zeros_like(y_obs)
        acc[post] = np.array([rhs(0, y) for y in sol.y.T])[:, 2 + row]
        r = y_obs - acc
        return lp - 0.5 * np.sum(r * r) / sigma**2 - r.size * np.log(sigma) + u[4]

    return log_prob


def run_naive(result, seconds: float, seed: int = 0):
    obs = result.likelihood.observations[0]
    space = get_design("default").resolve(result.likelihood.model.parameters)
    log_prob = _naive_log_prob(obs, result.likelihood.model.vehicle, space)
    sigma0 = float(np.std(obs.values[obs.grid.times >= 0]))
    u0 = np.log(np.r_[result.lsq.theta[:4], sigma0])
    rng = np.random.default_rng(seed)
    n_walkers = 32
    pos = u0 + 1e-3 * rng.standard_normal((n_walkers, 5))
    sampler = emcee.EnsembleSampler(n_walkers, 5, log_prob)
    sampler.random_state = np.random.RandomState(seed).get_state()
    t0 = time.perf_counter()
    state = pos
    while time.perf_counter() - t0 < seconds:
        state = sampler.run_mcmc(state, 1)
    wall = time.perf_counter() - t0
    chain = np.swapaxes(sampler.get_chain(), 0, 1)  # (walkers, steps, 5)
    half = chain[:, chain.shape[1] // 2 :, :4]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ess = [float(az.ess(half[:, :, j], method="bulk")) for j in range(4)]
    return {
        "steps": chain.shape[1],
        "wall_s": wall,
        "ess_bulk_min": min(ess),
        "ess_per_s": min(ess) / wall,
    }


def timed_calibration(rec, seed: int, jobs: int):
    """The default calibration of ``rec`` at ``seed`` and its wall time (s)."""
    t0 = time.perf_counter()
    result = calibrate(rec, seed=seed, sampler=SamplerSettings(jobs=jobs))
    return result, time.perf_counter() - t0


def _run_row(seed: int, wall: float, summary: dict) -> dict:
    """One seed's line of the result file."""
    n_steps = summary["diagnostics"]["n_steps"]
    return {"seed": seed, "wall_s": wall, "n_steps": n_steps, "processes": summary["processes"]}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--naive-seconds", type=float, default=60.0)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--jobs", type=int, default=usable_cores(), help="processes sharing our walkers")
    p.add_argument("--seeds", type=int, default=8, help="seeds calibrated for the median (>= 1)")
    args = p.parse_args()
    if args.seeds < 1:
        p.error("--seeds must be at least 1")
    rec, label = _recording()
    print(f"recording: {label}")
    result, wall = timed_calibration(rec, args.seed, args.jobs)
    s = result.summary
    ours = s["ess_bulk_min"] / wall
    print(
        f"default calibration: converged={s['converged']} wall {wall:.1f} s "
        f"(sampling {s['sampling_wall_s']:.1f} s, {s['diagnostics']['n_steps']} steps, "
        f"{s['processes']} of {args.jobs} processes kept), "
        f"R-hat max {s['rhat_max']:.4f}, bulk ESS min {s['ess_bulk_min']:.0f}, "
        f"ESS/s {ours:.1f}"
    )
    for name, v in s["parameters"].items():
        print(f"  {name}: mean {v['mean']:.5g} sd {v['sd']:.3g} [{v['q05']:.5g}, {v['q95']:.5g}]")
    naive = run_naive(result, args.naive_seconds, args.seed)
    print(
        f"naive reference (RK45 per walker, iid Gaussian on raw samples): "
        f"{naive['steps']} steps in {naive['wall_s']:.1f} s, bulk ESS min "
        f"{naive['ess_bulk_min']:.1f}, ESS/s {naive['ess_per_s']:.3f}"
    )
    ratio = ours / naive["ess_per_s"] if naive["ess_per_s"] > 0 else float("inf")
    print(
        f"ESS/s ratio ours/naive: {ratio:.0f}x (target >= 50x); "
        f"wall {wall:.1f} s (target < 60 s, converged)"
    )
    runs = [_run_row(args.seed, wall, s)]
    for seed in range(args.seed + 1, args.seed + args.seeds):
        other, other_wall = timed_calibration(rec, seed, args.jobs)
        other = other.summary
        runs.append(_run_row(seed, other_wall, other))
        print(
            f"seed {seed}: {runs[-1]['wall_s']:.1f} s, {runs[-1]['n_steps']} steps, "
            f"{other['processes']} process(es) kept, converged={other['converged']}"
        )
    median = float(np.median([r["wall_s"] for r in runs]))
    steps = [r["n_steps"] for r in runs]
    print(f"median over {len(runs)} seeds: {median:.1f} s ({min(steps)}-{max(steps)} steps)")
    write_result(
        "calibration",
        "`bench_calibration.py`: default calibration of the bundled recording to "
        f"R-hat < 1.01, ESS > 400 (at most {args.jobs} process{'es' if args.jobs > 1 else ''})",
        f"{wall:.1f} s, {ours:.0f} ESS/s at seed {args.seed} ({runs[0]['n_steps']:,} steps); "
        f"median {median:.1f} s over seeds {args.seed}-{args.seed + len(runs) - 1} "
        f"({min(steps):,}-{max(steps):,} steps)",
        f"emcee + solve_ivp + independent-Gaussian likelihood: {naive['ess_per_s']:.2f} ESS/s",
        f"x{ratio:.0f}",
        "< 60 s, >= 50x",
        {
            "wall_s": wall,
            "ess_per_s": ours,
            "naive": naive,
            "converged": s["converged"],
            "seeds": runs,
            "median_wall_s": median,
        },
    )


if __name__ == "__main__":
    main()
