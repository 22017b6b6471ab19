"""First contact is bounded by when the recording leaves its pre-contact noise.

The recordings are bayescrash's own simulations (``synthetic_recording``) with a known
first contact; the bound's own detector is tested on truthsim's cars in
tests/signal/test_noise_departure.py (every channel departs 0.9-4.7 ms after contact).
"""

import numpy as np
import pytest

from bayescrash.diagnosis.run import CONTACT_SLACK_S, ONSET_DELAY_S, recording_fitter
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.noise import departure_time

BASE = np.array([1.9e6, 1.5e6, 8.7e4, 4.0e3])


@pytest.mark.parametrize("contact_s", [0.0, 0.003])
def test_the_bound_lies_past_the_true_contact_and_the_fit_finds_it(contact_s):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["time_offset"])
    theta = np.append(BASE, contact_s)
    rec = synthetic_recording(model, theta, np.random.default_rng(2), masses=("m2",),
                              noise_fraction=0.03, n_samples=2000)  # fmt: skip
    _, fitter, _ = recording_fitter(
        rec, None, None, None, np.random.default_rng(0), contact_bound=True
    )
    _, unbounded, _ = recording_fitter(rec, None, None, None, np.random.default_rng(0))
    assert unbounded.latest_contact_s is None  # off by default
    ch = rec.channel(rec.default_channel_id())
    departed = departure_time(ch.values, ch.t0_s, ch.dt_s)
    # the compartment's pulse builds through the front spring: it departs after contact,
    # within the onset delay a front can make (ONSET_DELAY_S)
    assert contact_s < departed < contact_s + ONSET_DELAY_S
    assert fitter.latest_contact_s == pytest.approx(departed + CONTACT_SLACK_S)
    base = fitter((), None)
    fit = fitter(("time_offset",), base)
    j = fit.space.index("t_offset_s")
    assert fit.space.upper[j] == pytest.approx(fitter.latest_contact_s)
    assert fit.space.priors[j].upper == pytest.approx(fitter.latest_contact_s)
    # a compartment channel places contact to about a millisecond (it trades against
    # k1: here 0.9 ms early at k1 7% low, bounded or not)
    assert abs(fit.theta_map[j] - contact_s) < 1.5e-3
    assert fit.theta_map[j] < fitter.latest_contact_s
    # the model without the offset is not bounded: it has no contact-time parameter
    assert "t_offset_s" not in base.space.names


def test_no_bound_without_a_pre_contact_record():
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), [])
    rec = synthetic_recording(model, BASE, np.random.default_rng(2), masses=("m2",),
                              t0_s=-0.005, n_samples=1500)  # fmt: skip
    _, fitter, _ = recording_fitter(
        rec, None, None, None, np.random.default_rng(0), contact_bound=True
    )
    assert fitter.latest_contact_s is None
