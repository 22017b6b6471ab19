"""ISO/TS 18571 ratings of a fitted model against its recording, channel by channel.

The rated curves (reference and candidate) are defined once, here, for ``calibrate``,
``diagnose`` and their reports. See docs/rating.md#which-curves-are-rated.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from bayescrash.inference.likelihood import ChannelData, CrashLikelihood
from bayescrash.signal import cfc_filter, parse_cfc
from bayescrash.signal.iso18571 import Rating, rate

__all__ = ["ChannelCurves", "channel_curves", "rate_channels", "ratings_json"]

#: Posterior draws used for the mean model curve and its bands.
DEFAULT_RATING_DRAWS = 200


@dataclass(frozen=True, eq=False)
class ChannelCurves:
    """Full-rate recording and model curves of one fitted channel over its fit window.

    Attributes
    ----------
    name : str
        Observation name (``"acc_093"``).
    label : str
        Human-readable channel label.
    times : ndarray, shape (n,)
        Sample times (s), the recording's own samples inside the fit window.
    recording : ndarray, shape (n,)
        The recording, filtered like the likelihood filters it (m/s^2).
    draws : ndarray, shape (n_draws, n)
        The model's filtered acceleration for each posterior draw used (m/s^2).
    """

    name: str
    label: str
    times: np.ndarray
    recording: np.ndarray
    draws: np.ndarray

    @property
    def mean(self) -> np.ndarray:
        """Posterior-mean model curve (the rated candidate), shape (n,)."""
        return self.draws.mean(axis=0)

    def band(self, level: float = 0.9) -> tuple[np.ndarray, np.ndarray]:
        """Pointwise central ``level`` band of the model curves (lower, upper)."""
        tail = (1.0 - level) / 2.0
        return tuple(np.quantile(self.draws, [tail, 1.0 - tail], axis=0))  # type: ignore[return-value]

    def rating(self) -> Rating:
        """ISO/TS 18571 rating of the posterior-mean model against the recording."""
        return rate(self.times, self.recording, self.mean)


def _window_indices(ch: ChannelData) -> np.ndarray:
    g, (start, end) = ch.obs.grid, ch.obs.window
    i0 = int(np.ceil((start - g.t0_s) / g.dt_s - 1e-9))
    i1 = int(np.floor((end - g.t0_s) / g.dt_s + 1e-9))
    return np.arange(i0, i1 + 1)


def _subsample(theta_model: np.ndarray, n_draws: int) -> np.ndarray:
    theta_model = np.atleast_2d(np.asarray(theta_model, dtype=float))
    return theta_model[:: max(1, theta_model.shape[0] // n_draws)][:n_draws]


def channel_curves(
    likelihood: CrashLikelihood,
    theta_model: np.ndarray,
    n_draws: int = DEFAULT_RATING_DRAWS,
) -> dict[str, ChannelCurves]:
    """Full-rate filtered recording and model curves of every fitted channel.

    Parameters
    ----------
    likelihood : CrashLikelihood
        The likelihood the model was fitted with (its filters and windows are used).
    theta_model : ndarray, shape (n_sets, n_model) or (n_model,)
        Posterior draws of the model parameters (noise parameters excluded); evenly
        thinned to at most ``n_draws``.
    n_draws : int
        Most draws simulated.

    Returns
    -------
    dict of str to ChannelCurves
        By observation name, in the likelihood's channel order.
    """
    theta = _subsample(np.asarray(theta_model)[..., : likelihood.n_model], n_draws)
    sim = likelihood.sim_grid
    resp = likelihood.model.simulate(theta, sim, likelihood.outputs)
    out = {}
    for ch in likelihood.channels:
        idx = _window_indices(ch)
        times = ch.obs.grid.t0_s + ch.obs.grid.dt_s * idx
        recording = cfc_filter(ch.obs.values, ch.obs.grid.dt_s, likelihood.config.cfc)[idx]
        model = np.array(ch.obs.model_signal(resp), dtype=float)
        for f in (ch.obs.prefilter, likelihood.config.cfc):
            if parse_cfc(f) is not None:
                model = cfc_filter(model, likelihood.dt, f)
        cols = np.rint((times - sim.t0_s) / likelihood.dt).astype(np.int64)
        curves = ChannelCurves(ch.obs.name, ch.obs.label, times, recording, model[:, cols])
        out[ch.obs.name] = curves
    return out


def rate_channels(curves: dict[str, ChannelCurves]) -> dict[str, Rating]:
    """The rating of every channel's posterior-mean model curve."""
    return {name: c.rating() for name, c in curves.items()}


def ratings_json(curves: dict[str, ChannelCurves]) -> dict[str, dict]:
    """``{channel name: Rating.as_dict()}`` for the JSON outputs."""
    return {name: r.as_dict() for name, r in rate_channels(curves).items()}
