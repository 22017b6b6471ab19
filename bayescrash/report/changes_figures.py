"""Figures of baseline + changes and of sweeps (matplotlib, PNG).

See docs/studies.md#baseline--changes and docs/studies.md#sweeps.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np

from bayescrash.report.study_figures import _COLORS, _save
from bayescrash.study.changes import improvement_sense

__all__ = ["LOAD_LABELS", "plot_paired", "plot_sweep", "plot_variance_split", "write_figures"]

#: Short axis labels of the compared loads.
LOAD_LABELS = {
    "olc_mps2": "OLC (m/s²)",
    "chest_decel_peak_mps2": "chest peak (m/s²)",
    "chest_clip3ms_mps2": "chest 3 ms clip (m/s²)",
    "peak_accel_m1_mps2": "peak accel m1 (m/s²)",
    "peak_accel_m2_mps2": "peak accel m2 (m/s²)",
    "mean_accel_m1_mps2": "mean accel m1 (m/s²)",
    "mean_accel_m2_mps2": "mean accel m2 (m/s²)",
    "dynamic_crush_m": "dynamic crush (m)",
    "permanent_crush_m": "permanent crush (m)",
}


def plot_paired(changes, path: Path) -> Path:
    """Paired difference (design - baseline) of every load per design: 90 % and 50 % bars."""
    loads, variants = changes.loads, changes.variants
    fig, axes = plt.subplots(
        1,
        len(loads),
        figsize=(2.6 * len(loads), 0.6 * len(variants) + 1.8),
        layout="constrained",
        sharey=True,
    )
    y = np.arange(len(variants))
    for ax, m in zip(np.atleast_1d(axes), loads, strict=True):
        for i, v in enumerate(variants):
            d = v.metrics[m] - changes.baseline.metrics[m]
            d = d[np.isfinite(d)]
            if d.size == 0:
                continue
            q = np.quantile(d, [0.05, 0.25, 0.5, 0.75, 0.95])
            c = _COLORS[i % len(_COLORS)]
            ax.plot([q[0], q[4]], [i, i], color=c, lw=1.5)
            ax.plot([q[1], q[3]], [i, i], color=c, lw=5, alpha=0.6)
            ax.plot(q[2], i, "o", color="k", ms=3)
        ax.axvline(0.0, color="k", lw=0.8)
        better = "← better" if improvement_sense(m) > 0 else "better →"
        ax.set_xlabel(f"Δ {LOAD_LABELS.get(m, m)}\n{better}", fontsize=8)
        ax.tick_params(labelsize=7)
    first = np.atleast_1d(axes)[0]
    first.set_yticks(y, [v.name for v in variants], fontsize=8)
    fig.suptitle(
        "Paired difference design - baseline, same car and restraint draws "
        "(thin: 90 %, thick: 50 %)"
    )
    return _save(fig, path)


def plot_variance_split(changes, path: Path) -> Path:
    """Share of each load's variance from the car (posterior) and from the restraint."""
    rows = [changes.baseline, *changes.variants]
    loads = [m for m in changes.loads if m.startswith(("olc", "chest"))] or list(changes.loads)
    fig, axes = plt.subplots(
        1,
        len(loads),
        figsize=(3.6 * len(loads), 0.45 * len(rows) + 1.6),
        layout="constrained",
        sharey=True,
    )
    y = np.arange(len(rows))
    for ax, m in zip(np.atleast_1d(axes), loads, strict=True):
        car = np.array([r.split[m]["car_share"] for r in rows], dtype=float)
        ax.barh(y, car, color="#1f77b4", label="car (posterior, and the change's own uncertainty)")
        ax.barh(y, 1.0 - car, left=car, color="#ff7f0e", label="restraint")
        ax.set_xlim(0, 1)
        ax.set_xlabel(f"share of Var {LOAD_LABELS.get(m, m)}", fontsize=8)
    first = np.atleast_1d(axes)[0]
    first.set_yticks(y, [r.name for r in rows], fontsize=8)
    fig.legend(*first.get_legend_handles_labels(), loc="outside lower center", ncols=2, fontsize=8)
    fig.suptitle("Where the spread comes from (law of total variance)")
    return _save(fig, path)


def _quantiles(values: np.ndarray) -> np.ndarray:
    v = values[np.isfinite(values)]
    return np.quantile(v, [0.05, 0.25, 0.5, 0.75, 0.95]) if v.size else np.full(5, np.nan)


def plot_sweep(result, path: Path) -> Path:
    """Each load against the swept factor (50 % and 90 % bands) and P(beats baseline)."""
    changes, sweep = result.changes, result.spec.sweep
    loads = changes.loads
    shape = sweep.shape
    x = np.asarray(sweep.factors[0].values)
    n_lines = shape[1] if len(shape) == 2 else 1
    fig, axes = plt.subplots(
        2,
        len(loads),
        figsize=(2.9 * len(loads), 6.2),
        layout="constrained",
        sharex=True,
        squeeze=False,
    )
    for j, m in enumerate(loads):
        q = np.array([_quantiles(v.metrics[m]) for v in changes.variants]).reshape(*shape, 5)
        p = np.array([v.paired[m]["p_improvement"] for v in changes.variants]).reshape(shape)
        ax, axp = axes[0, j], axes[1, j]
        for k in range(n_lines):
            qk = q if len(shape) == 1 else q[:, k]
            pk = p if len(shape) == 1 else p[:, k]
            c = _COLORS[k % len(_COLORS)]
            label = (
                None
                if len(shape) == 1
                else f"{sweep.factors[1].label} {sweep.factors[1].values[k]:.3g}"
            )
            if n_lines == 1 or k == n_lines // 2:  # 90 % band of the middle line only
                ax.fill_between(x, qk[:, 0], qk[:, 4], color=c, alpha=0.15, lw=0)
            ax.fill_between(x, qk[:, 1], qk[:, 3], color=c, alpha=0.35, lw=0)
            ax.plot(x, qk[:, 2], color=c, lw=1.2, label=label)
            axp.plot(x, pk, "o-", color=c, ms=3, lw=1)
        base = _quantiles(changes.baseline.metrics[m])
        ax.axhline(base[2], color="k", ls="--", lw=0.8)
        ax.set_title(LOAD_LABELS.get(m, m), fontsize=9)
        ax.tick_params(labelsize=7)
        axp.axhline(0.5, color="0.5", ls=":", lw=0.8)
        axp.set_ylim(-0.02, 1.02)
        axp.set_xlabel(sweep.factors[0].label, fontsize=8)
        axp.tick_params(labelsize=7)
        if sweep.factors[0].spacing == "log":
            axp.set_xscale("log")
            ticks = x[:: max(1, (len(x) - 1) // 4)]
            axp.set_xticks(ticks, [f"{t:.3g}" for t in ticks])
            axp.minorticks_off()
    axes[1, 0].set_ylabel("P(beats baseline)")
    axes[0, 0].set_ylabel("load: median, 50 % and 90 % bands")
    if len(shape) == 2:
        axes[0, 0].legend(fontsize=6)
    fig.suptitle("Sweep on the calibrated car (common draws; dashed: baseline median)")
    return _save(fig, path)


def write_figures(result, out_dir: Path) -> dict[str, Path]:
    """The figures of the changes section or the sweep; name -> path."""
    changes = result.changes
    figures = {"variance_split": plot_variance_split(changes, out_dir / "fig_variance_split.png")}
    if result.spec.sweep is not None:
        figures["sweep"] = plot_sweep(result, out_dir / "fig_sweep.png")
    else:
        figures["paired"] = plot_paired(changes, out_dir / "fig_paired.png")
    return figures
