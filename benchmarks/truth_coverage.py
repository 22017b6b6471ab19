"""Predictive coverage of the diagnosed model on the truthsim calibration set.

For every recording of SET_DIR (default ``data/truth/calibration``: 50 realistic cars
made by the independent truth simulator, every real mechanism switched on) this runs
the diagnosis as a user would (``diagnose_recording``, default channel, seed 0), then
propagates the final model's posterior draws, extensions included, through
``bayescrash.propagation.propagate.propagate`` and scores the 90% intervals of the five
predicted quantities against the truth files (read only after every diagnosis):
dynamic crush, permanent crush, rebound velocity, OLC and peak compartment
deceleration (definitions: docs/truth_simulator.md). Target (issue 11): 80-97%.

Each quantity is scored twice: from the model alone (``propagate``; its permanent crush
is the front's crush when the car leaves the barrier plus the link's set,
``separation_crush_m``, as the diagnosis predicts it), and at the recorded
sensor with the model discrepancy the recording showed
(``bayescrash.propagation.sensor``: model plus conditioned ``gp`` discrepancy, the
Kennedy-O'Hagan prediction of the real process, advanced by a draw of the measurement
chain's delay; the permanent crush at the sensor is the displacement at the end of the
rebound, ``crush_at_rebound_end_m``). The model's barrier force (CFC60, as the
diagnosis reports it) is scored too: its peak and the time of the peak against the
truth's barrier force after the same filter.

Nothing is fitted to the truth and no setting is chosen here; the numbers measure the
diagnosis as it is. ``benchmarks/truth_baseline.py`` measured the same quantities for a
plain linear calibration under AR(1).

    OPENBLAS_NUM_THREADS=1 python benchmarks/truth_coverage.py [SET_DIR] [--jobs 2]
        [--channel body:m2 --channel engine:m1]

Results: ``benchmarks/results/truth/truth_coverage.json`` (``--out``); each finished case
is appended to ``OUT.cases.jsonl`` first, and a rerun skips those (``--fresh`` starts over).
"""

from __future__ import annotations

import argparse
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from truth_baseline import HORIZON_S, QUANTITIES, predicted_quantiles, quantiles

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SET = ROOT / "data" / "truth" / "calibration"
N_DRAWS = 1000  # posterior draws propagated per recording
DT_S = 1e-4


def predict_one(path: str, channels: list[str] | None = None, contact_bound: bool = False) -> dict:
    """Diagnose one recording and return its verdict and the five predictive quantiles.

    ``channels`` as the diagnosis takes them (default: the recording's primary channel);
    the first one is the sensor the at-sensor quantities are scored at. ``contact_bound``
    as ``diagnose --contact-bound``.
    """
    from bayescrash.diagnosis.run import barrier_force, diagnose_recording
    from bayescrash.propagation.propagate import propagate
    from bayescrash.propagation.sensor import sensor_kinematics, sensor_metrics

    warnings.simplefilter("ignore")
    start = time.perf_counter()
    d = diagnose_recording(path, channels=channels, seed=0, contact_bound=contact_bound)
    fit = d.ranking.final
    lik = fit.likelihood
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    rng = np.random.default_rng(0)
    idx = np.sort(rng.choice(draws.shape[0], min(N_DRAWS, draws.shape[0]), replace=False))
    theta = draws[idx, : lik.n_model]
    model = lik.model
    met = propagate(theta, model.vehicle, DT_S, round(HORIZON_S / DT_S) + 1, "m2", model=model)
    kin = sensor_kinematics(lik, draws[idx], rng, end_s=HORIZON_S)
    sensor = sensor_metrics(kin)
    # keyed as propagate's metrics, which predicted_quantiles reads; at the sensor the
    # permanent crush is the displacement at the end of the rebound
    corrected = predicted_quantiles(
        {
            "dynamic_crush_m": sensor["dynamic_crush_m"],
            "separation_crush_m": sensor["crush_at_rebound_end_m"],
            "rebound_velocity_mps": -sensor["rebound_velocity_mps"],
            "olc_mps2": sensor["olc_mps2"],
            "peak_accel_m2_mps2": -sensor["peak_decel_mps2"],
        }
    )
    bf = barrier_force(lik, theta)
    force = bf["filtered"]
    barrier = {
        "peak_N": quantiles(force.max(axis=1)),
        "peak_time_s": quantiles(bf["times"][force.argmax(axis=1)]),
    }
    out = {
        "name": Path(path).stem,
        "verdict": d.verdict,
        "mechanisms": d.mechanisms,
        "n_draws": int(theta.shape[0]),
        "stopped_by": None if fit.chain is None else fit.chain.stopped_by,
        "wall_s": time.perf_counter() - start,
    }
    return {**out, **predicted_quantiles(met), "sensor": corrected, "barrier": barrier,
            "channel_mass": lik.channels[0].obs.mass}  # fmt: skip


