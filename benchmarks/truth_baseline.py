"""Honest baseline: today's diagnosis and calibration, unchanged, on the truthsim sets.

Runs ``python -m bayescrash.diagnose`` on every recording of ``data/truth/concealed``
and ``python -m bayescrash.calibrate`` on every recording of ``data/truth/calibration``
(default settings; only ``--no-report`` / ``--no-figures`` to skip the figures), one
process at a time, then scores the outputs against the truth files:

- top-1 accuracy per mechanism (single-mechanism cases: verdict == mechanism);
- false alarms on the "none" cases (verdict != none);
- both-found rate on the two-mechanism cases (both names in ``mechanisms``);
- 90 % predictive coverage of dynamic crush, permanent crush, rebound velocity, OLC
  and peak compartment deceleration on the calibration set. ``calibrate`` does not
  output predictive spreads of these, so the 5 %/95 % quantiles are computed from the
  posterior draws in ``posterior.nc`` with the package's own public forward model,
  ``bayescrash.propagation.propagate.propagate`` (as ``bayescrash/study/runner.py`` does).

Resumable: a case whose ``diagnosis.json`` / ``summary.json`` exists is skipped. The
work order interleaves the sets (round-robin over mechanisms, one calibration per two
diagnoses) so that a partial run still scores every class. Outputs:
``benchmarks/results/truth/truth_baseline.json`` and ``truth_baseline.md``.

    OMP_NUM_THREADS=1 NUMBA_NUM_THREADS=1 PYTHONPATH=. \\
        nohup python benchmarks/truth_baseline.py > benchmarks/results/truth/truth_baseline.log &
    python benchmarks/truth_baseline.py --score-only      # score what has finished
"""

from __future__ import annotations

import argparse
import csv
import json
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
CONCEALED = ROOT / "data" / "truth" / "concealed"
CALIBRATION = ROOT / "data" / "truth" / "calibration"
RUNS = ROOT / "benchmarks" / "results" / "truth" / "truth_baseline_runs"
RESULTS = ROOT / "benchmarks" / "results" / "truth"  # not a README benchmark row
MECHANISMS = (
    "plastic_unloading", "contact_separation", "time_offset", "bottoming_out",
    "progressive_stiffness", "quadratic_damping", "sensor_filter",
)  # fmt: skip
QUANTITIES = (
    "dynamic_crush_m", "permanent_crush_m", "rebound_velocity_mps", "olc_mps2",
    "peak_compartment_decel_mps2",
)  # fmt: skip
N_DRAWS = 2000  # posterior draws propagated per calibration case
HORIZON_S = 0.3


def _index(folder: Path) -> list[dict]:
    if not (folder / "truth_index.csv").exists():
        return []
    with (folder / "truth_index.csv").open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def work_order(concealed: list[dict], calibration: list[dict]) -> list[tuple[str, str]]:
    """(task, name) pairs: diagnoses round-robin over classes, one calibration per two."""
    groups: dict[str, list[str]] = defaultdict(list)
    for row in concealed:
        groups[row["mechanisms"]].append(row["name"])
    keys = sorted(groups, key=lambda k: (k.count("+"), k))
    diag = []
    while any(groups[k] for k in keys):
        diag += [("diagnose", groups[k].pop(0)) for k in keys if groups[k]]
    cal = [("calibrate", row["name"]) for row in calibration]
    out = []
    while diag or cal:
        out += [diag.pop(0) for _ in range(2) if diag]
        if cal:
            out.append(cal.pop(0))
    return out


def run_one(task: str, name: str) -> None:
    """Run one CLI job unless its output exists (errors are logged, not raised)."""
    folder = CONCEALED if task == "diagnose" else CALIBRATION
    out = RUNS / task / name
    marker = out / ("diagnosis.json" if task == "diagnose" else "summary.json")
    if marker.exists():
        return
    cmd = [sys.executable, "-m", f"bayescrash.{task}", str(folder / f"{name}.csv"),
           "--out", str(out), "--seed", "0",
           "--no-report" if task == "diagnose" else "--no-figures"]  # fmt: skip
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    (out / "run.log").write_text(
        f"$ {' '.join(cmd)}\nexit {proc.returncode}, {wall:.1f} s\n{proc.stdout}\n{proc.stderr}"
    )
    print(f"{time.strftime('%H:%M:%S')} {task} {name}: exit {proc.returncode}, {wall:.0f} s",
          flush=True)  # fmt: skip


