"""A likelihood for crash pulses that gives honest spreads.

CFC filter, decimated comparison grid, a noise model per channel and a static-crush term.
See docs/calibration.md#likelihood-honest-spreads.
"""

from __future__ import annotations

import weakref
from collections.abc import Sequence
from dataclasses import dataclass, replace

import numpy as np
from scipy.integrate import cumulative_trapezoid

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.designs import ParameterSpace
from bayescrash.inference.noise import ChannelLayout, NoiseModel, get_noise_model
from bayescrash.inference.noise.base import LOG_SQRT_2PI
from bayescrash.inference.observations import Observation
from bayescrash.inference.residuals import decimation_step, filter_operator, filtered_functionals
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics.base import ParameterSpec
from bayescrash.signal import cfc_filter, parse_cfc
from bayescrash.signal.grid import TimeGrid
from bayescrash.signal.noise import fit_autoregression
from bayescrash.units import G0

#: Model time simulated beyond the fit window on each side, so filter end effects
#: of the model fall outside the window (10 CFC60 time constants are 18 ms).
FILTER_MARGIN_S = 0.02

#: Default measurement sd of the mean static crush (m).
STATIC_CRUSH_SD_M = 0.010
#: Smallest model-form allowance of the static-crush term, as a fraction of the mean
#: crush (used when the profile has one point or no spread).
MIN_CRUSH_ALLOWANCE = 0.05
#: Bound on the CFC60 peak deceleration of the model's front mass (m/s^2): 150 g, the
#: largest engine-channel peak of the truth simulator's cars (31-156 g; NHTSA v10146's
#: engine 107 g). Beyond it the log density falls as a half-normal of scale
#: :data:`FRONT_DECEL_SCALE_MPS2` (docs/calibration.md#likelihood-honest-spreads, item 7).
FRONT_DECEL_BOUND_MPS2 = 150.0 * G0
#: Scale of the half-normal beyond :data:`FRONT_DECEL_BOUND_MPS2` (m/s^2): 25 g.
FRONT_DECEL_SCALE_MPS2 = 25.0 * G0
#: Step of the samples on which the front mass's peak deceleration is read (s).
FRONT_DECEL_STEP_S = 0.001
#: The bound reads the front mass from this long after first contact (s): the paper's
#: Kelvin front starts with a ``c1 v0`` step that CFC60 spreads over the first
#: milliseconds (its seed designs: 207-376 g at contact, 5-38 g from 10 ms on), a
#: transient of the model family, not a stop the recording cannot see.
FRONT_DECEL_AFTER_CONTACT_S = 0.010
#: Group name of the bound's term among the pointwise terms.
FRONT_DECEL_GROUP = "front_decel_bound"


#: Prepared channels by observation (weakly: they go with it), then settings and grid.
_PREPARED: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


