"""Signal processing on crash pulses: CFC filtering, integration, pulse metrics.

Pure functions on numpy arrays, batched over pulses along the leading axes (time is
the last axis). SI units; acceleration is negative while the vehicle decelerates,
the impact speed ``v0`` is positive, t = 0 is first contact (see docs/conventions.md).
"""

from bayescrash.signal.cfc import (
    CFC_DESIGN_FACTOR,
    cfc_coefficients,
    cfc_filter,
    cfc_filter_transpose,
    cfc_frequency_response,
    parse_cfc,
)
from bayescrash.signal.kinematics import (
    PostContact,
    integrate_displacement,
    integrate_velocity,
    post_contact,
    time_axis,
)
from bayescrash.signal.metrics import (
    CLIP_DURATION_S,
    OLC_FREE_FLIGHT_M,
    OLC_RESTRAINT_M,
    OccupantLoad,
    PulseMetrics,
    clip_3ms,
    delta_v,
    dynamic_crush,
    mean_accel,
    mean_accel_contact,
    occupant_load_criterion,
    peak_deceleration,
    pulse_metrics,
    rebound_velocity,
    restitution,
    separation_time,
    zero_velocity_time,
)

__all__ = [
    "CFC_DESIGN_FACTOR",
    "CLIP_DURATION_S",
    "OLC_FREE_FLIGHT_M",
    "OLC_RESTRAINT_M",
    "OccupantLoad",
    "PostContact",
    "PulseMetrics",
    "cfc_coefficients",
    "cfc_filter",
    "cfc_filter_transpose",
    "cfc_frequency_response",
    "clip_3ms",
    "delta_v",
    "dynamic_crush",
    "integrate_displacement",
    "integrate_velocity",
    "mean_accel",
    "mean_accel_contact",
    "occupant_load_criterion",
    "parse_cfc",
    "peak_deceleration",
    "post_contact",
    "pulse_metrics",
    "rebound_velocity",
    "restitution",
    "separation_time",
    "time_axis",
    "zero_velocity_time",
]