def truth_barrier(set_dir: Path, name: str) -> dict:
    """The truth's barrier-force peak (N) and its time (s) after CFC60."""
    from bayescrash.signal import cfc_filter

    b = json.loads((set_dir / f"{name}.truth.json").read_text())["barrier_force_kn"]
    force = cfc_filter(1e3 * np.asarray(b["values"], dtype=float), b["dt_s"], 60)
    peak_t = b["t0_s"] + b["dt_s"] * int(force.argmax())
    return {"peak_N": float(force.max()), "peak_time_s": peak_t}


def score_barrier(rows: list[dict], set_dir: Path) -> dict:
    """Coverage and median error of the barrier-force peak and its time (rows with one)."""
    rows = [r for r in rows if "barrier" in r]
    out = {"n": len(rows)}
    for q in ("peak_N", "peak_time_s"):
        truth = [truth_barrier(set_dir, r["name"])[q] for r in rows]
        pairs = list(zip([r["barrier"][q] for r in rows], truth, strict=True))
        out[q] = {
            "coverage_90": float(np.mean([p["q05"] <= t <= p["q95"] for p, t in pairs])),
            "median_rel_error_of_median": float(
                np.median([abs(p["q50"] - t) / abs(t) for p, t in pairs])
            ),
            "truth_above_interval": int(sum(t > p["q95"] for p, t in pairs)),
            "median_abs_error_of_median": float(np.median([abs(p["q50"] - t) for p, t in pairs])),
        }
    return out


def score(rows: list[dict], set_dir: Path, key: str | None = None) -> dict:
    """Coverage and median relative error of each quantity; verdict counts.

    ``key`` None scores the model-alone quantiles, ``"sensor"`` the corrected ones.
    """
    cover, rel, above = {}, {}, {}
    for q in QUANTITIES:
        inside, errors, high = [], [], 0
        for r in rows:
            truth = json.loads((set_dir / f"{r['name']}.truth.json").read_text())[q]
            p = r[q] if key is None else r[key][q]
            high += int(p is not None and truth > p["q95"])
            inside.append(p is not None and p["q05"] <= truth <= p["q95"])
            if p is not None and truth:
                errors.append(abs(p["q50"] - truth) / abs(truth))
            r.setdefault("truth", {})[q] = truth
        cover[q] = float(np.mean(inside)) if rows else None
        rel[q] = float(np.median(errors)) if errors else None
        above[q] = high
    verdicts: dict[str, int] = {}
    for r in rows:
        key = "+".join(r["mechanisms"]) or "none"
        verdicts[key] = verdicts.get(key, 0) + 1
    return {
        "n": len(rows),
        "coverage_90": cover,
        "median_rel_error_of_median": rel,
        "truth_above_interval": above,
        "mechanisms_found": dict(sorted(verdicts.items(), key=lambda kv: -kv[1])),
        "median_wall_s": float(np.median([r["wall_s"] for r in rows])) if rows else None,
    }