@dataclass(frozen=True)
class LikelihoodConfig:
    """Settings of :class:`CrashLikelihood`.

    Attributes
    ----------
    cfc : str, float or None
        Filter applied to model and data (``60``, ``"CFC180"``; ``None`` for none).
    decimate_s : float or None
        Step of the comparison grid (s); default ``1 / (4 CFC)`` rounded down to a
        multiple of 0.5 ms (4 ms for CFC60).
    noise : str or NoiseModel
        A registered noise model (:mod:`bayescrash.inference.noise`): ``"gp"``
        (default: measured sensor noise plus a Gaussian-process discrepancy),
        ``"ar1"`` or ``"iid"``, or an instance.
    velocity : bool or None
        Also compare the velocity change integrated from the filtered acceleration
        (every ``velocity_step_s``), so rebound and crush history count. Needs a noise
        model with a joint acceleration-velocity covariance (``"gp"``); None: use it
        when the noise model supports it.
    velocity_step_s : float
        Step of the velocity comparison samples (s).
    static_crush : bool
        Use the recording's static crush profile (every model: an elastic one
        predicts zero permanent crush).
    static_crush_sd_m : float
        Measurement sd of the mean static crush (m). The term's sd adds, in
        quadrature, the spread of the crush profile across the car: the model-form
        allowance of a lumped model that predicts one crush for the whole front.
    sigma_prior_fraction : float
        Median of each channel's ``sigma`` prior as a fraction of the RMS of the
        filtered data in the window (log-normal, log-sd 1).
    front_decel_bound : bool
        Bound the CFC60 peak deceleration of the model's front mass from
        :data:`FRONT_DECEL_AFTER_CONTACT_S` after first contact on (prior knowledge of
        what a car's front does, not data: :data:`FRONT_DECEL_BOUND_MPS2`). Without it
        a front element that carries no force over a long soft depth can stop the
        front mass at several hundred g when no channel records it, a mode the
        accelerations of the compartment alone do not rule out.
    """

    cfc: str | float | None = 60
    decimate_s: float | None = None
    noise: str | NoiseModel = "gp"
    velocity: bool | None = None
    velocity_step_s: float = 0.010
    static_crush: bool = True
    static_crush_sd_m: float = STATIC_CRUSH_SD_M
    sigma_prior_fraction: float = 0.2
    front_decel_bound: bool = True

    def __post_init__(self) -> None:
        get_noise_model(self.noise)  # raises for an unknown name
        parse_cfc(self.cfc)
        if self.decimate_s is not None and not self.decimate_s > 0:
            raise InvalidParameterError(f"decimate_s must be positive, got {self.decimate_s!r}")
        if not self.static_crush_sd_m > 0:
            raise InvalidParameterError("static_crush_sd_m must be positive")
        if not self.velocity_step_s > 0:
            raise InvalidParameterError("velocity_step_s must be positive")
        if self.velocity and not self.noise_model.supports_velocity:
            raise InvalidParameterError(
                f"velocity evidence needs a noise model with a joint acceleration-velocity "
                f"covariance (--noise gp); {self.noise_model.name!r} has none"
            )

    @property
    def uses_velocity(self) -> bool:
        """Whether velocity samples enter the likelihood."""
        if self.velocity is None:
            return self.noise_model.supports_velocity
        return self.velocity

    @property
    def noise_model(self) -> NoiseModel:
        """The residual model of every channel."""
        return get_noise_model(self.noise)


@dataclass(frozen=True, eq=False)
class VelocityData:
    """Velocity comparison samples of one channel.

    Attributes
    ----------
    name : str
        Term name (``"vel_093"``).
    times : ndarray, shape (m_v,)
    data : ndarray, shape (m_v,)
        Velocity change since first contact integrated from the filtered data (m/s).
    operator : ndarray, shape (n_sim, m_v)
        Filter, integrate and sample matrix applied to the simulated acceleration.
    """

    name: str
    times: np.ndarray
    data: np.ndarray
    operator: np.ndarray


@dataclass(frozen=True, eq=False)
class ChannelData:
    """One observation prepared for the likelihood.

    Attributes
    ----------
    obs : Observation
    times : ndarray, shape (m,)
        Times of the decimated comparison samples (s).
    data : ndarray, shape (m,)
        Filtered, decimated data (m/s^2).
    operator : ndarray, shape (n_sim, m)
        Filter-and-decimate matrix applied to the simulated history.
    scale : float
        RMS of ``data`` (m/s^2), the scale of the noise prior and of the LSQ weights.
    noise : NoiseModel
        The noise model bound to this channel's layout.
    velocity : VelocityData or None
        The velocity comparison samples, when used.
    sensor_sd : float or None
        Sensor-noise sd of the filtered, decimated acceleration (m/s^2): the raw
        pre-contact autocovariance carried through the data pipeline, averaged over
        the window's samples; None when the recording has too few pre-contact samples.
    """

    obs: Observation
    times: np.ndarray
    data: np.ndarray
    operator: np.ndarray
    scale: float
    noise: NoiseModel
    velocity: VelocityData | None = None
    sensor_sd: float | None = None

    @property
    def residual_size(self) -> int:
        """Length of the residual vector: acceleration then velocity samples."""
        return self.data.size + (0 if self.velocity is None else self.velocity.data.size)

    @property
    def residual_times(self) -> np.ndarray:
        """Times of the residual vector's samples (s)."""
        if self.velocity is None:
            return self.times
        return np.concatenate([self.times, self.velocity.times])


