"""Report of the ``paper`` study: the seed's figures next to ours, with the reasons.

See docs/studies.md#the-paper-study.
"""

from __future__ import annotations

import json
import warnings
from pathlib import Path
from typing import Any

import matplotlib.pyplot as plt
import numpy as np

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.paper import PARAMETER_NAMES
from bayescrash.report.html import Document, write_document
from bayescrash.report.study import _write_csv, build_document, build_summary, jsonable
from bayescrash.signal import cfc_filter
from bayescrash.signal.grid import TimeGrid

__all__ = ["write_paper_report"]


def _save(fig, path: Path) -> Path:
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def fig_sensor(sensor: dict, out: Path) -> Path:
    """The paper's Figures 3 and 4: sensor acceleration and its integrated velocity."""
    t, a, v = sensor["time"] * 1e3, sensor["accel"], sensor["velocity"]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(12, 3.8), layout="constrained")
    ax1.plot(t, a, lw=0.5, color="0.5", label="raw")
    ax1.plot(t, cfc_filter(a, sensor["dt_s"], "CFC60"), lw=1.2, color="k", label="CFC60")
    ax1.axvspan(sensor["samples_700_1399_time_s"][0] * 1e3,
                sensor["samples_700_1399_time_s"][1] * 1e3, color="C1", alpha=0.15,
                label="samples 700-1399")  # fmt: skip
    ax1.set(xlabel="time (ms)", ylabel="acceleration (m/s²)", title="Figure 3: sensor X accel")
    ax1.legend(fontsize=8, loc="lower right")  # "best" would scan every raw sample
    ax2.plot(t, v, color="k")
    ax2.axhline(0, color="0.7", lw=0.8)
    ax2.set(xlabel="time (ms)", ylabel="velocity (m/s)", title="Figure 4: velocity by integration")
    return _save(fig, out / "fig_paper_sensor.png")


def fig_model(parts: dict, out: Path) -> Path:
    """The paper's Figures 6 and 7 at its regression values and at ours, sensor on top."""
    sensor, reg, veh = parts["sensor"], parts["regression"], parts["vehicle"]
    grid = TimeGrid(0.0, sensor["dt_s"], round(0.25 / sensor["dt_s"]) + 1)
    sets = {"paper": reg["paper"]} | ({"ours (LSQ)": reg["ours"]} if "ours" in reg else {})
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.0), layout="constrained")
    keep = (sensor["time"] >= -0.005) & (sensor["time"] <= 0.25)
    ts = sensor["time"][keep] * 1e3
    for (name, p), ls in zip(sets.items(), ("--", "-"), strict=False):
        th = np.array([[p[n] for n in PARAMETER_NAMES]])
        r = CrashModel(veh).simulate(th, grid, ("v1", "v2", "a1", "a2"))
        for m, c in (("1", "C1"), ("2", "C0")):
            axes[0].plot(grid.times * 1e3, r["v" + m][0], ls, color=c, label=f"m{m} {name}")
            axes[1].plot(grid.times * 1e3, r["a" + m][0], ls, color=c, label=f"m{m} {name}")
    axes[0].plot(ts, sensor["velocity"][keep], color="k", label="sensor")
    acc = cfc_filter(sensor["accel"], sensor["dt_s"], "CFC60")[keep]
    axes[1].plot(ts, acc, color="k", label="sensor CFC60")
    axes[0].set(xlabel="time (ms)", ylabel="velocity (m/s)", title="Figure 6")
    axes[1].set(xlabel="time (ms)", ylabel="acceleration (m/s²)", title="Figure 7",
                ylim=(min(-800.0, acc.min() * 1.1), 400.0))  # fmt: skip
    axes[0].legend(fontsize=7, loc="upper right")
    return _save(fig, out / "fig_paper_model.png")


def _table1(doc: Document, t1: dict) -> None:
    doc.add("h2", "Table 1: crush and the energy estimate")
    doc.table(["zone", "pre-test (mm)", "post-test (mm)", "difference (mm)"],
              [[r["zone"], r["pre_test_mm"], r["post_test_mm"], r["difference_mm"]]
               for r in t1["rows"]])  # fmt: skip
    doc.table(["quantity", "paper", "ours"],
              [["mean crush dx (mm)", 366.3, t1["mean_crush_mm"]],
               ["a = V²/(2 dx) (m/s²)", 333.1, t1["energy_decel_mps2"]]])  # fmt: skip
    doc.add(
        "p",
        "Identical (zone 6's pre-test length is printed as '.769' in the seed, a typo for "
        "4769 mm; the difference column, 301 mm, is what enters the mean).",
    )


