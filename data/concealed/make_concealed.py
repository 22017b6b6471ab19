"""Generate concealed-effect recordings: the paper's model plus one hidden mechanism plus noise.

Each recording is the paper's two-mass model with (at most) one physics extension,
seen by one accelerometer (on m1 or m2) with white or AR(1) noise. The mechanism's
parameter is tuned by bisection so that the RMS of (signal with the mechanism - the
same base parameters without it) is a target ratio in [1.2, 2.0] times the noise RMS:
the effect is there but not visible by eye. ``contact_separation`` has no parameter;
its noise level is set from the effect instead, and base parameters are redrawn until
that noise level is realistic (1-5 % of the peak).

Usage::

    python data/concealed/make_concealed.py                      # the committed set
    python data/concealed/make_concealed.py --seed 101 --out data/concealed-dev

Outputs per recording ``NAME.csv`` + ``NAME.json`` (sidecar, no truth in it) and
``NAME.truth.json``; ``truth_index.csv`` lists every recording's truth (scoring only).
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from bayescrash.inference.synthetic import (
    SensorNoise,
    bisect_log,
    build_recording,
    fit_linear_ls,
    rms,
)
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.paper import PAPER_REGRESSION
from bayescrash.model.physics import candidate_names, mechanism_of
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import RecordingMetadata, write_recording_csv
from bayescrash.signal.grid import TimeGrid

HERE = Path(__file__).resolve().parent
DEFAULT_SEED = 20260
# the seven mechanisms of CONVENTIONS.md, in its order, each in its own form (a second
# form such as rate_hardening is not drawn: this set was made before it existed)
MECHANISMS = tuple(n for n in candidate_names() if mechanism_of(n) == n)
TARGET_RATIO = (1.2, 2.0)
NOISE_FRACTION = (0.01, 0.05)  # noise RMS over the peak |acceleration|
MAX_LS_RATIO = 1.6
MAX_ATTEMPTS = 60
#: Largest hidden sensor time constant (s): beyond ~5 ms a filter flattens the pulse so
#: much that a noise level set from the unfiltered peak would swamp it.
MAX_FILTER_TAU_S = 0.005


def _draw_setup(rng: np.random.Generator) -> dict:
    """Vehicle, grid, sensor, noise kind and base parameters of one recording."""
    mass = round(float(rng.uniform(1100.0, 2600.0)), 1)
    front = float(rng.uniform(0.15, 0.35))
    m1 = round(mass * front, 1)
    kind = "ar1" if rng.random() < 0.5 else "white"
    grid_choice = int(rng.integers(3))
    t0, n = ((-0.05, 3500), (-0.05, 3000), (-0.02, 3500))[grid_choice]
    return {
        "test_mass_kg": mass,
        "m1_kg": m1,
        "m2_kg": round(mass - m1, 1),
        "impact_speed_kmh": round(float(rng.uniform(40.0, 64.0)), 2),
        "sensor_mass": "m1" if rng.random() < 0.4 else "m2",
        "noise_kind": kind,
        "rho": round(float(rng.uniform(0.3, 0.95)), 3) if kind == "ar1" else 0.0,
        "grid": {"t0_s": t0, "dt_s": 1e-4, "n_samples": n},
        "base": {
            "k1": float(np.exp(rng.uniform(np.log(0.8e6), np.log(5e6)))),
            "k2": float(np.exp(rng.uniform(np.log(0.8e6), np.log(5e6)))),
            "c1": float(np.exp(rng.uniform(np.log(5e4), np.log(3.5e5)))),
            "c2": float(np.exp(rng.uniform(np.log(2e3), np.log(6e4)))),
        },
    }


def _signal(setup: dict, mechanism: str, ext: dict[str, float]) -> np.ndarray:
    """Noise-free acceleration of the sensor mass with ``mechanism`` at ``ext`` values."""
    vehicle = Vehicle(setup["m1_kg"], setup["m2_kg"], setup["impact_speed_kmh"] / 3.6)
    model = CrashModel(vehicle, () if mechanism == "none" else (mechanism,))
    values = {**setup["base"], **ext}
    theta = np.array([[values[n] for n in model.parameter_names]])
    key = "a1" if setup["sensor_mass"] == "m1" else "a2"
    return model.simulate(theta, TimeGrid(**setup["grid"]), (key,))[key][0]


def _link_closure(setup: dict) -> float:
    vehicle = Vehicle(setup["m1_kg"], setup["m2_kg"], setup["impact_speed_kmh"] / 3.6)
    theta = np.array([[setup["base"][n] for n in ("k1", "k2", "c1", "c2")]])
    r = CrashModel(vehicle).simulate(theta, TimeGrid(**setup["grid"]), ("x1", "x2"))
    return float(np.max(r["x2"][0] - r["x1"][0]))


def _tune(
    rng: np.random.Generator, setup: dict, mechanism: str, base_sig: np.ndarray, noise: float
):
    """Mechanism parameters giving an effect of a target ratio, or None if unreachable."""
    target = float(rng.uniform(*TARGET_RATIO))

    def effect(ext: dict[str, float]) -> float:
        return rms(_signal(setup, mechanism, ext) - base_sig) / noise

    if mechanism == "plastic_unloading":
        make, lo, hi = (lambda p: {"unload_ratio": 1.0 + p}), 1e-4, 199.0
    elif mechanism == "time_offset":
        sign = 1.0 if rng.random() < 0.5 else -1.0
        make, lo, hi = (lambda p: {"t_offset_s": sign * p}), 1e-7, 0.02
    elif mechanism == "bottoming_out":
        gap = float(rng.uniform(0.4, 0.85)) * _link_closure(setup)
        if gap <= 1e-3:
            return None
        make, lo, hi = (lambda p: {"gap_m": gap, "bottoming_ratio": p}), 1e-5, 200.0
    elif mechanism == "progressive_stiffness":
        sign = 1.0 if rng.random() < 0.5 else -1.0
        make, lo, hi = (lambda p: {"stiffness_beta": sign * p}), 1e-5, 10.0 if sign > 0 else 0.9
    elif mechanism == "quadratic_damping":
        make, lo, hi = (lambda p: {"quad_damping": p}), 1e-3, 1e5
    elif mechanism == "sensor_filter":
        make, lo, hi = (lambda p: {"filter_tau_s": p}), 1e-7, MAX_FILTER_TAU_S
    else:
        raise ValueError(mechanism)
    if effect(make(hi)) < target or effect(make(lo)) > target:
        return None
    p = bisect_log(lambda q: effect(make(q)), target, lo, hi)
    ext = make(p)
    return ext, target, effect(ext)


def make_one(seed: int, job: int, mechanism: str) -> tuple[dict, np.ndarray]:
    """Truth and noisy signal of job ``job`` (deterministic in ``seed`` and ``job``)."""
    rng = np.random.default_rng([seed, job])
    for attempt in range(MAX_ATTEMPTS):
        setup = _draw_setup(rng)
        base_sig = _signal(setup, "none", {})
        peak = float(np.max(np.abs(base_sig)))
        if mechanism == "contact_separation":
            target = float(rng.uniform(*TARGET_RATIO))
            clean = _signal(setup, mechanism, {})
            noise = rms(clean - base_sig) / target
            if not NOISE_FRACTION[0] * peak <= noise <= NOISE_FRACTION[1] * peak:
                continue
            ext, ratio = {}, target
        else:
            noise = float(rng.uniform(*NOISE_FRACTION)) * peak
            if mechanism == "none":
                ext, target, ratio = {}, 0.0, 0.0
            else:
                tuned = _tune(rng, setup, mechanism, base_sig, noise)
                if tuned is None:
                    continue
                ext, target, ratio = tuned
            clean = _signal(setup, mechanism, ext)
        model = SensorNoise(setup["noise_kind"], noise, setup["rho"])
        signal = clean + model.sample(rng, setup["grid"]["n_samples"])
        b = setup["base"]
        truth_base = [b["k1"], b["k2"], b["c1"], b["c2"]]
        paper = [PAPER_REGRESSION[k] for k in ("k1", "k2", "c1", "c2")]
        starts = [truth_base, paper, [2e6, 1.5e6, 1e5, 1.5e4]]
        vehicle = Vehicle(setup["m1_kg"], setup["m2_kg"], setup["impact_speed_kmh"] / 3.6)
        fit = fit_linear_ls(
            signal, TimeGrid(**setup["grid"]), vehicle, setup["sensor_mass"], starts
        )
        ls_ratio = fit.rmse_mps2 / rms(signal - clean)
        if ls_ratio > MAX_LS_RATIO:
            continue
        truth = {
            "mechanism": mechanism,
            "mechanism_parameters": ext,
            "base_parameters": setup["base"],
            **{k: setup[k] for k in ("test_mass_kg", "m1_kg", "m2_kg", "impact_speed_kmh")},
            "sensor_mass": setup["sensor_mass"],
            "grid": setup["grid"],
            "noise": model.as_dict(),
            "noise_rms_realised_mps2": rms(signal - clean),
            "peak_abs_accel_mps2": peak,
            "target_effect_ratio": target,
            "effect_noise_rms_ratio": ratio,
            "ls_fit": {
                "k1": fit.theta[0],
                "k2": fit.theta[1],
                "c1": fit.theta[2],
                "c2": fit.theta[3],
            },
            "ls_rmse_mps2": fit.rmse_mps2,
            "ls_rmse_noise_ratio": ls_ratio,
            "seed": seed,
            "job": job,
            "attempt": attempt,
        }
        return truth, signal
    raise RuntimeError(f"job {job} ({mechanism}): no concealed setup in {MAX_ATTEMPTS} draws")


def jobs(seed: int, per_mechanism: int, n_none: int) -> list[str]:
    """Mechanism of each recording, in (seeded) shuffled order: index i is ``concealed_i``."""
    names = [m for m in MECHANISMS for _ in range(per_mechanism)] + ["none"] * n_none
    order = np.random.default_rng(seed).permutation(len(names))
    return [names[i] for i in order]


def write_one(out: Path, name: str, truth: dict, signal: np.ndarray) -> None:
    """Write ``NAME.csv``, ``NAME.json`` (no truth) and ``NAME.truth.json``."""
    meta = RecordingMetadata(
        test_mass_kg=truth["test_mass_kg"],
        impact_speed_mps=truth["impact_speed_kmh"] / 3.6,
        title=f"Concealed-effect recording {name}",
        m1_kg=truth["m1_kg"],
        m2_kg=truth["m2_kg"],
        sensor_mass=truth["sensor_mass"],
        filter="none",
        source=f"synthetic, bayescrash data/concealed/make_concealed.py ({name})",
    )
    rec = build_recording(TimeGrid(**truth["grid"]), {"accel": signal}, meta)
    _, side_path = write_recording_csv(rec, out / f"{name}.csv")
    side = json.loads(side_path.read_text(encoding="utf-8"))
    side.pop("impact_speed_mps")
    side.pop("static_crush_mm", None)
    side = {
        "test_mass_kg": side.pop("test_mass_kg"),
        "impact_speed_kmh": truth["impact_speed_kmh"],
        **side,
    }
    side_path.write_text(json.dumps(side, indent=2) + "\n", encoding="utf-8")
    (out / f"{name}.truth.json").write_text(json.dumps(truth, indent=2) + "\n", encoding="utf-8")


INDEX_COLUMNS = (
    "name", "mechanism", "parameters", "effect_noise_rms_ratio", "ls_rmse_noise_ratio",
    "sensor_mass", "test_mass_kg", "m1_fraction", "impact_speed_kmh", "noise_kind", "rho",
    "noise_rms_mps2", "t0_s", "n_samples",
)  # fmt: skip


def generate(
    out: Path, seed: int = DEFAULT_SEED, per_mechanism: int = 3, n_none: int = 3,
    limit: int | None = None, verbose: bool = False,
) -> list[dict]:  # fmt: skip
    """Generate the set into ``out``; return the index rows (``limit``: first N only)."""
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    for job, mechanism in enumerate(jobs(seed, per_mechanism, n_none)[:limit]):
        name = f"concealed_{job:03d}"
        truth, signal = make_one(seed, job, mechanism)
        write_one(out, name, truth, signal)
        params = ";".join(f"{k}={v:.6g}" for k, v in truth["mechanism_parameters"].items())
        rows.append({
            "name": name, "mechanism": mechanism, "parameters": params,
            "effect_noise_rms_ratio": round(truth["effect_noise_rms_ratio"], 3),
            "ls_rmse_noise_ratio": round(truth["ls_rmse_noise_ratio"], 3),
            "sensor_mass": truth["sensor_mass"], "test_mass_kg": truth["test_mass_kg"],
            "m1_fraction": round(truth["m1_kg"] / truth["test_mass_kg"], 3),
            "impact_speed_kmh": truth["impact_speed_kmh"], "noise_kind": truth["noise"]["kind"],
            "rho": truth["noise"]["rho"], "noise_rms_mps2": round(truth["noise"]["rms_mps2"], 3),
            "t0_s": truth["grid"]["t0_s"], "n_samples": truth["grid"]["n_samples"],
        })  # fmt: skip
        if verbose:
            print(", ".join(f"{k}={rows[-1][k]}" for k in INDEX_COLUMNS[:5]), flush=True)
    with (out / "truth_index.csv").open("w", newline="", encoding="utf-8") as fh:
        writer = csv.DictWriter(fh, fieldnames=INDEX_COLUMNS, lineterminator="\n")
        writer.writeheader()
        writer.writerows(rows)
    return rows


def main(argv: list[str] | None = None) -> int:
    """Command line: ``make_concealed.py [--seed N] [--out DIR] [--per-mechanism K]``."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seed", type=int, default=DEFAULT_SEED)
    parser.add_argument("--out", type=Path, default=HERE)
    parser.add_argument("--per-mechanism", type=int, default=3)
    parser.add_argument("--none", type=int, default=3, help="recordings with no mechanism")
    parser.add_argument("--limit", type=int, default=None, help="write only the first N")
    args = parser.parse_args(argv)
    generate(args.out, args.seed, args.per_mechanism, args.none, args.limit, verbose=True)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
