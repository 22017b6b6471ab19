"""A candidate of the linear model also starts from its own least-squares fit.

On a plastically unloading car the linear model's mode is a weak spring behind a strong
damper (the damper absorbs the energy the stiff unloading keeps); plastic unloading's
mode is a stiff spring that unloads stiffly, in another basin of k1 and c1. Started
only from the parent's mode, the candidate stays in the damper's basin and looks
useless. docs/diagnosis.md#fitting-a-candidate
"""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.diagnosis import fitting
from bayescrash.diagnosis.ranking import log_bayes_factor
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.observations import observations_from_recording
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle

#: k1, k2 (N/m), c1, c2 (N s/m), unloading ratio: a stiff front whose damping sits in the
#: link (the basin truthsim's plastically unloading cars fall in).
TRUTH = np.array([9.5e5, 1.0e6, 1.5e3, 5.0e4, 10.0])


@pytest.fixture(scope="module")
def fitter():
    vehicle = Vehicle(m1_kg=550.0, m2_kg=1300.0, v0_mps=14.4)
    model = CrashModel(vehicle, extensions=["plastic_unloading"])
    rec = synthetic_recording(
        model, TRUTH, np.random.default_rng(0), masses=("m2",), noise_fraction=0.02
    )
    obs = observations_from_recording(rec)
    return fitting.ModeFitter(
        vehicle, obs, LikelihoodConfig(noise="ar1"), None, np.random.default_rng(0)
    )


@pytest.fixture(scope="module")
def linear(fitter):
    return fitter([])


def test_the_linear_models_mode_is_the_dampers_basin(linear):
    k1, c1 = linear.theta_map[0], linear.theta_map[2]
    assert k1 < 0.4 * TRUTH[0] and c1 > 10 * TRUTH[2]


def test_warm_started_alone_the_candidate_stays_in_the_parents_basin(fitter, linear):
    lik, space = fitter.problem(["plastic_unloading"])
    warm = fitting.fit_from_parent(
        lik, space, ["plastic_unloading"], fitting.parent_starts(linear), quantile_starts=True
    )
    assert log_bayes_factor(warm, linear) < 2.0
    assert warm.theta_map[0] < 0.4 * TRUTH[0]


def test_with_its_own_least_squares_start_it_finds_the_generators_mode(fitter, linear):
    fit = fitter(["plastic_unloading"], linear)
    assert log_bayes_factor(fit, linear) > 20.0
    k1, k2, c1, c2, ratio = fit.theta_map[:5]
    np.testing.assert_allclose([k1, k2, c2], TRUTH[[0, 1, 3]], rtol=0.1)
    assert c1 < 5 * TRUTH[2]
    assert ratio == pytest.approx(TRUTH[4], rel=0.15)


def test_the_start_is_named_and_the_same_in_any_order(fitter):
    lik, space = fitter.problem(["plastic_unloading"])
    a = fitting.least_squares_start(lik, space, ["plastic_unloading"])
    other, other_space = fitter.problem(["time_offset"])
    fitting.least_squares_start(other, other_space, ["time_offset"])
    b = fitting.least_squares_start(lik, space, ["plastic_unloading"])
    assert list(a) == list(space.names)
    assert a == b


def test_only_candidates_of_the_linear_model_get_it(fitter, linear, monkeypatch):
    calls = []
    real = fitting.least_squares_start

    def counting(lik, space, extensions, n_starts=3):
        calls.append(tuple(extensions))
        return real(lik, space, extensions, n_starts)

    monkeypatch.setattr(fitting, "least_squares_start", counting)
    single = fitter(["plastic_unloading"], linear)
    assert calls == [("plastic_unloading",)]
    fitter(["plastic_unloading", "time_offset"], single)
    assert calls == [("plastic_unloading",)]


def test_a_fit_on_a_bound_starts_inside_it(fitter, monkeypatch):
    """A least-squares end on a bound (quadratic damping's 0, which a log-scaled
    parameter has no unconstrained image of; a time offset at the latest contact the
    recording allows) is nudged inside; the diagnosis of a clean linear recording
    once failed on the first."""
    lik, space = fitter.problem(["quadratic_damping", "time_offset"])
    space = space.with_upper_bound("t_offset_s", -0.001)  # a negative upper bound
    real = fitting.fit_least_squares

    def on_bounds(lik, space, rng, n_starts):
        out = real(lik, space, rng, n_starts)
        out.theta[list(space.names).index("quad_damping")] = 0.0
        out.theta[list(space.names).index("t_offset_s")] = -0.001
        return out

    monkeypatch.setattr(fitting, "fit_least_squares", on_bounds)
    start = fitting.least_squares_start(lik, space, ["quadratic_damping", "time_offset"])
    u = space.to_unconstrained(np.array([[start[n] for n in space.names]]))
    assert np.all(np.isfinite(u))
    q, t = space.index("quad_damping"), space.index("t_offset_s")
    assert space.lower[q] < start["quad_damping"] < 1e-6 * space.upper[q]
    assert space.lower[t] < start["t_offset_s"] < -0.001
