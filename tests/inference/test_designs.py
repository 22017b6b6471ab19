"""Prior designs and the parameter space (priors, bounds, transforms)."""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.designs import DESIGNS, design_from_mapping, get_design
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics import BASE_PARAMETERS
from bayescrash.model.physics.base import ParameterSpec
from bayescrash.model.priors import LogNormal, TruncatedNormal, Uniform
from bayescrash.model.vehicle import Vehicle

NOISE = (
    ParameterSpec("sigma_x", "m/s^2", 1e-3, 1e4, LogNormal(10.0, 1.0), "noise"),
    ParameterSpec("rho_x", "1", 0.0, 0.99, Uniform(0.0, 0.99), "corr"),
)


def test_paper_designs_declare_the_seed_priors():
    weak, strong = get_design("weak_damping"), get_design("strong_damping")
    assert weak.priors["c1"] == TruncatedNormal(87000.0, 10000.0, 0.0)
    assert weak.priors["c2"] == TruncatedNormal(4000.0, 1500.0, 0.0)
    assert strong.priors["c1"].mean == 327000.0 and strong.priors["c2"].mean == 16000.0
    for d in (weak, strong):
        assert d.priors["k1"] == TruncatedNormal(1895790.0, 200000.0, 0.0)
        assert d.priors["k2"] == TruncatedNormal(1479080.0, 15000.0, 0.0)
    assert get_design("weak_stiffness").priors["k1"].mean == 995790.0
    assert get_design("weak_stiffness").priors["k2"].mean == 779080.0
    assert get_design("strong_stiffness").priors["k1"].mean == 3695790.0
    assert get_design("strong_stiffness").priors["k2"].sd == 15000.0
    assert get_design("default").priors == {}


def test_unknown_design_lists_known_names():
    with pytest.raises(InvalidParameterError, match="weak_damping") as err:
        get_design("wobbly")
    assert "wobbly" in str(err.value)
    assert set(DESIGNS) == {
        "default",
        "weak_damping",
        "strong_damping",
        "weak_stiffness",
        "strong_stiffness",
    }


def test_resolve_truncates_to_bounds_and_falls_back_to_spec_priors():
    space = get_design("weak_damping").resolve(BASE_PARAMETERS + NOISE)
    c2 = space.priors[space.index("c2")]
    assert c2.lower == BASE_PARAMETERS[3].lower  # 10 N.s/m, tighter than 0
    # spec default priors, truncated to the spec's bounds
    assert space.priors[space.index("sigma_x")] == LogNormal(10.0, 1.0, 1e-3, 1e4)
    default = get_design("default").resolve(BASE_PARAMETERS)
    for prior, spec in zip(default.priors, BASE_PARAMETERS, strict=True):
        assert (prior.median, prior.sigma) == (spec.prior.median, spec.prior.sigma)
        assert (prior.lower, prior.upper) == (spec.lower, spec.upper)


def test_fast_log_prior_matches_scipy():
    space = get_design("strong_damping").resolve(BASE_PARAMETERS + NOISE)
    theta = space.sample_prior(np.random.default_rng(1), 50)
    expected = sum(p.logpdf(theta[:, j]) for j, p in enumerate(space.priors))
    np.testing.assert_allclose(space.log_prior(theta), expected, rtol=1e-10)
    theta[0, 0] = -1.0
    assert space.log_prior(theta)[0] == -np.inf


def test_transform_round_trip_and_jacobian():
    space = get_design("default").resolve(BASE_PARAMETERS + NOISE)
    theta = space.sample_prior(np.random.default_rng(2), 20)
    u = space.to_unconstrained(theta)
    back, log_jac = space.from_unconstrained(u)
    np.testing.assert_allclose(back, theta, rtol=1e-10)
    assert space.kinds == ("log",) * 4 + ("log", "logit")
    eps = 1e-6  # numerical |dx/du| of each coordinate
    num = np.zeros(len(u))
    for j in range(space.n_dim):
        du = np.zeros(space.n_dim)
        du[j] = eps
        num += np.log(np.abs(space.from_unconstrained(u + du)[0][:, j] - back[:, j]) / eps)
    np.testing.assert_allclose(log_jac, num, atol=1e-4)


