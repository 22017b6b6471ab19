"""Predictions at a recorded sensor: the model's pulse plus the discrepancy the data show.

Kennedy and O'Hagan's prediction of the real process where a channel was recorded: for
each posterior draw, the model's filtered pulse of the channel's mass plus a draw of the
``gp`` model discrepancy conditioned on that draw's residual, integrated to velocity and
displacement, and advanced by a draw of the data-acquisition chain's unknown delay.
It predicts the tested car at that sensor, not a design change (the discrepancy is this
recording's). See docs/calibration.md#predictions-at-the-recorded-sensor.
"""

from __future__ import annotations

from dataclasses import dataclass
from weakref import WeakKeyDictionary

import numpy as np
from scipy.integrate import cumulative_trapezoid
from scipy.interpolate import CubicSpline

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.likelihood import ChannelData, CrashLikelihood
from bayescrash.inference.noise.discrepancy import GPDiscrepancy
from bayescrash.propagation.occupant import OCCUPANT_MASS_KG, chest_metrics, olc_from_kinematics
from bayescrash.signal import cfc_filter
from bayescrash.signal.grid import TimeGrid

__all__ = [
    "OCCUPANT_LOADS",
    "SENSOR_METRICS",
    "SensorKinematics",
    "conditioning_likelihood",
    "sensor_kinematics",
    "sensor_metrics",
    "sensor_occupant_loads",
]

#: Metrics of :func:`sensor_metrics`.
SENSOR_METRICS: tuple[str, ...] = (
    "peak_decel_mps2",
    "dynamic_crush_m",
    "rebound_velocity_mps",
    "olc_mps2",
    "time_zero_velocity_s",
    "crush_at_rebound_end_m",
)
#: Loads of :func:`sensor_occupant_loads`.
OCCUPANT_LOADS: tuple[str, ...] = ("chest_decel_peak_mps2", "chest_clip3ms_mps2")
#: Range (s) of the uniform prior on the delay of the data-acquisition chain between the
#: structure and the recorded samples (analogue anti-alias filter, mount): from none (a
#: phase-corrected chain) to the 0.30 ms group delay of a 4-pole Butterworth
#: anti-alias filter at 1.4 kHz, the lowest corner that keeps a CFC 1000 channel's
#: passband (SAE J211-1) flat. A recording's own samples cannot reveal it (it shifts
#: every channel and the time zero alike), yet it adds ``v0 * delay`` to the
#: integrated crush. docs/calibration.md#predictions-at-the-recorded-sensor.
CHAIN_DELAY_S: tuple[float, float] = (0.0, 3.0e-4)
#: Spacing (s) at which the discrepancy is drawn before cubic interpolation to the
#: sample grid: a third of the prior median time scale (8 ms; the acceleration
#: discrepancy correlates over about 3.6 ms, disc_time / sqrt(5)).
DISCREPANCY_STEP_S = 1e-3
#: Latest time (s, recording clock) searched for the end of the rebound, the most negative
#: velocity (the rebound speed) at which ``crush_at_rebound_end_m`` is read: the diagnosis
#: window's end, after which the discrepancy is unconditioned and its integral wanders
#: (the crush would be read where the wandering velocity is lowest, up to 0.1 s x 2.5
#: m/s later).
REBOUND_SEARCH_END_S = 0.2
#: Spacing (s) of the acceleration samples the discrepancy is conditioned on. The
#: likelihood compares every ``1 / (4 CFC)`` (4 ms for CFC60: enough to learn the
#: parameters, whose pulse is 50-100 ms long), but a CFC60 peak falls up to 2 ms from
#: the nearest of those samples and the conditioned discrepancy, smooth between them,
#: cut the recorded peak by a median 3.7% (data/truth/calibration, 2026-12-20). At 1 ms
#: the prediction reads the recorded pulse within 0.1% of its peak.
CONDITION_STEP_S = 1e-3
#: Draws conditioned at once (bounds memory: batch x g x g doubles).
BATCH = 16
#: The conditioning likelihood of each likelihood predicted from (freed with it).
_CONDITIONING: WeakKeyDictionary = WeakKeyDictionary()


