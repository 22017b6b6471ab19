"""Predict a channel the calibration did not see: its velocity band with discrepancy.

The band of a withheld channel is the model's velocity for posterior draws plus a
draw of sensor noise and model discrepancy; the withheld channel's discrepancy
amplitude and time scale were never fitted, so they come from their priors. See
docs/calibration.md#predicting-a-withheld-channel.
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.observations import Observation
from bayescrash.model.crash_model import CrashModel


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
        The 90% band (m/s).
    """

    times: np.ndarray
    recorded: np.ndarray
    q05: np.ndarray
    q95: np.ndarray

    @property
    def coverage(self) -> float:
        """Fraction of samples whose recorded velocity lies inside the band."""
        return float(np.mean((self.recorded >= self.q05) & (self.recorded <= self.q95)))

    @property
    def mean_width(self) -> float:
        """Mean width of the band (m/s)."""
        return float(np.mean(self.q95 - self.q05))

    def as_dict(self) -> dict:
        """JSON-ready summary."""
        return {"coverage": self.coverage, "mean_width_mps": self.mean_width, "n": self.times.size}


def withheld_velocity_band(
    model: CrashModel,
    theta_model: np.ndarray,
    observation: Observation,
    rng: np.random.Generator,
    window: tuple[float, float] = (0.0, 0.1),
    config: LikelihoodConfig | None = None,
    n_draws: int = 200,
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
    return VelocityBand(ch.velocity.times, ch.velocity.data, q05, q95)
