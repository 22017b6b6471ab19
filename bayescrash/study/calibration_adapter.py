"""The one place a study calls the calibration: recording + design -> posterior draws.

:func:`calibrate_design` records a :class:`~bayescrash.errors.ConvergenceWarning` instead
of raising it, so the study reports a non-converged run. See
docs/studies.md#what-a-design-study-does.
"""

from __future__ import annotations

import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from bayescrash.inference.checkpoint import Checkpoint
from bayescrash.inference.designs import Design
from bayescrash.model.paper import PARAMETER_NAMES
from bayescrash.recordings import Recording

__all__ = ["PosteriorOutcome", "calibrate_design", "thin_draws"]


@dataclass(frozen=True, eq=False)
class PosteriorOutcome:
    """The calibrated posterior of one design.

    Attributes
    ----------
    design : str
    draws : ndarray, shape (n_draws, n_parameters)
        Posterior draws of the model parameters ``parameter_names`` (SI), chains
        flattened.
    idata : arviz.InferenceData or None
    converged : bool
    rhat_max, ess_bulk_min, wall_s : float
    stopped_by : str
    reasons : tuple of str
        Why the run did not converge (empty when it did).
    lsq : dict
        Least-squares values by parameter name.
    summary : dict
        The calibration's own summary (``bayescrash.inference.calibrate`` schema).
    messages : list of str
        Warnings raised during the run.
    """

    design: str
    draws: np.ndarray
    idata: Any
    converged: bool
    rhat_max: float
    ess_bulk_min: float
    wall_s: float
    stopped_by: str
    reasons: tuple[str, ...] = ()
    lsq: dict = field(default_factory=dict)
    summary: dict = field(default_factory=dict)
    messages: list[str] = field(default_factory=list)
    parameter_names: tuple[str, ...] = PARAMETER_NAMES

    def convergence(self) -> dict[str, Any]:
        """JSON-ready convergence info."""
        return {
            "converged": bool(self.converged),
            "rhat_max": float(self.rhat_max),
            "ess_bulk_min": float(self.ess_bulk_min),
            "wall_s": float(self.wall_s),
            "stopped_by": self.stopped_by,
            "reasons": list(self.reasons),
            "n_draws": int(self.draws.shape[0]),
        }


def _settings(sampler: Mapping[str, Any], quick: bool):
    from bayescrash.inference.calibrate import QUICK_SETTINGS
    from bayescrash.inference.sampler import SamplerSettings

    kw = {k: v for k, v in sampler.items() if k != "n_starts"}
    if quick:
        base = {
            "min_steps": QUICK_SETTINGS.min_steps, "chunk": QUICK_SETTINGS.chunk,
            "max_steps": QUICK_SETTINGS.max_steps, "max_wall_s": QUICK_SETTINGS.max_wall_s,
        }  # fmt: skip
        kw = {**base, **kw}
    return SamplerSettings(**kw)


def calibrate_design(
    recording: Recording,
    channels: Sequence[str] | None,
    design: Design,
    sampler: Mapping[str, Any],
    seed: int,
    quick: bool = False,
    window: Sequence[float] = (0.0, 0.15),
    checkpoint: Checkpoint | None = None,
    extensions: Sequence[str] = (),
    noise: str | None = None,
) -> PosteriorOutcome:
    """Calibrate the paper's model on ``recording`` under ``design``'s priors.

    Parameters
    ----------
    recording : Recording
        The loaded recording (masses already overridden if the study says so).
    channels : sequence of str or None
        Channel choices ``"ID:m1"``/``"ID:m2"``; None: the recording's default.
    design : Design
        Prior design.
    sampler : mapping
        ``n_starts`` and :class:`bayescrash.inference.sampler.SamplerSettings` fields.
    seed : int
        Seed of the calibration's ``np.random.Generator``.
    quick : bool
        Short capped run (the study's ``[sampler.quick]`` values are in ``sampler``).
    window : (float, float)
        Fit window (s).
    checkpoint : Checkpoint, optional
        The sampler's checkpoint (``--resume``; see docs/reliability.md).
    extensions : sequence of str
        Physics extensions of the calibrated model.
    noise : str, optional
        Noise model of the likelihood (None: the default ``LikelihoodConfig()``).

    Returns
    -------
    PosteriorOutcome
    """
    from bayescrash.inference.calibrate import calibrate
    from bayescrash.inference.likelihood import LikelihoodConfig

    kw: dict[str, Any] = {"sampler": _settings(sampler, quick), "extensions": tuple(extensions)}
    if noise is not None:
        kw["likelihood_config"] = LikelihoodConfig(noise=noise)
    if "n_starts" in sampler:
        kw["n_starts"] = int(sampler["n_starts"])
    elif quick:
        kw["n_starts"] = 2
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = calibrate(
            recording, channels=list(channels) if channels else None, design=design,
            seed=seed, window=tuple(window), checkpoint=checkpoint, **kw,
        )  # fmt: skip
    draws = result.model_draws()
    rep = result.convergence
    return PosteriorOutcome(
        design=design.name, draws=draws, idata=result.idata, converged=bool(rep.converged),
        rhat_max=float(rep.rhat_max), ess_bulk_min=float(rep.ess_bulk_min),
        wall_s=float(result.summary.get("wall_s", np.nan)),
        stopped_by=str(result.summary.get("stopped_by", "")), reasons=tuple(rep.reasons),
        lsq={k: float(v) for k, v in result.lsq.values().items()}, summary=result.summary,
        messages=[str(w.message) for w in caught],
        parameter_names=tuple(result.likelihood.model.parameter_names),
    )  # fmt: skip


def thin_draws(draws: np.ndarray, n_max: int, rng: np.random.Generator) -> np.ndarray:
    """At most ``n_max`` rows of ``draws`` (n, p), sampled without replacement."""
    if draws.shape[0] <= n_max:
        return draws
    return draws[np.sort(rng.choice(draws.shape[0], size=n_max, replace=False))]
