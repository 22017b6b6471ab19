"""Sensor filter: the recording lags and smooths the true motion.

The law, its parameter and its prior: see
docs/physics.md#sensor_filter--the-recording-lags-and-smooths-the-true-motion.
"""

from __future__ import annotations

import numba
import numpy as np

from bayescrash.model.physics.base import Extension, ParameterSpec, register
from bayescrash.model.priors import LogNormal


@numba.njit(cache=True)
def first_order_lag(signal, alpha):  # pragma: no cover - jit
    """Causal one-pole low-pass per row; signal (n_sets, n), alpha (n_sets,)."""
    out = np.empty_like(signal)
    for s in range(signal.shape[0]):
        y = signal[s, 0]
        a = alpha[s]
        for n in range(signal.shape[1]):
            y = a * y + (1.0 - a) * signal[s, n]
            out[s, n] = y
    return out


@register
class SensorFilter(Extension):
    """The recording was low-pass filtered, or the sensor mount filters it."""

    name = "sensor_filter"
    meaning = "the sensor or its mount low-pass filters the acceleration, so it lags"
    phase = "whole_pulse"
    order = 110
    rank = 7
    parameters = (
        ParameterSpec(
            "filter_tau_s",
            "s",
            0.0,
            0.005,
            LogNormal(1.0e-3, 1.0, 0.0, 0.005),
            "time constant of the sensor's first-order low-pass",
            neutral=0.0,
        ),
    )
    describes_recording = True

    @classmethod
    def transform(cls, histories: dict, params: np.ndarray, grid) -> dict:
        """Low-pass the accelerations."""
        tau = np.asarray(params[:, 0], dtype=float)
        with np.errstate(divide="ignore"):
            alpha = np.where(tau > 0, np.exp(-grid.dt_s / np.where(tau > 0, tau, 1.0)), 0.0)
        out = dict(histories)
        for name in ("a1", "a2"):
            if name in histories:
                out[name] = first_order_lag(np.ascontiguousarray(histories[name]), alpha)
        return out
