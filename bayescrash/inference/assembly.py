"""The one assembly path: recording -> observations -> model -> likelihood -> parameter space.

Calibration, the diagnosis and the studies all build their problems here. See
docs/calibration.md#pipeline.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from bayescrash.inference.designs import Design, ParameterSpace, get_design
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.observations import (
    DEFAULT_WINDOW_S,
    Observation,
    observations_from_recording,
    parse_channel_spec,
)
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import BARRIER, Recording, load_recording
from bayescrash.recordings.plausibility import check_once
from bayescrash.recordings.recording import match_channel_id


def load_for_channels(
    recording: Recording | str | Path, channels: Sequence[str | int] | None = None
) -> Recording:
    """A loaded recording passes through; a path is read with only the chosen channels.

    Either way the recording goes through the plausibility checks
    (:func:`bayescrash.recordings.plausibility.check_once`: the chosen channels, or every
    channel when ``channels`` is None; a recording checked before is not warned about
    again).

    ``channels`` are choices such as ``"95:m1"`` or ``93`` (the mass part is ignored
    here); None reads every channel.
    """
    keys = [parse_channel_spec(str(c))[0] for c in channels] if channels else None
    rec = recording if isinstance(recording, Recording) else load_recording(recording, keys)
    ids = None
    if keys is not None and (isinstance(recording, Recording) or BARRIER in keys):
        # the chosen channels only (``barrier`` loads every channel: check its cells)
        ids = [i for i in (match_channel_id(k, rec.channels) for k in keys) if i is not None]
        if BARRIER in keys and BARRIER not in rec.channels:
            ids += [c.id for c in rec.barrier_cells()]
    check_once(rec, ids)  # plausibility warnings (errors under --strict)
    return rec


def likelihood_and_space(
    vehicle: Vehicle,
    observations: Sequence[Observation],
    extensions: Sequence[str] = (),
    config: LikelihoodConfig | None = None,
    static_crush_mm: np.ndarray | None = None,
    design: str | Design = "default",
) -> tuple[CrashLikelihood, ParameterSpace]:
    """The model (paper's plus ``extensions``), its likelihood and the prior space."""
    model = CrashModel(vehicle, tuple(extensions))
    lik = CrashLikelihood(model, observations, config, static_crush_mm)
    return lik, get_design(design).resolve(lik.parameter_specs())


@dataclass(frozen=True, eq=False)
class Problem:
    """An assembled calibration problem."""

    recording: Recording
    observations: tuple[Observation, ...]
    likelihood: CrashLikelihood
    space: ParameterSpace


def assemble(
    recording: Recording | str | Path,
    channels: Sequence[str | int] | None = None,
    window: Sequence[float] = DEFAULT_WINDOW_S,
    extensions: Sequence[str] = (),
    config: LikelihoodConfig | None = None,
    design: str | Design = "default",
) -> Problem:
    """Everything a calibration needs, from a recording (or its path) and choices."""
    rec = load_for_channels(recording, channels)
    obs = observations_from_recording(rec, channels, window)
    lik, space = likelihood_and_space(
        Vehicle.from_metadata(rec.metadata),
        obs,
        extensions,
        config,
        rec.metadata.static_crush_mm,
        design,
    )
    return Problem(rec, tuple(obs), lik, space)
