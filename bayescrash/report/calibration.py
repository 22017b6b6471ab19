"""Figures and the HTML/Markdown report of a calibration run.

Figure functions take a calibration result and an optional ``ax``; :func:`write_report`
writes ``report.html`` and ``report.md``. See docs/calibration.md#pipeline.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bayescrash.inference.convergence import az
from bayescrash.report.html import Document, setup_warning, write_document


def _axes(ax, figsize=(7.0, 4.0)):
    if ax is None:
        _fig, ax = plt.subplots(figsize=figsize, layout="constrained")
    return ax.figure, ax


def _channel(result, name: str):
    return next(ch for ch in result.likelihood.channels if ch.obs.name == name)


def _draws(idata, var: str) -> np.ndarray:
    x = np.asarray(idata.posterior_predictive[var])
    return x.reshape(-1, x.shape[-1])


def plot_predictive(result, name: str, ax=None):
    """Data vs posterior-predictive bands of one channel (m/s^2 over ms).

    Shows the raw and the filtered, decimated data, the posterior mean model, the
    90 % band of the model and the 90 % band of replicates with the fitted noise model.
    """
    fig, ax = _axes(ax)
    ch = _channel(result, name)
    t_ms = 1e3 * ch.times
    model, reps = _draws(result.idata, f"{name}_model"), _draws(result.idata, name)
    g = ch.obs.grid
    raw_mask = (g.times >= ch.obs.window[0]) & (g.times <= ch.obs.window[1])
    ax.plot(1e3 * g.times[raw_mask], ch.obs.values[raw_mask], color="0.8", lw=0.5, label="raw")
    ax.fill_between(
        t_ms,
        *np.quantile(reps, [0.05, 0.95], axis=0),
        color="C0",
        alpha=0.2,
        label="90% predictive (with noise)",
    )
    ax.fill_between(
        t_ms, *np.quantile(model, [0.05, 0.95], axis=0), color="C0", alpha=0.5, label="90% model"
    )
    ax.plot(t_ms, model.mean(axis=0), color="C0", lw=1.2, label="posterior mean model")
    ax.plot(t_ms, ch.data, "k.", ms=3, label="data (filtered, decimated)")
    ax.set(xlabel="time after contact (ms)", ylabel="acceleration (m/s$^2$)", title=ch.obs.label)
    # a fixed corner: "best" scans every raw sample (slow, and a warning under load)
    ax.legend(fontsize=7, loc="lower right")
    return fig


def plot_residuals(result, name: str, ax=None):
    """Residuals data - posterior mean model over time, with the +-2 sd noise band."""
    fig, ax = _axes(ax)
    ch = _channel(result, name)
    resid = ch.data - _draws(result.idata, f"{name}_model").mean(axis=0)
    params = {
        base: float(np.asarray(result.idata.posterior[f"{base}_{ch.obs.channel_id}"]).mean())
        for base in ch.noise.parameters
    }
    sd = ch.noise.marginal_sd(ch.data.size, params)
    t_ms = 1e3 * ch.times
    ax.fill_between(
        t_ms, -2 * sd, 2 * sd, color="C1", alpha=0.2, label="+-2 sd of the residual model"
    )
    ax.plot(t_ms, resid, "k.-", ms=3, lw=0.6, label="residual")
    ax.axhline(0.0, color="0.5", lw=0.8)
    ax.set(
        xlabel="time after contact (ms)",
        ylabel="data - model (m/s$^2$)",
        title=f"residuals, {ch.obs.label}",
    )
    ax.legend(fontsize=7, loc="upper right")
    return fig


def plot_pair(result, ax=None):
    """Pair (corner) plot of the model parameters."""
    names = list(result.space.names[: result.likelihood.n_model])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        axes = az.plot_pair(
            result.idata,
            var_names=names,
            kind="scatter",
            marginals=True,
            ax=ax,
            scatter_kwargs={"alpha": 0.3, "s": 3},
        )
    return np.ravel(axes)[0].figure


def plot_trace(result, ax=None):
    """Trace plots of every sampled parameter: one line per walker, one pooled density.

    The walkers of one ensemble are not independent chains, so their draws are pooled
    into one density per parameter (one KDE per walker hid the shape behind dozens of
    curves and took most of a report's drawing time).
    """
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        axes = az.plot_trace(
            result.idata, var_names=list(result.space.names), compact=True, combined=True, axes=ax
        )
    return np.ravel(axes)[0].figure


def write_figures(result, out_dir: str | Path) -> dict[str, Path]:
    """Write every figure as PNG into ``out_dir``; returns name -> path."""
    out = Path(out_dir)
    paths = {}
    jobs = [("pair", lambda: plot_pair(result)), ("trace", lambda: plot_trace(result))]
    for ch in result.likelihood.channels:
        n = ch.obs.name
        jobs.append((f"predictive_{n}", lambda n=n: plot_predictive(result, n)))
        jobs.append((f"residuals_{n}", lambda n=n: plot_residuals(result, n)))
    for key, job in jobs:
        fig = job()
        paths[f"figure_{key}"] = out / f"{key}.png"
        fig.savefig(paths[f"figure_{key}"], dpi=110)
        plt.close(fig)
    return paths


#: Columns of the ISO/TS 18571 rating tables (keys of ``Rating.as_dict()``).
RATING_KEYS = ("corridor", "phase", "magnitude", "slope", "overall", "grade")


def rating_rows(ratings: dict[str, dict], labels: dict[str, str] | None = None) -> list[list]:
    """Table rows ``[channel, corridor, phase, magnitude, slope, overall, grade]``."""
    labels = labels or {}
    return [[labels.get(n, n), *(r[k] for k in RATING_KEYS)] for n, r in ratings.items()]


def _relative_width(stats: dict) -> float:
    return (stats["q95"] - stats["q05"]) / abs(stats["mean"]) if stats["mean"] else float("nan")


def answer(summary: dict, quick: bool = False) -> str:
    """The opening paragraph: what was asked, what the data say, how sure (from ``summary``)."""
    params = summary["parameters"]
    chans = ", ".join(c["name"] for c in summary["channels"])
    values = "; ".join(
        f"{n} = {v['mean']:.3g} [{v['q05']:.3g}, {v['q95']:.3g}]" for n, v in params.items()
    )
    ratings = summary.get("rating", {})
    fit = "; ".join(
        f"{n}: ISO/TS 18571 {r['overall']:.2f} ({r['grade']}), "
        f"RMSE {summary['fit'][n]['rmse_mps2']:.3g} m/s^2"
        for n, r in ratings.items()
    )
    widest = max(params, key=lambda n: _relative_width(params[n]))
    narrowest = min(params, key=lambda n: _relative_width(params[n]))
    if summary["converged"]:
        sure = (
            f"the sampler met the convergence rule (R-hat max {summary['rhat_max']:.3f}, "
            f"bulk ESS min {summary['ess_bulk_min']:.0f})"
        )
    else:
        sure = (
            f"the sampler did NOT converge (R-hat max {summary['rhat_max']:.3f}, bulk ESS "
            f"min {summary['ess_bulk_min']:.0f}, stopped by {summary['stopped_by']}), so "
            "these intervals are not reliable"
        )
    if quick:
        sure += " and this was a --quick run"
    return (
        f"Asked: which stiffnesses and dampings of the paper's two-mass model (design "
        f"{summary['design']}) does the recording {summary['title'] or summary['recording']} "
        f"support, fitting {chans}? The data say (posterior mean [5 %, 95 %], SI units): "
        f"{values}. The posterior-mean model against the filtered recording: {fit}. "
        f"How sure: {sure}; the 90 % interval is narrowest for {narrowest} "
        f"({100 * _relative_width(params[narrowest]):.0f} % of its mean) and widest for "
        f"{widest} ({100 * _relative_width(params[widest]):.0f} %). The evidence follows."
    )


def build_document(result, figures: dict[str, Path], quick: bool = False) -> Document:
    """The calibration report: answer, parameters, ratings, figures, noise, convergence."""
    s = result.summary
    doc = Document(f"Calibration: {s['title'] or s['recording']}")
    doc.add("p", answer(s, quick))
    if warning := setup_warning(s.get("setup")):
        doc.add("warn", warning)
    if not s["converged"]:
        doc.add("warn", result.convergence.message() + " The posterior is NOT reliable.")
    if quick:
        doc.add("warn", "QUICK RUN (--quick): capped sampler run, for a first look only.")
    lsq, paper = s["lsq"]["values"], s["paper_regression"]
    doc.table(
        ["parameter", "posterior mean", "sd", "q05", "q95", "least squares", "paper"],
        [
            [n, v["mean"], v["sd"], v["q05"], v["q95"], lsq.get(n), paper.get(n)]
            for n, v in s["parameters"].items()
        ],
        "Model parameters (SI units: N/m, N.s/m)",
    )
    labels = {ch.obs.name: ch.obs.label for ch in result.likelihood.channels}
    doc.add("h2", "Fit in the field's terms: ISO/TS 18571")
    doc.table(
        ["channel", *RATING_KEYS],
        rating_rows(s["rating"], labels),
        "Posterior-mean model against the recording, both CFC-filtered, full rate, fit "
        "window (docs/rating.md)",
    )
    doc.table(
        ["channel", "RMSE (m/s^2)", "RMS of filtered data (m/s^2)", "points compared"],
        [
            [labels[n], f["rmse_mps2"], f["data_rms_mps2"], c["n_points"]]
            for (n, f), c in zip(s["fit"].items(), s["channels"], strict=True)
        ],
        f"Fit on the likelihood's grid (every {1000 * s['likelihood']['decimate_s']:g} ms)",
    )
    doc.add("h2", "Data against the model")
    for ch in result.likelihood.channels:
        n = ch.obs.name
        if f"figure_predictive_{n}" in figures:
            doc.add(
                "figure",
                (figures[f"figure_predictive_{n}"], f"{ch.obs.label}: data and 90 % bands"),
            )
        if f"figure_residuals_{n}" in figures:
            doc.add("figure", (figures[f"figure_residuals_{n}"], f"{ch.obs.label}: residuals"))
    doc.add("h2", "Posterior")
    if "figure_pair" in figures:
        doc.add("figure", (figures["figure_pair"], "Pair plot of the model parameters"))
    doc.table(
        ["noise parameter", "mean", "sd", "q05", "q95"],
        [[n, v["mean"], v["sd"], v["q05"], v["q95"]] for n, v in s["noise_parameters"].items()],
        f"Residual model: {s['likelihood']['noise']}",
    )
    doc.table(
        ["channel", "sensor noise before contact (m/s^2, filtered)", "residual model"],
        [
            [
                c["id"],
                "none recorded"
                if c["sensor_sd_precontact_mps2"] is None
                else c["sensor_sd_precontact_mps2"],
                ", ".join(
                    f"{k} {v['mean']:.3g} [{v['q05']:.3g}, {v['q95']:.3g}]"
                    for k, v in c["noise"].items()
                ),
            ]
            for c in s["channels"]
        ],
        "Sensor noise measured before contact beside the fitted residual model "
        "(disc_sd: discrepancy amplitude, m/s; disc_time: its time scale, s)",
    )
    doc.add("p", "Evidence in the likelihood: " + "; ".join(s["likelihood"]["evidence"]) + ".")
    doc.add("h2", "Convergence")
    doc.table(
        ["converged", "R-hat max", "bulk ESS min", "stopped by", "wall (s)"],
        [[s["converged"], s["rhat_max"], s["ess_bulk_min"], s["stopped_by"], s["wall_s"]]],
    )
    if "figure_trace" in figures:
        doc.add("figure", (figures["figure_trace"], "Trace of every sampled parameter"))
    return doc


def write_report(
    result, figures: dict[str, Path], out_dir: str | Path, quick: bool = False
) -> dict[str, Path]:
    """Write ``report.html`` (self-contained) and ``report.md`` into ``out_dir``.

    Parameters
    ----------
    result : CalibrationResult
    figures : dict of str to Path
        From :func:`write_figures` (missing figures are left out).
    out_dir : str or Path
    quick : bool
        The run was a ``--quick`` one (said in the report).

    Returns
    -------
    dict of str to Path
        ``"html"`` and ``"markdown"``.
    """
    return write_document(build_document(result, figures, quick), Path(out_dir))
