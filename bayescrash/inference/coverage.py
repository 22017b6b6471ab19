"""Frequentist coverage of the calibration's credible intervals.

See docs/calibration.md#coverage-honest-spreads.
"""

from __future__ import annotations

import warnings

import numpy as np

from bayescrash.errors import ConvergenceWarning
from bayescrash.inference.calibrate import calibrate
from bayescrash.inference.designs import Design, get_design
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.sampler import SamplerSettings
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle


def coverage_study(
    n_recordings: int = 50,
    design: str | Design = "weak_damping",
    seed: int = 0,
    level: float = 0.9,
    noise_fraction: float = 0.05,
    corr_time_s: float = 0.001,
    sampler: SamplerSettings | None = None,
    vehicle: Vehicle | None = None,
    callback=None,
    likelihood_config: LikelihoodConfig | None = None,
) -> dict:
    """Frequentist coverage of the credible intervals on synthetic recordings.

    Each recording draws its true k1, k2, c1, c2 from ``design``'s prior, simulates
    both masses through the exact model (10 kHz, -50 to 300 ms), adds AR(1) noise
    (sd ``noise_fraction`` of the pulse RMS, correlation time ``corr_time_s``) and is
    calibrated under the same design with both channels, with ``likelihood_config``
    (default: the calibration's default likelihood).

    Returns
    -------
    dict
        ``"table"``: per parameter ``coverage`` (fraction of equal-tailed ``level``
        intervals containing the truth), ``mean_width`` and ``mean_rel_width``;
        ``"rows"``: per recording truth, interval, ``converged``, ``wall_s``.
    """
    rng = np.random.default_rng(seed)
    model = CrashModel(vehicle or Vehicle(430.0, 1289.0, 15.86))
    names = model.parameter_names
    truths = get_design(design).resolve(model.parameters).sample_prior(rng, n_recordings)
    qs = [(1.0 - level) / 2.0, (1.0 + level) / 2.0]
    rows = []
    for i, truth in enumerate(truths):
        rec = synthetic_recording(model, truth, rng, ("m1", "m2"), noise_fraction, corr_time_s)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", ConvergenceWarning)
            res = calibrate(
                rec, ["m1", "m2"], design, likelihood_config=likelihood_config,
                sampler=sampler, rng=rng,
            )  # fmt: skip
        row = {"index": i, "converged": res.converged, "wall_s": res.summary["wall_s"]}
        for j, n in enumerate(names):
            lo, hi = np.quantile(np.asarray(res.idata.posterior[n]).ravel(), qs)
            row[n] = {"truth": float(truth[j]), "lo": float(lo), "hi": float(hi)}
        rows.append(row)
        if callback is not None:
            callback(row)
    table = {}
    for n in names:
        cov = [r[n]["lo"] <= r[n]["truth"] <= r[n]["hi"] for r in rows]
        width = [r[n]["hi"] - r[n]["lo"] for r in rows]
        rel = [w / r[n]["truth"] for w, r in zip(width, rows, strict=False)]
        table[n] = {
            "coverage": float(np.mean(cov)),
            "mean_width": float(np.mean(width)),
            "mean_rel_width": float(np.mean(rel)),
        }
    n_conv = sum(r["converged"] for r in rows)
    return {"level": level, "n": n_recordings, "n_converged": n_conv, "table": table, "rows": rows}
