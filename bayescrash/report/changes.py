"""Report the baseline + changes section and sweeps: summary keys, tables, document.

See docs/studies.md#baseline--changes for the ``summary.json`` keys written here.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from bayescrash.propagation.propagate import METRIC_UNITS
from bayescrash.report.changes_figures import LOAD_LABELS
from bayescrash.report.html import Document

__all__ = ["add_sections", "changes_summary", "reading", "write_tables"]

_Q = (0.05, 0.25, 0.5, 0.75, 0.95)
G = 9.80665


def _spread(values: np.ndarray) -> dict[str, float]:
    v = np.asarray(values, dtype=float).ravel()
    v = v[np.isfinite(v)]
    if v.size == 0:
        return {k: float("nan") for k in ("mean", "sd", "q05", "q25", "q50", "q75", "q95")}
    q = np.quantile(v, _Q)
    return {
        "mean": float(v.mean()),
        "sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
        **{f"q{round(100 * p):02d}": float(x) for p, x in zip(_Q, q, strict=True)},
        "n": int(v.size),
    }


def _variant_entry(v, loads) -> dict[str, Any]:
    return {
        "description": v.variant.description,
        "change": v.variant.describe(),
        "changes": [
            {"target": c.target, "mode": c.mode, "value": c.value, "rel_sd": c.rel_sd}
            for c in v.variant.changes
        ],
        "conditions": {
            "impact_speed_mps": v.variant.impact_speed_mps,
            "payload_kg": v.variant.payload_kg,
        },
        "loads": {m: _spread(v.metrics[m]) for m in loads},
        "paired": v.paired,
        "variance_split": v.split,
        "extrapolation": v.extrapolation,
    }


def changes_summary(result) -> dict[str, Any]:
    """The ``baseline_car`` key and ``changes`` or ``sweep`` (JSON-ready before to_jsonable)."""
    c, spec = result.changes, result.spec
    car = spec.baseline_car
    base = c.baseline
    out: dict[str, Any] = {
        "baseline_car": {
            "prior": car.prior,
            "extensions": list(car.extensions),
            "noise": car.noise,
            "parameter_names": list(c.posterior.parameter_names),
            "convergence": c.posterior.convergence(),
            "posterior_parameters": c.posterior.summary.get("parameters", {}),
            "n_cars": c.common.n_cars,
            "restraint_per_car": c.common.n_restraint,
            "car_indices": c.common.indices.tolist(),
            "loads": {m: _spread(base.metrics[m]) for m in c.loads},
            "variance_split": base.split,
            "vehicle": {
                "m1_kg": c.model.vehicle.m1_kg,
                "m2_kg": c.model.vehicle.m2_kg,
                "v0_mps": c.model.vehicle.v0_mps,
            },
            "method": "one calibration of the car as tested; every design = the same posterior "
            "draws (car_indices) and the same restraint draws, changed as stated",
        },
        "loads": list(c.loads),
    }
    if spec.sweep is None:
        out["changes"] = {v.name: _variant_entry(v, c.loads) for v in c.variants}
        return out
    points = []
    for v, point in zip(c.variants, spec.sweep.points(), strict=True):
        entry = _variant_entry(v, c.loads)
        points.append(
            {
                "name": v.name,
                "factor_values": list(point),
                "loads": entry["loads"],
                "paired": entry["paired"],
                "extrapolation": entry["extrapolation"],
            }
        )
    out["sweep"] = {
        "factors": [
            {
                "label": f.label,
                "targets": list(f.targets),
                "values": list(f.values),
                "spacing": f.spacing,
                "rel_sd": f.rel_sd,
            }
            for f in spec.sweep.factors
        ],
        "shape": list(spec.sweep.shape),
        "points": points,
    }
    return out


def write_tables(result, out: Path, write_csv) -> dict[str, Path]:
    """``tables/paired.csv`` (or ``sweep.csv``) and ``tables/variance_split.csv``."""
    c = result.changes
    rows_split = [
        [
            r.name,
            m,
            *(
                r.split[m][k]
                for k in ("var_total", "var_car", "var_restraint", "car_share", "restraint_share")
            ),
        ]
        for r in (c.baseline, *c.variants)
        for m in c.loads
    ]
    paths = {
        "variance_split": write_csv(
            out / "tables" / "variance_split.csv",
            [
                "design",
                "metric",
                "var_total",
                "var_car",
                "var_restraint",
                "car_share",
                "restraint_share",
            ],
            rows_split,
        )
    }
    keys = ("mean", "sd", "q05", "q50", "q95", "p_improvement", "p_worse", "n")
    rows = [
        [v.name, v.variant.describe(), m, METRIC_UNITS[m], *(v.paired[m][k] for k in keys)]
        for v in c.variants
        for m in c.loads
    ]
    name = "sweep" if result.spec.sweep is not None else "paired"
    paths[name] = write_csv(
        out / "tables" / f"{name}.csv", ["design", "change", "metric", "unit", *keys], rows
    )
    return paths


def reading(p_improvement: float, p_worse: float) -> str:
    """Plain words for a paired comparison's probabilities."""
    if not np.isfinite(p_improvement):
        return "not computable"
    if p_improvement == 0 and p_worse == 0:
        return "no change"
    p = max(p_improvement, p_worse)
    if p < 0.8:
        return "no clear effect"
    sense = "improves" if p_improvement >= p_worse else "worsens"
    return f"{'very likely' if p >= 0.95 else 'likely'} {sense}"


