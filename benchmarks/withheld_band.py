"""The withheld-channel velocity band: how often it holds where the truth is known.

Calibrated on one accelerometer, the model predicts the other's velocity
(:func:`bayescrash.propagation.withheld.withheld_velocity_band`): posterior draws of
the model plus sensor noise and a discrepancy drawn from its prior. On v10146 that
band held 43% (engine from the crossmember) and 10% (the other way) of the samples
from 0 to 100 ms (docs/calibration.md#predicting-a-withheld-channel). This script
measures the band on the truth simulator's calibration sets, where both channels are
recorded, and fits an allowance that makes it honest:

``run``: for every recording of SET_DIR, calibrate on the compartment alone
(``body:m2``) and predict the engine's velocity band, then the other way round
(``engine:m1`` predicting ``body``), with plastic unloading as on v10146 and the
default likelihood; append per recording and direction the band and the recorded
velocity every 1 ms (JSON lines; a rerun skips what is there).

``fit``: the split-conformal allowance of each direction, one per sample time (the
score of a car at a time is how far its recorded velocity lies outside the band; the
allowance is the ``ceil(0.9 (n + 1))``-th smallest over the n cars), merged into
``bayescrash/resources/model_form.json`` as the quantity ``withheld.velocity_mps`` by
the calibration's channel configuration.
Run it on the development set only (``python -m truthsim.make_sets --set calibration
--seed 77``).

``score``: the fraction of samples inside the band and its mean width, without and
with the bundled allowance, on another set (the report set ``data/truth/calibration``).

    OPENBLAS_NUM_THREADS=1 python benchmarks/withheld_band.py run SET_DIR --out F.jsonl
        [--jobs 2] [--limit N]
    python benchmarks/withheld_band.py fit F.jsonl [--source TEXT]
    python benchmarks/withheld_band.py score F.jsonl
"""

from __future__ import annotations

import argparse
import datetime
import json
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np

#: The calibration's configuration (model_form.channel_configuration) -> the calibrated
#: and the withheld channel (truthsim's channel names and masses).
DIRECTIONS = {"compartment": ("body:m2", "engine:m1"), "engine": ("engine:m1", "body:m2")}
EXTENSIONS = ("plastic_unloading",)


def run_one(path: str, seed: int = 1) -> list[dict]:
    """Both directions on one recording."""
    from bayescrash import calibrate, load_recording
    from bayescrash.inference.calibrate import posterior_model_draws
    from bayescrash.inference.observations import observations_from_recording
    from bayescrash.propagation.withheld import withheld_velocity_band

    warnings.simplefilter("ignore")
    rec = load_recording(path)
    rows = []
    for direction, (fitted, withheld) in DIRECTIONS.items():
        start = time.perf_counter()
        res = calibrate(rec, [fitted], extensions=EXTENSIONS, seed=seed)
        lik = res.likelihood
        draws = posterior_model_draws(res.idata, lik.parameter_names[: lik.n_model])
        obs = observations_from_recording(rec, [withheld])[0]
        band = withheld_velocity_band(
            lik.model, draws, obs, np.random.default_rng(seed), allowance_mps=0.0
        )
        rows.append(
            {
                "name": Path(path).stem,
                "direction": direction,
                "converged": bool(res.summary["converged"]),
                "wall_s": time.perf_counter() - start,
                "times": band.times.tolist(),
                "recorded": band.recorded.tolist(),
                "q05": band.q05.tolist(),
                "q95": band.q95.tolist(),
            }
        )
    return rows


def load(paths: list[Path]) -> dict[str, list[dict]]:
    """Rows of the JSON-lines files, by direction."""
    out: dict[str, list[dict]] = {d: [] for d in DIRECTIONS}
    for p in paths:
        for line in p.read_text().splitlines():
            if line.strip():
                row = json.loads(line)
                out[row["direction"]].append(row)
    return out


def cmd_run(args) -> int:
    args.out.parent.mkdir(parents=True, exist_ok=True)
    done = set()
    if args.out.exists():
        done = {json.loads(line)["name"] for line in args.out.read_text().splitlines() if line}
    paths = sorted(p for p in args.set_dir.glob("*.csv") if p.with_suffix(".truth.json").exists())
    paths = [str(p) for p in paths[: args.limit] if p.stem not in done]
    with ProcessPoolExecutor(args.jobs) as pool, args.out.open("a") as fh:
        futures = {pool.submit(run_one, p): p for p in paths}
        for fut in as_completed(futures):
            rows = fut.result()
            for row in rows:
                fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(Path(futures[fut]).stem, *(f"{r['wall_s']:.0f} s" for r in rows), flush=True)
    return 0


