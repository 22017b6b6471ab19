"""Derived-quantity checks and per-window residual comparison for a diagnosis.

Onset time, zero-velocity time, rebound and restitution, and permanent crush, of the
recording against the fitted models. See docs/diagnosis.md#2-locate-the-mismatch.
"""

from __future__ import annotations

import numpy as np

from bayescrash.diagnosis.fitting import CandidateFit
from bayescrash.diagnosis.scan import CrashPhases, MismatchWindow, crash_phases
from bayescrash.signal import cfc_filter, integrate_velocity
from bayescrash.signal.grid import TimeGrid

#: Onset: first time the filtered deceleration exceeds this fraction of its peak.
ONSET_FRACTION = 0.05


def posterior_mean_theta(fit: CandidateFit) -> np.ndarray:
    """Posterior mean of the draws (or the mode when unscored), shape (n_dim,)."""
    return fit.theta_draws.mean(axis=0) if fit.theta_draws is not None else fit.theta_map


def noise_of(fit: CandidateFit, channel_index: int = 0) -> dict[str, float]:
    """Posterior-mean noise parameters of one channel, by base name (``sigma``, ``rho``)."""
    lik = fit.likelihood
    params = lik.noise_parameters(posterior_mean_theta(fit), lik.channels[channel_index])
    return {k: float(v) for k, v in params.items()}


