"""Model-form allowance of predicted quantities: fitted on one set, scored on another.

The diagnosis predicts the barrier force from the lumped model's posterior: its interval
is as wide as the parameters' uncertainty, but the two-mass force differs from a real
front's by more than that. Its predictions at the compartment sensor (model plus
conditioned discrepancy) read the recorded pulse closely, but the recording is not the
structure (mount, anti-alias filter) and the permanent crush read at the end of the
rebound is not the crush after springback (docs/calibration.md#model-form-allowance).
This script measures how much, with the truth simulator's truths as the reference:

``run``: diagnose every recording of SET_DIR with the defaults (or ``--channel ...``)
and append, per recording, the reported 90% interval and mean of the barrier force
peak, of its time and of the permanent crush (``predicted.spreads``) and of the
compartment sensor's metrics
(``predicted.at_sensor``), the named mechanisms and the truths (the barrier force's
CFC60 peak and time; the quantities of ``SENSOR_TRUTH``; read after the diagnosis),
to OUT (JSON lines; a rerun skips the recordings already there).

``fit``: the split-conformal corrections (conformalized quantile regression, Romano,
Patterson and Candes 2019) of those intervals, per channel configuration (and, for a
quantity of ``model_form.STRATA``, per stratum of the named mechanisms), written to
``bayescrash/resources/model_form.json``; entries the rows do not refit are kept. Run
it on the development sets only (``python -m truthsim.make_sets --set calibration
--seed 77`` and ``--seed 78``; the bundled table is fitted on both, 96 cars per
configuration).

``score``: coverage of the reported intervals, and of the same intervals widened by
the bundled corrections, on another set (the report set ``data/truth/calibration``),
by configuration.

``compare``: the bundled symmetric correction (one amount for both sides,
``model_form.conformal_correction``) against per-side corrections (``per_side``: each
side at half the miss rate, so an interval that errs one way is moved as well as
widened), fitted on some rows and scored on others: the development sets cross-fitted
(seed 77 -> 78 and back) to choose, then the report set once, with v10146's diagnoses
(``--diagnosis``). Tried and not adopted: docs/calibration.md#model-form-allowance.

    OPENBLAS_NUM_THREADS=1 python benchmarks/model_form_allowance.py run SET_DIR --out F.jsonl
        [--channel body:m2 --channel engine:m1] [--jobs 2] [--limit N]
    python benchmarks/model_form_allowance.py fit F.jsonl [G.jsonl ...] [--source TEXT]
    python benchmarks/model_form_allowance.py score F.jsonl [G.jsonl ...]
    python benchmarks/model_form_allowance.py compare --fit F.jsonl ... --on G.jsonl ... [--out J]
"""

from __future__ import annotations

import argparse
import datetime
import json
import math
import sys
import time
import warnings
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path

import numpy as np
from truth_coverage import truth_barrier

BARRIER_QUANTITIES = ("barrier_force_peak_N", "barrier_force_peak_time_s")
#: Predictions of the model alone (``predicted.spreads``) -> the truth file's quantity.
MODEL_TRUTH = {"permanent_crush_m": "permanent_crush_m"}
#: At-sensor metric of the compartment channel -> the truth file's quantity.
SENSOR_TRUTH = {
    "peak_decel_mps2": "peak_compartment_decel_mps2",
    "dynamic_crush_m": "dynamic_crush_m",
    "crush_at_rebound_end_m": "permanent_crush_m",
    "rebound_velocity_mps": "rebound_velocity_mps",
    "olc_mps2": "olc_mps2",
    "time_zero_velocity_s": "time_zero_velocity_recording_clock_s",
}
#: Predictions of the model alone (not at a sensor).
MODEL_QUANTITIES = BARRIER_QUANTITIES + tuple(MODEL_TRUTH)
QUANTITIES = MODEL_QUANTITIES + tuple(f"at_sensor.{m}" for m in SENSOR_TRUTH)


