"""Write a design study to disk: summary.json, CSV tables, NetCDF, figures, reports.

See docs/studies.md#outputs-reportsstudy for the layout of ``reports/<study>/``.
"""

from __future__ import annotations

import csv
import json
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from bayescrash.jsonutil import to_jsonable
from bayescrash.propagation.propagate import METRIC_NAMES, METRIC_UNITS
from bayescrash.report import changes as changes_report
from bayescrash.report.changes_figures import write_figures as write_changes_figures
from bayescrash.report.html import Document, write_document
from bayescrash.report.study_figures import write_study_figures

__all__ = ["build_summary", "jsonable", "write_study_report"]

jsonable = to_jsonable

_HEADLINE_METRICS = ("olc_mps2", "chest_decel_peak_mps2", "chest_clip3ms_mps2",
                     "peak_accel_m2_mps2", "mean_accel_m2_mps2")  # fmt: skip


def build_summary(result) -> dict[str, Any]:
    """The study's summary.json content."""
    spec = result.spec
    out: dict[str, Any] = {
        "study": spec.name, "title": spec.title, "kind": spec.kind, "quick": result.quick,
        "seed": result.seed,
        "converged": result.converged, "designs": list(spec.design_names),
        "recording": str(spec.recording), "channels": dict(spec.channels or {}),
        "vehicle": {"m1_kg": result.vehicle.m1_kg, "m2_kg": result.vehicle.m2_kg,
                    "v0_mps": result.vehicle.v0_mps},
        "compartment": spec.compartment,
        "occupant_model": {"restraint_priors": spec.restraint.describe()},
        "grid": {"dt_s": result.grid.dt_s, "n_samples": result.grid.n_samples,
                 "horizon_s": result.grid.t_end_s},
        "metric_units": METRIC_UNITS, "wall_s": result.wall_s, "timings_s": result.timings,
    }  # fmt: skip
    if result.changes is not None:
        out.update(changes_report.changes_summary(result))
    if not result.designs:
        if not result.converged:
            out["warning"] = "sampler NOT CONVERGED for the baseline calibration"
        return jsonable(out)
    comp = result.comparison()
    for d in result.designs:
        s = d.spreads()
        out[d.name] = {
            "description": d.design.description, "priors": d.design.describe(),
            "prior": s["prior"], "posterior": s["posterior"],
            "narrowing": comp["narrowing"][d.name], "convergence": d.posterior.convergence(),
            "least_squares": d.posterior.lsq,
            "posterior_parameters": d.posterior.summary.get("parameters", {}),
        }  # fmt: skip
    out["comparison"] = {k: v for k, v in comp.items() if k != "narrowing"}
    if not result.converged:
        bad = [d.name for d in result.designs if not d.posterior.converged]
        if result.changes is not None and not result.changes.posterior.converged:
            bad.append("the baseline calibration")
        out["warning"] = f"sampler NOT CONVERGED for {', '.join(bad)}"
    return jsonable(out)


def _write_csv(path: Path, header: list[str], rows: list[list[Any]]) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="", encoding="utf-8") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        w.writerows(jsonable(rows))
    return path


def write_tables(result, summary: dict, out: Path) -> dict[str, Path]:
    """CSV tables of spreads, narrowing, sensitivity, probabilities and paired differences."""
    paths = {}
    if result.changes is not None:
        paths.update(changes_report.write_tables(result, out, _write_csv))
    if result.designs:
        paths.update(_design_tables(summary, out))
    return paths