#: Why the paired comparison is the one to use, when the literal one is in the report too.
WHY = (
    "Why this and not the literal comparison further down: there, each design replaces "
    "the prior of every parameter (the paper's Monte Carlo means and sds) and is "
    "calibrated separately; the recording informs those tight priors little, so each "
    "posterior stays near its own prior and the difference is mostly the difference "
    "between the paper's assumptions, compared as independent draws. Here the car is "
    "what the test measured, only the stated parameters change, and the draws are "
    "paired, so what stays uncertain about this car is shared by both sides instead of "
    "being counted as a difference. Read a design decision from the paired differences."
)


def _fmt_d(p: dict, metric: str) -> str:
    if metric.endswith("_m"):
        return f"{1e3 * p['mean']:+.0f} mm [{1e3 * p['q05']:+.0f}, {1e3 * p['q95']:+.0f}]"
    return f"{p['mean']:+.1f} [{p['q05']:+.1f}, {p['q95']:+.1f}]"


def _fmt_sd(sd: float, metric: str) -> str:
    return f"{1e3 * sd:.0f} mm" if metric.endswith("_m") else f"{sd:.1f}"


def _fmt_load(s: dict, metric: str) -> str:
    if metric.endswith("_m"):
        return f"{1e3 * s['mean']:.0f} mm [{1e3 * s['q05']:.0f}, {1e3 * s['q95']:.0f}]"
    return f"{s['mean']:.1f} [{s['q05']:.1f}, {s['q95']:.1f}]"


def _conclusion(result) -> str:
    """What a reviewer should conclude from the changes, and why."""
    c = result.changes
    head = result.spec.headline
    parts = []
    for v in c.variants:
        p = v.paired[head]
        parts.append(
            f"{v.name} ({v.variant.describe()}): {LOAD_LABELS[head]} "
            f"{_fmt_d(p, head)}, P(improvement) = {p['p_improvement']:.2f} "
            f"({reading(p['p_improvement'], p['p_worse'])})"
        )
    return "; ".join(parts)


def _prediction(result) -> str:
    c = result.changes
    s = _spread(c.baseline.metrics["chest_decel_peak_mps2"])
    olc = _spread(c.baseline.metrics["olc_mps2"])
    return (
        f"Predicted for the car as tested (posterior of the one baseline calibration, "
        f"restraint from its priors): chest deceleration peak {s['mean']:.0f} m/s² "
        f"({s['mean'] / G:.1f} g), 90% interval [{s['q05']:.0f}, {s['q95']:.0f}] m/s² "
        f"([{s['q05'] / G:.1f}, {s['q95'] / G:.1f}] g); OLC {olc['mean']:.0f} m/s² "
        f"[{olc['q05']:.0f}, {olc['q95']:.0f}]. The recording's dummy (occupant) channels, "
        "where it has any, were not used: this is a prediction to compare with them."
    )


def _split_rows(rows, loads) -> list[list[Any]]:
    out = []
    for r in rows:
        for m in loads:
            s = r.split[m]
            out.append(
                [
                    r.name,
                    m,
                    np.sqrt(s["var_total"]),
                    np.sqrt(s["var_car"]),
                    np.sqrt(s["var_restraint"]),
                    s["car_share"],
                    s["restraint_share"],
                ]
            )
    return out


