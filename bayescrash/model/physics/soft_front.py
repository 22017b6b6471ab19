"""Soft front: the bumper system crushes at next to no force before the main structure engages.

The second form of the ``progressive_stiffness`` mechanism (the front stiffens with
crush): the front element carries no force over its first ``soft_depth_m`` of crush
(fascia, energy absorber, bumper beam and crash boxes crush at a small fraction of
the rails' force), then the paper's spring and damper engage. In the accelerations
alone this is a time offset of ``soft_depth_m / v0``; unlike a shifted clock, the crush
it takes is part of the car's (permanent) crush. The law, its parameter and its
prior: see docs/physics.md#soft_front--the-bumper-system-crushes-first.
"""

from __future__ import annotations

import numba
import numpy as np

from bayescrash.model.physics.base import Extension, ParameterSpec, register
from bayescrash.model.physics.rail_load_path import DAMPER_ENGAGE_M, damper_engagement
from bayescrash.model.priors import LogNormal


@numba.njit(cache=True)
def front_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    """No force over the soft depth; then ``k1 (x - d)`` and a damper that ramps in.

    h[ho] = maximum crush so far (for the permanent crush).
    """
    if commit and x > h[ho]:
        h[ho] = x
    depth = p[po]
    if x < depth:
        return 0.0, 0.0
    if depth <= 0.0:  # neutral: the paper's front element
        return fs, fd
    return p[0] * (x - depth), fd * damper_engagement((x - depth) / DAMPER_ENGAGE_M)


@register
class SoftFront(Extension):
    """The bumper system crushes at next to no force before the main structure engages."""

    name = "soft_front"
    mechanism = "progressive_stiffness"
    meaning = (
        "the bumper system crushes, carrying next to no force, over the first "
        "centimetres before the main structure engages"
    )
    phase = "onset"
    order = 1
    rank = 9
    n_history = 1
    # below its depth it carries no force at any time: with a vanishing depth it is a
    # contact separation
    reduces_to = "contact_separation"
    parameters = (
        ParameterSpec(
            "soft_depth_m",
            "m",
            0.0,
            0.4,
            LogNormal(0.1, 0.6, 0.0, 0.4),
            "front crush taken by the bumper system before the main structure engages",
            neutral=0.0,
        ),
    )
    front_hook = front_hook

    @classmethod
    def history_init(cls) -> np.ndarray:
        """Maximum crush so far, zero at contact."""
        return np.zeros(1)

    @classmethod
    def permanent_crush(cls, history: np.ndarray, params: np.ndarray) -> np.ndarray:
        """The crushed bumper system does not come back: ``min(x_max, depth)``."""
        return np.minimum(history[:, 0], params[:, 0])
