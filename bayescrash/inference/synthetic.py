"""Synthetic crash recordings: sensor noise, structural ringing, and Recording assembly.

Shared by the generators of the bundled data. See
docs/physics.md#signal-content-of-synthetic-recordings-bayescrashinferencesynthetic.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, dataclass

import numpy as np
from scipy.signal import cont2discrete, lfilter, ss2tf

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.lsq import multistart
from bayescrash.inference.noise import ar1_noise, rho_from_corr_time, white_noise
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.recordings import Channel, Recording, RecordingMetadata
from bayescrash.signal.grid import TimeGrid

__all__ = [
    "NOISE_KINDS",
    "LinearFit",
    "RingingMode",
    "SensorNoise",
    "bisect_log",
    "build_recording",
    "fit_linear_ls",
    "impact_excitation",
    "rms",
    "structural_ringing",
    "synthetic_recording",
]


def rms(x: np.ndarray) -> float:
    """Root mean square of ``x`` (all elements)."""
    return float(np.sqrt(np.mean(np.square(np.asarray(x, dtype=float)))))


# -- noise --------------------------------------------------------------------------------
#: Sensor-noise kinds of :class:`SensorNoise` and the noise models that simulate them.
NOISE_KINDS: dict[str, str] = {"white": "iid", "ar1": "ar1"}


@dataclass(frozen=True)
class SensorNoise:
    """Sensor noise: ``kind`` ``"white"`` or ``"ar1"``, RMS (m/s^2), and lag-1 ``rho``.

    Samples come from the likelihood's noise models (:mod:`bayescrash.inference.noise`).
    """

    kind: str
    rms_mps2: float
    rho: float = 0.0

    def __post_init__(self) -> None:
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"noise kind must be 'white' or 'ar1', got {self.kind!r}")
        if self.kind == "white" and self.rho != 0.0:
            raise ValueError("white noise has rho = 0")

    def sample(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """Draw ``n`` samples."""
        if self.kind == "white":
            return white_noise(rng, n, self.rms_mps2)
        return ar1_noise(rng, n, self.rms_mps2, self.rho)

    def as_dict(self) -> dict[str, float | str]:
        """JSON-ready description."""
        return asdict(self)


# -- structural ringing -------------------------------------------------------------------
@dataclass(frozen=True)
class RingingMode:
    """One damped structural mode: frequency (Hz), damping ratio, modal gain (1)."""

    freq_hz: float
    zeta: float
    gain: float = 1.0


def _mode_filter(mode: RingingMode, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Discrete (zero-order-hold) filter from excitation ``u`` to ``y''`` of one mode.

    The mode obeys ``y'' + 2 zeta w y' + w^2 y = u``; its output is ``y''``.
    """
    w = 2.0 * np.pi * mode.freq_hz
    a = np.array([[0.0, 1.0], [-(w**2), -2.0 * mode.zeta * w]])
    b = np.array([[0.0], [1.0]])
    c = np.array([[-(w**2), -2.0 * mode.zeta * w]])
    d = np.array([[1.0]])
    ad, bd, cd, dd, _ = cont2discrete((a, b, c, d), dt, method="zoh")
    num, den = ss2tf(ad, bd, cd, dd)
    return num[0], den


def structural_ringing(
    excitation: np.ndarray, dt: float, modes: Sequence[RingingMode]
) -> np.ndarray:
    """Acceleration of damped structural modes driven by ``excitation``.

    Parameters
    ----------
    excitation : ndarray, shape (n,)
        Modal forcing per unit mass (m/s^2), e.g. from :func:`impact_excitation`.
    dt : float
        Sampling interval (s).
    modes : sequence of RingingMode

    Returns
    -------
    numpy.ndarray, shape (n,)
        ``sum_j gain_j y_j''`` (m/s^2). Each ``y_j`` starts at rest and decays once
        the excitation stops, so the ringing integrates to no net velocity change.
    """
    u = np.asarray(excitation, dtype=float)
    out = np.zeros_like(u)
    for mode in modes:
        num, den = _mode_filter(mode, dt)
        out += mode.gain * lfilter(num, den, u)
    return out