def score_concealed(rows: list[dict]) -> dict:
    """Scores of the finished diagnoses."""
    per = {m: {"n": 0, "correct": 0, "verdicts": {}} for m in MECHANISMS}
    none = {"n": 0, "false_alarms": 0, "verdicts": {}}
    pairs = {"n": 0, "both_found": 0, "one_found": 0, "cases": []}
    failed, cases = [], []
    for row in rows:
        path = RUNS / "diagnose" / row["name"] / "diagnosis.json"
        if not path.exists():
            if (RUNS / "diagnose" / row["name"] / "run.log").exists():
                failed.append(row["name"])
            continue
        d = json.loads(path.read_text())
        verdict, found = d["verdict"], set(d.get("mechanisms", []))
        truth = row["mechanisms"].split("+") if row["mechanisms"] != "none" else []
        cases.append({"name": row["name"], "truth": row["mechanisms"], "verdict": verdict,
                      "mechanisms": sorted(found), "wall_s": d.get("wall_s")})  # fmt: skip
        if not truth:
            none["n"] += 1
            none["false_alarms"] += verdict != "none"
            none["verdicts"][verdict] = none["verdicts"].get(verdict, 0) + 1
        elif len(truth) == 1:
            p = per[truth[0]]
            p["n"] += 1
            p["correct"] += verdict == truth[0]
            p["verdicts"][verdict] = p["verdicts"].get(verdict, 0) + 1
        else:
            pairs["n"] += 1
            hit = len(set(truth) & found)
            pairs["both_found"] += hit == len(truth)
            pairs["one_found"] += hit >= 1
            pairs["cases"].append({"name": row["name"], "truth": truth, "verdict": verdict,
                                   "mechanisms": sorted(found)})  # fmt: skip
    n_single = sum(p["n"] for p in per.values())
    correct = sum(p["correct"] for p in per.values())
    return {
        "per_mechanism": per, "none": none, "pairs": pairs, "failed": failed, "cases": cases,
        "single_n": n_single, "single_correct": correct,
        "top1_accuracy": correct / n_single if n_single else None,
    }  # fmt: skip


def predictive(name: str) -> dict | None:
    """5/50/95 % predictive quantiles of the five quantities from ``posterior.nc``."""
    import arviz as az

    from bayescrash.model.vehicle import Vehicle
    from bayescrash.propagation.propagate import propagate

    out = RUNS / "calibrate" / name
    if not (out / "posterior.nc").exists():
        return None
    side = json.loads((CALIBRATION / f"{name}.json").read_text())
    post = az.from_netcdf(out / "posterior.nc").posterior
    theta = np.column_stack([np.asarray(post[k]).reshape(-1) for k in ("k1", "k2", "c1", "c2")])
    idx = np.random.default_rng(0).choice(theta.shape[0], min(N_DRAWS, theta.shape[0]), False)
    theta = theta[np.sort(idx)]
    vehicle = Vehicle(side["m1_kg"], side["m2_kg"], side["impact_speed_kmh"] / 3.6)
    dt = 1e-4
    met = propagate(theta, vehicle, dt, round(HORIZON_S / dt) + 1, "m2")
    summary = json.loads((out / "summary.json").read_text())
    res = {"converged": bool(summary.get("converged")), "n_draws": int(theta.shape[0])}
    return {**res, **predicted_quantiles(met)}


def predicted_quantiles(met: dict[str, np.ndarray]) -> dict[str, dict | None]:
    """5/50/95 % quantiles of the five truth quantities from ``propagate`` metrics.

    ``met`` holds ``propagate``'s metrics of the draws (compartment ``m2``); the
    permanent crush is the crush at which the car leaves the barrier, as the diagnosis
    predicts it (``separation_crush_m``); the rebound is taken as a speed and the peak
    deceleration as a positive number, as the truth files give them. A quantity with no
    finite draw is None.
    """
    values = {
        "dynamic_crush_m": met["dynamic_crush_m"],
        "permanent_crush_m": met["separation_crush_m"],
        "rebound_velocity_mps": np.abs(met["rebound_velocity_mps"]),
        "olc_mps2": met["olc_mps2"],
        "peak_compartment_decel_mps2": -met["peak_accel_m2_mps2"],
    }
    return {q: quantiles(x) for q, x in values.items()}


def quantiles(x: np.ndarray) -> dict | None:
    """5/50/95 % quantiles of the finite values of ``x`` and their count (None if none)."""
    x = np.asarray(x, dtype=float)
    x = x[np.isfinite(x)]
    if not x.size:
        return None
    q05, q50, q95 = (float(v) for v in np.quantile(x, [0.05, 0.5, 0.95]))
    return {"q05": q05, "q50": q50, "q95": q95, "n_finite": int(x.size)}