class CrashLikelihood:
    """Multi-channel likelihood of a :class:`CrashModel` against observations.

    Parameters
    ----------
    model : CrashModel
    observations : sequence of Observation
        All with the same sample interval.
    config : LikelihoodConfig
    static_crush_mm : ndarray, optional
        The recording's static crush profile (mm); its mean is the observed crush.

    Notes
    -----
    Parameter vectors are ``model.parameter_names`` followed by
    the noise model's parameters per channel (``disc_sd_<id>``, ``disc_time_<id>`` for gp).
    """

    def __init__(
        self,
        model: CrashModel,
        observations: Sequence[Observation],
        config: LikelihoodConfig | None = None,
        static_crush_mm: np.ndarray | None = None,
    ) -> None:
        if not observations:
            raise InvalidParameterError("at least one observation is needed")
        self.model, self.config = model, config or LikelihoodConfig()
        self.observations = tuple(observations)
        self.dt = self.observations[0].grid.dt_s
        self.step = decimation_step(self.dt, self.config.cfc, self.config.decimate_s)
        self.sim_grid = self._sim_grid()
        self.channels = tuple(self._prepared(o) for o in self.observations)
        self.outputs = tuple(dict.fromkeys(o.output for o in self.observations))
        self.front_samples = None
        if self.config.front_decel_bound:
            self.front_samples = self._front_samples()
            self.outputs = tuple(dict.fromkeys((*self.outputs, "a1")))
        self.crush_sd_m = self.config.static_crush_sd_m
        self.static_crush_mm = static_crush_mm
        self.crush_observed_m = self._crush_target(static_crush_mm)

    def with_config(self, **changes) -> CrashLikelihood:
        """The same model, observations and static crush under a changed configuration.

        ``changes`` are :class:`LikelihoodConfig` fields; ``self`` when none changes.
        """
        config = replace(self.config, **changes)
        if config == self.config:
            return self
        return CrashLikelihood(self.model, self.observations, config, self.static_crush_mm)

    # -- set-up -------------------------------------------------------------------------
    def _sim_grid(self) -> TimeGrid:
        ref = self.observations[0].grid.t0_s
        for o in self.observations:
            offset = (o.grid.t0_s - ref) / self.dt
            if o.grid.dt_s != self.dt or abs(offset - round(offset)) > 1e-6:
                raise InvalidParameterError("observations must share one sample grid")
        start = min(o.window[0] for o in self.observations) - FILTER_MARGIN_S
        end = max(o.window[1] for o in self.observations) + FILTER_MARGIN_S
        n0 = int(np.floor((start - ref) / self.dt + 1e-9))
        n1 = int(np.ceil((end - ref) / self.dt - 1e-9))
        return TimeGrid(ref + n0 * self.dt, self.dt, n1 - n0 + 1)

    def _front_samples(self) -> tuple[np.ndarray, np.ndarray]:
        """Samples of the simulated grid on which the bound reads the model's CFC-filtered
        ``a1``: every :data:`FRONT_DECEL_STEP_S` from first contact's earliest
        (t = -20 ms) to the end of the fit window; their indices and times, each shape
        (m,)."""
        g = self.sim_grid
        end = max(o.window[1] for o in self.observations)
        times = np.arange(max(g.t0_s, -0.02), end + 1e-12, FRONT_DECEL_STEP_S)
        cols = np.rint((times - g.t0_s) / g.dt_s).astype(np.int64)
        cols = np.unique(np.clip(cols, 0, g.n_samples - 1))
        return cols, g.t0_s + g.dt_s * cols

    def _prepared(self, obs: Observation) -> ChannelData:
        """:meth:`_prepare`, shared by every likelihood of the same observation, settings
        and grid (it does not depend on the model: a diagnosis builds one likelihood per
        candidate from the same observations)."""
        per_obs = _PREPARED.setdefault(obs, {})
        key = (self.config, self.sim_grid)
        if key not in per_obs:
            per_obs[key] = self._prepare(obs)
        return per_obs[key]

    def _prepare(self, obs: Observation) -> ChannelData:
        g = obs.grid
        i0 = int(np.ceil((obs.window[0] - g.t0_s) / g.dt_s - 1e-9))
        i1 = int(np.floor((obs.window[1] - g.t0_s) / g.dt_s + 1e-9))
        idx = np.arange(i0, i1 + 1, self.step)
        data = cfc_filter(obs.values, g.dt_s, self.config.cfc)[idx]
        times = g.t0_s + g.dt_s * idx
        cols = np.rint((times - self.sim_grid.t0_s) / self.dt).astype(np.int64)
        op = filter_operator(
            self.sim_grid.n_samples, self.dt, [obs.prefilter, self.config.cfc], cols
        )
        scale = float(np.sqrt(np.mean(data**2)))
        if not scale > 0:
            raise InvalidParameterError(
                f"channel {obs.channel_id} is identically zero in the window"
            )
        filters = [obs.prefilter, self.config.cfc]
        velocity = self._velocity(obs, filters) if self.config.uses_velocity else None
        autocov = precontact_autocovariance(obs)
        measured = autocov is not None
        if not measured:
            autocov = np.array([DEFAULT_RAW_SENSOR_SD**2])
        noise_op = self._data_operator(obs, idx, velocity)
        sensor_cov = sensor_covariance(noise_op, autocov)
        sensor_sd = float(np.sqrt(np.mean(np.diag(sensor_cov)[: idx.size])))
        layout = ChannelLayout(
            obs.channel_id,
            scale,
            times,
            np.empty(0) if velocity is None else velocity.times,
            obs.window[0],
            sensor_cov,
        )
        noise = self.config.noise_model.bind(layout)
        return ChannelData(
            obs, times, data, op, scale, noise, velocity, sensor_sd if measured else None
        )

    def _data_operator(
        self, obs: Observation, idx: np.ndarray, velocity: VelocityData | None
    ) -> np.ndarray:
        """Raw samples of the channel to its compared samples (acceleration, velocity).

        Shape (n_samples, m): the data pipeline (filter, keep; filter, integrate,
        keep) as a matrix, for the sensor-noise covariance.
        """
        g = obs.grid
        acc = filter_operator(g.n_samples, g.dt_s, [self.config.cfc], idx)
        if velocity is None:
            return acc
        i_start, pick = self._velocity_indices(obs)
        vel = _integrated_operator(g.n_samples, g.dt_s, [self.config.cfc], i_start, pick)
        return np.concatenate([acc, vel], axis=1)

    def _velocity_indices(self, obs: Observation) -> tuple[int, np.ndarray]:
        """Start of the velocity integration and the kept offsets from it."""
        g = obs.grid
        i_start = max(0, int(np.rint((self.sim_grid.t0_s - g.t0_s) / g.dt_s)))
        i0 = int(np.ceil((obs.window[0] - g.t0_s) / g.dt_s - 1e-9))
        i1 = int(np.floor((obs.window[1] - g.t0_s) / g.dt_s + 1e-9))
        stride = max(1, round(self.config.velocity_step_s / g.dt_s))
        return i_start, np.arange(i0 + stride, i1 + 1, stride) - i_start

    def _velocity(self, obs: Observation, filters) -> VelocityData:
        """Velocity change from full-rate filtered samples, every ``velocity_step_s``.

        Both data and model are integrated from the start of the simulated grid
        (before first contact, where the model is at rest), so the filter's spread of
        the contact onset to earlier times is counted on both sides.
        """
        g = obs.grid
        i_start, pick = self._velocity_indices(obs)
        filtered = cfc_filter(obs.values, g.dt_s, self.config.cfc)[i_start:]
        data = cumulative_trapezoid(filtered, dx=g.dt_s, axis=-1, initial=0.0)[pick]
        col0 = int(np.rint((g.t0_s + g.dt_s * i_start - self.sim_grid.t0_s) / self.dt))
        op = _integrated_operator(self.sim_grid.n_samples, self.dt, filters, col0, pick)
        times = g.t0_s + g.dt_s * (i_start + pick)
        return VelocityData(f"vel_{obs.channel_id}", times, data, np.ascontiguousarray(op))

    def _crush_target(self, static_crush_mm: np.ndarray | None) -> float | None:
        """Observed mean static crush (m) when used; sets :attr:`crush_sd_m` either way."""
        if static_crush_mm is None:
            return None
        crush = np.asarray(static_crush_mm, dtype=float)
        crush = crush[np.isfinite(crush)]
        if crush.size == 0:
            return None
        spread = float(np.std(crush, ddof=1)) / 1000.0 if crush.size > 1 else 0.0
        spread = max(spread, MIN_CRUSH_ALLOWANCE * float(np.mean(crush)) / 1000.0)
        self.crush_sd_m = float(np.hypot(self.config.static_crush_sd_m, spread))
        return float(np.mean(crush)) / 1000.0 if self.config.static_crush else None

    # -- parameters ---------------------------------------------------------------------
    def noise_specs(self) -> tuple[ParameterSpec, ...]:
        """Per-channel noise parameters with data-scaled default priors."""
        frac = self.config.sigma_prior_fraction
        return tuple(
            spec
            for ch in self.channels
            for spec in ch.noise.parameter_specs(ch.obs.channel_id, ch.scale, frac)
        )

    def noise_parameters(self, theta: np.ndarray, channel: ChannelData) -> dict:
        """A channel's noise parameters by base name, from theta (n_sets, n_dim) or (n_dim,)."""
        names = self.parameter_names
        cid = channel.obs.channel_id
        theta = np.asarray(theta)
        return {
            base: theta[..., names.index(f"{base}_{cid}")]
            for base in self.config.noise_model.parameters
        }

    def parameter_specs(self) -> tuple[ParameterSpec, ...]:
        """Model parameters then noise parameters."""
        return self.model.parameters + self.noise_specs()

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Names of the full parameter vector."""
        return tuple(s.name for s in self.parameter_specs())

    @property
    def n_model(self) -> int:
        """Number of model (physical) parameters at the start of the vector."""
        return self.model.n_parameters

    @property
    def term_names(self) -> tuple[str, ...]:
        """Names of the pointwise log-likelihood groups (channels, then static crush)."""
        names = tuple(ch.obs.name for ch in self.channels)
        names += tuple(ch.velocity.name for ch in self.channels if ch.velocity is not None)
        return (*names, "static_crush") if self.crush_observed_m is not None else names

    # -- evaluation ---------------------------------------------------------------------
    def _buffer(self, n_sets: int) -> np.ndarray | None:
        """Reused simulator output buffer for batches of ``n_sets`` (linear models).

        emcee evaluates half the ensemble per call, so one or two shapes recur; the
        buffer saves the operating system's zeroing of fresh pages on every call.
        The simulated histories are consumed at once by the filter operator.
        """
        if not self.model.is_linear:
            return None
        shape = (len(self.outputs), n_sets, self.sim_grid.n_samples)
        buffers = self.__dict__.setdefault("_buffers", {})
        if shape not in buffers:
            if len(buffers) > 8:
                buffers.clear()
            buffers[shape] = np.empty(shape)
        return buffers[shape]

    def predict(self, theta_model: np.ndarray) -> tuple[dict[str, np.ndarray], dict]:
        """Filtered, decimated model predictions.

        Parameters
        ----------
        theta_model : ndarray, shape (n_sets, n_model)

        Returns
        -------
        predictions : dict of str to ndarray, each shape (n_sets, m_channel)
            By observation name (``"acc_093"``).
        scalars : dict of str to ndarray, each shape (n_sets,)
            The response's scalars (e.g. ``permanent_crush_m``).
        """
        theta_model = np.atleast_2d(theta_model)
        buffer = self._buffer(theta_model.shape[0])
        extra = {} if buffer is None else {"out": buffer}
        resp = self.model.simulate(theta_model, self.sim_grid, self.outputs, **extra)
        preds = {}
        for ch in self.channels:
            acc = ch.obs.model_signal(resp)
            preds[ch.obs.name] = acc @ ch.operator
            if ch.velocity is not None:
                preds[ch.velocity.name] = acc @ ch.velocity.operator
        scalars = dict(resp.scalars)
        if self.front_samples is not None:
            cols, times = self.front_samples
            a1 = cfc_filter(resp["a1"], self.dt, self.config.cfc)[:, cols]
            start = self.model.contact_times(theta_model) + FRONT_DECEL_AFTER_CONTACT_S
            decel = np.where(times[None, :] >= start[:, None], -a1, 0.0)
            scalars["front_decel_peak_mps2"] = decel.max(axis=1)
        return preds, scalars

    def pointwise(self, theta: np.ndarray) -> dict[str, np.ndarray]:
        """Pointwise log-likelihood terms.

        Parameters
        ----------
        theta : ndarray, shape (n_sets, n_dim)
            Physical parameters (inside their bounds).

        Returns
        -------
        dict of str to ndarray
            Per channel name, shape (n_sets, m_channel) (times in
            ``channels[i].times``); ``"static_crush"`` shape (n_sets, 1) when used.
        """
        return self.evaluate(theta)[0]

    def evaluate(self, theta: np.ndarray) -> tuple[dict, dict, dict]:
        """Pointwise terms, predictions and scalars of one batch (see :meth:`pointwise`)."""
        theta = np.atleast_2d(theta)
        preds, scalars = self.predict(theta[:, : self.n_model])
        out = {}
        for ch in self.channels:
            terms = ch.noise.pointwise(self.residual(ch, preds), self.noise_parameters(theta, ch))
            out[ch.obs.name] = terms[:, : ch.data.size]
            if ch.velocity is not None:
                out[ch.velocity.name] = terms[:, ch.data.size :]
        if self.crush_observed_m is not None:
            out["static_crush"] = self._crush_term(scalars, theta.shape[0])
        if self.front_samples is not None:
            out[FRONT_DECEL_GROUP] = front_decel_term(scalars["front_decel_peak_mps2"])
        return out, preds, scalars

    def residual(self, ch: ChannelData, preds: dict[str, np.ndarray]) -> np.ndarray:
        """Data minus model of one channel, acceleration then velocity, (n_sets, m)."""
        resid = ch.data - preds[ch.obs.name]
        if ch.velocity is None:
            return resid
        return np.concatenate([resid, ch.velocity.data - preds[ch.velocity.name]], axis=1)

    def predicted_crush(self, scalars: dict, n_sets: int) -> np.ndarray:
        """Permanent crush of each set (m); zero for a model that is elastic."""
        return np.asarray(scalars.get("permanent_crush_m", np.zeros(n_sets)), dtype=float)

    def _crush_term(self, scalars: dict, n_sets: int) -> np.ndarray:
        sd = self.crush_sd_m
        z = (self.predicted_crush(scalars, n_sets) - self.crush_observed_m) / sd
        return (-0.5 * z * z - np.log(sd) - LOG_SQRT_2PI)[:, None]

    def loo_matrix(self, theta: np.ndarray, batch: int = 256) -> np.ndarray:
        """Log densities of the leave-one-out units of draws, (n_draws, n_units).

        Units are the noise model's (samples for iid and AR(1); 10 ms blocks of
        acceleration and velocity for ``gp``), channel by channel, then the static
        crush. See :meth:`unit_times`.
        """
        rows = []
        for s in range(0, theta.shape[0], batch):
            th = theta[s : s + batch]
            preds, scalars = self.predict(th[:, : self.n_model])
            parts = [
                ch.noise.loo_units(self.residual(ch, preds), self.noise_parameters(th, ch))
                for ch in self.channels
            ]
            if self.crush_observed_m is not None:
                parts.append(self._crush_term(scalars, th.shape[0]))
            rows.append(np.concatenate(parts, axis=1))
        return np.concatenate(rows)

    def evidence_kinds(self) -> list[str]:
        """Kinds of evidence used: ``"acceleration"``, ``"velocity"``, ``"static_crush"``."""
        kinds = ["acceleration"]
        if any(ch.velocity is not None for ch in self.channels):
            kinds.append("velocity")
        if self.crush_observed_m is not None:
            kinds.append("static_crush")
        return kinds

    def front_bound(self) -> dict | None:
        """The front-deceleration bound when used (prior knowledge, not evidence), else None.

        ``{"bound_mps2", "scale_mps2", "after_contact_s", "cfc", "group"}``: the log
        density falls as a half-normal of ``scale_mps2`` beyond ``bound_mps2``
        (:func:`front_decel_term`), read from ``after_contact_s`` after first contact.
        """
        if self.front_samples is None:
            return None
        return {
            "bound_mps2": FRONT_DECEL_BOUND_MPS2,
            "scale_mps2": FRONT_DECEL_SCALE_MPS2,
            "after_contact_s": FRONT_DECEL_AFTER_CONTACT_S,
            "cfc": self.config.cfc,
            "group": FRONT_DECEL_GROUP,
        }

    def evidence(self) -> list[str]:
        """What the likelihood uses, one line each (for summaries and reports)."""
        lines = []
        for ch in self.channels:
            lines.append(f"acceleration {ch.obs.channel_id} ({ch.data.size} samples)")
            if ch.velocity is not None:
                lines.append(f"velocity {ch.obs.channel_id} ({ch.velocity.data.size} samples)")
        if self.crush_observed_m is not None:
            lines.append(
                f"static crush {1000 * self.crush_observed_m:.0f} mm "
                f"(sd {1000 * self.crush_sd_m:.0f} mm with the model-form allowance)"
            )
        if self.front_samples is not None:
            lines.append(
                f"front mass peak deceleration bound {FRONT_DECEL_BOUND_MPS2 / G0:.0f} g "
                f"(CFC{self.config.cfc}, from {1000 * FRONT_DECEL_AFTER_CONTACT_S:.0f} ms after "
                f"contact; half-normal of {FRONT_DECEL_SCALE_MPS2 / G0:.0f} g beyond; prior "
                "knowledge, not data)"
            )
        return lines

    def unit_groups(self) -> np.ndarray:
        """Evidence group of each leave-one-out unit: the channel id or ``"static_crush"``."""
        parts = [
            np.full(
                ch.noise.unit_times(ch.residual_size, ch.residual_times).size, ch.obs.channel_id
            )
            for ch in self.channels
        ]
        if self.crush_observed_m is not None:
            parts.append(np.array(["static_crush"]))
        return np.concatenate(parts).astype(object)

    def unit_times(self) -> np.ndarray:
        """Time of each leave-one-out unit of :meth:`loo_matrix` (NaN: static crush)."""
        parts = [ch.noise.unit_times(ch.residual_size, ch.residual_times) for ch in self.channels]
        if self.crush_observed_m is not None:
            parts.append(np.array([np.nan]))
        return np.concatenate(parts)

    def evaluate_batched(self, theta: np.ndarray, batch: int = 1024) -> tuple[dict, dict, dict]:
        """:meth:`evaluate` of many draws (n_draws, n_dim), ``batch`` rows per call.

        Returns the pointwise terms, predictions and scalars concatenated over draws
        (the one batched pointwise log-likelihood: InferenceData and PSIS-LOO use it).
        """
        parts: dict[str, list[np.ndarray]] = {}
        preds: dict[str, list[np.ndarray]] = {}
        scalars: dict[str, list[np.ndarray]] = {}
        for s in range(0, theta.shape[0], batch):
            terms, p, scal = self.evaluate(theta[s : s + batch])
            for store, values in ((parts, terms), (preds, p), (scalars, scal)):
                for k, v in values.items():
                    store.setdefault(k, []).append(v)
        join = lambda d: {k: np.concatenate(v) for k, v in d.items()}  # noqa: E731
        return join(parts), join(preds), join(scalars)

    def loglike(self, theta: np.ndarray) -> np.ndarray:
        """Joint log-likelihood, theta (n_sets, n_dim) -> (n_sets,); NaN becomes -inf."""
        total = sum(v.sum(axis=1) for v in self.pointwise(theta).values())
        return np.where(np.isfinite(total), total, -np.inf)

    def scaled_residuals(self, theta_model: np.ndarray) -> np.ndarray:
        """Residuals ``(model - data) / scale`` of all channels, concatenated, (n_sets, M)."""
        preds, _ = self.predict(theta_model)
        return np.concatenate(
            [(preds[ch.obs.name] - ch.data) / ch.scale for ch in self.channels], axis=1
        )

    def noise_estimate(self, theta_model: np.ndarray) -> dict[str, float]:
        """Moment estimates of each channel's sigma (and rho) at one model vector (n_model,)."""
        preds, _ = self.predict(np.asarray(theta_model)[None, :])
        out = {}
        for ch in self.channels:
            est = ch.noise.estimate(self.residual(ch, preds)[0], ch.scale)
            out.update({f"{k}_{ch.obs.channel_id}": v for k, v in est.items()})
        return out


