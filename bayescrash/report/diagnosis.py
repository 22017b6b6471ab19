"""Figures and the HTML/Markdown report of a diagnosis.

See docs/diagnosis.md#mismatch-diagnosis.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bayescrash.diagnosis import checks
from bayescrash.inference.convergence import RULE
from bayescrash.model.physics import mechanism_label
from bayescrash.propagation.sensor import OCCUPANT_LOADS, SENSOR_METRICS
from bayescrash.report.calibration import RATING_KEYS
from bayescrash.report.html import Document, setup_warning, write_document
from bayescrash.signal.kinematics import integrate_displacement, integrate_velocity

#: Pairs of the second step listed in the report (diagnosis.json holds all of them).
PAIRS_SHOWN = 5
#: Colours of the linear (paper) model and the diagnosed model.
_COLORS = {"baseline": "tab:blue", "extended": "tab:red"}


def _kinematics(curve: np.ndarray, times: np.ndarray, v0: float) -> dict[str, np.ndarray]:
    """Acceleration, velocity and displacement of curve(s) over ``times``.

    The integration starts at the first sample with the impact speed ``v0`` (the window
    starts at or before contact, where the car still moves at v0) and with the
    displacement ``v0 * min(t[0], 0)``, so x = 0 at contact for the undisturbed motion.
    Anchoring at the first sample, not at t = 0, keeps the zero-phase filter's spread of
    the pulse onset to before contact from shifting the pre-contact speed.
    """
    dt = float(times[1] - times[0])
    x_start = v0 * min(float(times[0]), 0.0)
    return {
        "acceleration": curve,
        "velocity": integrate_velocity(curve, dt, v0),
        "displacement": x_start + integrate_displacement(curve, dt, v0),
    }


_UNITS = {"acceleration": "m/s$^2$", "velocity": "m/s", "displacement": "m"}


def plot_fit(diagnosis, ax=None):
    """Every fitted channel: recording against both models, 90% bands, a, v and x panels.

    Rows are the fitted channels; columns are acceleration, velocity (integrated from
    the impact speed at the window's start) and displacement (see :func:`_kinematics`).
    The recording is the
    CFC-filtered channel at its full rate; the models are their posterior-mean curves
    with pointwise 90% bands of the posterior draws, filtered the same way (the curves
    the ISO/TS 18571 ratings compare). When the verdict is ``none`` the diagnosed model
    is the linear model and one curve stands for both. ``ax`` is ignored (a grid).
    """
    curves = diagnosis.curves()
    same = diagnosis.ranking.final is diagnosis.ranking.baseline
    labels = {"baseline": "linear (paper)", "extended": diagnosis.ranking.final.label}
    if same:
        labels["baseline"] = "linear = diagnosed model (verdict none)"
    names = list(curves["baseline"])
    v0 = diagnosis.ranking.baseline.likelihood.model.vehicle.v0_mps
    fig, axes = plt.subplots(
        len(names), 3, figsize=(14, 3.6 * len(names)), constrained_layout=True, squeeze=False
    )
    for row, name in enumerate(names):
        rec = curves["baseline"][name]
        t_ms = 1000 * rec.times
        data = _kinematics(rec.recording, rec.times, v0)
        sides = ("baseline",) if same else ("baseline", "extended")
        for col, quantity in enumerate(("acceleration", "velocity", "displacement")):
            ax_ = axes[row, col]
            ax_.plot(t_ms, data[quantity], color="k", lw=1.0, label="recording (filtered)")
            for side in sides:
                c = curves[side][name]
                kin = _kinematics(c.draws, c.times, v0)[quantity]
                lo, hi = np.quantile(kin, [0.05, 0.95], axis=0)
                ax_.fill_between(t_ms, lo, hi, color=_COLORS[side], alpha=0.25, lw=0)
                ax_.plot(
                    t_ms, kin.mean(axis=0), color=_COLORS[side], lw=1.3,
                    label=f"{labels[side]}, mean and 90% band",
                )  # fmt: skip
            if quantity == "acceleration":
                for w in diagnosis.windows:
                    ax_.axvspan(1000 * w.start_s, 1000 * w.end_s, color="orange", alpha=0.2)
            title = rec.label if quantity == "acceleration" else f"{name}: {quantity}"
            ax_.set(
                xlabel="time since contact (ms)",
                ylabel=f"{quantity} ({_UNITS[quantity]})",
                title=title,
            )
            ax_.title.set_fontsize(9)
    handles, texts = axes[0, 0].get_legend_handles_labels()
    fig.legend(handles, texts, loc="outside upper center", ncols=len(texts), fontsize=9)
    return fig


def plot_candidates(diagnosis, ax=None):
    """Log Bayes factor of every candidate over the linear model (symmetric-log axis).

    Candidates that were also sampled show their PSIS-LOO ELPD gain with its standard
    error beside it.
    """
    fig, ax = _axes(ax, (7, 3.8))
    rows = diagnosis.ranking.candidate_table()[::-1]
    y = np.arange(len(rows))
    ax.plot([r["delta_log_evidence"] for r in rows], y, "o", color="tab:red",
            label="log Bayes factor (Laplace)")  # fmt: skip
    loo = [(k, r) for k, r in enumerate(rows) if "delta_elpd" in r]
    if loo:
        ax.errorbar([r["delta_elpd"] for _, r in loo], [k - 0.2 for k, _ in loo],
                    xerr=[r["delta_elpd_se"] for _, r in loo], fmt="s", color="tab:blue",
                    capsize=4, label="ELPD gain (PSIS-LOO) +/- se")  # fmt: skip
    ax.axvline(0, color="k", lw=0.8)
    ax.axvline(diagnosis.rule.min_log_bf, color="gray", ls="--", lw=0.8, label="decision bar")
    ax.set_xscale("symlog", linthresh=10.0)
    ax.set_yticks(y, [mechanism_label(r["extension"]) for r in rows])
    ax.set_ylim(-0.6, len(rows) - 0.4)
    ax.set(xlabel="gain over the linear model", title="Candidate physics")
    ax.legend(fontsize=8)
    return fig


def plot_residuals(diagnosis, ax=None):
    """Whitened residuals before (linear) and after (final model), every fitted channel."""
    fig, ax = _axes(ax, (10, 3.5))
    base, final = diagnosis.ranking.baseline, diagnosis.ranking.final
    styles = ("-", "--", ":", "-.")
    for i, ch in enumerate(base.likelihood.channels):
        t_ms, ls = 1000 * ch.times, styles[i % len(styles)]
        name = ch.obs.name
        z = checks.whitened_residuals(base, i)
        ax.plot(t_ms, z, color="tab:blue", lw=1, ls=ls, label=f"linear, {name}")
        if final is not base:
            z = checks.whitened_residuals(final, i)
            ax.plot(t_ms, z, color="tab:red", lw=1, ls=ls, label=f"{final.label}, {name}")
    for w in diagnosis.windows:
        ax.axvspan(1000 * w.start_s, 1000 * w.end_s, color="orange", alpha=0.25)
    ax.axhline(0, color="k", lw=0.6)
    ax.set(
        xlabel="time since contact (ms)",
        ylabel="whitened residual",
        title="Residuals (whitened by the noise model: N(0,1) where the model is right)",
    )
    ax.legend(fontsize=8)
    return fig


def _axes(ax, size):
    if ax is None:
        fig, ax = plt.subplots(figsize=size, constrained_layout=True)
        return fig, ax
    return ax.figure, ax


def answer(summary: dict) -> str:
    """The opening paragraph: what was asked, what the data say, how sure (from ``summary``)."""
    rec = summary["recording"]["title"] or summary["recording"]["source"]
    chans = list(summary["baseline"]["rating"])
    cands = summary["candidates"]
    best = max(cands, key=lambda c: c["delta_log_evidence"]) if cands else None
    bar = summary["decision_rule"]["min_log_bf"]
    if summary["verdict"] == "none":
        said = "the paper's linear model is not beaten by any candidate physics"
        if best:
            said += (
                f"; the best candidate, {mechanism_label(best['extension'])}, has a log "
                f"Bayes factor of {best['delta_log_evidence']:.1f}, short of the rule's "
                f"bar of {bar:g}"
            )
    else:
        gain = summary["final_vs_baseline"]
        said = (
            f"the linear model misses "
            f"{' and '.join(mechanism_label(e) for e in summary['extensions'])}: the final "
            f"model's log Bayes factor over it is {gain['delta_log_evidence']:.1f} (the rule "
            f"asks more than {bar:g} at each step: a mechanism over the linear model, a pair "
            f"over the best single), and it gains {gain['delta_elpd']:.1f} +/- "
            f"{gain['se']:.1f} ELPD out of sample"
        )
    ratings = "; ".join(
        f"{n} {summary['baseline']['rating'][n]['overall']:.2f} "
        f"({summary['baseline']['rating'][n]['grade']}) -> "
        f"{summary['extended']['rating'][n]['overall']:.2f} "
        f"({summary['extended']['rating'][n]['grade']})"
        for n in chans
    )
    same = " (the same model: nothing was added)" if summary["extended"]["same_as_baseline"] else ""
    return (
        f"Asked: does the paper's linear two-mass model explain the recording {rec} "
        f"({', '.join(chans)}), and if not, which missing physics does? The data say: {said}. "
        f"How sure: {len(summary['mismatch_windows'])} time window(s) leave the linear "
        f"model's noise band at a {100 * summary['localisation']['false_alarm']:g}% "
        f"false-alarm rate; the ISO/TS 18571 overall score, linear -> diagnosed{same}: "
        f"{ratings}. The evidence follows."
    )


def write_report(diagnosis, summary: dict, out_dir: Path) -> dict[str, Path]:
    """Figures (PNG), report.html (self-contained) and report.md into ``out_dir``."""
    out_dir.mkdir(parents=True, exist_ok=True)
    figs = {"fit": plot_fit, "candidates": plot_candidates, "residuals": plot_residuals}
    paths = {}
    for name, func in figs.items():
        fig = func(diagnosis)
        paths[name] = out_dir / f"diagnosis_{name}.png"
        fig.savefig(paths[name], dpi=110)
        plt.close(fig)
    doc = Document(f"Diagnosis: {summary['recording']['title'] or summary['recording']['source']}")
    doc.add("p", answer(summary))
    ext = summary["extended"]
    final_name = "same as linear (verdict none)" if ext["same_as_baseline"] else ext["model"]
    doc.table(
        ["", "linear (paper)", f"diagnosed: {final_name}"],
        [
            ["RMSE (m/s^2)", summary["baseline"]["rmse_mps2"], ext["rmse_mps2"]],
            ["ELPD (PSIS-LOO)", summary["baseline"]["elpd_loo"], ext["elpd_loo"]],
            *[
                [
                    f"ISO/TS 18571 overall, {n}",
                    summary["baseline"]["rating"][n]["overall"],
                    ext["rating"][n]["overall"],
                ]
                for n in summary["baseline"]["rating"]
            ],
        ],
        "Fit before and after",
    )
    doc.add("note", summary["explanation"])
    if warning := setup_warning(summary["recording"].get("setup")):
        doc.add("warn", warning)
    if not summary["converged"]:
        doc.add(
            "warn",
            f"The sampler of the reported model ({final_name}) did NOT CONVERGE by the "
            f"package's rule ({RULE.describe()}): its intervals are indicative. The "
            "verdict rests on the modes' Laplace evidence, not on these draws.",
        )
    runs = [("linear (paper)", summary["baseline"]["sampling"])]
    if not ext["same_as_baseline"]:
        runs.append((f"diagnosed: {final_name}", ext["sampling"]))
    doc.table(
        ["model", "steps", "stopped by", "R-hat max", "bulk ESS min", "tau max", "converged"],
        [
            [label, s["n_steps"], s["stopped_by"], s["rhat_max"], s["ess_bulk_min"],
             max(s["tau"].values()), s["converged"]]
            for label, s in runs
        ],
        "How each posterior was sampled (emcee; the linear model beside a named mechanism "
        "gets the short scoring caps: it is only the reference)",
    )  # fmt: skip
    modes = ext.get("modes") or []
    if len(modes) > 1:
        names = [k for k in modes[0]["parameters"] if not k.startswith("disc_")]
        doc.table(
            ["weight", "log evidence", "log density", *names],
            [[m["weight"], m["log_evidence"], m["log_post"],
              *(m["parameters"][k] for k in names)] for m in modes],
            f"Posterior modes of {final_name}, most massive first: its evidence is their "
            "sum, its draws mix those of weight 0.05 or more in proportion "
            "(docs/diagnosis.md#several-modes)",
        )  # fmt: skip
    notes = [f"linear (paper): {n}" for n in summary["baseline"].get("notes", [])]
    if not ext["same_as_baseline"]:
        notes += [f"{final_name}: {n}" for n in ext.get("notes", [])]
    for note in notes:
        doc.add("note", f"Fit note, {note}")
    doc.add("h2", "ISO/TS 18571 ratings, linear and diagnosed model side by side")
    rows = []
    for n in summary["baseline"]["rating"]:
        for side, label in (("baseline", "linear"), ("extended", final_name)):
            rows.append([n, label, *(summary[side]["rating"][n][k] for k in RATING_KEYS)])
    doc.table(
        ["channel", "model", *RATING_KEYS],
        rows,
        "Posterior-mean model against the recording, both CFC-filtered, full rate, fit "
        "window (docs/rating.md)",
    )
    doc.add(
        "figure",
        (
            paths["fit"],
            "Every fitted channel: the filtered full-rate recording (black), the models' "
            "posterior-mean curves with 90% bands; velocity integrated from the impact "
            "speed at the window's start, displacement from v0 * t there; located windows "
            "shaded.",
        ),
    )
    doc.table(
        ["mechanism (form)", "phase", "log Bayes factor", "loglik gain at mode", "ELPD gain", "se",
         "max Pareto k"],
        [
            [
                mechanism_label(c["extension"]),
                c["phase"],
                c["delta_log_evidence"],
                c["delta_loglik_map"],
                c.get("delta_elpd", "not sampled"),
                c.get("delta_elpd_se", ""),
                c.get("pareto_k_max", ""),
            ]
            for c in summary["candidates"]
        ],
        "Candidates over the linear model: the Laplace log Bayes factor decides (bar "
        f"{summary['decision_rule']['min_log_bf']:g}); PSIS-LOO where the candidate was sampled",
    )  # fmt: skip
    doc.add("figure", (paths["candidates"], "Log Bayes factor of each candidate."))
    groups = sorted(
        {g for step in summary["selection_steps"] for g in step["delta_loglik_by_evidence"]}
    )
    doc.table(
        ["step", "model", "against", "log Bayes factor", "accepted", *groups],
        [
            [
                step["step"],
                step["model"],
                step["against"],
                step["delta_log_evidence"],
                step["accepted"],
                *(step["delta_loglik_by_evidence"].get(g, "") for g in groups),
            ]
            for step in summary["selection_steps"]
        ],
        "Which evidence decided: log-likelihood gain at the modes by channel, velocity and "
        "static crush (sequential terms: a velocity gain is given its channel's acceleration)",
    )
    if summary.get("pairs"):
        shown = summary["pairs"][:PAIRS_SHOWN]
        doc.table(
            ["pair (stronger single first)", "log Bayes factor over the best single",
             "loglik gain at mode"],
            [
                [" + ".join(mechanism_label(e) for e in row["extensions"]),
                 row["delta_log_evidence"], row["delta_loglik_map"]]
                for row in shown
            ],
            f"The second step's alternatives: the {len(shown)} best of {len(summary['pairs'])} "
            f"pairs fitted (a pair is named only when the first row clears the bar "
            f"{summary['decision_rule']['min_log_bf']:g}; all in diagnosis.json `pairs`)",
        )  # fmt: skip
    ppc = summary["checks"].get("predictive_checks", {})
    doc.table(
        ["model", "quantity", "recorded", "replicates q05", "median", "q95", "p-value"],
        [
            [label, q, v["observed"], v["replicate_q05"], v["replicate_median"],
             v["replicate_q95"], v["p_value"]]
            for label, rows in ppc.items()
            for q, v in rows.items()
        ],
        "Posterior-predictive checks of derived quantities (two-sided p-values)",
    )  # fmt: skip
    doc.add("figure", (paths["residuals"], "Whitened residuals before and after."))
    if summary["extended"]["parameters"]:
        doc.table(
            ["parameter", "mean", "sd", "q05", "q95"],
            [
                [k, v["mean"], v["sd"], v["q05"], v["q95"]]
                for k, v in summary["extended"]["parameters"].items()
            ],
            "Posterior of the added physics",
        )
    pred = summary["predicted"]
    caption = (
        f"Predictions of the {pred['model']} model; barrier force after "
        f"CFC{pred.get('barrier_force_cfc', 60)}, as load cells are reported; "
        "permanent_crush_m is the front's crush when the car leaves the barrier plus the "
        "set the m1-m2 link keeps (link_set_m: a bottoming out's closure beyond its gap), "
        "law_set_m the set of the model's own front law (zero for an elastic one), which "
        "the crush profile is weighed against"
    )
    spreads = pred["spreads"]
    if "barrier_force_at_contact_N" in spreads:
        step = spreads["barrier_force_at_contact_N"]["mean"]
        peak = spreads["barrier_force_peak_N"]["mean"]
        if peak > 0 and step >= 0.5 * peak:
            caption += (
                f". The force at contact ({step / 1e3:.0f} kN, {100 * step / peak:.0f}% of the "
                "peak) is the Kelvin damper's c1 v0 step, which no real front shows: where the "
                "peak sits at contact it is the model's, not the car's (docs/diagnosis.md)"
            )
    doc.table(
        ["predicted (not recorded)", "mean", "q05", "q95"],
        [[k, v["mean"], v["q05"], v["q95"]] for k, v in spreads.items()],
        caption,
    )
    model_form = pred.get("model_form", {})
    if model_form:
        any_entry = next(iter(model_form.values()))
        doc.table(
            ["with the model-form allowance", "q05", "q95", "correction", "scale",
             "fitted for", "n"],
            [[k, v["q05"], v["q95"], v["correction"], v["scale"], v.get("key", ""), v["n"]]
             for k, v in model_form.items()],
            "The 90% intervals above widened by the split-conformal correction that made such "
            "intervals cover the truth in 90% of n development cases fitted with the same "
            "channels (and, for the permanent crush, the same answer to whether a bottoming "
            f"out is named; {any_entry['fitted_on']}); simulated cars, so for a real front "
            "read them as a lower bound on the model-form error (docs/calibration.md)",
        )  # fmt: skip
    for name, block in pred.get("at_sensor", {}).items():
        widened = block.get("model_form", {})
        header = ["at the sensor", "mean", "q05", "q95"]
        rows = [[k, block[k]["mean"], block[k]["q05"], block[k]["q95"]] for k in SENSOR_METRICS]
        caption = (
            f"Channel {name} ({block['mass']}): the model plus the discrepancy this recording "
            "showed, the prediction of the tested car at that sensor (not of a design change), "
            "advanced by a draw of the data-acquisition chain's delay (0-0.3 ms; a delay L "
            "adds v0 L to the integrated crush). crush_at_rebound_end_m, the displacement "
            "when the barrier stops pushing, estimates the permanent crush"
        )
        if widened:
            any_entry = next(iter(widened.values()))
            header += ["q05 with allowance", "q95 with allowance"]
            rows = [r + ([widened[r[0]]["q05"], widened[r[0]]["q95"]] if r[0] in widened
                         else ["", ""]) for r in rows]  # fmt: skip
            caption += (
                "; the last two columns widen the interval by the model-form allowance fitted "
                f"on {any_entry['n']} simulated cars with this channel configuration (the "
                "structure is not the recording: mount, anti-alias filter; the front springs "
                "back after the rebound)"
            )
        doc.table(header, rows, caption + " (docs/calibration.md#model-form-allowance)")
        occupant = block.get("occupant")
        if occupant:
            prior = ", ".join(f"{k} {v}" for k, v in occupant["restraint"].items())
            doc.table(
                ["occupant (predicted, not recorded)", "mean", "q05", "q50", "q95"],
                [
                    [k, *(occupant[k][q] for q in ("mean", "q05", "q50", "q95"))]
                    for k in OCCUPANT_LOADS
                ],
                f"Occupant on the predicted compartment pulse of channel {name}: a point "
                "mass on a linear belt-and-airbag restraint with slack, one restraint draw "
                f"from generic priors per pulse draw ({prior}); the spread is mostly the "
                "restraint's, not the car's. A stand-in for a dummy's chest accelerometer "
                "(docs/occupant.md)",
            )
    paths.update(write_document(doc, out_dir))
    return paths