def _design_tables(summary: dict, out: Path) -> dict[str, Path]:
    stats = ("mean", "sd", "q05", "q50", "q95", "n")
    spreads = [
        [d, st, m, METRIC_UNITS[m], *(summary[d][st][m][k] for k in stats)]
        for d in summary["designs"]
        for st in ("prior", "posterior")
        for m in METRIC_NAMES
    ]
    narrow = [
        [d, m, summary[d]["narrowing"][m]["sd_ratio"], summary[d]["narrowing"][m]["width90_ratio"]]
        for d in summary["designs"]
        for m in METRIC_NAMES
    ]
    sens = [
        [m, v["max_shift_sd"], v["max_shift"], v["pair"]]
        for m, v in summary["comparison"]["prior_sensitivity"].items()
    ]
    probs = [[p["metric"], p["stage"], p["design"], p["baseline"], p["p_lower"]]
             for p in summary["comparison"]["probabilities"]]  # fmt: skip
    t = out / "tables"
    return {
        "spreads": _write_csv(t / "spreads.csv", ["design", "stage", "metric", "unit", *stats],
                              spreads),
        "narrowing": _write_csv(t / "narrowing.csv",
                                ["design", "metric", "sd_ratio", "width90_ratio"], narrow),
        "sensitivity": _write_csv(t / "sensitivity.csv",
                                  ["metric", "max_shift_sd", "max_shift", "pair"], sens),
        "probabilities": _write_csv(t / "probabilities.csv",
                                    ["metric", "stage", "design", "baseline", "p_lower"], probs),
    }  # fmt: skip


def _interval(s: dict) -> str:
    return f"{s['mean']:.4g} [{s['q05']:.4g}, {s['q95']:.4g}]"


def _headline(doc: Document, result, summary: dict) -> None:
    spec, comp = result.spec, summary["comparison"]
    for d in result.designs:
        if not d.posterior.converged:
            doc.add("warn", f"Sampler NOT CONVERGED for design {d.name}: "
                            f"{'; '.join(d.posterior.reasons) or d.posterior.stopped_by}. "
                            "Its posterior numbers are unreliable.")  # fmt: skip
    rows = []
    for d in summary["designs"]:
        post = summary[d]["posterior"]
        conv = "yes" if summary[d]["convergence"]["converged"] else "NO"
        rows.append([d, *(_interval(post[m]) for m in _HEADLINE_METRICS), conv])
    doc.table(["design", "OLC (m/s²)", "chest peak (m/s²)", "chest 3 ms clip (m/s²)",
               "peak accel m2 (m/s²)", "mean accel m2 (m/s²)", "converged"], rows,
              "Posterior predictive mean [5 %, 95 %] per design")  # fmt: skip
    for h in comp["headline"]:
        text = verdict(h["p_lower"], h["design"], h["baseline"], h["metric"])
        doc.add("p", f"{text[0].upper()}{text[1:]}: {h['statement']}.")
    probs = [[p["metric"], p["stage"], p["statement"], p["p_lower"],
              verdict(p["p_lower"], p["design"], p["baseline"], p["metric"])]
             for p in comp["probabilities"]]  # fmt: skip
    doc.table(["load", "stage", "comparison", "probability", "reading"], probs,
              "Which design gives lower occupant loads, and how sure")  # fmt: skip
    doc.add("note", f"Probabilities compare {comp['method']}. Compartment (occupant loads, crush, "
                    f"rebound): {spec.compartment}.")  # fmt: skip


def verdict(p: float, design: str, baseline: str, metric: str) -> str:
    """Plain-language reading of ``P(load[design] < load[baseline]) = p``."""
    name = {"olc_mps2": "OLC", "chest_decel_peak_mps2": "chest peak",
            "chest_clip3ms_mps2": "chest 3 ms clip"}.get(metric, metric)  # fmt: skip
    if not np.isfinite(p):
        return f"{name}: not computable"
    low, high, q = (design, baseline, p) if p >= 0.5 else (baseline, design, 1.0 - p)
    if q < 0.6:
        return f"no clear difference in {name} between {design} and {baseline}"
    strength = "very likely" if q >= 0.95 else "likely" if q >= 0.8 else "weak evidence"
    return f"{low} gives a lower {name} than {high} ({strength}, P = {q:.2f})"