def run_one(path: str, channels: list[str] | None) -> dict:
    """Diagnose one recording; its predicted intervals and the truth's values."""
    from bayescrash.diagnosis.run import diagnose_recording
    from bayescrash.propagation.model_form import channel_configuration

    warnings.simplefilter("ignore")
    start = time.perf_counter()
    d = diagnose_recording(path, channels=channels, seed=0)
    pred = d.predicted
    truth = truth_barrier(Path(path).parent, Path(path).stem)
    row = {
        "name": Path(path).stem,
        "configuration": channel_configuration(d.ranking.final.likelihood),
        "mechanisms": d.mechanisms,
        "wall_s": time.perf_counter() - start,
    }
    for q, t in zip(BARRIER_QUANTITIES, ("peak_N", "peak_time_s"), strict=True):
        s = pred["spreads"][q]
        row[q] = {"q05": s["q05"], "q95": s["q95"], "mean": s["mean"], "truth": truth[t]}
    truths = json.loads(Path(path).with_suffix(".truth.json").read_text())
    for q, key in MODEL_TRUTH.items():
        s = pred["spreads"][q]
        row[q] = {"q05": s["q05"], "q95": s["q95"], "mean": s["mean"], "truth": truths[key]}
    sensors = [v for v in pred["at_sensor"].values() if v["mass"] == "m2"]
    if sensors:
        for metric, key in SENSOR_TRUTH.items():
            s = sensors[0][metric]
            row[f"at_sensor.{metric}"] = {"q05": s["q05"], "q95": s["q95"], "mean": s["mean"],
                                          "truth": truths[key]}  # fmt: skip
    return row


def _finite(entry: dict | None) -> bool:
    """Whether a row has this quantity with a finite interval and truth."""
    if entry is None:
        return False
    return all(entry[k] is not None and np.isfinite(entry[k]) for k in ("q05", "q95", "truth"))


def read_rows(files: list[str]) -> list[dict]:
    rows = []
    for f in files:
        rows += [json.loads(line) for line in Path(f).read_text().splitlines() if line.strip()]
    return rows


def cmd_run(args) -> int:
    paths = [p for p in sorted(Path(args.set_dir).glob("*.csv"))
             if p.with_suffix(".truth.json").exists()][: args.limit]  # fmt: skip
    out = Path(args.out)
    done = {r["name"] for r in read_rows([str(out)])} if out.exists() else set()
    todo = [str(p) for p in paths if p.stem not in done]
    print(f"{len(todo)} to diagnose ({len(done)} already in {out})", flush=True)
    with out.open("a") as fh, ProcessPoolExecutor(args.jobs) as pool:
        futures = {pool.submit(run_one, p, args.channel): p for p in todo}
        for i, fut in enumerate(as_completed(futures), 1):
            row = fut.result()
            fh.write(json.dumps(row) + "\n")
            fh.flush()
            print(f"  [{i}/{len(todo)}] {row['name']} {'+'.join(row['mechanisms']) or 'none'} "
                  f"({row['wall_s']:.0f} s)", flush=True)  # fmt: skip
    return 0


def _groups(rows: list[dict], q: str) -> dict[str, list[dict]]:
    """Rows with a finite interval and truth of ``q``, by their correction's key
    (configuration, and stratum for a stratified quantity)."""
    from bayescrash.propagation.model_form import allowance_key

    out: dict[str, list[dict]] = {}
    for r in rows:
        if _finite(r.get(q)):
            key = allowance_key(q, r["configuration"], r["mechanisms"])
            out.setdefault(key, []).append(r)
    return dict(sorted(out.items()))


def cmd_fit(args) -> int:
    from bayescrash.propagation.model_form import (
        MODEL_FORM_FILE,
        SCALES,
        TARGET_COVERAGE,
        conformal_correction,
    )

    rows = read_rows(args.files)
    today = datetime.date.today().isoformat()
    table: dict = {"fitted_on": args.source, "date": today, "coverage": TARGET_COVERAGE,
                   "corrections": {}}  # fmt: skip
    # entries these rows do not refit (another script's quantities, or a configuration
    # not among the rows) are kept, each with the provenance it was fitted with
    if MODEL_FORM_FILE.exists():
        old = json.loads(MODEL_FORM_FILE.read_text())
        was = {"fitted_on": old.get("fitted_on", ""), "date": old.get("date", "")}
        for q, entries in old.get("corrections", {}).items():
            table["corrections"][q] = {
                k: e if "fitted_on" in e else {**was, **e} for k, e in entries.items()
            }
    for q in QUANTITIES:
        fitted = table["corrections"].setdefault(q, {})
        for key, sel in _groups(rows, q).items():
            fwd = SCALES[q][0]
            lo, hi, y = (fwd(np.array([r[q][k] for r in sel])) for k in ("q05", "q95", "truth"))
            corr = conformal_correction(lo, hi, y, TARGET_COVERAGE)
            fitted[key] = {"correction": corr, "n": len(sel)}
            print(f"{q:34s} {key:30s} n={len(sel):3d} correction {corr:.4g} "
                  f"(raw coverage {np.mean((lo <= y) & (y <= hi)):.0%})")  # fmt: skip
    MODEL_FORM_FILE.write_text(json.dumps(table, indent=1) + "\n")
    print(f"written to {MODEL_FORM_FILE}")
    return 0