def _sensor(doc: Document, s: dict, fig: Path) -> None:
    doc.add("h2", "The sensor: 70-140 ms mean, peak and velocity (Figures 3 and 4)")
    doc.table(["quantity", "paper", "ours"], [
        ["mean over samples 700-1399 (m/s²)", -325.0, s["samples_700_1399_mean_mps2"]],
        ["mean over 70-140 ms after contact (m/s²)", "–", s["window_70_140ms_mean_mps2"]],
        ["raw peak (m/s²)", -2574.0, s["raw_peak_mps2"]],
        ["time of zero velocity (s)", "–", s["zero_velocity_time_s"]],
        ["minimum velocity (m/s)", "–", s["min_velocity_mps"]],
    ])  # fmt: skip
    t0, t1 = s["samples_700_1399_time_s"]
    doc.add(
        "p",
        f"The bundled recording is a reconstruction built to match the paper's printed "
        f"sensor figures, so the sample-window mean and the peak agree by construction. "
        f"The paper calls samples 700-1399 '70-140 ms', but NHTSA files start at "
        f"{s['t0_s']:g} s, so those samples are {t0 * 1e3:.0f}-{t1 * 1e3:.0f} ms after "
        "contact; the true 70-140 ms window gives the second row.",
    )
    doc.add(
        "figure", (fig, "Sensor acceleration (Figure 3) and velocity by integration (Figure 4)")
    )


def _regression(doc: Document, reg: dict, fig: Path) -> None:
    doc.add("h2", "Regression values (Section 3.1) and Figures 6-7")
    ours = reg.get("ours", {})
    rows = [[n, reg["paper"][n], reg["paper"][n], ours.get(n, "–")] for n in PARAMETER_NAMES]
    rows.append(["RMSE vs recording, CFC60, 0-150 ms (m/s²)", "–",
                 reg["paper_rmse_cfc60_mps2"], reg.get("ours_rmse_cfc60_mps2", "–")])  # fmt: skip
    m2 = reg["m2_contact_mean_decel_mps2"]
    rows.append(["m2 mean deceleration, contact phase (m/s²)", 274.4, m2["paper"],
                 m2.get("ours", "–")])  # fmt: skip
    doc.table(["quantity", "paper (printed)", "paper's values on this recording",
               "ours (least squares)"], rows)  # fmt: skip
    doc.add("p", "Our parameters differ because the paper fitted the real test-15005 engine "
                 "signal, which is not available here; we fit the reconstruction (the RMSE row "
                 "scores both parameter sets on the same data). The paper's 'total deceleration "
                 "of mass 2' (28 g = 274.4 m/s²) is reproduced by the contact-phase mean of m2 "
                 f"at its own regression values: {m2['paper']:.1f} m/s² here.")  # fmt: skip
    doc.add(
        "figure",
        (
            fig,
            "Velocity (Figure 6) and deceleration (Figure 7) of m1 and m2 at the "
            "paper's regression values (dashed) and ours (solid), sensor in black",
        ),
    )


def _monte_carlo(doc: Document, parts: dict) -> None:
    doc.add("h2", "Monte Carlo tables (Tables 2 and 3): average accelerations")
    rows = [[r["design"], r["stage"], r["definition"], r["m1_mps2"], r["m2_mps2"],
             r["paper_m1_mps2"], r["paper_m2_mps2"]] for r in parts["monte_carlo"]]  # fmt: skip
    doc.table(
        ["design", "stage", "definition", "ours m1", "ours m2", "paper m1", "paper m2"],
        rows,
        "Mean over draws of each draw's average acceleration (m/s²)",
    )
    doc.table(["definition", "meaning"], [[k, v] for k, v in parts["definitions"].items()])
    doc.add(
        "p",
        "The paper's values (-3 to -30 m/s²) are an order of magnitude below any pulse "
        "average (contact-phase means are -140 to -270 m/s²). The only average that "
        "small is a time average over a long simulated record, which equals "
        "(v(T) - v0)/T: once the motion settles (the linear model's car stays on the "
        "barrier, v -> 0) it is -v0/T for both masses and every design. The paper's "
        "strong-damping pair (-8.51, -8.43, nearly equal, as a settled record gives) "
        f"matches T = {parts['t_settled_s']:.2f} s; its other pairs differ between m1 and "
        "m2 and between designs, which no record length reproduces with these priors "
        "(their printed values cannot be recovered from the text). We therefore report "
        "our values under every definition, the 'settled' one included.",
    )