def _setup(doc: Document, result) -> None:
    spec, v = result.spec, result.vehicle
    doc.add("h2", "Study")
    doc.add("p", spec.description or spec.title)
    rows = [["recording", str(spec.recording)],
            ["channels -> masses", ", ".join(f"{c.id} -> {c.mass}" for c in result.channels)],
            ["masses", f"m1 = {v.m1_kg:g} kg, m2 = {v.m2_kg:g} kg; v0 = {v.v0_mps:.4g} m/s"],
            ["compartment (occupant loads)", spec.compartment],
            ["analysis grid", f"0 to {result.grid.t_end_s:g} s, dt = {result.grid.dt_s:g} s"],
            ["seed / quick", f"{result.seed} / {result.quick}"],
            ["run time", f"{result.wall_s:.1f} s"]]  # fmt: skip
    doc.table(["item", "value"], rows)
    if result.designs:
        prior_rows = [
            [d.name, p, txt] for d in result.designs for p, txt in d.design.describe().items()
        ]
        doc.table(["design", "parameter", "prior"], prior_rows, "Prior designs (SI units)")


def _spreads(doc: Document, summary: dict) -> None:
    doc.add("h2", "Spreads per design")
    for d in summary["designs"]:
        rows = []
        for m in METRIC_NAMES:
            pr, po, nr = (
                summary[d]["prior"][m],
                summary[d]["posterior"][m],
                summary[d]["narrowing"][m],
            )
            rows.append([m, pr["mean"], pr["sd"], pr["q05"], pr["q50"], pr["q95"],
                         po["mean"], po["sd"], po["q05"], po["q50"], po["q95"],
                         nr["sd_ratio"], nr["width90_ratio"]])  # fmt: skip
        doc.table(["metric", "prior mean", "sd", "q05", "q50", "q95", "posterior mean", "sd",
                   "q05", "q50", "q95", "sd ratio", "90% width ratio"], rows,
                  f"{d}: prior predictive (the paper's Monte Carlo) vs posterior predictive; "
                  "ratios = posterior / prior (how much the data narrowed the spread)")  # fmt: skip
    sens = summary["comparison"]["prior_sensitivity"]
    doc.add("h2", "Prior sensitivity")
    doc.add(
        "p",
        "Same data, different priors: the largest difference of posterior means between "
        "designs, in units of the pooled posterior sd. Near 0: the data decide; well "
        "above 1: the posterior still mostly reflects the design's prior.",
    )
    doc.table(
        ["metric", "shift (posterior sd)", "shift (units)", "designs"],
        [[m, v["max_shift_sd"], v["max_shift"], v["pair"]] for m, v in sens.items()],
    )


def _convergence(doc: Document, summary: dict) -> None:
    doc.add("h2", "Convergence")
    rows = [[d, c["converged"], c["rhat_max"], c["ess_bulk_min"], c["n_draws"], c["stopped_by"],
             c["wall_s"], "; ".join(c["reasons"])]
            for d in summary["designs"] for c in [summary[d]["convergence"]]]  # fmt: skip
    doc.table(["design", "converged", "R-hat max", "bulk ESS min", "draws", "stopped by",
               "wall (s)", "reasons"], rows)  # fmt: skip


def answer(summary: dict) -> str:
    """The opening paragraph: what was asked, what the data say, how sure (from ``summary``)."""
    comp, designs = summary["comparison"], summary["designs"]
    metric = comp["headline_metric"]
    name = {"olc_mps2": "OLC", "chest_decel_peak_mps2": "chest peak deceleration",
            "chest_clip3ms_mps2": "chest 3 ms clip"}.get(metric, metric)  # fmt: skip
    means = "; ".join(
        f"{d} {_interval(summary[d]['posterior'][metric])} m/s²"
        for d in designs
        if metric in summary[d]["posterior"]
    )
    readings = "; ".join(
        verdict(h["p_lower"], h["design"], h["baseline"], h["metric"]) for h in comp["headline"]
    )
    bad = [d for d in designs if not summary[d]["convergence"]["converged"]]
    sure = (
        "every design's sampler met the convergence rule"
        if not bad
        else f"the sampler did NOT converge for {', '.join(bad)}, so those numbers are unreliable"
    )
    if summary["quick"]:
        sure += "; this was a --quick run, for a first look only"
    return (
        f"Asked: which of the designs {', '.join(designs)} gives the lower occupant load "
        f"({name}), calibrated on {summary['recording']}? The data say (posterior "
        f"predictive mean [5 %, 95 %]): {means}; {comp['lower_design']} has the lower mean. "
        f"How sure: {readings or 'no comparison'}; {sure}. The evidence follows."
    )


