"""The mode search with the front-deceleration bound: every start is searched without
it, then polished with it.

docs/reliability.md#mode-search-and-floating-point-round-off
"""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.diagnosis import fitting
from bayescrash.inference.assembly import likelihood_and_space
from bayescrash.inference.likelihood import FRONT_DECEL_GROUP, LikelihoodConfig
from bayescrash.inference.observations import observations_from_recording
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle

TRUTH = np.array([1.9e6, 1.48e6, 9.0e4, 5.0e3])


@pytest.fixture(scope="module")
def observations():
    model = CrashModel(Vehicle(m1_kg=430.0, m2_kg=1290.0, v0_mps=15.6))
    rec = synthetic_recording(model, TRUTH, np.random.default_rng(0), masses=("m2",))
    return model.vehicle, observations_from_recording(rec)


def parent_mode(space):
    """A full parameter vector (the truth, noise parameters at their prior medians) and
    the parent's mode without the soft front's parameter."""
    theta = np.array(
        [np.median(p.sample(np.random.default_rng(0), 501)) for p in space.priors], dtype=float
    )
    theta[:4] = TRUTH
    known = {n: float(v) for n, v in zip(space.names, theta, strict=True) if n != "soft_depth_m"}
    return theta, known


def test_with_config_without_the_bound_is_the_same_likelihood_less_the_bound(observations):
    vehicle, obs = observations
    lik, space = likelihood_and_space(vehicle, obs, ["soft_front"], LikelihoodConfig(noise="ar1"))
    free = lik.with_config(front_decel_bound=False)
    assert free is not lik and free.front_bound() is None
    assert free.parameter_names == lik.parameter_names
    assert free.with_config(front_decel_bound=False) is free
    assert lik.with_config() is lik
    theta = np.tile(parent_mode(space)[0], (2, 1))
    theta[:, space.index("soft_depth_m")] = [0.0, 0.3]
    theta[1, 2] *= 13  # a front that stops hard against its damper after 300 mm
    terms = lik.pointwise(theta)
    np.testing.assert_allclose(
        lik.loglike(theta) - free.loglike(theta), terms[FRONT_DECEL_GROUP][:, 0], atol=1e-9
    )
    assert terms[FRONT_DECEL_GROUP][1, 0] < -1.0  # the difference can be large


@pytest.mark.parametrize("bound", [True, False])
def test_each_start_is_also_searched_without_the_bound_then_polished(
    observations, monkeypatch, bound
):
    vehicle, obs = observations
    config = LikelihoodConfig(noise="ar1", front_decel_bound=bound)
    lik, space = likelihood_and_space(vehicle, obs, ["soft_front"], config)
    calls = []

    def fake_find_mode(log_post, u0, *args, **kwargs):
        calls.append((log_post.likelihood.front_bound() is not None, u0.copy()))
        return u0 + (0.0 if log_post.likelihood.front_bound() is not None else 0.01)

    monkeypatch.setattr(fitting, "find_mode", fake_find_mode)
    _, known = parent_mode(space)
    fitting.fit_from_parent(lik, space, ["soft_front"], [known])
    bounded = [c for c in calls if c[0]]
    free = [c for c in calls if not c[0]]
    if not bound:
        assert not bounded and len(free) >= 2  # one search per start, nothing to polish
        return
    # per start: the free search, then the polish from its end
    assert len(free) >= 2 and len(bounded) == len(free)
    for f, b in zip(free, bounded, strict=True):
        np.testing.assert_allclose(b[1], f[1] + 0.01)