@dataclass(frozen=True)
class SensorKinematics:
    """Predicted kinematics of a recorded channel's mass, one row per posterior draw.

    Attributes
    ----------
    times : ndarray, shape (n,)
        Sample times on the recording's clock (s).
    accel : ndarray, shape (n_draws, n)
        Acceleration (m/s^2, negative while decelerating) filtered as the channel's
        data are (its prefilter, then the likelihood's CFC).
    velocity, displacement : ndarray, shape (n_draws, n)
        Velocity (m/s) and forward displacement (m) of the mass as its channel sees
        it: integrated from the recorded acceleration when a sensor filter is named.
    contact_index : ndarray of int, shape (n_draws,)
        First sample at or after each draw's first contact: the model's contact time,
        or with the discrepancy the earlier of it and the recording's time zero.
    v0 : float
        Impact speed (m/s).
    corrected : bool
        True when the discrepancy is included.
    delay_s : ndarray, shape (n_draws,)
        Measurement-chain delay (s) each row was advanced by (zeros for the model alone).
    """

    times: np.ndarray
    accel: np.ndarray
    velocity: np.ndarray
    displacement: np.ndarray
    contact_index: np.ndarray
    v0: float
    corrected: bool
    delay_s: np.ndarray

    @property
    def dt(self) -> float:
        """Sample interval (s)."""
        return float(self.times[1] - self.times[0])


def _channel(likelihood: CrashLikelihood, channel_id: str | None) -> ChannelData:
    chans = likelihood.channels
    if channel_id is None:
        ch = chans[0]
    else:
        found = [c for c in chans if c.obs.channel_id == channel_id]
        if not found:
            known = ", ".join(c.obs.channel_id for c in chans)
            raise InvalidParameterError(f"channel {channel_id!r} is not fitted (fitted: {known})")
        ch = found[0]
    if ch.obs.mass not in ("m1", "m2"):
        raise InvalidParameterError(
            f"channel {ch.obs.channel_id} records the {ch.obs.mass}, not a mass's acceleration"
        )
    return ch


def sensor_kinematics(
    likelihood: CrashLikelihood,
    theta: np.ndarray,
    rng: np.random.Generator,
    channel_id: str | None = None,
    end_s: float = 0.3,
    discrepancy: bool = True,
    chain_delay_s: tuple[float, float] = CHAIN_DELAY_S,
) -> SensorKinematics:
    """Predicted filtered acceleration, velocity and displacement at a recorded sensor.

    Parameters
    ----------
    likelihood : CrashLikelihood
        The likelihood the draws were sampled under (its model, channels, filters).
    theta : ndarray, shape (n_draws, n_dim)
        Posterior draws, ``likelihood.parameter_names`` (noise parameters included).
    rng : numpy.random.Generator
        Draws the discrepancy.
    channel_id : str, optional
        Which fitted channel (default the first); it must record ``m1`` or ``m2``.
    end_s : float
        End of the predicted record (s, recording clock); past the fit window the
        discrepancy relaxes to its prior.
    discrepancy : bool
        Add the conditioned discrepancy (False: the model alone, filtered the same
        way, for comparison). Requires the ``gp`` noise model when True.
    chain_delay_s : (float, float)
        Bounds (s) of the uniform prior on the measurement chain's delay; with the
        discrepancy, each row is advanced by its own draw (the recording lags the
        structure: ``a(t) = a_rec(t + d)``, ``x(t) = x_rec(t + d) - v0 d``). ``(0, 0)``
        takes the recording's clock as the structure's.

    Returns
    -------
    SensorKinematics
    """
    theta = np.atleast_2d(np.asarray(theta, dtype=float))
    ch = _channel(likelihood, channel_id)
    if discrepancy and not isinstance(ch.noise, GPDiscrepancy):
        raise InvalidParameterError(
            f"a discrepancy-corrected prediction needs the gp noise model, not "
            f"{ch.noise.name!r}; pass discrepancy=False for the model alone"
        )
    model, sim = likelihood.model, likelihood.sim_grid
    if end_s <= ch.obs.window[0]:
        raise InvalidParameterError(f"end_s must be after the fit window's start, got {end_s}")
    n = max(sim.n_samples, int(np.floor((end_s - sim.t0_s) / sim.dt_s + 1e-9)) + 1)
    grid = TimeGrid(sim.t0_s, sim.dt_s, n)
    mass = ch.obs.mass[-1]
    theta_model = theta[:, : likelihood.n_model]
    resp = model.simulate(theta_model, grid, (f"a{mass}", f"v{mass}", f"x{mass}"))
    accel = ch.obs.model_signal(resp) / ch.obs.gain
    for f in (ch.obs.prefilter, likelihood.config.cfc):
        accel = cfc_filter(accel, grid.dt_s, f)
    velocity = np.array(resp[f"v{mass}"], dtype=float)
    displacement = np.array(resp[f"x{mass}"], dtype=float)
    if any(ext.describes_recording and ext.has_transform() for ext in model.extensions):
        # a named sensor filter lags the acceleration the channel records, and the
        # discrepancy is fitted against that: the velocity and crush are its integrals
        # (the mass's own, unlagged, would mix two clocks)
        velocity = velocity[:, :1] + cumulative_trapezoid(
            np.asarray(resp[f"a{mass}"], dtype=float), dx=grid.dt_s, axis=1, initial=0.0
        )
        displacement = displacement[:, :1] + cumulative_trapezoid(
            velocity, dx=grid.dt_s, axis=1, initial=0.0
        )
    if discrepancy:
        d_a = _discrepancy(likelihood, ch, theta, grid.times, rng)
        d_v = cumulative_trapezoid(d_a, dx=grid.dt_s, axis=1, initial=0.0)
        accel = accel + d_a
        velocity += d_v
        displacement += cumulative_trapezoid(d_v, dx=grid.dt_s, axis=1, initial=0.0)
    t_c = model.contact_times(theta_model)
    if discrepancy:
        # the data, not the model, say when the car met the barrier: time zero is first
        # contact (CONVENTIONS), and a model contact after it (a time offset, often named
        # where the front merely loads slowly) leaves the deceleration before it to the
        # discrepancy, so the crush is counted from the earlier of the two
        t_c = np.minimum(t_c, 0.0)
    contact = np.ceil((t_c - grid.t0_s) / grid.dt_s - 1e-9).astype(np.int64)
    delay = np.zeros(theta.shape[0])
    v0 = model.vehicle.v0_mps
    if discrepancy:
        lo, hi = chain_delay_s
        if not 0.0 <= lo <= hi:
            raise InvalidParameterError(f"chain_delay_s must be 0 <= lo <= hi, got {chain_delay_s}")
        delay = rng.uniform(lo, hi, theta.shape[0]) if hi > 0.0 else delay
        accel, velocity = _advance(accel, delay, grid.dt_s), _advance(velocity, delay, grid.dt_s)
        displacement = _advance(displacement, delay, grid.dt_s) - v0 * delay[:, None]
    return SensorKinematics(
        grid.times,
        accel,
        velocity,
        displacement,
        np.clip(contact, 0, n - 2),
        v0,
        discrepancy,
        delay,
    )