def cmd_score(args) -> int:
    from bayescrash.propagation.model_form import allowance

    rows = read_rows(args.files)
    result = {}
    for q in QUANTITIES:
        for key, sel in _groups(rows, q).items():
            ent = [r[q] for r in sel]
            y = np.array([s["truth"] for s in ent])
            raw = np.mean([s["q05"] <= s["truth"] <= s["q95"] for s in ent])
            # the bundled corrections (fitted on another set) applied to these intervals
            wid = [(allowance(q, r["configuration"], r[q]["q05"], r[q]["q95"], r["mechanisms"]),
                    r[q]["truth"]) for r in sel]  # fmt: skip
            wid = [(a, t) for a, t in wid if a is not None]
            cov = np.mean([a["q05"] <= t <= a["q95"] for a, t in wid]) if wid else float("nan")
            width = np.median([a["q95"] - a["q05"] for a, _ in wid]) if wid else float("nan")
            err = np.median(np.abs(np.array([s["mean"] for s in ent]) - y) / np.abs(y))
            result[f"{q}/{key}"] = {"n": len(sel), "coverage_posterior": float(raw),
                                    "coverage_with_allowance": float(cov),
                                    "median_width_with_allowance": float(width),
                                    "median_rel_error_of_mean": float(err)}  # fmt: skip
            print(f"{q:34s} {key:30s} n={len(sel):3d} posterior {raw:4.0%}  with allowance "
                  f"{cov:4.0%} (median width {width:.4g}); median error {err:.1%}")  # fmt: skip
    if args.out:
        Path(args.out).write_text(json.dumps(result, indent=1) + "\n")
    return 0


def per_side(lo: np.ndarray, hi: np.ndarray, y: np.ndarray, coverage: float) -> tuple[float, float]:
    """Per-side split-conformal corrections ``(a, b)`` of intervals ``[lo, hi]``, shape (n,).

    ``a`` is the ``ceil((n + 1) (1 + coverage) / 2)``-th smallest of ``lo - y``, ``b``
    the same of ``y - hi``: each side misses at most half of ``1 - coverage`` (the
    single-sided split-conformal argument; the two by a union bound), so
    ``[lo - a, hi + b]`` covers with probability at least ``coverage``. One side may be
    negative (the interval moves); when ``a + b < 0`` both are raised by
    ``-(a + b) / 2``, so the interval never narrows in all (a superset: the guarantee
    holds). ``(inf, inf)`` with fewer than 19 cases at 90%.
    """
    k = math.ceil((y.size + 1) * (1.0 + coverage) / 2.0)
    if k > y.size:
        return math.inf, math.inf
    a, b = float(np.sort(lo - y)[k - 1]), float(np.sort(y - hi)[k - 1])
    if a + b < 0.0:
        a, b = a - (a + b) / 2.0, b - (a + b) / 2.0
    return a, b


def _corrected(q: str, sides: tuple[float, float], r: dict) -> tuple[float, float]:
    """Row ``r``'s interval of ``q`` corrected by ``sides`` on the quantity's scale."""
    from bayescrash.propagation.model_form import corrected_interval

    return corrected_interval(q, r[q]["q05"], r[q]["q95"], *sides)


