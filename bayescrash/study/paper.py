"""The seed paper's whole chain on the bundled reconstruction, beside its numbers.

Each step is printed and written to ``reports/paper/``. See docs/studies.md#the-paper-study.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.energy import (
    PAPER_TABLE1,
    PAPER_TEST_SPEED_KMH,
    crush_mean_m,
    energy_deceleration,
)
from bayescrash.model.paper import PAPER_REGRESSION, PARAMETER_NAMES, state_matrices
from bayescrash.model.physics import BASE_PARAMETERS
from bayescrash.model.solvers.linear import propagators
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import Recording, load_recording
from bayescrash.resources import repo_root
from bayescrash.signal import cfc_filter, integrate_velocity, pulse_metrics
from bayescrash.signal.grid import TimeGrid
from bayescrash.study.spec import StudySpec

__all__ = [
    "PAPER_MONTE_CARLO",
    "monte_carlo_table",
    "record_average",
    "regression_table",
    "run_paper",
    "sensor_figures",
    "table1",
    "v10146_metrics",
]

#: The paper's Tables 2 and 3: average accelerations of m1, m2 (m/s^2).
PAPER_MONTE_CARLO: dict[str, tuple[float, float]] = {
    "weak_damping": (-11.349217, -29.663047),
    "strong_damping": (-8.513171, -8.426537),
    "weak_stiffness": (-18.003677, -17.010079),
    "strong_stiffness": (-3.149762, -7.202527),
}
#: Figures the paper prints about the sensor and the model.
PAPER_SENSOR = {"peak_mps2": -2574.0, "window_mean_mps2": -325.0, "m2_total_decel_mps2": 274.4}
#: Long-record length (s) at which ``-v0 / T`` equals the paper's strong-damping average.
T_SETTLED_S = (PAPER_TEST_SPEED_KMH / 3.6) / (0.5 * (8.513171 + 8.426537))
#: The paper's simulated record: 3500 samples of 1e-4 s.
T_RECORD_S = 0.35


def v10146_dir() -> Path:
    """``<repo>/../shared/nhtsa/v10146`` (may not exist)."""
    return repo_root().parent / "shared" / "nhtsa" / "v10146"


def table1() -> dict[str, Any]:
    """The Table 1 replication: mean crush (mm) and energy deceleration (m/s^2)."""
    crush = crush_mean_m([row.difference_mm for row in PAPER_TABLE1])
    v0 = PAPER_TEST_SPEED_KMH / 3.6
    return {
        "rows": [row._asdict() for row in PAPER_TABLE1],
        "mean_crush_mm": round(crush * 1000.0, 1),
        "energy_decel_mps2": round(float(energy_deceleration(v0, crush)), 1),
        "paper": {"mean_crush_mm": 366.3, "energy_decel_mps2": 333.1},
        "v0_mps": v0,
    }


def _metrics_row(channel, v0: float) -> dict[str, float]:
    acc = cfc_filter(channel.values, channel.dt_s, "CFC60")
    pm = pulse_metrics(acc, channel.dt_s, v0, channel.t0_s, window=(0.07, 0.14))
    keys = ("peak_accel_mps2", "peak_time_s", "mean_accel_contact_mps2", "delta_v_mps",
            "zero_velocity_time_s", "dynamic_crush_m", "rebound_velocity_mps", "restitution",
            "clip_3ms_mps2", "olc_mps2")  # fmt: skip
    return {k: float(getattr(pm, k)) for k in keys}


def v10146_metrics(path: Path | None = None) -> dict[str, Any] | None:
    """CFC 60 pulse metrics of v10146 channels 093 (crossmember) and 095 (engine).

    Loads only those two channels (channel 096 would warn). None when absent.
    """
    path = path or v10146_dir()
    if not (path / "v10146.EV5").is_file():
        return None
    rec = load_recording(path, ["093", "095"])
    v0 = rec.metadata.impact_speed_mps
    return {
        "path": str(path), "v0_mps": v0, "vehicle": rec.metadata.vehicle,
        "channels": {c.id: {"location": c.location, **_metrics_row(c, v0)}
                     for c in rec.channels.values()},
    }  # fmt: skip


def sensor_figures(rec: Recording, channel_id: str) -> dict[str, Any]:
    """Sensor figures: samples 700-1399 mean, 70-140 ms mean, raw peak, velocity."""
    ch = rec.channel(channel_id)
    v0 = rec.metadata.impact_speed_mps
    k = int(np.argmin(ch.values))
    t = ch.time
    vel = integrate_velocity(ch.values, ch.dt_s, v0, ch.t0_s)
    win = (t >= 0.07) & (t < 0.14)
    zero = np.flatnonzero((vel <= 0) & (t >= 0))
    return {
        "channel": ch.id, "t0_s": ch.t0_s, "dt_s": ch.dt_s, "n_samples": ch.n_samples,
        "samples_700_1399_mean_mps2": float(np.mean(ch.values[700:1400])),
        "samples_700_1399_time_s": [float(t[700]), float(t[min(1399, ch.n_samples - 1)])],
        "window_70_140ms_mean_mps2": float(np.mean(ch.values[win])),
        "raw_peak_mps2": float(ch.values[k]), "raw_peak_time_s": float(t[k]),
        "raw_peak_sample": k, "v0_mps": v0, "min_velocity_mps": float(np.min(vel)),
        "zero_velocity_time_s": float(t[zero[0]]) if zero.size else float("nan"),
        "final_velocity_mps": float(vel[-1]),
        "paper": PAPER_SENSOR, "time": t, "accel": ch.values, "velocity": vel,
    }  # fmt: skip


def _rmse_vs(rec_ch, theta: np.ndarray, vehicle: Vehicle, mass: str) -> float:
    grid = TimeGrid(rec_ch.t0_s, rec_ch.dt_s, rec_ch.n_samples)
    sim = CrashModel(vehicle).simulate(theta[None, :], grid, ("a1" if mass == "m1" else "a2",))
    pred = cfc_filter(sim["a1" if mass == "m1" else "a2"][0], rec_ch.dt_s, "CFC60")
    data = cfc_filter(rec_ch.values, rec_ch.dt_s, "CFC60")
    keep = (grid.times >= 0) & (grid.times <= 0.15)
    return float(np.sqrt(np.mean((pred[keep] - data[keep]) ** 2)))


def regression_table(lsq: dict[str, float] | None, rec: Recording, channel_id: str,
                     mass: str, vehicle: Vehicle) -> dict[str, Any]:  # fmt: skip
    """Paper's regression values beside ours, each scored against the recording."""
    ch = rec.channel(channel_id)
    paper = np.array([PAPER_REGRESSION[n] for n in PARAMETER_NAMES])
    out: dict[str, Any] = {
        "paper": dict(PAPER_REGRESSION),
        "paper_rmse_cfc60_mps2": _rmse_vs(ch, paper, vehicle, mass),
    }
    mean_m2 = {}
    sets = {"paper": paper}
    if lsq:
        ours = np.array([lsq[n] for n in PARAMETER_NAMES])
        out["ours"] = {n: float(lsq[n]) for n in PARAMETER_NAMES}
        out["ours_rmse_cfc60_mps2"] = _rmse_vs(ch, ours, vehicle, mass)
        sets["ours"] = ours
    grid = TimeGrid(0.0, ch.dt_s, round(0.2 / ch.dt_s) + 1)
    for name, th in sets.items():
        r = CrashModel(vehicle).simulate(th[None, :], grid, ("a2", "v2"))
        pm = pulse_metrics(r["a2"][0], grid.dt_s, vehicle.v0_mps)
        mean_m2[name] = -float(pm.mean_accel_contact_mps2)
    out["m2_contact_mean_decel_mps2"] = mean_m2
    return out


