"""Rail load path: the rails load the compartment from contact; the engine meets the wall late.

Changes the model's topology from the paper's chain to Kamal's: element 3 (the rails)
joins the barrier to m2, and m1 stands for the engine, which reaches the barrier only
once the front has crushed by a gap. Not a diagnosis candidate (it changes what m1
means). The law, its parameters and priors: see
docs/physics.md#rail_load_path--the-engine-gets-a-mass-of-its-own.
"""

from __future__ import annotations

import numba
import numpy as np

from bayescrash.model.physics.base import Extension, ParameterSpec, register
from bayescrash.model.priors import LogNormal

#: Crush beyond the gap over which the engine's damper comes in (m), so the engine
#: meets the barrier without a force step (as its spring does).
DAMPER_ENGAGE_M = 0.01


@numba.njit(cache=True)
def damper_engagement(s):  # pragma: no cover - jit
    """Share ``3 s^2 - 2 s^3`` of a damper engaged over a crush ``s`` (in DAMPER_ENGAGE_M).

    0 at ``s <= 0``, 1 at ``s >= 1``, with zero slope at both ends: the damper force's
    rate has no jump, so the fixed-step integrator keeps its order through the
    engagement (a linear ramp's two kinks cost the soft front up to 2 nats of
    log-likelihood at the default step; docs/physics.md, section soft_front).
    """
    if s <= 0.0:
        return 0.0
    if s >= 1.0:
        return 1.0
    return s * s * (3.0 - 2.0 * s)


@numba.njit(cache=True)
def front_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    """The engine's element carries no force until the crush passes the gap."""
    gap = p[po + 1]
    if x < gap:
        return 0.0, 0.0
    if gap <= 0.0:  # neutral: the paper's front element, damper step included
        return fs, fd
    return p[0] * (x - gap), fd * damper_engagement((x - gap) / DAMPER_ENGAGE_M)


@numba.njit(cache=True)
def rail_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    """Elastic-plastic rails: load along ``r k1 x``, unload ``u`` times stiffer.

    h[ho] = maximum rail crush so far, h[ho + 1] = rail force at that crush. The
    rails never pull (the force is floored at zero), and they have no damper, so the
    barrier force starts at zero at contact.
    """
    k_rail = p[po] * p[0]
    x_max, f_max = h[ho], h[ho + 1]
    if x >= x_max:
        f = k_rail * x
        if commit:
            h[ho] = x
            h[ho + 1] = f
        return fs + f, fd
    if x_max <= 0.0 or f_max <= 0.0:
        return fs, fd
    f = f_max - p[po + 2] * (f_max / x_max) * (x_max - x)
    return fs + max(f, 0.0), fd


@register
class RailLoadPath(Extension):
    """The rails load the compartment from contact; m1 (the engine) engages after a gap."""

    name = "rail_load_path"
    meaning = (
        "the rails carry load from the barrier straight to the compartment (m2); "
        "m1 stands for the engine, which meets the barrier only after a gap"
    )
    phase = "onset"
    order = 5
    rank = 100
    n_history = 2
    diagnosis_candidate = False
    parameters = (
        ParameterSpec(
            "rail_ratio",
            "1",
            0.0,
            10.0,
            LogNormal(0.3, 1.0, 0.0, 10.0),
            "stiffness of the rails (barrier to compartment) over k1",
            neutral=0.0,
        ),
        ParameterSpec(
            "engine_gap_m",
            "m",
            0.0,
            1.0,
            LogNormal(0.2, 0.7, 0.0, 1.0),
            "crush at which the engine (m1) reaches the barrier",
            neutral=0.0,
        ),
        ParameterSpec(
            "rail_unload_ratio",
            "1",
            1.0,
            200.0,
            LogNormal(5.0, 1.0, 1.0, 200.0),
            "unloading stiffness of the rails over their loading stiffness",
            neutral=1.0,
        ),
    )
    front_hook = front_hook
    rail_hook = rail_hook

    @classmethod
    def history_init(cls) -> np.ndarray:
        """Maximum rail crush and the rail force there, both zero at contact."""
        return np.zeros(2)

    @classmethod
    def stiffening(cls, params, v0):
        """The rails add up to ``r u k1`` (counted on the front element's rate)."""
        return 1.0 + params[:, 0] * params[:, 2], 1.0, 0.0