#: Fewest pre-contact samples for a sensor-noise estimate.
MIN_PRECONTACT_SAMPLES = 100
#: Raw sensor-noise sd (m/s^2, white) assumed when a channel has too few pre-contact
#: samples: 0.15 g, typical of crash accelerometers at 10 kHz.
DEFAULT_RAW_SENSOR_SD = 1.5
#: Longest lag of the pre-contact autocovariance (s).
MAX_NOISE_LAG_S = 0.010
#: Lags whose autocovariance is below this fraction of the variance are dropped.
NOISE_LAG_TOL = 1e-6


def front_decel_term(peak_mps2: np.ndarray) -> np.ndarray:
    """Log density of the front-deceleration bound, shape (n_sets, 1).

    Zero up to :data:`FRONT_DECEL_BOUND_MPS2`, a half-normal of scale
    :data:`FRONT_DECEL_SCALE_MPS2` beyond it: ``-0.5 (max(a - a_b, 0) / s)^2``.

    Parameters
    ----------
    peak_mps2 : ndarray, shape (n_sets,)
        CFC60 peak deceleration of the model's front mass (positive, m/s^2).
    """
    z = np.maximum(np.asarray(peak_mps2, dtype=float) - FRONT_DECEL_BOUND_MPS2, 0.0)
    z = z / FRONT_DECEL_SCALE_MPS2
    return (-0.5 * z * z)[:, None]


