"""Predict a channel the calibration did not see: its velocity band with discrepancy.

The band of a withheld channel is the model's velocity for posterior draws plus a
draw of sensor noise and model discrepancy; the withheld channel's discrepancy
amplitude and time scale were never fitted, so they come from their priors. A
model-form allowance fitted where the truth is known widens it. See
docs/calibration.md#predicting-a-withheld-channel.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.observations import Observation
from bayescrash.model.crash_model import CrashModel
from bayescrash.propagation.model_form import correction


@dataclass(frozen=True)
class VelocityBand:
    """Posterior-predictive velocity band of a withheld channel.

    Attributes
    ----------
    times : ndarray, shape (m,)
        Sample times (s).
    recorded : ndarray, shape (m,)
        Velocity change integrated from the recorded channel (m/s).
    q05, q95 : ndarray, shape (m,)
        The 90% posterior-predictive band (m/s).
    allowance_mps : ndarray, shape (m,), or float
        Model-form allowance added on each side (m/s).
    """

    times: np.ndarray
    recorded: np.ndarray
    q05: np.ndarray
    q95: np.ndarray
    allowance_mps: np.ndarray | float = 0.0

    @property
    def lower(self) -> np.ndarray:
        """Lower edge of the band widened by the allowance (m/s), shape (m,)."""
        return self.q05 - self.allowance_mps

    @property
    def upper(self) -> np.ndarray:
        """Upper edge of the band widened by the allowance (m/s), shape (m,)."""
        return self.q95 + self.allowance_mps

    @property
    def coverage(self) -> float:
        """Fraction of samples whose recorded velocity lies inside the widened band."""
        return float(np.mean((self.recorded >= self.lower) & (self.recorded <= self.upper)))

    @property
    def coverage_posterior(self) -> float:
        """The same for the posterior-predictive band alone (no allowance)."""
        return float(np.mean((self.recorded >= self.q05) & (self.recorded <= self.q95)))

    @property
    def mean_width(self) -> float:
        """Mean width of the widened band (m/s)."""
        return float(np.mean(self.upper - self.lower))

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        return {
            "coverage": self.coverage,
            "mean_width_mps": self.mean_width,
            "allowance_mean_mps": float(np.mean(self.allowance_mps)),
            "coverage_posterior": self.coverage_posterior,
            "mean_width_posterior_mps": float(np.mean(self.q95 - self.q05)),
            "n": self.times.size,
        }


#: The model-form quantity of :mod:`bayescrash.propagation.model_form` that holds the
#: withheld band's allowance, by the configuration the calibration saw.
ALLOWANCE_QUANTITY = "withheld.velocity_mps"


def bundled_allowance(configuration: str, times: np.ndarray) -> np.ndarray:
    """The bundled allowance (m/s) at ``times`` of a band predicted from a fit.

    Parameters
    ----------
    configuration : str
        :func:`~bayescrash.propagation.model_form.channel_configuration` of the
        calibration: ``"compartment"`` (the engine's band is predicted) or
        ``"engine"`` (the compartment's).
    times : ndarray, shape (m,)
        Times after contact (s).

    Returns
    -------
    ndarray, shape (m,)
        The fitted allowance interpolated in time (its end values beyond the fitted
        window); zeros when none was fitted for ``configuration``.
    """
    times = np.asarray(times, dtype=float)
    entry = correction(ALLOWANCE_QUANTITY, configuration)
    if entry is None:
        return np.zeros(times.shape)
    return np.interp(times, entry["times_s"], np.maximum(entry["allowance_mps"], 0.0))


def withheld_velocity_band(
    model: CrashModel,
    theta_model: np.ndarray,
    observation: Observation,
    rng: np.random.Generator,
    window: tuple[float, float] = (0.0, 0.1),
    config: LikelihoodConfig | None = None,
    n_draws: int = 200,
    allowance_mps: float | np.ndarray | None = None,
) -> VelocityBand:
    """90% velocity band of ``observation`` predicted from posterior draws.

    Parameters
    ----------
    model : CrashModel
        The calibrated model.
    theta_model : ndarray, shape (n_draws_total, model.n_parameters)
        Posterior draws of the model parameters.
    observation : Observation
        The withheld channel (its mass decides which history is compared).
    rng : np.random.Generator
    window : (float, float)
        Times compared (s).
    config : LikelihoodConfig, optional
        Filter and noise settings (default ``gp`` with velocity every 1 ms).
    n_draws : int
        Posterior draws used.
    allowance_mps : float or ndarray of shape (m,), optional
        Widening of the band on each side (m/s); default the bundled allowance of a
        band predicted from the other accelerometer (:func:`bundled_allowance` of
        ``"compartment"`` when the withheld channel is on m1, ``"engine"`` when on m2;
        none for a withheld barrier force).

    Returns
    -------
    VelocityBand
    """
    config = config or LikelihoodConfig(noise="gp", velocity=True, velocity_step_s=0.001)
    obs = replace(observation, window=window)
    lik = CrashLikelihood(model, [obs], config)
    ch = lik.channels[0]
    pick = rng.choice(theta_model.shape[0], min(n_draws, theta_model.shape[0]), replace=False)
    preds, _ = lik.predict(theta_model[pick])
    velocity = preds[ch.velocity.name]
    specs = lik.noise_specs()
    hyper = {
        s.name.removesuffix(f"_{ch.obs.channel_id}"): s.prior.sample(rng, pick.size) for s in specs
    }
    m = ch.residual_size
    reps = np.empty_like(velocity)
    for i in range(pick.size):
        draw = ch.noise.simulate(rng, m, {k: float(v[i]) for k, v in hyper.items()})
        reps[i] = velocity[i] + draw[ch.data.size :]
    q05, q95 = np.quantile(reps, [0.05, 0.95], axis=0)
    times = ch.velocity.times
    if allowance_mps is None:
        # fitted on the other accelerometer; none is fitted for a withheld barrier
        fitted = {"m1": "compartment", "m2": "engine"}.get(obs.mass, "")
        allowance = bundled_allowance(fitted, times)
    else:
        allowance = np.broadcast_to(np.asarray(allowance_mps, dtype=float), times.shape)
    if not np.all(np.isfinite(allowance) & (allowance >= 0.0)):
        raise InvalidParameterError("allowance_mps must be finite and >= 0")
    return VelocityBand(times, ch.velocity.data, q05, q95, np.array(allowance))