def add_sections(doc: Document, result, summary: dict, figures: dict[str, Path]) -> None:
    """The baseline + changes (or sweep) part of the report."""
    c, spec = result.changes, result.spec
    post = c.posterior
    sweep = spec.sweep is not None
    car = spec.baseline_car
    ext = f", extensions {', '.join(car.extensions)}" if car.extensions else ""
    doc.add(
        "h2",
        "Sweep on the calibrated car"
        if sweep
        else "Baseline + changes: this car as tested, with design changes",
    )
    if not post.converged:
        doc.add(
            "warn",
            f"Baseline sampler NOT CONVERGED: {'; '.join(post.reasons) or post.stopped_by}."
            " Its numbers are unreliable.",
        )
    doc.add(
        "p",
        "The comparison an engineer can trust: the baseline car is calibrated once on "
        f"the recording (prior '{car.prior}', {car.noise} likelihood{ext}); "
        "every design is that calibrated car with a stated change, evaluated on the same "
        f"{c.common.n_cars} posterior draws (the same sample indices) and the same "
        f"{c.common.n_restraint} restraint draws per car draw. Differences are paired: "
        "design minus baseline, draw by draw, so the uncertainty shared by both "
        "(what the test did not pin down about this car) cancels where it should.",
    )
    doc.add("p", _prediction(result))
    if not sweep:
        doc.add("p", f"Conclusion on {LOAD_LABELS[spec.headline]}: {_conclusion(result)}.")
    if result.designs:
        doc.add("p", WHY)
    base_rows = [
        [m, METRIC_UNITS[m], _fmt_load(summary["baseline_car"]["loads"][m], m)] for m in c.loads
    ]
    doc.table(
        ["load", "unit", "baseline mean [5 %, 95 %]"],
        base_rows,
        "The baseline car as tested (posterior predictive)",
    )
    if sweep:
        doc.add(
            "figure",
            (
                figures["sweep"],
                "Each load against the swept factor: median, 50 % "
                "and 90 % bands (top; with two factors, one line per value of the second "
                "and the 90 % band of the middle one); probability that the point beats "
                "the baseline, paired over common draws (bottom)",
            ),
        )
        rows = []
        for p in summary["sweep"]["points"]:
            rows.append(
                [
                    p["name"],
                    *(
                        f"{_fmt_d(p['paired'][m], m)}; P = {p['paired'][m]['p_improvement']:.2f}"
                        for m in (*c.loads[:3], "dynamic_crush_m")
                    ),
                    p["extrapolation"]["p_crush_beyond_tested"],
                ]
            )
        doc.table(
            ["point", *(f"Δ {LOAD_LABELS[m]}" for m in (*c.loads[:3], "dynamic_crush_m")),
             "P(crush beyond the tested range)"],
            rows,
            "Paired difference to the baseline, mean [5 %, 95 %]; P = P(improvement); the last "
            "column: share of draws crushing beyond the baseline's 95 % crush (extrapolation)",
        )  # fmt: skip
    else:
        rows = [
            [
                v.name,
                v.variant.describe(),
                LOAD_LABELS.get(m, m),
                _fmt_d(v.paired[m], m),
                _fmt_sd(v.paired[m]["sd"], m),
                v.paired[m]["p_improvement"],
                v.paired[m]["p_worse"],
                reading(v.paired[m]["p_improvement"], v.paired[m]["p_worse"]),
            ]
            for v in c.variants
            for m in c.loads
        ]
        doc.table(
            [
                "design",
                "change",
                "load",
                "Δ mean [5 %, 95 %]",
                "Δ sd",
                "P(improvement)",
                "P(worse)",
                "reading",
            ],
            rows,
            "Paired difference design - baseline on common draws (m/s² or mm)",
        )
        doc.add("figure", (figures["paired"], "Paired differences per design and load"))
        ext = [
            [
                v.name,
                v.extrapolation["energy_ratio"],
                v.extrapolation["p_crush_beyond_tested"],
                v.extrapolation["statement"],
            ]
            for v in c.variants
        ]
        doc.table(
            [
                "design",
                "kinetic energy / tested",
                "P(crush beyond tested q95)",
                "how far the model is supported",
            ],
            ext,
            "Extrapolation: a lumped model calibrated at one speed and mass",
        )
    doc.add("h3", "Car or restraint: where each load's spread comes from")
    doc.add(
        "p",
        "Law of total variance over the common draws: Var_car = Var(E[load | car draw]), "
        "Var_restraint = E[Var(load | car draw)], estimated from the "
        f"{c.common.n_restraint} restraint draws per car draw (one-way ANOVA, "
        "unbiased: the variance of the per-car means minus Var_restraint / R). OLC, "
        "compartment deceleration and crush do not depend on the restraint (share 0); "
        "the chest loads do.",
    )
    doc.add("figure", (figures["variance_split"], "Share of each occupant load's variance"))
    rows = [c.baseline] if sweep else [c.baseline, *c.variants]
    doc.table(
        ["design", "load", "sd total", "sd car", "sd restraint", "car share", "restraint share"],
        _split_rows(rows, c.loads),
        "Variance split (sd in the load's unit)",
    )
    conv = post.convergence()
    doc.table(
        ["item", "value"],
        [
            [
                "baseline calibration",
                f"prior {spec.baseline_car.prior}, noise {spec.baseline_car.noise}",
            ],
            ["converged", conv["converged"]],
            ["R-hat max", conv["rhat_max"]],
            ["bulk ESS min", conv["ess_bulk_min"]],
            ["posterior draws", conv["n_draws"]],
            ["wall (s)", conv["wall_s"]],
            *[
                [
                    f"{n} (posterior mean [5 %, 95 %])",
                    f"{s['mean']:.4g} [{s['q05']:.4g}, {s['q95']:.4g}]",
                ]
                for n, s in summary["baseline_car"]["posterior_parameters"].items()
            ],
        ],
        "The baseline calibration",
    )
