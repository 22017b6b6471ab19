"""Rate hardening: the crush force rises with the crush rate (Cowper-Symonds).

The second form of the ``quadratic_damping`` mechanism (a velocity-dependent force):
it scales the front's loading spring force instead of adding a damper force. The law,
its parameter and its prior: see
docs/physics.md#rate_hardening--the-crush-force-rises-with-the-crush-rate.
"""

from __future__ import annotations

import numba

from bayescrash.model.physics.base import Extension, ParameterSpec, register
from bayescrash.model.priors import LogNormal

#: Crush rate at which the factor is ``1 + beta`` (m/s).
REFERENCE_RATE_MPS = 10.0
#: Cowper-Symonds exponent ``1/q`` (q = 5, the textbook value for steel).
RATE_EXPONENT = 0.2
#: Rate (m/s) that keeps the law's slope finite at zero crush rate, where the plain
#: power law's is infinite (an explicit integrator then chatters at the turning point).
RATE_REGULARISATION_MPS = 0.1
_SHIFT = RATE_REGULARISATION_MPS**RATE_EXPONENT
_NORM = (REFERENCE_RATE_MPS + RATE_REGULARISATION_MPS) ** RATE_EXPONENT - _SHIFT


@numba.njit(cache=True)
def rate_shape(v):  # pragma: no cover - jit
    """``((v + eps)^(1/q) - eps^(1/q)) / ((v_ref + eps)^(1/q) - eps^(1/q))`` for ``v > 0``."""
    return ((v + RATE_REGULARISATION_MPS) ** RATE_EXPONENT - _SHIFT) / _NORM


@numba.njit(cache=True)
def front_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    """Scale a compressive spring force by ``1 + beta g(v)`` while the front crushes."""
    if v <= 0.0 or fs <= 0.0:
        return fs, fd
    return fs * (1.0 + p[po] * rate_shape(v)), fd


@register
class RateHardening(Extension):
    """The front's crush force rises with the crush rate (strain-rate hardening)."""

    name = "rate_hardening"
    mechanism = "quadratic_damping"
    meaning = "the front's crush force rises with the crush rate (strain-rate hardening)"
    phase = "loading"
    order = 15
    rank = 8
    parameters = (
        ParameterSpec(
            "rate_beta",
            "1",
            0.0,
            5.0,
            LogNormal(0.5, 0.7, 0.0, 5.0),
            "relative rise of the front's crush force at a 10 m/s crush rate",
            neutral=0.0,
        ),
    )
    front_hook = front_hook

    @classmethod
    def stiffening(cls, params, v0):
        """The factor at the impact speed, its largest value."""
        return 1.0 + params[:, 0] * rate_shape(max(float(v0), 0.0)), 1.0, 0.0