def answer(parts: dict, result) -> str:
    """The opening paragraph: what was asked, what the data say, how sure (from ``parts``)."""
    t1, sensor, reg = parts["table1"], parts["sensor"], parts["regression"]
    said = (
        f"Table 1 gives a mean crush of {t1['mean_crush_mm']:.1f} mm (paper 366.3) and "
        f"V²/(2 dx) = {t1['energy_decel_mps2']:.1f} m/s² (paper 333.1); the sensor's "
        f"samples 700-1399 average {sensor['samples_700_1399_mean_mps2']:.1f} m/s² (paper "
        f"-325) with a raw peak of {sensor['raw_peak_mps2']:.0f} m/s² (paper -2574)"
    )
    if "ours_rmse_cfc60_mps2" in reg:
        said += (
            f"; on this recording the paper's regression values fit with RMSE "
            f"{reg['paper_rmse_cfc60_mps2']:.1f} m/s² (CFC60, 0-150 ms) and our least "
            f"squares with {reg['ours_rmse_cfc60_mps2']:.1f} m/s²"
        )
    if result is None:
        sure = "no posterior was sampled in this run, so only the deterministic checks stand"
    elif result.converged:
        sure = "every design's sampler met the convergence rule"
    else:
        sure = "a sampler did NOT converge, so the posterior part is unreliable"
    return (
        "Asked: do the seed paper's numbers (Table 1, the sensor figures, the regression and "
        f"the Monte Carlo tables) come out of its own data and model? The data say: {said}. "
        f"How sure: the first numbers are arithmetic on the recording; {sure}. The evidence "
        "follows."
    )


def write_paper_report(spec, parts: dict, result, out: Path, seed: int, quick: bool) -> dict:
    """Write report.html/md, summary.json, CSV tables and figures of the paper study."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)
        return _write_paper_report(spec, parts, result, out, seed, quick)


def _write_paper_report(spec, parts: dict, result, out: Path, seed: int, quick: bool) -> dict:
    from bayescrash.report.study import _netcdf, write_tables
    from bayescrash.report.study_figures import write_study_figures

    out.mkdir(parents=True, exist_ok=True)
    figs = {"sensor": fig_sensor(parts["sensor"], out), "model": fig_model(parts, out)}
    doc = Document(f"{spec.title} — the seed paper's numbers beside ours")
    doc.add("p", answer(parts, result))
    if quick:
        doc.add("warn", "QUICK RUN (--quick): short sampler runs, for a first look only.")
    _table1(doc, parts["table1"])
    _sensor(doc, parts["sensor"], figs["sensor"])
    _regression(doc, parts["regression"], figs["model"])
    _monte_carlo(doc, parts)
    summary: dict[str, Any] = {}
    paths: dict[str, Path] = {}
    if result is not None:
        summary = build_summary(result)
        paths.update(write_tables(result, summary, out))
        paths.update(_netcdf(result, out))
        study_figs = write_study_figures(result, out)
        paths.update(study_figs)
        doc.add("h2", "Posterior version: design study over the four paper designs")
        doc.blocks += build_document(result, summary, study_figs).blocks
    sensor = {k: v for k, v in parts["sensor"].items() if k not in ("time", "accel", "velocity")}
    summary.update({
        "study": spec.name, "quick": quick, "seed": seed, "table1": parts["table1"],
        "sensor": sensor, "regression": parts["regression"], "monte_carlo": parts["monte_carlo"],
        "monte_carlo_definitions": parts["definitions"], "v10146": parts["v10146"],
    })  # fmt: skip
    if parts["v10146"]:
        doc.add("h2", "NHTSA v10146 (real test), CFC 60 pulse metrics")
        chans = parts["v10146"]["channels"]
        keys = list(next(iter(chans.values())))
        doc.table(["metric", *chans], [[k, *(chans[c][k] for c in chans)] for k in keys])
    paths["summary"] = out / "summary.json"
    paths["summary"].write_text(json.dumps(jsonable(summary), indent=2) + "\n", encoding="utf-8")
    paths["monte_carlo"] = _write_csv(
        out / "tables" / "monte_carlo.csv",
        list(parts["monte_carlo"][0]),
        [list(r.values()) for r in parts["monte_carlo"]],
    )
    paths.update({f"fig_{k}": v for k, v in figs.items()})
    paths.update(write_document(doc, out))
    return paths