def record_average(theta: np.ndarray, vehicle: Vehicle, t_end: float) -> np.ndarray:
    """Time-average acceleration of m1, m2 over ``[0, T]``, ``(v(T) - v0) / T`` (exact).

    Returns
    -------
    ndarray, shape (n_draws, 2)
    """
    a = state_matrices(theta, vehicle.m1_kg, vehicle.m2_kg)
    phi = propagators(a, t_end)
    v_end = phi[:, 2:4, 2] * vehicle.v0_mps + phi[:, 2:4, 3] * vehicle.v0_mps
    return (v_end - vehicle.v0_mps) / t_end


#: Definitions of "average acceleration" compared with the paper's Tables 2 and 3.
DEFINITIONS = {
    "contact": "mean over the contact phase (0 to that mass's minimum velocity)",
    "window_70_140ms": "mean over 70-140 ms after contact",
    "record_0.35s": "time average over the paper's 3500-sample record, (v(T) - v0)/T, T = 0.35 s",
    "settled": f"time average over a settled record, (v(T) - v0)/T, T = {T_SETTLED_S:.3f} s",
}


def monte_carlo_table(
    design_draws: dict[str, dict[str, np.ndarray]],
    vehicle: Vehicle,
    metrics: dict[str, dict[str, dict[str, np.ndarray]]],
) -> list[dict]:
    """Rows (design, stage, definition, mean m1, mean m2, paper m1, paper m2).

    Parameters
    ----------
    design_draws : dict
        Design -> stage (``prior``/``posterior``) -> draws (n, 4).
    vehicle : Vehicle
    metrics : dict
        Design -> stage -> :func:`bayescrash.propagation.propagate.propagate` output.
    """
    rows = []
    for d, stages in design_draws.items():
        p1, p2 = PAPER_MONTE_CARLO.get(d, (float("nan"), float("nan")))
        for stage, theta in stages.items():
            m = metrics[d][stage]
            values = {
                "contact": (m["mean_accel_m1_mps2"], m["mean_accel_m2_mps2"]),
                "window_70_140ms": (m["window_mean_accel_m1_mps2"], m["window_mean_accel_m2_mps2"]),
                "record_0.35s": tuple(record_average(theta, vehicle, T_RECORD_S).T),
                "settled": tuple(record_average(theta, vehicle, T_SETTLED_S).T),
            }
            for key, (a1, a2) in values.items():
                rows.append({"design": d, "stage": stage, "definition": key,
                             "m1_mps2": float(np.nanmean(a1)), "m2_mps2": float(np.nanmean(a2)),
                             "paper_m1_mps2": p1, "paper_m2_mps2": p2})  # fmt: skip
    return rows


