"""Bayesian calibration of a crash model against a recording (library entry point).

:func:`calibrate` runs the whole chain from recording to ArviZ InferenceData; the command
line is ``bayescrash calibrate``. See docs/calibration.md#library-api.

The problem it samples is the one :func:`bayescrash.inference.assembly.assemble` builds:

>>> from bayescrash.inference.assembly import assemble
>>> from bayescrash.resources import default_recording_path
>>> problem = assemble(default_recording_path())
>>> problem.space.names
('k1', 'k2', 'c1', 'c2', 'disc_sd_engine', 'disc_time_engine')
"""

from __future__ import annotations

import json
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayescrash.inference.assembly import assemble
from bayescrash.inference.checkpoint import Checkpoint
from bayescrash.inference.convergence import (
    ConvergenceReport,
    assess_convergence,
    az,
    summarize,
    to_inference_data,
    warn_if_not_converged,
)
from bayescrash.inference.designs import Design, ParameterSpace
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig, LogPosterior
from bayescrash.inference.lsq import DEFAULT_STARTS, LSQResult, fit_least_squares
from bayescrash.inference.observations import (
    DEFAULT_WINDOW_S,
)
from bayescrash.inference.rating import ChannelCurves, channel_curves, ratings_json
from bayescrash.inference.sampler import (
    ChainResult,
    SamplerSettings,
    run_ensemble,
    single_threaded_blas,
)
from bayescrash.jsonutil import to_jsonable
from bayescrash.model.paper import PAPER_REGRESSION
from bayescrash.recordings import Recording
from bayescrash.recordings.plausibility import setup_record

#: Sampler caps of ``quick=True`` (smoke runs; may well not converge).
QUICK_SETTINGS = SamplerSettings(min_steps=300, chunk=200, max_steps=1500, max_wall_s=30.0)


@dataclass(frozen=True, eq=False)
class CalibrationResult:
    """Everything a calibration produced.

    Attributes
    ----------
    idata : arviz.InferenceData
    summary : dict
        The ``summary.json`` content (docs/conventions.md schema plus more keys).
    lsq : LSQResult
    convergence : ConvergenceReport
    likelihood : CrashLikelihood
    space : ParameterSpace
    chain : ChainResult
    """

    idata: az.InferenceData
    summary: dict
    lsq: LSQResult
    convergence: ConvergenceReport
    likelihood: CrashLikelihood
    space: ParameterSpace
    chain: ChainResult

    @property
    def converged(self) -> bool:
        """Whether the run met the convergence rule."""
        return self.convergence.converged

    def model_draws(self) -> np.ndarray:
        """Posterior draws of the model parameters, shape (n_draws, n_model)."""
        return posterior_model_draws(self.idata, self.space.names[: self.likelihood.n_model])

    def channel_curves(self) -> dict[str, ChannelCurves]:
        """Full-rate filtered recording and model curves per channel (the rated ones)."""
        return channel_curves(self.likelihood, self.model_draws())

    def save(self, out_dir: str | Path) -> dict[str, Path]:
        """Write ``posterior.nc`` and ``summary.json`` into ``out_dir`` (figures: report/)."""
        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        paths = {"posterior": out / "posterior.nc", "summary": out / "summary.json"}
        self.idata.to_netcdf(str(paths["posterior"]))
        paths["summary"].write_text(json.dumps(to_jsonable(self.summary), indent=2) + "\n")
        return paths


def posterior_model_draws(idata, names: Sequence[str]) -> np.ndarray:
    """Posterior draws of ``names`` from InferenceData, shape (n_draws, len(names))."""
    return np.stack([np.asarray(idata.posterior[n]).reshape(-1) for n in names], axis=1)


def _fit_quality(idata, likelihood: CrashLikelihood) -> dict:
    out = {}
    for ch in likelihood.channels:
        mean_pred = np.asarray(idata.posterior_predictive[f"{ch.obs.name}_model"]).mean(axis=(0, 1))
        out[ch.obs.name] = {
            "rmse_mps2": float(np.sqrt(np.mean((ch.data - mean_pred) ** 2))),
            "data_rms_mps2": ch.scale,
            "raw_rms_mps2": float(np.sqrt(np.mean(ch.obs.values[_window_mask(ch)] ** 2))),
        }
    return out


def _window_mask(ch) -> np.ndarray:
    t = ch.obs.grid.times
    return (t >= ch.obs.window[0]) & (t <= ch.obs.window[1])


