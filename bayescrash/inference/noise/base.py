"""The :class:`NoiseModel` interface of sensor-noise (residual) models.

Members register with :func:`register_noise_model` and are chosen by name. See
docs/extending.md#a-noise-model.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import ClassVar

import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.model.physics.base import ParameterSpec
from bayescrash.model.priors import LogNormal

LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


@dataclass(frozen=True, eq=False)
class ChannelLayout:
    """Where a channel's residuals sit in time, for noise models that need it.

    Attributes
    ----------
    channel_id : str
    scale : float
        RMS of the filtered acceleration data in the window (m/s^2).
    acc_times : ndarray, shape (m_a,)
        Acceleration comparison times (s).
    vel_times : ndarray, shape (m_v,)
        Velocity comparison times (s); empty when velocity is not used.
    t_ref : float
        Start of the velocity integration (first contact, s).
    sensor_cov : ndarray or None, shape (m_a + m_v, m_a + m_v)
        Covariance of the sensor noise in the compared samples (acceleration then
        velocity): the raw noise's autocovariance carried through the filter and
        the integration.
    """

    channel_id: str
    scale: float
    acc_times: np.ndarray
    vel_times: np.ndarray = field(default_factory=lambda: np.empty(0))
    t_ref: float = 0.0
    sensor_cov: np.ndarray | None = None


class NoiseModel(ABC):
    """Residual model of one channel; subclasses set ``name`` and ``description``.

    Parameter names are ``<base>_<channel id>`` for each base name in
    :attr:`parameters` (``sigma``, the marginal sd in m/s^2, for iid and AR(1)).
    """

    name: ClassVar[str]
    description: ClassVar[str] = ""
    #: Base names of the per-channel parameters.
    parameters: ClassVar[tuple[str, ...]] = ("sigma",)
    #: Whether residual vectors may hold velocity samples after the acceleration ones
    #: (a joint covariance over both); models without it see acceleration only.
    supports_velocity: ClassVar[bool] = False

    def bind(self, layout: ChannelLayout) -> NoiseModel:
        """The model for one channel (stateless models return themselves)."""
        return self

    def parameter_specs(
        self, channel_id: str, scale: float, sigma_fraction: float
    ) -> tuple[ParameterSpec, ...]:
        """Parameters of one channel; ``scale`` is the RMS of its filtered data (m/s^2)."""
        return (
            ParameterSpec(
                f"sigma_{channel_id}",
                "m/s^2",
                1e-4 * scale,
                1e2 * scale,
                LogNormal(sigma_fraction * scale, 1.0),
                f"residual scale of channel {channel_id} (after filtering)",
            ),
        )

    @abstractmethod
    def pointwise(self, resid: np.ndarray, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Pointwise log density, resid (n_sets, m) -> (n_sets, m); params by base name."""

    def loo_units(self, resid: np.ndarray, params: Mapping[str, np.ndarray]) -> np.ndarray:
        """Log densities of the leave-one-out units, (n_sets, m) -> (n_sets, n_units).

        Default: the pointwise terms (each sample a unit).
        """
        return self.pointwise(resid, params)

    def unit_times(self, m: int, times: np.ndarray) -> np.ndarray:
        """Time of each leave-one-out unit of a residual of length ``m`` (s)."""
        return times

    @abstractmethod
    def whiten(self, resid: np.ndarray, params: Mapping[str, float]) -> np.ndarray:
        """Residuals (m,) to iid N(0, 1) values (m,) when the model holds."""

    @abstractmethod
    def simulate(self, rng: np.random.Generator, n: int, params: Mapping[str, float]) -> np.ndarray:
        """``n`` samples of the noise process, shape (n,)."""

    def estimate(self, resid: np.ndarray, scale: float) -> dict[str, float]:
        """Moment estimates of the parameters from residuals (m,), by base name."""
        return {"sigma": float(np.clip(np.std(resid), 1e-3 * scale, 10 * scale))}

    def marginal_sd(self, m: int, params: Mapping[str, float]) -> np.ndarray:
        """Sd of each of ``m`` residual samples, shape (m,) (``sigma`` by default)."""
        return np.full(m, float(params["sigma"]))


_NOISE_MODELS: dict[str, NoiseModel] = {}


def register_noise_model(cls: type[NoiseModel]) -> type[NoiseModel]:
    """Class decorator: make a noise model available by its ``name``."""
    if not getattr(cls, "name", None):
        raise InvalidParameterError(f"noise model {cls.__name__} has no name")
    _NOISE_MODELS[cls.name] = cls()
    return cls


def unregister_noise_model(name: str) -> None:
    """Remove a noise model (tests)."""
    _NOISE_MODELS.pop(name, None)


def get_noise_model(name: str | NoiseModel) -> NoiseModel:
    """The registered noise model ``name`` (an instance passes through)."""
    if isinstance(name, NoiseModel):
        return name
    try:
        return _NOISE_MODELS[name]
    except (KeyError, TypeError):
        raise InvalidParameterError(
            f"unknown noise model {name!r}; known: {', '.join(_NOISE_MODELS)}"
        ) from None


def noise_model_names() -> tuple[str, ...]:
    """Names of the registered noise models, in registration order."""
    return tuple(_NOISE_MODELS)