def impact_excitation(
    rng: np.random.Generator,
    grid: TimeGrid,
    force: np.ndarray,
    *,
    impact_amplitude: float,
    event_rate_hz: float,
    event_amplitude: float,
    pulse_s: float = 4e-4,
    t_contact_s: float = 0.0,
) -> np.ndarray:
    """Modal forcing from first contact and from fold events during crush.

    Half-sine pulses of width ``pulse_s``: one of height ``impact_amplitude`` at
    contact, and Poisson events (rate ``event_rate_hz``) while the front is loaded
    (force above 5 % of its maximum), each of height
    ``event_amplitude * F/F_max * LogNormal(0, 0.5)`` (metal folds and components
    striking each other; louder when the structure carries more). Heights are signed:
    negative (compressive spikes) decelerate the sensor mount.

    Parameters
    ----------
    rng : numpy.random.Generator
    grid : TimeGrid
    force : ndarray, shape (n_samples,)
        Barrier force history (N); only its shape over time matters.
    impact_amplitude, event_amplitude : float
        Pulse heights (m/s^2 per unit modal gain).
    event_rate_hz : float
        Mean number of fold events per second of loaded crush.
    pulse_s : float
        Width of each half-sine pulse (s).
    t_contact_s : float
        Time of first contact on the grid's clock (s).

    Returns
    -------
    numpy.ndarray, shape (n_samples,)
    """
    t = grid.times
    f = np.clip(np.asarray(force, dtype=float), 0.0, None)
    fmax = float(f.max()) if f.max() > 0 else 1.0
    loaded = np.flatnonzero(f > 0.05 * fmax)
    starts = [t_contact_s]
    heights = [impact_amplitude]
    if loaded.size:
        t_a, t_b = t[loaded[0]], t[loaded[-1]]
        n_ev = rng.poisson(event_rate_hz * (t_b - t_a))
        for te in np.sort(rng.uniform(t_a, t_b, n_ev)):
            level = np.interp(te, t, f) / fmax
            starts.append(float(te))
            heights.append(event_amplitude * level * float(rng.lognormal(0.0, 0.5)))
    u = np.zeros_like(t)
    for t_s, h in zip(starts, heights, strict=True):
        inside = (t >= t_s) & (t < t_s + pulse_s)
        u[inside] += h * np.sin(np.pi * (t[inside] - t_s) / pulse_s)
    return u


# -- recordings ---------------------------------------------------------------------------
def build_recording(
    grid: TimeGrid,
    channels: Mapping[str, np.ndarray],
    metadata: RecordingMetadata,
    *,
    location: Mapping[str, str] | None = None,
) -> Recording:
    """A :class:`Recording` of acceleration channels (m/s^2) on ``grid``.

    Parameters
    ----------
    grid : TimeGrid
    channels : mapping of channel id to ndarray, each shape (grid.n_samples,)
        Use ``"accel"`` for a single plain ``accel_mps2`` column.
    metadata : RecordingMetadata
    location : mapping of channel id to str, optional
        Sensor description stored with the channel.
    """
    location = location or {}
    chans = {}
    for cid, values in channels.items():
        values = np.asarray(values, dtype=float)
        if values.shape != (grid.n_samples,):
            raise ValueError(f"channel {cid}: shape {values.shape}, expected ({grid.n_samples},)")
        chans[cid] = Channel(
            cid,
            values,
            grid.t0_s,
            grid.dt_s,
            quantity="acceleration",
            si_units="m/s^2",
            source_units="m/s^2",
            location=location.get(cid, ""),
            axis="XG",
        )
    return Recording(chans, metadata)


# -- the paper's regression (for checking that a recording still looks linear) ------------
@dataclass(frozen=True)
class LinearFit:
    """Least-squares fit of the paper's linear model to one signal.

    Attributes
    ----------
    theta : ndarray, shape (4,)
        Fitted k1, k2, c1, c2 (SI).
    rmse_mps2 : float
        RMS residual (m/s^2).
    """

    theta: np.ndarray
    rmse_mps2: float


