"""Benchmark: the compiled extended-model integrator against scipy's solve_ivp.

Model: the paper's model with plastic unloading and contact separation (the physics
of the bundled reconstruction). bayescrash integrates a batch of parameter sets
with fixed-step RK4 in one compiled kernel; the reference integrates the same force
laws with scipy.integrate.solve_ivp (RK45, rtol=1e-6, the maximum crush as an extra
state), one trajectory at a time. Both produce a1 and a2 on 3,500 samples.

Target (issue 3): at least 100x faster per trajectory, batched.

It then prints the cost of each registered force law alone (ns per internal RK4 step,
18 sets at the paper's design, the batch a sampler's half-ensemble passes) against the
same kernel with the paper's linear elements: a law that costs more than twice the
linear elements is flagged (the bottoming-out law's branch once cost 4x, a quarter of
every diagnosis that chose it; docs/fleet.md#where-one-diagnosis-spends-its-time).

Usage: python benchmarks/bench_extended.py [--sets 1000] [--reference-sets 20]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import scipy.integrate
from results_io import write_result

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics.base import get_extension, registered_names
from bayescrash.model.solvers.nonlinear import simulate_extended
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid

VEHICLE = Vehicle(400.0, 1200.0, 56.24 / 3.6)
MEANS = np.array([1895790.0, 1479080.0, 87000.0, 4000.0, 6.0])


def reference_trajectory(theta: np.ndarray, grid: TimeGrid) -> np.ndarray:
    """a1, a2 (2, n_samples) from solve_ivp with the same force laws."""
    k1, k2, c1, c2, ratio = theta
    m1, m2, v0 = VEHICLE.m1_kg, VEHICLE.m2_kg, VEHICLE.v0_mps

    def rhs(_, y):
        x1, x2, v1, v2, xmax = y
        fs1, fd1 = k1 * x1, c1 * v1
        if x1 < xmax:
            fs1 = k1 * xmax - ratio * k1 * (xmax - x1)
        f1 = 0.0 if (x1 < 0 or fs1 + fd1 <= 0) else fs1 + fd1
        f2 = k2 * (x2 - x1) + c2 * (v2 - v1)
        dxmax = v1 if (x1 >= xmax and v1 > 0) else 0.0
        return [v1, v2, (f2 - f1) / m1, -f2 / m2, dxmax]

    t = grid.times
    tc = t[grid.first_contact_index() :]
    sol = scipy.integrate.solve_ivp(rhs, (0.0, tc[-1]), [0, 0, v0, v0, 0], t_eval=tc, rtol=1e-6)
    acc = np.array([rhs(0, y)[2:4] for y in sol.y.T]).T
    return np.concatenate([np.zeros((2, t.size - tc.size)), acc], axis=1)


def _ns_per_step(model: CrashModel, theta: np.ndarray, grid: TimeGrid, repeats: int = 15) -> float:
    """Best-of-``repeats`` wall time of the RK4 kernel per set and internal step (ns)."""
    simulate_extended(model, theta[:1], grid, ("a1",))  # compile / load the cache
    best = np.inf
    for _ in range(repeats):
        start = time.perf_counter()
        simulate_extended(model, theta, grid, ("a1",))
        best = min(best, time.perf_counter() - start)
    return best / theta.shape[0] / (grid.n_samples - grid.first_contact_index()) * 1e9


def per_extension_cost(n_sets: int = 18) -> dict[str, float]:
    """ns per internal step of each force law alone and of the linear elements ("linear").

    Parameters at the paper's design, each extension's parameters at their prior medians
    (of 2,001 draws, seed 0), where the laws are active.
    """
    rng = np.random.default_rng(0)
    grid = TimeGrid(-0.01, 1e-4, 2601)
    base = MEANS[:4]
    costs = {"linear": _ns_per_step(CrashModel(VEHICLE), np.tile(base, (n_sets, 1)), grid)}
    for name in registered_names():
        ext = get_extension(name)
        if not ext.has_force_law():
            continue
        extra = [float(np.median(spec.prior.sample(rng, 2001))) for spec in ext.parameters]
        theta = np.tile(np.concatenate([base, extra]), (n_sets, 1))
        costs[name] = _ns_per_step(CrashModel(VEHICLE, [name]), theta, grid)
    return costs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--sets", type=int, default=1000)
    parser.add_argument("--reference-sets", type=int, default=20)
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    theta = MEANS * rng.uniform(0.7, 1.3, size=(args.sets, 5))
    grid = TimeGrid(-0.05, 1e-4, 3500)
    model = CrashModel(VEHICLE, ["plastic_unloading", "contact_separation"])
    model.simulate(theta[:1], grid, ("a1", "a2"))  # compile
    best = np.inf
    for _ in range(3):
        start = time.perf_counter()
        ours = model.simulate(theta, grid, ("a1", "a2"))
        best = min(best, time.perf_counter() - start)
    per_ours = best / args.sets
    start = time.perf_counter()
    refs = [reference_trajectory(th, grid) for th in theta[: args.reference_sets]]
    per_ref = (time.perf_counter() - start) / args.reference_sets
    err = max(np.abs(ours["a1"][i] - r[0]).max() / np.abs(r[0]).max() for i, r in enumerate(refs))
    print("model: paper + plastic_unloading + contact_separation, 3500 samples, a1 and a2")
    print(f"{'method':<40}{'us/trajectory':>14}{'ratio':>8}")
    print(f"{'bayescrash RK4 kernel (batched)':<40}{per_ours * 1e6:>14.1f}{1.0:>8.1f}")
    print(f"{'scipy solve_ivp RK45 rtol=1e-6':<40}{per_ref * 1e6:>14.1f}{per_ref / per_ours:>8.1f}")
    print(f"max |a1 difference| / peak (RK45 at rtol=1e-6 is the looser one): {err:.1e}")
    print("target >= 100x:", "MET" if per_ref / per_ours >= 100 else "NOT MET")
    costs = per_extension_cost()
    print(f"\n{'force law alone (18 sets)':<40}{'ns/step':>14}{'x linear':>10}")
    for name, ns in costs.items():
        ratio = ns / costs["linear"]
        flag = "  <- more than 2x the linear elements" if ratio > 2.0 else ""
        print(f"{name:<40}{ns:>14.1f}{ratio:>10.2f}{flag}")
    write_result(
        "extended",
        "`bench_extended.py`: paper + plastic unloading + contact separation, batched RK4",
        f"{per_ours * 1e6:.0f} us/trajectory",
        f"solve_ivp RK45 rtol=1e-6, same force laws: {per_ref * 1e6:,.0f} us",
        f"x{per_ref / per_ours:.0f}",
        ">= 100x",
        {
            "ours_s": per_ours,
            "reference_s": per_ref,
            "max_rel_diff": float(err),
            "ns_per_step_alone": costs,
        },
    )


if __name__ == "__main__":
    main()