def test_design_from_mapping_builds_priors_and_names_bad_keys():
    d = design_from_mapping(
        "mine",
        {
            "k1": {"dist": "normal", "mean": 2e6, "sd": 1e5},
            "c1": {"dist": "lognormal", "median": 1e5, "sigma": 0.5},
            "c2": {"dist": "uniform", "lower": 100.0, "upper": 1e5},
        },
    )
    assert d.priors["k1"].mean == 2e6 and isinstance(d.priors["c1"], LogNormal)
    space = d.resolve(CrashModel(Vehicle(400.0, 1300.0, 15.0)).parameters)
    assert space.priors[0].lower == BASE_PARAMETERS[0].lower
    with pytest.raises(InvalidParameterError, match=r"'k1'.*normal, lognormal, uniform"):
        design_from_mapping("bad", {"k1": {"dist": "gamma", "mean": 1}})
    with pytest.raises(InvalidParameterError, match=r"'k2'.*missing.*sd"):
        design_from_mapping("bad", {"k2": {"dist": "normal", "mean": 1}})
    with pytest.raises(InvalidParameterError, match=r"unknown keys.*'std'"):
        design_from_mapping("bad", {"k2": {"dist": "normal", "mean": 1, "sd": 1, "std": 2}})
    with pytest.raises(InvalidParameterError, match="must be a number"):
        design_from_mapping("bad", {"k2": {"dist": "normal", "mean": "big", "sd": 1}})


def test_extension_parameters_use_their_own_priors():
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86), ["plastic_unloading", "time_offset"])
    space = get_design("weak_damping").resolve(model.parameters)
    assert space.names[4:] == model.parameter_names[4:]
    for j in range(4, space.n_dim):
        assert space.priors[j] == model.parameters[j].prior
    theta = space.sample_prior(np.random.default_rng(3), 40)
    expected = sum(p.logpdf(theta[:, j]) for j, p in enumerate(space.priors))
    np.testing.assert_allclose(space.log_prior(theta), expected, rtol=1e-10)


def test_log_prior_of_mixed_prior_kinds_matches_each_priors_logpdf():
    """Normal, log-normal and uniform columns together, and points outside each."""
    d = design_from_mapping(
        "mixed",
        {
            "k1": {"dist": "normal", "mean": 2e6, "sd": 3e5},
            "k2": {"dist": "lognormal", "median": 1.5e6, "sigma": 0.7},
            "c2": {"dist": "uniform", "lower": 100.0, "upper": 1e5},
        },
    )
    space = d.resolve(BASE_PARAMETERS + NOISE)
    theta = space.sample_prior(np.random.default_rng(4), 60)
    expected = sum(p.logpdf(theta[:, j]) for j, p in enumerate(space.priors))
    np.testing.assert_allclose(space.log_prior(theta), expected, rtol=1e-10)
    theta[0, 1] = 0.0  # log-normal column at zero
    theta[1, 3] = 2e5  # above the uniform prior's range
    theta[2, 0] = -5.0  # below the normal column's bound
    got = space.log_prior(theta)
    assert np.all(got[:3] == -np.inf) and np.all(np.isfinite(got[3:]))


def test_an_upper_bound_truncates_the_prior_and_renormalises_it():
    specs = (ParameterSpec("t", "s", -0.02, 0.02, TruncatedNormal(0.0, 0.004, -0.02, 0.02), "t"),)
    space = get_design("default").resolve(specs)
    cut = space.with_upper_bound("t", 0.001)
    assert cut.upper[0] == 0.001 and cut.priors[0].upper == 0.001
    x = np.linspace(-0.02, 0.001, 20001)
    mass = np.trapezoid(np.exp(cut.log_prior(x[:, None])), x)
    assert mass == pytest.approx(1.0, abs=1e-4)
    # the density rises by the mass cut off: P(t <= 1 ms) under N(0, 4 ms) is 0.5987
    assert cut.log_prior(np.array([[0.0]]))[0] - space.log_prior(np.array([[0.0]]))[0] == (
        pytest.approx(-np.log(0.598706), abs=1e-4)
    )
    assert not np.isfinite(cut.log_prior(np.array([[0.002]]))[0])
    assert space.with_upper_bound("t", 0.05) is space
    with pytest.raises(InvalidParameterError, match="not above its lower bound"):
        space.with_upper_bound("t", -0.03)