#: What the literal comparison is, said where it starts.
LITERAL_NOTE = (
    "What this section is: the seed paper's comparison taken literally. Each design is a "
    "different prior (the paper's Monte Carlo means and sds), each calibrated separately "
    "on the same recording of the same car. The recording barely informs these tight "
    "priors, so the 'posterior' comparison is close to the prior Monte Carlo: it compares "
    "the paper's assumptions, not two cars. The baseline + changes section above is the "
    "comparison to use for a design decision."
)


def build_document(result, summary: dict, figures: dict[str, Path]) -> Document:
    """The report content (shared by HTML and Markdown)."""
    doc = Document(f"{result.spec.title} — design study report")
    if result.quick:
        doc.add(
            "warn",
            "QUICK RUN (--quick): short sampler runs and fewer draws, for a first "
            "look only; rerun without --quick before using these numbers.",
        )
    if result.changes is not None:
        changes_report.add_sections(doc, result, summary, figures)
    if not result.designs:
        _setup(doc, result)
        return doc
    if result.changes is not None:
        doc.add("h2", "The seed paper's literal comparison: its priors as designs")
        doc.add("note", LITERAL_NOTE)
    doc.add("p", answer(summary))
    _headline(doc, result, summary)
    doc.add("figure", (figures["occupant"], "Occupant-load distributions per design"))
    _setup(doc, result)
    doc.add("h2", "Figures")
    doc.add(
        "figure",
        (
            figures["distributions"],
            "Peak and mean acceleration of m1 and m2: prior (grey) and posterior per design",
        ),
    )
    doc.add(
        "figure",
        (
            figures["bands"],
            "90 % bands of velocity and acceleration over time "
            "(prior light, posterior dark), recording in black",
        ),
    )
    _spreads(doc, summary)
    _convergence(doc, summary)
    doc.add("figure", (figures["convergence"], "Convergence panel: R-hat and bulk ESS"))
    doc.add("h2", "Definitions")
    doc.add(
        "p",
        "Peak acceleration: most negative sample. Mean acceleration: mean over the "
        "contact phase of that mass (first contact to its minimum velocity). Window "
        f"mean: over {result.spec.mean_window_s[0]:g}-{result.spec.mean_window_s[1]:g} s. "
        "Dynamic crush and rebound velocity: of the compartment mass. OLC: Euro NCAP "
        "(65 mm free flight, 235 mm restraint). Chest loads: 75 kg occupant on the "
        "compartment through a belt+airbag spring-damper with slack (docs/occupant.md).",
    )
    return doc


def _netcdf(result, out: Path) -> dict[str, Path]:
    paths = {}
    if result.changes is not None and result.changes.posterior.idata is not None:
        p = out / "posterior_baseline.nc"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            result.changes.posterior.idata.to_netcdf(str(p))
        paths["posterior_baseline"] = p
    for d in result.designs:
        if d.posterior.idata is None:
            continue
        p = out / f"posterior_{d.name}.nc"
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            d.posterior.idata.to_netcdf(str(p))
        paths[f"posterior_{d.name}"] = p
    return paths


def write_study_report(result, out_dir: str | Path) -> dict[str, Path]:
    """Write every output of a design study into ``out_dir``; name -> path."""
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = build_summary(result)
    paths = {"summary": out / "summary.json"}
    paths["summary"].write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
    paths.update(write_tables(result, summary, out))
    paths.update(_netcdf(result, out))
    figures = write_study_figures(result, out) if result.designs else {}
    if result.changes is not None:
        figures.update(write_changes_figures(result, out))
    paths.update(figures)
    paths.update(write_document(build_document(result, summary, figures), out))
    return paths
