"""Sensor-noise models of the likelihood: a :class:`NoiseModel` base and its registry.

The members ``iid``, ``ar1`` and ``gp`` register on import. See docs/extending.md#a-noise-model.
"""

from bayescrash.inference.noise.ar1 import AR1Noise, ar1_noise, rho_from_corr_time
from bayescrash.inference.noise.base import (
    ChannelLayout,
    NoiseModel,
    get_noise_model,
    noise_model_names,
    register_noise_model,
    unregister_noise_model,
)
from bayescrash.inference.noise.discrepancy import GPDiscrepancy
from bayescrash.inference.noise.iid import IIDNoise, white_noise

__all__ = [
    "AR1Noise",
    "ChannelLayout",
    "GPDiscrepancy",
    "IIDNoise",
    "NoiseModel",
    "ar1_noise",
    "get_noise_model",
    "noise_model_names",
    "register_noise_model",
    "rho_from_corr_time",
    "unregister_noise_model",
    "white_noise",
]