def _advance(x: np.ndarray, delay: np.ndarray, dt: float) -> np.ndarray:
    """Rows of ``x`` (n_rows, n) read ``delay`` (n_rows,) seconds later: ``x(t + d)``.

    Linear interpolation between samples; the last sample is held past the end.
    """
    if not np.any(delay):
        return x
    n = x.shape[1]
    pos = np.arange(n)[None, :] + delay[:, None] / dt
    i0 = np.minimum(np.floor(pos).astype(np.int64), n - 1)
    i1 = np.minimum(i0 + 1, n - 1)
    w = np.clip(pos - i0, 0.0, 1.0)
    return (1.0 - w) * np.take_along_axis(x, i0, axis=1) + w * np.take_along_axis(x, i1, axis=1)


def conditioning_likelihood(likelihood: CrashLikelihood) -> CrashLikelihood:
    """The likelihood with its acceleration samples every :data:`CONDITION_STEP_S`.

    The same model, observations, filters, velocity samples and noise model (so the
    same parameter vector) with a finer comparison grid: the data the discrepancy is
    conditioned on for a prediction at the sensor. ``likelihood`` itself when it
    already compares that often.
    """
    if likelihood.step * likelihood.dt <= CONDITION_STEP_S * (1.0 + 1e-9):
        return likelihood
    if likelihood not in _CONDITIONING:  # built once per likelihood, for all its channels
        _CONDITIONING[likelihood] = likelihood.with_config(decimate_s=CONDITION_STEP_S)
    return _CONDITIONING[likelihood]


def _discrepancy(likelihood, ch, theta, times, rng) -> np.ndarray:
    """One conditioned acceleration-discrepancy draw per set on ``times`` (0 before t_ref).

    Conditioned on the channel's residual every :data:`CONDITION_STEP_S` (and its
    velocity samples), under the discrepancy parameters the coarser fit learnt.
    """
    likelihood = conditioning_likelihood(likelihood)
    ch = next(c for c in likelihood.channels if c.obs.channel_id == ch.obs.channel_id)
    t_ref = ch.noise.layout.t_ref
    coarse = np.arange(t_ref, times[-1] + DISCREPANCY_STEP_S, DISCREPANCY_STEP_S)
    after = times >= t_ref
    out = np.zeros((theta.shape[0], times.size))
    for start in range(0, theta.shape[0], BATCH):
        rows = theta[start : start + BATCH]
        preds, _ = likelihood.predict(rows[:, : likelihood.n_model])
        resid = likelihood.residual(ch, preds)
        _, draw = ch.noise.posterior_acceleration(
            resid, likelihood.noise_parameters(rows, ch), coarse, rng
        )
        out[start : start + rows.shape[0], after] = CubicSpline(coarse, draw, axis=1)(times[after])
    return out