def main(argv: list[str] | None = None) -> int:
    """Diagnose every recording of the set, then score and print the coverage table."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("set_dir", nargs="?", type=Path, default=DEFAULT_SET)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--limit", type=int, default=None, help="only the first N recordings")
    parser.add_argument(
        "--channel",
        action="append",
        default=None,
        help="channel of the diagnosis, repeatable (e.g. body:m2 engine:m1; the first is "
        "scored at the sensor); default the recording's primary channel",
    )
    parser.add_argument(
        "--contact-bound",
        action="store_true",
        help="diagnose with first contact bounded (diagnose --contact-bound)",
    )
    parser.add_argument(
        "--fresh",
        action="store_true",
        help="forget the cases scored before (OUT.cases.jsonl)",
    )
    parser.add_argument(
        "--out", type=Path, default=ROOT / "benchmarks/results/truth/truth_coverage.json"
    )
    args = parser.parse_args(argv)
    paths = sorted(args.set_dir.glob("*.csv"))[: args.limit]
    paths = [p for p in paths if p.with_suffix(".truth.json").exists()]
    if not paths:
        parser.error(f"no recording with a NAME.truth.json in {args.set_dir}")
    # each finished case is appended to a side file, so an interrupted run resumes
    parts = args.out.with_suffix(".cases.jsonl")
    done: dict[str, dict] = {}
    if parts.exists() and not args.fresh:
        for line in parts.read_text().splitlines():
            row = json.loads(line)
            done[row["name"]] = row
    elif parts.exists():
        parts.unlink()
    todo = [p for p in paths if p.stem not in done]
    print(f"{len(paths) - len(todo)} cases already scored in {parts}", file=sys.stderr)
    parts.parent.mkdir(parents=True, exist_ok=True)
    with ProcessPoolExecutor(args.jobs) as pool:
        futures = [pool.submit(predict_one, str(p), args.channel, args.contact_bound) for p in todo]
        for k, fut in enumerate(as_completed(futures), 1):
            row = fut.result()
            with parts.open("a") as fh:
                fh.write(json.dumps(row) + "\n")
            done[row["name"]] = row
            print(f"[{k}/{len(todo)}] {row['name']} {row['verdict']} {row['wall_s']:.0f} s",
                  file=sys.stderr)  # fmt: skip
    rows = [done[p.stem] for p in paths]
    result = {
        "generated_by": f"python benchmarks/truth_coverage.py {args.set_dir} "
        + "".join(f"--channel {c} " for c in args.channel or ())
        + ("--contact-bound " if args.contact_bound else "")
        + (f"--limit {args.limit} " if args.limit else "")
        + f"({time.strftime('%Y-%m-%d')}, seed 0, default diagnosis)",
        **score(rows, args.set_dir),
        "at_sensor": {
            k: v for k, v in score(rows, args.set_dir, "sensor").items()
            if k in ("coverage_90", "median_rel_error_of_median", "truth_above_interval")
        },
        "barrier_force": score_barrier(rows, args.set_dir) if rows else None,
        "cases": rows,
    }  # fmt: skip
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(json.dumps(result, indent=1))
    print(f"\n{result['n']} recordings; mechanisms named: {result['mechanisms_found']}")
    print("quantity                       90% coverage (model / at sensor)   median rel. error")
    sensor = result["at_sensor"]
    for q in QUANTITIES:
        c, e = result["coverage_90"][q], result["median_rel_error_of_median"][q]
        cs, es = sensor["coverage_90"][q], sensor["median_rel_error_of_median"][q]
        print(
            f"{q:30s} {100 * c:9.0f} % / {100 * cs:3.0f} %   {100 * e:9.0f} % / {100 * es:3.0f} %"
        )
    bar = result["barrier_force"]
    for q in ("peak_N", "peak_time_s"):
        b = bar[q]
        print(f"barrier force {q:16s} {100 * b['coverage_90']:9.0f} %"
              f"{100 * b['median_rel_error_of_median']:22.0f} %")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