def _integrated_operator(
    n: int, dt: float, filters: Sequence, start: int, pick: np.ndarray
) -> np.ndarray:
    """Filter, integrate from sample ``start`` (trapezoid) and keep offsets ``pick``.

    Shape (n, pick.size): column j is the velocity change from ``start`` to
    ``start + pick[j]`` as a linear map of the n raw samples.
    """
    weights = np.zeros((pick.size, n))  # the trapezoid rule from start to start + pick[j]
    for j, k in enumerate(pick):
        if k > 0:
            weights[j, start : start + k + 1] = dt
            weights[j, [start, start + k]] = 0.5 * dt
    return filtered_functionals(n, dt, filters, weights)


def precontact_autocovariance(obs: Observation) -> np.ndarray | None:
    """Autocovariance of the raw noise before the window start, lags 0..L, or None.

    The autocovariance of an autoregression fitted to the pre-contact samples
    (:func:`bayescrash.signal.noise.fit_autoregression`: Yule-Walker, order by AIC),
    cut where it has decayed below ``NOISE_LAG_TOL`` of the variance and at
    :data:`MAX_NOISE_LAG_S` at most; a single lag for white noise. None when fewer
    than :data:`MIN_PRECONTACT_SAMPLES` samples precede the window or they are
    constant.
    """
    g = obs.grid
    n_pre = int(np.floor((obs.window[0] - g.t0_s) / g.dt_s + 1e-9))
    if n_pre < MIN_PRECONTACT_SAMPLES:
        return None
    x = obs.values[:n_pre]
    if not np.ptp(x) > 0:
        return None
    gamma = fit_autoregression(x).autocovariance(round(MAX_NOISE_LAG_S / g.dt_s))
    above = np.flatnonzero(np.abs(gamma) > NOISE_LAG_TOL * gamma[0])
    return gamma[: above[-1] + 1]