def _summary(result_parts: dict) -> dict:
    lik, space, report = result_parts["likelihood"], result_parts["space"], result_parts["report"]
    idata, lsq, chain = result_parts["idata"], result_parts["lsq"], result_parts["chain"]
    stats = summarize(idata, space.names)
    n_model = lik.n_model
    return {
        "parameters": {n: stats[n] for n in space.names[:n_model]},
        "noise_parameters": {n: stats[n] for n in space.names[n_model:]},
        "converged": report.converged,
        "rhat_max": report.rhat_max,
        "ess_bulk_min": report.ess_bulk_min,
        "wall_s": result_parts["wall_s"],
        "sampling_wall_s": chain.wall_s,
        "processes": chain.processes,
        "ess_bulk_per_s": report.ess_bulk_min / max(result_parts["wall_s"], 1e-9),
        "stopped_by": chain.stopped_by,
        "n_steps": chain.n_steps,
        "reproduce": f"--max-steps {chain.n_steps} with the same seed gives this result exactly",
        "diagnostics": report.to_dict(),
        "lsq": {
            "values": lsq.values(),
            "cost": lsq.cost,
            "rmse_mps2": lsq.rmse,
            "n_starts": len(lsq.starts),
            "comparison": lsq.comparison(),
        },
        "paper_regression": dict(PAPER_REGRESSION),
        "design": space.design_name,
        "priors": space.describe(),
        "channels": [
            {
                "id": ch.obs.channel_id,
                "mass": ch.obs.mass,
                "name": ch.obs.name,
                "location": ch.obs.location,
                "window_s": list(ch.obs.window),
                "n_points": int(ch.data.size),
                "n_velocity_points": 0 if ch.velocity is None else int(ch.velocity.data.size),
                # sensor noise of the filtered channel, measured before contact (m/s^2)
                "sensor_sd_precontact_mps2": ch.sensor_sd,
                "noise": {
                    base: stats[f"{base}_{ch.obs.channel_id}"] for base in ch.noise.parameters
                },
            }
            for ch in lik.channels
        ],
        "likelihood": {
            "cfc": lik.config.cfc,
            "decimate_s": lik.step * lik.dt,
            "noise": lik.config.noise_model.name,
            "evidence": lik.evidence(),
            "static_crush_observed_m": lik.crush_observed_m,
            "static_crush_sd_m": lik.crush_sd_m,
        },
        "fit": _fit_quality(idata, lik),
        # ISO/TS 18571 of the posterior-mean model, full rate, filtered (docs/rating.md)
        "rating": ratings_json(
            channel_curves(lik, posterior_model_draws(idata, space.names[:n_model]))
        ),
        "model": {
            "extensions": list(lik.model.extension_names),
            "m1_kg": lik.model.vehicle.m1_kg,
            "m2_kg": lik.model.vehicle.m2_kg,
            "v0_mps": lik.model.vehicle.v0_mps,
        },
        **result_parts["extra"],
    }


def calibrate(
    recording: Recording | str | Path,
    channels: Sequence[str | int] | None = None,
    design: str | Design = "default",
    extensions: Sequence[str] = (),
    seed: int | None = 0,
    likelihood_config: LikelihoodConfig | None = None,
    window: Sequence[float] = DEFAULT_WINDOW_S,
    sampler: SamplerSettings | None = None,
    n_starts: int = DEFAULT_STARTS,
    quick: bool = False,
    rng: np.random.Generator | None = None,
    checkpoint: Checkpoint | None = None,
) -> CalibrationResult:
    """Calibrate the paper's model (plus ``extensions``) against a recording.

    Parameters
    ----------
    recording : Recording, str or Path
        A loaded recording or a path (EV5 folder/zip, CSV with sidecar).
    channels : sequence of str or int, optional
        Channel choices ``"93"``, ``"95:m1"``; default: the primary X accelerometer.
    design : str or Design
        Prior design (``"default"``, ``"weak_damping"``, ...).
    extensions : sequence of str
        Physics extensions to add to the model.
    seed : int or None
        Seed of the ``np.random.Generator`` (ignored when ``rng`` is given).
    likelihood_config : LikelihoodConfig, optional
        Filter, decimation, noise model, static-crush term.
    window : (float, float)
        Fit window (s).
    sampler : SamplerSettings, optional
        Run-length settings (``quick=True`` uses :data:`QUICK_SETTINGS`).
    n_starts : int
        Prior-drawn least-squares starts (the paper's values are one more).
    quick : bool
        Short capped run for smoke tests (2 starts, at most 1,500 steps).
    rng : np.random.Generator, optional
    checkpoint : Checkpoint, optional
        Save the sampler's state at every chunk boundary; with ``checkpoint.resume``
        continue a killed run from it (the result equals an uninterrupted run's).
        See docs/reliability.md#checkpoint-and-resume.

    Returns
    -------
    CalibrationResult
        A run that misses the convergence rule emits a ConvergenceWarning and has
        ``summary["converged"] == False``.
    """
    with single_threaded_blas():  # small matrices: threads only contend
        t_start = time.perf_counter()
        rng = rng if rng is not None else np.random.default_rng(seed)
        problem = assemble(recording, channels, window, extensions, likelihood_config, design)
        rec, obs, lik, space = (
            problem.recording,
            problem.observations,
            problem.likelihood,
            problem.space,
        )
        source = rec.metadata.source if isinstance(recording, Recording) else str(recording)
        lsq = fit_least_squares(lik, space, rng, 2 if quick else n_starts)
        seed_theta = np.array([lsq.values()[n] for n in space.names])
        u0 = space.to_unconstrained(seed_theta[None, :])[0]  # may sit on a bound
        settings = sampler or (QUICK_SETTINGS if quick else SamplerSettings())

        def prior_starts(n: int) -> np.ndarray:  # drawn only when the seed's ball fails
            return space.to_unconstrained(space.sample_prior(rng, n))

        chain = run_ensemble(
            LogPosterior(lik, space),
            u0,
            rng,
            settings,
            space.unconstrained_bounds(),
            prior_starts,
            checkpoint,
        )
        report = assess_convergence(chain, space.names)
        warn_if_not_converged(report)
        attrs = {
            "design": space.design_name,
            "channels": [o.name for o in obs],
            "converged": int(report.converged),
            "tau": report.tau,
            "seed": -1 if seed is None else int(seed),
            "recording": source,
            "inference_library": "emcee",
        }
        idata = to_inference_data(chain, space, lik, rng, attrs)
        wall = time.perf_counter() - t_start
        extra = {"seed": seed, "recording": source, "title": rec.metadata.title}
        extra["setup"] = setup_record(rec.metadata)
        parts = dict(likelihood=lik, space=space, report=report, idata=idata, lsq=lsq)
        parts.update(chain=chain, wall_s=wall, extra=extra)
        return CalibrationResult(idata, _summary(parts), lsq, report, lik, space, chain)