def mean_prediction(fit: CandidateFit) -> dict[str, np.ndarray]:
    """Posterior-mean prediction of each channel on its comparison grid.

    The mean over draws of the predictions (not the prediction at the mean).
    """
    lik = fit.likelihood
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    sub = draws[:: max(1, draws.shape[0] // 200)]
    preds, _ = lik.predict(sub[:, : lik.n_model])
    return {k: v.mean(axis=0) for k, v in preds.items()}


def whitened_residuals(
    fit: CandidateFit, channel_index: int = 0, noise_from: CandidateFit | None = None
) -> np.ndarray:
    """Whitened residuals (data minus posterior-mean model) of one channel, shape (m,).

    ``noise_from`` supplies the noise model (default: ``fit`` itself). A
    model's own noise estimate absorbs part of its misfit, so residuals of the
    paper's model are best whitened with the noise of the model that explains the
    recording (the diagnosed one), when there is one.
    """
    ch = fit.likelihood.channels[channel_index]
    resid = ch.data - mean_prediction(fit)[ch.obs.name]
    source = noise_from or fit
    noise = source.likelihood.channels[channel_index].noise
    return noise.whiten(resid, noise_of(source, channel_index))


def model_phases(fit: CandidateFit) -> CrashPhases:
    """Crash phases from the fitted model's own kinematics (posterior mean)."""
    lik = fit.likelihood
    theta = posterior_mean_theta(fit)[None, : lik.n_model]
    grid = lik.sim_grid
    resp = lik.model.simulate(theta, grid, ("x1", "v1", "v2", "barrier_force"))
    v = lik.model.vehicle
    v_cg = (v.m1_kg * resp["v1"][0] + v.m2_kg * resp["v2"][0]) / v.test_mass_kg
    return crash_phases(grid.times, resp["x1"][0], v_cg, resp["barrier_force"][0])


def rmse(fit: CandidateFit) -> float:
    """RMSE of the posterior-mean prediction over all channels' comparison points (m/s^2)."""
    preds = mean_prediction(fit)
    sq = [(ch.data - preds[ch.obs.name]) ** 2 for ch in fit.likelihood.channels]
    return float(np.sqrt(np.mean(np.concatenate(sq))))


def window_residuals(fits: dict[str, CandidateFit], windows: list[MismatchWindow]) -> list[dict]:
    """RMS residual of each model inside each located window (first channel)."""
    rows = []
    for w in windows:
        row = {"start_s": w.start_s, "end_s": w.end_s, "phase": w.phase}
        for label, fit in fits.items():
            ch = fit.likelihood.channels[0]
            inside = (ch.times >= w.start_s) & (ch.times <= w.end_s)
            resid = ch.data - mean_prediction(fit)[ch.obs.name]
            row[f"rms_{label}_mps2"] = float(np.sqrt(np.mean(resid[inside] ** 2)))
        rows.append(row)
    return rows


def _body_channel(fit: CandidateFit) -> int:
    """Index of the channel whose kinematics stand for the car's (m2 first; the barrier
    force, the centre of mass's, is a car's kinematics too)."""
    masses = [ch.obs.mass for ch in fit.likelihood.channels]
    return masses.index("m2") if "m2" in masses else 0


def _recording_kinematics(fit: CandidateFit) -> dict[str, float]:
    """Onset, zero-velocity time, rebound and pulse duration of the body channel."""
    ch = fit.likelihood.channels[_body_channel(fit)]
    obs = ch.obs
    v0 = fit.likelihood.model.vehicle.v0_mps
    acc = cfc_filter(obs.values, obs.grid.dt_s, fit.likelihood.config.cfc)
    return _kinematics(obs.grid, acc, v0)


def _kinematics(grid: TimeGrid, acc: np.ndarray, v0: float) -> dict[str, float]:
    t = grid.times
    vel = integrate_velocity(acc, grid.dt_s, v0, grid.t0_s)
    peak = np.abs(np.minimum(acc, 0)).max()
    onset_idx = np.flatnonzero(acc < -ONSET_FRACTION * peak)
    zero = np.flatnonzero((t >= 0) & (vel <= 0))
    onset = int(onset_idx[0]) if onset_idx.size else None
    out = {
        "onset_s": float(t[onset]) if onset is not None else float("nan"),
        "zero_velocity_s": float(t[zero[0]]) if zero.size else float("nan"),
        "rebound_velocity_mps": float(vel[zero[0] :].min()) if zero.size else float("nan"),
        "pulse_duration_s": float("nan"),
    }
    out["restitution"] = -out["rebound_velocity_mps"] / v0 if zero.size else float("nan")
    if onset is not None:
        after = onset + int(np.argmin(acc[onset:]))
        end = np.flatnonzero(acc[after:] > -ONSET_FRACTION * peak)
        if end.size:
            out["pulse_duration_s"] = float(t[after + end[0]] - t[onset])
    return out


def _model_kinematics(fit: CandidateFit) -> dict[str, float]:
    lik = fit.likelihood
    ch = lik.channels[_body_channel(fit)]
    theta = posterior_mean_theta(fit)[None, : lik.n_model]
    grid = ch.obs.grid
    resp = lik.model.simulate(theta, grid, (ch.obs.output,))
    acc = cfc_filter(ch.obs.model_signal(resp)[0], grid.dt_s, lik.config.cfc)
    out = _kinematics(grid, acc, lik.model.vehicle.v0_mps)
    out["permanent_crush_m"] = float(lik.predicted_crush(resp.scalars, 1)[0])
    return out


#: Derived quantities of the posterior-predictive checks.
CHECKED_QUANTITIES = ("restitution", "permanent_crush_m", "zero_velocity_s", "pulse_duration_s")


def predictive_checks(
    fit: CandidateFit, recording: dict[str, float], rng: np.random.Generator, n_draws: int = 120
) -> dict[str, dict[str, float]]:
    """Posterior-predictive checks of derived quantities, with two-sided p-values.

    Replicates are the model's quantity for posterior draws; the rebound (so the
    restitution) adds a draw of the fitted velocity discrepancy of the body channel,
    the permanent crush a draw of the static-crush term's sd. Times get no replicate
    noise. ``p = 2 min(P(rep <= obs), P(rep >= obs))``, at least ``1 / (n + 1)``.
    """
    lik = fit.likelihood
    index = _body_channel(fit)
    ch = lik.channels[index]
    draws = fit.theta_draws if fit.theta_draws is not None else fit.theta_map[None, :]
    sub = draws[rng.choice(draws.shape[0], min(n_draws, draws.shape[0]), replace=False)]
    grid = ch.obs.grid
    resp = lik.model.simulate(sub[:, : lik.n_model], grid, (ch.obs.output,))
    acc = cfc_filter(resp[ch.obs.output], grid.dt_s, lik.config.cfc)
    v0 = lik.model.vehicle.v0_mps
    reps = {q: np.empty(sub.shape[0]) for q in CHECKED_QUANTITIES}
    crush = lik.predicted_crush(resp.scalars, sub.shape[0])
    params = lik.noise_parameters(sub, ch)
    disc = np.asarray(params.get("disc_sd", np.zeros(sub.shape[0])), dtype=float)
    for i in range(sub.shape[0]):
        kin = _kinematics(grid, acc[i], v0)
        rebound = kin["rebound_velocity_mps"] + disc[i] * rng.standard_normal()
        reps["restitution"][i] = -rebound / v0
        reps["zero_velocity_s"][i] = kin["zero_velocity_s"]
        reps["pulse_duration_s"][i] = kin["pulse_duration_s"]
    reps["permanent_crush_m"] = crush + lik.crush_sd_m * rng.standard_normal(sub.shape[0])
    observed = dict(recording)
    if "static_crush_mean_m" in recording:
        observed["permanent_crush_m"] = recording["static_crush_mean_m"]
    out = {}
    for q in CHECKED_QUANTITIES:
        obs_q = observed.get(q, float("nan"))
        rep = reps[q][np.isfinite(reps[q])]
        if not np.isfinite(obs_q) or rep.size < 10:
            continue
        lo, hi = float(np.mean(rep <= obs_q)), float(np.mean(rep >= obs_q))
        out[q] = {
            "observed": float(obs_q),
            "replicate_q05": float(np.quantile(rep, 0.05)),
            "replicate_median": float(np.median(rep)),
            "replicate_q95": float(np.quantile(rep, 0.95)),
            "p_value": float(min(1.0, max(2.0 * min(lo, hi), 1.0 / (rep.size + 1)))),
        }
    return out


def derived_checks(
    fits: dict[str, CandidateFit],
    static_crush_mm: np.ndarray | None,
    rng: np.random.Generator | None = None,
) -> dict:
    """Recording versus each model: onset, zero velocity, rebound, restitution, crush.

    With ``rng``, also the posterior-predictive checks (:func:`predictive_checks`)
    of each model under ``"predictive_checks"``.
    """
    first = next(iter(fits.values()))
    out = {"recording": _recording_kinematics(first)}
    if static_crush_mm is not None and np.size(static_crush_mm):
        out["recording"]["static_crush_mean_m"] = float(np.mean(static_crush_mm)) / 1000.0
    for label, fit in fits.items():
        out[label] = _model_kinematics(fit)
    if rng is not None:
        out["predictive_checks"] = {
            label: predictive_checks(fit, out["recording"], rng) for label, fit in fits.items()
        }
    return out