def score_calibration(rows: list[dict]) -> dict:
    """90 % predictive coverage of the five quantities over the finished calibrations."""
    cases = []
    for row in rows:
        pred = predictive(row["name"])
        if pred is None:
            continue
        truth = json.loads((CALIBRATION / f"{row['name']}.truth.json").read_text())
        entry = {"name": row["name"], "converged": pred["converged"]}
        for q in QUANTITIES:
            p, t = pred[q], truth[q]
            inside = p is not None and t is not None and p["q05"] <= t <= p["q95"]
            entry[q] = {"truth": t, **(p or {}), "covered": bool(inside)}
        cases.append(entry)
    cover = {q: (sum(c[q]["covered"] for c in cases) / len(cases) if cases else None)
             for q in QUANTITIES}  # fmt: skip
    rel = {
        q: (float(np.median([abs(c[q]["q50"] - c[q]["truth"]) / abs(c[q]["truth"])
                             for c in cases if c[q].get("q50") is not None and c[q]["truth"]]))
            if cases else None)
        for q in QUANTITIES
    }  # fmt: skip
    return {"n": len(cases), "coverage_90": cover, "median_rel_error_of_median": rel,
            "n_converged": sum(c["converged"] for c in cases), "cases": cases}  # fmt: skip


def _pct(a: int, b: int) -> str:
    return f"{a}/{b} ({100.0 * a / b:.0f} %)" if b else "0/0 (not run)"


def markdown(con: dict, cal: dict, n_con: int, n_cal: int) -> str:
    """The tables of ``docs/truth_simulator.md``."""
    lines = [
        f"Based on {con['single_n'] + con['none']['n'] + con['pairs']['n']} of {n_con} "
        f"concealed diagnoses and {cal['n']} of {n_cal} calibrations finished.",
        "",
        "| truth | cases | top-1 correct | verdicts |",
        "|---|---|---|---|",
    ]
    for m, p in con["per_mechanism"].items():
        v = ", ".join(f"{k} {n}" for k, n in sorted(p["verdicts"].items()))
        lines.append(f"| {m} | {p['n']} | {_pct(p['correct'], p['n'])} | {v} |")
    nv = ", ".join(f"{k} {n}" for k, n in sorted(con["none"]["verdicts"].items()))
    lines.append(f"| none (false alarms) | {con['none']['n']} | "
                 f"{_pct(con['none']['n'] - con['none']['false_alarms'], con['none']['n'])} "
                 f"correct, {con['none']['false_alarms']} false alarms | {nv} |")  # fmt: skip
    pr = con["pairs"]
    lines += [
        "",
        f"- top-1 accuracy (single mechanism): {_pct(con['single_correct'], con['single_n'])}",
        f"- false alarms on none: {_pct(con['none']['false_alarms'], con['none']['n'])}",
        f"- two mechanisms, both found: {_pct(pr['both_found'], pr['n'])}; "
        f"at least one found: {_pct(pr['one_found'], pr['n'])}",
        f"- diagnoses that failed (no diagnosis.json): {len(con['failed'])}",
        "",
        f"90 % predictive coverage on the calibration set ({cal['n']} cases, "
        f"{cal['n_converged']} converged):",
        "",
        "| quantity | coverage of 90 % interval | median relative error of the median |",
        "|---|---|---|",
    ]
    for q in QUANTITIES:
        c, r = cal["coverage_90"][q], cal["median_rel_error_of_median"][q]
        lines.append(f"| {q} | {'-' if c is None else f'{100 * c:.0f} %'} | "
                     f"{'-' if r is None else f'{100 * r:.0f} %'} |")  # fmt: skip
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    """Run (unless --score-only) and score."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--score-only", action="store_true")
    args = parser.parse_args(argv)
    if not args.score_only:
        done: set[tuple[str, str]] = set()
        while True:  # re-plan after every job: resumable, and robust to a set appearing late
            todo = [j for j in work_order(_index(CONCEALED), _index(CALIBRATION)) if j not in done]
            if not todo:
                break
            run_one(*todo[0])
            done.add(todo[0])
    con_rows, cal_rows = _index(CONCEALED), _index(CALIBRATION)
    con, cal = score_concealed(con_rows), score_calibration(cal_rows)
    RESULTS.mkdir(parents=True, exist_ok=True)
    result = {"concealed": con, "calibration": cal, "n_concealed": len(con_rows),
              "n_calibration": len(cal_rows)}  # fmt: skip
    (RESULTS / "truth_baseline.json").write_text(json.dumps(result, indent=1) + "\n")
    md = markdown(con, cal, len(con_rows), len(cal_rows))
    (RESULTS / "truth_baseline.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    sys.exit(main())
