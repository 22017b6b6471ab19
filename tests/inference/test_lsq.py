"""The paper's regression: multi-start least squares."""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.inference.designs import get_design
from bayescrash.inference.likelihood import CrashLikelihood, LikelihoodConfig
from bayescrash.inference.lsq import fit_least_squares
from bayescrash.inference.observations import observations_from_recording
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.paper import PAPER_REGRESSION
from bayescrash.model.vehicle import Vehicle


@pytest.mark.parametrize("truth", [[1.9e6, 1.48e6, 9.0e4, 5.0e3], [3.5e6, 8.0e5, 2.0e5, 2.0e4]])
def test_lsq_recovers_noiseless_parameters(truth):
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86))
    rec = synthetic_recording(model, np.array(truth), np.random.default_rng(0), noise_fraction=0.0)
    obs = observations_from_recording(rec, ["m1", "m2"])
    lik = CrashLikelihood(model, obs, LikelihoodConfig(noise="ar1"))
    space = get_design("default").resolve(lik.parameter_specs())
    res = fit_least_squares(lik, space, np.random.default_rng(1), n_starts=3)
    np.testing.assert_allclose(res.theta, truth, rtol=1e-4)
    assert len(res.starts) == 4 and res.starts[0].origin == "paper"
    assert res.cost < 1e-8
    rows = res.comparison()
    assert [r["parameter"] for r in rows] == ["k1", "k2", "c1", "c2"]
    assert rows[0]["paper"] == PAPER_REGRESSION["k1"]
    assert "least squares" in res.table() and "paper" in res.table()
    assert set(res.values()) >= {"k1", "sigma_m1", "rho_m2"}


def test_lsq_is_deterministic_for_a_seed():
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86))
    rec = synthetic_recording(model, np.array([2e6, 1.5e6, 1e5, 1e4]), np.random.default_rng(4))
    lik = CrashLikelihood(model, observations_from_recording(rec, ["m2"]))
    space = get_design("weak_damping").resolve(lik.parameter_specs())
    a = fit_least_squares(lik, space, np.random.default_rng(9), n_starts=2)
    b = fit_least_squares(lik, space, np.random.default_rng(9), n_starts=2)
    np.testing.assert_array_equal(a.theta, b.theta)