def fit_linear_ls(
    signal: np.ndarray,
    grid: TimeGrid,
    vehicle: Vehicle,
    sensor_mass: str,
    starts: Sequence[Sequence[float]],
) -> LinearFit:
    """Fit k1, k2, c1, c2 of the paper's model by least squares in log-parameters.

    Parameters
    ----------
    signal : ndarray, shape (grid.n_samples,)
        Recorded acceleration (m/s^2).
    grid : TimeGrid
    vehicle : Vehicle
    sensor_mass : {"m1", "m2"}
    starts : sequence of (k1, k2, c1, c2)
        Starting points; the best optimum is returned.

    Returns
    -------
    LinearFit
    """
    model = CrashModel(vehicle)
    key = "a1" if sensor_mass == "m1" else "a2"
    y = np.asarray(signal, dtype=float)

    def resid(z: np.ndarray) -> np.ndarray:
        r = model.simulate(np.exp(z)[None, :], grid, (key,))
        return r[key][0] - y

    lo, hi = np.log([1e4, 1e4, 1e2, 1e1]), np.log([1e9, 1e9, 1e8, 1e8])
    z0 = [np.clip(np.log(np.asarray(s, dtype=float)), lo + 1e-9, hi - 1e-9) for s in starts]
    best = min(multistart(resid, z0, (lo, hi), x_scale=1.0, max_nfev=300), key=lambda r: r.cost)
    return LinearFit(np.exp(best.x), float(np.sqrt(2.0 * best.cost / y.size)))


def bisect_log(
    func: Callable[[float], float], target: float, lo: float, hi: float, n_iter: int = 40
) -> float:
    """Solve ``func(p) = target`` for increasing ``func`` by bisection in ``log p``."""
    a, b = np.log(lo), np.log(hi)
    for _ in range(n_iter):
        mid = 0.5 * (a + b)
        if func(float(np.exp(mid))) < target:
            a = mid
        else:
            b = mid
    return float(np.exp(0.5 * (a + b)))


# -- recordings simulated through a CrashModel -------------------------------------------
def synthetic_recording(
    model,
    theta: np.ndarray,
    rng: np.random.Generator,
    masses: Sequence[str] = ("m1", "m2"),
    noise_fraction: float = 0.05,
    corr_time_s: float = 0.001,
    t0_s: float = -0.05,
    dt_s: float = 1e-4,
    n_samples: int = 3500,
    static_crush_mm: Sequence[float] = (),
) -> Recording:
    """A recording simulated through ``model`` at ``theta`` plus AR(1) noise.

    Parameters
    ----------
    model : CrashModel
        Its vehicle gives the metadata (mass split given exactly, speed).
    theta : ndarray, shape (n_parameters,)
    rng : np.random.Generator
    masses : sequence of str
        One channel per entry, named ``m1``/``m2`` (a second channel on the same
        mass gets a suffix); each records that mass's acceleration.
    noise_fraction : float
        Noise sd as a fraction of the channel's RMS acceleration over 0-150 ms.
    corr_time_s : float
        Noise correlation time (s).

    Returns
    -------
    Recording
        Channel ids as described, ``sensor_mass`` mapping set, filter ``"none"``.

    Raises
    ------
    InvalidParameterError
        The record ends before contact.
    """
    grid = TimeGrid(t0_s, dt_s, n_samples)
    in_pulse = (grid.times >= 0) & (grid.times <= 0.15)
    if not in_pulse.any():
        raise InvalidParameterError(
            f"the record ({n_samples} samples of {dt_s:g} s from t0 = {t0_s:g} s) ends "
            "before contact (t = 0): nothing of the crash to record"
        )
    resp = model.simulate(np.asarray(theta, dtype=float)[None, :], grid, ("a1", "a2"))
    channels, mapping = {}, {}
    for i, mass in enumerate(masses):
        cid = mass if mass not in mapping.values() else f"{mass}_{i}"
        clean = resp["a1" if mass == "m1" else "a2"][0]
        sd = noise_fraction * float(np.sqrt(np.mean(clean[in_pulse] ** 2)))
        values = clean + ar1_noise(rng, n_samples, sd, rho_from_corr_time(corr_time_s, dt_s))
        channels[cid] = Channel(cid, values, t0_s, dt_s, location=f"synthetic {mass}")
        mapping[cid] = mass
    v = model.vehicle
    meta = RecordingMetadata(
        test_mass_kg=v.test_mass_kg,
        impact_speed_mps=v.v0_mps,
        m1_kg=v.m1_kg,
        m2_kg=v.m2_kg,
        sensor_mass=mapping,
        static_crush_mm=np.asarray(static_crush_mm, dtype=float),
        title="synthetic recording",
        source="synthetic",
    )
    return Recording(channels, meta)