def sensor_metrics(
    kin: SensorKinematics, rebound_end_s: float = REBOUND_SEARCH_END_S
) -> dict[str, np.ndarray]:
    """Pulse metrics of predicted sensor kinematics, each shape (n_draws,).

    - ``peak_decel_mps2``: largest filtered deceleration, ``max(-a)`` (positive);
    - ``dynamic_crush_m``: largest displacement since first contact;
    - ``rebound_velocity_mps``: largest rearward speed up to ``rebound_end_s``,
      ``max(0, -min v)`` (later the discrepancy is its prior's and the velocity wanders
      by about its amplitude: a free car keeps the speed it left the barrier with);
    - ``olc_mps2``: Euro NCAP OLC of the velocity and displacement from contact
      (NaN when the record ends first);
    - ``time_zero_velocity_s``: first time the velocity reaches zero (recording clock;
      NaN if it does not);
    - ``crush_at_rebound_end_m``: displacement since contact when the velocity is most
      negative up to ``rebound_end_s``, i.e. when the barrier stops pushing the car
      back. The front has unloaded to (nearly) zero force there, so this estimates the
      permanent crush from the acceleration alone, from above: the front can still
      spring back after it leaves the barrier (Huang, *Vehicle Crash Mechanics*, 2002:
      static crush = dynamic crush minus rebound).
    """
    n_draws = kin.accel.shape[0]
    idx = _from_contact(kin)
    rows = np.arange(n_draws)[:, None]
    v = kin.velocity[rows, idx]
    x = kin.displacement[rows, idx] - kin.displacement[rows, idx[:, :1]]
    stopped = v <= 0.0
    first = np.argmax(stopped, axis=1)
    t_zero = np.where(stopped.any(axis=1), kin.times[idx[np.arange(n_draws), first]], np.nan)
    searched = kin.times[idx] <= max(rebound_end_s, kin.times[kin.contact_index.max()])
    v_searched = np.where(searched, v, np.inf)
    rebound_end = np.argmin(v_searched, axis=1)
    return {
        "peak_decel_mps2": np.max(-kin.accel, axis=1),
        "dynamic_crush_m": np.max(x, axis=1),
        "rebound_velocity_mps": np.maximum(0.0, -v[np.arange(n_draws), rebound_end]),
        "olc_mps2": olc_from_kinematics(v, x, kin.dt, kin.v0)["olc_mps2"],
        "time_zero_velocity_s": t_zero,
        "crush_at_rebound_end_m": x[np.arange(n_draws), rebound_end],
    }


def sensor_occupant_loads(
    kin: SensorKinematics, restraint: np.ndarray, mass_kg: float = OCCUPANT_MASS_KG
) -> dict[str, np.ndarray]:
    """Chest loads of a restrained occupant riding the predicted compartment pulse.

    Each draw's filtered acceleration from its first contact drives the restraint
    model of :mod:`bayescrash.propagation.occupant` (docs/occupant.md) with one
    restraint row per draw: the tested car's pulse where it was measured, through a
    restraint that was not (its parameters come from their priors).

    Parameters
    ----------
    kin : SensorKinematics
        Predicted kinematics of a compartment channel, n_draws rows.
    restraint : ndarray, shape (n_draws, 3)
        Restraint parameters, columns
        :data:`~bayescrash.propagation.occupant.RESTRAINT_COLUMNS`.
    mass_kg : float
        Occupant (upper-body) mass (kg).

    Returns
    -------
    dict of str to ndarray
        :data:`OCCUPANT_LOADS`, each shape (n_draws,), positive m/s^2.
    """
    restraint = np.atleast_2d(np.asarray(restraint, dtype=float))
    n_draws = kin.accel.shape[0]
    if restraint.shape != (n_draws, 3):
        raise InvalidParameterError(
            f"restraint must have shape ({n_draws}, 3), one row per draw; got {restraint.shape}"
        )
    pulse = kin.accel[np.arange(n_draws)[:, None], _from_contact(kin)]
    return chest_metrics(pulse, kin.dt, restraint, mass_kg)


def _from_contact(kin: SensorKinematics) -> np.ndarray:
    """Sample indices from each draw's first contact, as long as the latest allows.

    Shape (n_draws, n - max(contact_index)): row i reads ``contact_index[i]`` onwards.
    """
    span = kin.accel.shape[1] - int(kin.contact_index.max())
    return kin.contact_index[:, None] + np.arange(span)[None, :]
