"""Barrier force as evidence, on an independent truth-simulator recording.

truthsim (the 5-mass truth simulator of docs/truth_simulator.md, not the package's
model) simulates a Camry-like car (``camry_params``) with contact separation and
plastic unloading. Its compartment accelerometer (digitised in g, converted here) is
channel 093 (m2); its barrier force, split over three load cells with 200 N of noise
each, stands in for a load-cell wall (vehicle 0). The package's model with plastic
unloading is calibrated twice (default ``gp`` likelihood, seed 1): on 093 alone, and
on 093 plus ``barrier``. Written: the posterior-predictive CFC60 barrier-force peak,
its time and the impulse (5/50/95%), the 90% intervals of k1, k2, c1, against the
truth's, in ``benchmarks/results/barrier/barrier_evidence.json``.

    OPENBLAS_NUM_THREADS=1 PYTHONPATH=. python benchmarks/barrier_evidence.py
"""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from bayescrash.inference.calibrate import calibrate
from bayescrash.recordings import Channel, Recording, RecordingMetadata
from bayescrash.signal import cfc_filter
from bayescrash.units import G0
from truthsim.sensor import sample
from truthsim.sets import make_case, recording_times
from truthsim.vehicle import camry_params

OUT = Path(__file__).resolve().parent / "results" / "barrier" / "barrier_evidence.json"
MECHANISMS = ("contact_separation", "plastic_unloading")
CELLS = (("107", 0.45), ("110", 0.35), ("113", 0.2))


def _q(x: np.ndarray) -> list[float]:
    return [float(v) for v in np.quantile(x, [0.05, 0.5, 0.95])]


def recording() -> tuple[Recording, dict]:
    """The truthsim case as a recording with barrier cells, and its barrier truth."""
    rng = np.random.default_rng(3)
    case = make_case("camry", camry_params(), MECHANISMS, rng)
    t = recording_times()
    dt = float(t[1] - t[0])
    force = sample(case.sim.t, case.sim.barrier_force_n, t, case.spec.t_offset_s)
    body = case.channels["body"] * G0  # truthsim digitises in g
    chans = {"093": Channel("093", body, t[0], dt, axis="XG", vehicle_no=1, senloc="FLLR")}
    for cid, share in CELLS:
        noisy = share * force + rng.normal(0.0, 200.0, t.size)
        chans[cid] = Channel(cid, noisy, t[0], dt, quantity="force", si_units="N", axis="XG",
                             vehicle_no=0)  # fmt: skip
    meta = RecordingMetadata(
        test_mass_kg=case.truth["test_mass_kg"],
        impact_speed_mps=case.truth["impact_speed_kmh"] / 3.6,
        source="truthsim camry (barrier_evidence.py)",
    )
    filtered = cfc_filter(force, dt, 60)
    after = t >= 0
    truth = {
        "peak_kN": float(filtered.max() / 1e3),
        "peak_time_s": float(t[np.argmax(filtered)]),
        "impulse_kNs": float(np.trapezoid(force[after], t[after]) / 1e3),
    }
    return Recording(chans, meta), truth


def run(rec: Recording, channels: list[str]) -> dict:
    """Calibrate on ``channels``; the predicted barrier force and k1, k2, c1 intervals."""
    start = time.perf_counter()
    res = calibrate(rec, channels, extensions=("plastic_unloading",), seed=1)
    draws = res.model_draws()
    pick = np.random.default_rng(0).choice(draws.shape[0], 300, replace=False)
    lik = res.likelihood
    resp = lik.model.simulate(draws[pick], lik.sim_grid, ("barrier_force",))
    force = cfc_filter(resp["barrier_force"], lik.dt, 60)
    times = lik.sim_grid.times
    after = times >= 0
    params = res.summary["parameters"]
    return {
        "channels": channels,
        "converged": bool(res.converged),
        "wall_s": time.perf_counter() - start,
        "peak_kN": _q(force.max(axis=1) / 1e3),
        "peak_time_s": _q(times[np.argmax(force, axis=1)]),
        "impulse_kNs": _q(np.trapezoid(resp["barrier_force"][:, after], times[after]) / 1e3),
        "intervals": {k: [params[k]["q05"], params[k]["q95"]] for k in ("k1", "k2", "c1")},
    }


def main() -> None:
    rec, truth = recording()
    out = {"truth": truth, "runs": [run(rec, ["93:m2"]), run(rec, ["93:m2", "barrier"])]}
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps(out, indent=2) + "\n")
    print(json.dumps(out, indent=2))


if __name__ == "__main__":
    main()