def _print_table1(t1: dict) -> None:
    print("Table 1 replication (NHTSA test 15005, 2023 Honda Accord LX, 56.24 km/h)")
    for r in t1["rows"]:
        print(f"  {r['zone']}: {r['pre_test_mm']:.0f} - {r['post_test_mm']:.0f} = "
              f"{r['difference_mm']:.0f} mm")  # fmt: skip
    print(f"  mean crush dx = {t1['mean_crush_mm']:.1f} mm (paper 366.3 mm)")
    print(f"  a = V^2 / (2 dx) = {t1['energy_decel_mps2']:.1f} m/s^2 (paper 333.1 m/s^2)")


def _print_v10146(v: dict | None) -> None:
    if v is None:
        print(f"note: NHTSA v10146 not found at {v10146_dir()}; skipping its pulse metrics")
        return
    print(f"NHTSA v10146 ({v['vehicle']}, v0 = {v['v0_mps']:.3f} m/s), CFC 60 pulse metrics:")
    for cid, m in v["channels"].items():
        print(f"  {cid} {m['location']}: peak {m['peak_accel_mps2']:.1f} m/s^2 at "
              f"{m['peak_time_s'] * 1e3:.1f} ms, contact mean {m['mean_accel_contact_mps2']:.1f}, "
              f"delta-V {m['delta_v_mps']:.2f} m/s, dynamic crush {m['dynamic_crush_m']:.3f} m, "
              f"rebound {m['rebound_velocity_mps']:.2f} m/s, 3 ms clip {m['clip_3ms_mps2']:.1f}, "
              f"OLC {m['olc_mps2']:.1f} m/s^2")  # fmt: skip


def _prior_only(spec: StudySpec, rec: Recording, rng: np.random.Generator, n: int):
    from bayescrash.propagation.propagate import propagate
    from bayescrash.study.runner import analysis_grid

    grid, vehicle = analysis_grid(rec, spec.horizon_s), Vehicle.from_metadata(rec.metadata)
    draws, metrics = {}, {}
    for d in spec.designs:
        th = d.resolve(BASE_PARAMETERS).sample_prior(rng, n)
        draws[d.name] = {"prior": th}
        m = propagate(th, vehicle, grid.dt_s, grid.n_samples, spec.compartment,
                      window=spec.mean_window_s)  # fmt: skip
        metrics[d.name] = {"prior": m}
    return draws, metrics


def run_paper(
    spec: StudySpec, seed: int = 0, quick: bool = False, checkpoint: Any = None
) -> tuple[dict, Any]:
    """Run the paper study and print the replication.

    Returns
    -------
    (dict, StudyResult or None)
        The report parts (tables, sensor figures, regression, Monte Carlo) and the
        design study behind the Monte Carlo tables (None when ``calibrate = false``);
        :func:`bayescrash.report.paper.write_paper_report` writes them.
    """
    from bayescrash.study.runner import load_study_recording, run_study

    t1 = table1()
    _print_table1(t1)
    v101 = v10146_metrics()
    _print_v10146(v101)
    rec = load_study_recording(spec)
    cid = next(iter(spec.channels)) if spec.channels else rec.default_channel_id()
    mass = spec.channels[cid] if spec.channels else rec.metadata.sensor_mass_for(cid)
    sensor = sensor_figures(rec, cid)
    print(
        f"sensor {cid}: mean over samples 700-1399 = {sensor['samples_700_1399_mean_mps2']:.1f}"
        f" m/s^2 (paper -325), raw peak {sensor['raw_peak_mps2']:.0f} m/s^2 (paper -2574)"
    )
    vehicle = Vehicle.from_metadata(rec.metadata)
    result = None
    if bool(spec.extra.get("calibrate", True)):
        result = run_study(spec, seed=seed, quick=quick, checkpoint=checkpoint)
        draws = {d.name: {"prior": d.prior_draws, "posterior": d.posterior.draws}
                 for d in result.designs}  # fmt: skip
        metrics = {d.name: d.metrics for d in result.designs}
        lsq = result.designs[0].posterior.lsq
    else:
        draws, metrics = _prior_only(spec, rec, np.random.default_rng(seed), spec.prior_draws)
        lsq = None
    reg = regression_table(lsq, rec, cid, mass, vehicle)
    mc = monte_carlo_table(draws, vehicle, metrics)
    parts = {"table1": t1, "v10146": v101, "sensor": sensor, "regression": reg,
             "monte_carlo": mc, "definitions": DEFINITIONS, "t_settled_s": T_SETTLED_S,
             "channel": cid, "mass": mass, "vehicle": vehicle}  # fmt: skip
    return parts, result
