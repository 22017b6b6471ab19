"""When a channel leaves its pre-contact noise (``departure_time``).

Synthetic records are white or ``scipy.signal.lfilter`` AR(1) noise plus a ramp of
known start; the recorded cars are truthsim's (an independent generator whose truth
files give the time of first contact on the recording's clock).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from scipy.signal import lfilter

from bayescrash.recordings import load_recording
from bayescrash.signal.noise import DEPARTURE_WINDOW_S, departure_time

DT = 1e-4
T0 = -0.05
TIMES = T0 + DT * np.arange(2000)
TRUTH_SET = Path(__file__).resolve().parents[2] / "data" / "truth" / "concealed"


def ramp(start_s: float, slope: float = 2.0e4) -> np.ndarray:
    """A deceleration rising at ``slope`` (m/s^2 per s) from ``start_s``."""
    return np.where(start_s <= TIMES, slope * (TIMES - start_s), 0.0)


@pytest.mark.parametrize("start_s", [0.0, 0.003, -0.004])
def test_a_ramp_is_found_after_it_starts_and_within_a_window(start_s):
    rng = np.random.default_rng(1)
    t = departure_time(rng.standard_normal(TIMES.size) + ramp(start_s), T0, DT)
    assert t is not None and start_s <= t <= start_s + DEPARTURE_WINDOW_S


def test_noise_alone_never_departs_white_or_correlated():
    for seed in range(20):
        rng = np.random.default_rng(seed)
        white = rng.standard_normal(TIMES.size)
        ar1 = lfilter([1.0], [1.0, -0.9], rng.standard_normal(TIMES.size + 500))[500:]
        assert departure_time(white, T0, DT) is None
        assert departure_time(ar1, T0, DT) is None


def test_a_single_spike_is_not_a_departure():
    x = np.random.default_rng(2).standard_normal(TIMES.size)
    x[np.searchsorted(TIMES, 0.005)] += 200.0  # one sample, 200 sd
    assert departure_time(x, T0, DT) is None


def test_too_little_before_contact_says_nothing():
    x = np.random.default_rng(3).standard_normal(TIMES.size) + ramp(0.003)
    late_start = TIMES >= -0.015  # 5 ms of reference: too few samples
    assert departure_time(x[late_start], float(TIMES[late_start][0]), DT) is None


def test_recorded_cars_depart_after_first_contact():
    """truthsim's 44 concealed cars, offsets of -2.7 to +5.8 ms among them: never before."""
    paths = sorted(TRUTH_SET.glob("tc_*.csv"))
    assert len(paths) == 44
    lags = []
    for path in paths:
        contact = json.loads(path.with_suffix(".truth.json").read_text())["t_offset_s"]
        for ch in load_recording(path).channels.values():
            t = departure_time(np.asarray(ch.values), ch.t0_s, ch.dt_s)
            assert t is not None, f"{path.name} {ch.id}"
            lags.append(t - contact)
    assert min(lags) > 0.0 and max(lags) < 0.006