def cmd_fit(args) -> int:
    from bayescrash.propagation.model_form import MODEL_FORM_FILE, conformal_correction
    from bayescrash.propagation.withheld import ALLOWANCE_QUANTITY

    by = load(args.files)
    table = json.loads(MODEL_FORM_FILE.read_text()) if MODEL_FORM_FILE.exists() else {}
    entries = {}
    for configuration, rows in by.items():
        if not rows:
            continue
        # one split-conformal correction per sample time, over the cars
        lo, hi, y = (np.array([r[k] for r in rows]) for k in ("q05", "q95", "recorded"))
        q = np.array([conformal_correction(lo[:, j], hi[:, j], y[:, j]) for j in range(y.shape[1])])
        if not np.all(np.isfinite(q)):
            raise SystemExit(f"{configuration}: {len(rows)} cars are too few for 90%")
        q = np.maximum(q, 0.0)
        per_car = np.maximum(lo - y, y - hi)
        entries[configuration] = {
            "correction": float(q.mean()),
            "n": len(rows),
            "fitted_on": f"{args.source}, {datetime.date.today().isoformat()}",
            "times_s": [round(t, 6) for t in rows[0]["times"]],
            "allowance_mps": [round(float(v), 4) for v in q],
        }
        print(f"{configuration:12s} {len(rows)} cars: {np.mean(per_car <= 0):.0%} of samples "
              f"inside the band; allowance mean {q.mean():.2f} m/s, "
              f"{q[9]:.2f} at 10 ms, {q[49]:.2f} at 50 ms, {q[-1]:.2f} at 100 ms")  # fmt: skip
    table.setdefault("corrections", {})[ALLOWANCE_QUANTITY] = entries
    MODEL_FORM_FILE.write_text(json.dumps(table, indent=1) + "\n")
    print(f"written to {MODEL_FORM_FILE}")
    return 0


def cmd_score(args) -> int:
    from bayescrash.propagation.withheld import VelocityBand, bundled_allowance

    by = load(args.files)
    table = {}
    for direction, rows in by.items():
        if not rows:
            continue
        q = bundled_allowance(direction, np.asarray(rows[0]["times"]))
        bands = [
            VelocityBand(*(np.asarray(r[k]) for k in ("times", "recorded", "q05", "q95")), q)
            for r in rows
        ]
        inside = [b.coverage_posterior for b in bands]
        inside_q = [b.coverage for b in bands]
        table[direction] = {
            "n_cars": len(rows),
            "allowance_mean_mps": float(q.mean()),
            "inside_band": float(np.mean(inside)),
            "inside_band_with_allowance": float(np.mean(inside_q)),
            "cars_with_80pct_inside": int(np.sum(np.asarray(inside) >= 0.8)),
            "cars_with_80pct_inside_with_allowance": int(np.sum(np.asarray(inside_q) >= 0.8)),
            "mean_width_mps": float(np.mean([np.mean(b.q95 - b.q05) for b in bands])),
            "mean_width_with_allowance_mps": float(np.mean([b.mean_width for b in bands])),
        }
    table["generated_by"] = (
        f"python benchmarks/withheld_band.py score {' '.join(str(f) for f in args.files)}, "
        f"{datetime.date.today().isoformat()}"
    )
    print(json.dumps(table, indent=1))
    if args.json:
        args.json.write_text(json.dumps(table, indent=1) + "\n")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run")
    r.add_argument("set_dir", type=Path)
    r.add_argument("--out", type=Path, required=True)
    r.add_argument("--jobs", type=int, default=2)
    r.add_argument("--limit", type=int, default=None)
    f = sub.add_parser("fit")
    f.add_argument("files", nargs="+", type=Path)
    f.add_argument("--source", required=True, help="what the rows were measured on")
    s = sub.add_parser("score")
    s.add_argument("files", nargs="+", type=Path)
    s.add_argument("--json", type=Path, default=None)
    args = p.parse_args(argv)
    return {"run": cmd_run, "fit": cmd_fit, "score": cmd_score}[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
