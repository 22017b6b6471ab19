"""Bottoming out: a gap closes and a second, stiffer load path engages.

The law, its parameter and its prior: see
docs/physics.md#bottoming_out--a-gap-closes-and-a-stiffer-load-path-engages.
"""

from __future__ import annotations

import numba
import numpy as np

from bayescrash.model.physics.base import Extension, ParameterSpec, register
from bayescrash.model.priors import LogNormal


@numba.njit(cache=True)
def link_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    """Add the bottoming spring on the closure beyond the gap."""
    gap, ratio = p[po], p[po + 1]
    return fs + ratio * p[1] * max(x - gap, 0.0), fd


@register
class BottomingOut(Extension):
    """A gap closes during the crash and a stiffer load path engages."""

    name = "bottoming_out"
    meaning = "a gap in the m1-m2 link closes and a second, stiffer load path engages"
    phase = "peak"
    order = 10
    rank = 4
    parameters = (
        ParameterSpec(
            "gap_m",
            "m",
            1e-3,
            1.0,
            LogNormal(0.05, 1.0, 1e-3, 1.0),
            "closure of the m1-m2 link at which the second load path engages",
            neutral=1.0,
        ),
        ParameterSpec(
            "bottoming_ratio",
            "1",
            0.0,
            200.0,
            LogNormal(5.0, 1.0, 0.0, 200.0),
            "stiffness of the second load path over k2",
            neutral=0.0,
        ),
    )
    link_hook = link_hook

    @classmethod
    def link_set(cls, closure_max, params):
        """The stop's structure keeps the closure beyond the gap: ``max(d_max - gap, 0)``.

        The law's stop spring is elastic while the car moves (it pushes the masses
        apart on unloading, as a stiff structure's elastic unloading does); what it
        stands for, the engine driven into the firewall or rails crushed on past the
        gap, keeps its crush. Counted as kept whole: the stop's own elastic return,
        ``1 + r_b`` times stiffer than k2, is small beside it.
        """
        return np.maximum(np.asarray(closure_max, dtype=float) - params[:, 0], 0.0)

    @classmethod
    def stiffening(cls, params, v0):
        """Once engaged, the link is ``1 + r_b`` times stiffer."""
        return 1.0, 1.0 + params[:, 1], 0.0