def cmd_compare(args) -> int:
    """Symmetric against per-side corrections: fitted on ``--fit`` rows, scored on ``--on``."""
    from bayescrash.propagation.model_form import (
        SCALES,
        TARGET_COVERAGE,
        allowance_key,
        conformal_correction,
    )

    def symmetric(lo, hi, y):
        c = max(conformal_correction(lo, hi, y, TARGET_COVERAGE), 0.0)
        return c, c

    methods = {"symmetric": symmetric,
               "per_side": lambda lo, hi, y: per_side(lo, hi, y, TARGET_COVERAGE)}  # fmt: skip
    fit_rows, test_rows = read_rows(args.fit), read_rows(args.on)
    result = {}
    for q in QUANTITIES:
        fwd = SCALES[q][0]
        test_groups = _groups(test_rows, q)
        for key, sel in _groups(fit_rows, q).items():
            if key not in test_groups:
                continue
            lo, hi, y = (fwd(np.array([r[q][k] for r in sel])) for k in ("q05", "q95", "truth"))
            entry = {"n_fit": len(sel), "n_scored": len(test_groups[key])}
            for name, method in methods.items():
                sides = method(lo, hi, y)
                if not all(np.isfinite(sides)):
                    entry[name] = None
                    continue
                iv = [(_corrected(q, sides, r), r[q]["truth"]) for r in test_groups[key]]
                entry[name] = {
                    "lower": float(sides[0]), "upper": float(sides[1]),
                    "coverage": float(np.mean([a <= t <= b for (a, b), t in iv])),
                    "median_width": float(np.median([b - a for (a, b), _ in iv])),
                }  # fmt: skip
            result[f"{q}/{key}"] = entry
            line = f"{q:34s} {key:36s} n={len(sel):3d}/{len(test_groups[key]):3d}"
            for name in methods:
                e = entry[name]
                line += f" | {name} -" if e is None else (
                    f" | {name} {e['coverage']:4.0%} width {e['median_width']:.4g}")  # fmt: skip
            print(line)
    both = [e for e in result.values() if e["symmetric"] and e["per_side"]]
    summary = {
        name: {
            "mean_coverage": float(np.mean([e[name]["coverage"] for e in both])),
            "min_coverage": float(np.min([e[name]["coverage"] for e in both])),
            "entries_below_85pct": int(sum(e[name]["coverage"] < 0.85 for e in both)),
        }
        for name in methods
    }
    real = {}
    for path in args.diagnosis or ():
        # a real test's intervals under both forms (the truth there is what the test
        # measured, e.g. the DPD crush, which the fit may not have used)
        d = json.loads(Path(path).read_text())
        configuration = d["predicted"]["model_form"]["barrier_force_peak_N"]["key"]
        row = {"configuration": configuration, "mechanisms": d["mechanisms"],
               **{q: d["predicted"]["spreads"][q] for q in MODEL_QUANTITIES}}  # fmt: skip
        real[path] = {}
        for q in MODEL_QUANTITIES:
            fwd = SCALES[q][0]
            key = allowance_key(q, configuration, d["mechanisms"])
            sel = _groups(fit_rows, q).get(key, [])
            lo, hi, y = (fwd(np.array([r[q][k] for r in sel])) for k in ("q05", "q95", "truth"))
            forms = {name: list(_corrected(q, method(lo, hi, y), row))
                     for name, method in methods.items()}  # fmt: skip
            real[path][q] = {"posterior": [row[q]["q05"], row[q]["q95"]], **forms}
            print(f"{path}: {q} posterior [{row[q]['q05']:.4g}, {row[q]['q95']:.4g}]"
                  + "".join(f"; {name} [{a:.4g}, {b:.4g}]" for name, (a, b) in
                            ((n, real[path][q][n]) for n in methods)))  # fmt: skip
    ratios = [e["per_side"]["median_width"] / e["symmetric"]["median_width"] for e in both
              if e["symmetric"]["median_width"] > 0]  # fmt: skip
    summary["median_width_ratio_per_side_to_symmetric"] = float(np.median(ratios))
    print(json.dumps(summary, indent=1))
    if args.out:
        Path(args.out).write_text(json.dumps({"fit": args.fit, "on": args.on,
                                              "summary": summary, "entries": result,
                                              "diagnoses": real}, indent=1) + "\n")  # fmt: skip
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="cmd", required=True)
    r = sub.add_parser("run", help="diagnose a set and record the predicted intervals")
    r.add_argument("set_dir")
    r.add_argument("--out", required=True)
    r.add_argument("--channel", action="append", default=None)
    r.add_argument("--jobs", type=int, default=1)
    r.add_argument("--limit", type=int, default=None)
    f = sub.add_parser("fit", help="conformal corrections from a development set")
    f.add_argument("files", nargs="+")
    f.add_argument("--source", required=True, help="what the rows are (set, seed, size)")
    s = sub.add_parser("score", help="coverage on another set")
    s.add_argument("files", nargs="+")
    s.add_argument("--out", default=None)
    c = sub.add_parser("compare", help="the symmetric correction against per-side ones, fitted "
                       "on some rows (development sets) and scored on others")  # fmt: skip
    c.add_argument("--fit", nargs="+", required=True)
    c.add_argument("--on", nargs="+", required=True)
    c.add_argument(
        "--diagnosis",
        nargs="*",
        default=None,
        help="diagnosis.json of a real test: its intervals under both forms",
    )
    c.add_argument("--out", default=None)
    args = p.parse_args(argv)
    commands = {"run": cmd_run, "fit": cmd_fit, "score": cmd_score, "compare": cmd_compare}
    return commands[args.cmd](args)


if __name__ == "__main__":
    sys.exit(main())