def sensor_covariance(operator: np.ndarray, autocov: np.ndarray) -> np.ndarray:
    """Covariance ``A^T R A`` of the sensor noise after a linear operator.

    Parameters
    ----------
    operator : ndarray, shape (n, m)
        Maps the raw samples (n,) to the compared samples (m,): ``y = x @ A``.
    autocov : ndarray, shape (L + 1,)
        Autocovariance of the raw noise at lags 0..L (zero beyond).

    Returns
    -------
    ndarray, shape (m, m)
        Symmetric positive semi-definite.

    Notes
    -----
    An autocovariance estimated from a short record and cut off at lag L need not be
    positive definite (30 ms of broadband noise, cut at 6 ms, gave ``A^T R A`` an
    eigenvalue of -0.6 against a largest of 9.8 (m/s^2)^2, and every parameter set a
    log density of -inf). The result is therefore the nearest positive semi-definite
    matrix in the Frobenius norm: negative eigenvalues set to zero.
    """
    from scipy.signal import fftconvolve

    kernel = np.concatenate([autocov[:0:-1], autocov])[:, None]
    ra = fftconvolve(operator, kernel, mode="same", axes=0)
    cov = operator.T @ ra
    cov = 0.5 * (cov + cov.T)
    w, v = np.linalg.eigh(cov)
    if w.min() >= 0:
        return cov
    return (v * np.maximum(w, 0.0)) @ v.T


class LogPosterior:
    """Log posterior density in the unconstrained space, vectorised for emcee.

    ``log p(u) = log prior(theta(u)) + log |dtheta/du| + log L(theta(u))``;
    rows outside the physical bounds get ``-inf`` without being simulated.

    Parameters
    ----------
    likelihood : CrashLikelihood
    space : ParameterSpace
        Priors of ``likelihood.parameter_names`` (same order).
    """

    def __init__(self, likelihood: CrashLikelihood, space: ParameterSpace) -> None:
        if tuple(space.names) != likelihood.parameter_names:
            raise InvalidParameterError(
                f"parameter space {space.names} does not match the likelihood "
                f"{likelihood.parameter_names}"
            )
        self.likelihood, self.space = likelihood, space

    def __call__(self, u: np.ndarray) -> np.ndarray:
        """u (n_walkers, n_dim) -> log posterior (n_walkers,)."""
        theta, log_jac = self.space.from_unconstrained(u)
        lp = self.space.log_prior(theta) + log_jac
        ok = np.isfinite(lp)
        if ok.any():
            lp[ok] += self.likelihood.loglike(theta[ok])
        return np.where(np.isfinite(lp), lp, -np.inf)
