"""Several posterior modes: which end points are distinct, their summed mass, their mixture.

The reference densities are Gaussian mixtures written here, whose normaliser and
component masses are known in closed form (the Laplace approximation is exact for a
Gaussian, and a component 12 sds from the other sees its density at its peak only).
"""

from types import SimpleNamespace

import numpy as np
import pytest
from scipy.special import logsumexp

from bayescrash.diagnosis import fitting
from bayescrash.diagnosis.fitting import CandidateFit, find_mode, sample_and_score
from bayescrash.diagnosis.modes import (
    LaplaceEvidence,
    PosteriorMode,
    distinct_modes,
    laplace_evidence,
    log_evidence_of,
    mixture_draws,
    mode_weights,
    same_basin,
)

MEANS = np.array([[0.0, 0.0], [4.0, -2.0]])
SDS = np.array([[0.3, 0.1], [0.15, 0.2]])
LOG_MASS = np.log(np.array([0.3, 0.7])) + 2.5  # an unnormalised density: total e^2.5


def _mixture(u):
    """Log density of two axis-aligned Gaussians of masses e^LOG_MASS, points (n, 2)."""
    u = np.atleast_2d(u)
    comps = [
        lm - 0.5 * np.sum(((u - m) / s) ** 2, axis=1) - np.sum(np.log(2 * np.pi * s**2)) / 2
        for m, s, lm in zip(MEANS, SDS, LOG_MASS, strict=True)
    ]
    return logsumexp(np.vstack(comps), axis=0)


def _weigh(u):
    return laplace_evidence(_mixture, u)


class _LogPost:
    """The mixture with the unbounded ``space`` that :func:`find_mode` asks for."""

    space = SimpleNamespace(unconstrained_bounds=lambda: (np.full(2, -np.inf), np.full(2, np.inf)))

    def __call__(self, u):
        return _mixture(u)


def _ends(starts):
    return [find_mode(_LogPost(), np.asarray(s, float)) for s in starts]


def test_two_modes_found_from_five_starts_carry_the_whole_mass():
    # three starts run into the first component, two into the second
    ends = _ends([[0.5, 0.3], [-0.4, -0.2], [0.1, 0.25], [3.6, -1.5], [4.4, -2.6]])
    modes = distinct_modes(_mixture, ends, _weigh)
    assert len(modes) == 2
    # the more massive first, each at its component's mean
    np.testing.assert_allclose(modes[0].u, MEANS[1], atol=1e-3)
    np.testing.assert_allclose(modes[1].u, MEANS[0], atol=1e-3)
    assert log_evidence_of(modes) == pytest.approx(2.5, abs=1e-3)
    np.testing.assert_allclose(mode_weights(modes), [0.7, 0.3], atol=1e-3)
    # one end point alone sees only its own component's mass
    assert modes[1].log_z == pytest.approx(LOG_MASS[0], abs=1e-3)


def test_points_of_one_basin_are_one_mode_and_a_valley_separates_two():
    a = PosteriorMode(MEANS[0], _weigh(MEANS[0]))
    near = MEANS[0] + np.array([0.3, 0.05])  # 1 sd and half an sd off: no valley between
    probe = PosteriorMode(near, LaplaceEvidence(np.nan, float(_mixture(near)[0]), np.nan, 0))
    assert same_basin(_mixture, a, probe)
    b = PosteriorMode(MEANS[1], _weigh(MEANS[1]))
    assert not same_basin(_mixture, a, b)
    # the higher of two points in one basin is kept: its mode, not the stray point
    modes = distinct_modes(_mixture, [near, MEANS[0]], _weigh)
    assert len(modes) == 1 and np.allclose(modes[0].u, MEANS[0])


def test_known_modes_pool_with_new_points_and_a_negligible_mode_is_dropped():
    known = (PosteriorMode(MEANS[0], _weigh(MEANS[0])),)
    modes = distinct_modes(_mixture, [MEANS[1]], _weigh, known)
    assert [m.log_z for m in modes] == pytest.approx(LOG_MASS[::-1], abs=1e-3)
    assert modes[1].evidence is known[0].evidence  # weighed once, not again

    def lopsided(u):  # the second component holds 1e-5 of the mass
        u = np.atleast_2d(u)
        comps = [-0.5 * np.sum((u - m) ** 2 / 0.01, axis=1) for m in MEANS]
        return logsumexp(np.vstack([comps[0], comps[1] + np.log(1e-5)]), axis=0)

    kept = distinct_modes(lopsided, list(MEANS), lambda u: laplace_evidence(lopsided, u))
    assert len(kept) == 1 and np.allclose(kept[0].u, MEANS[0])


def test_mixture_draws_follow_the_weights_and_use_no_draw_twice():
    rng = np.random.default_rng(0)
    a, b = rng.normal(size=(6000, 2)), 10 + rng.normal(size=(3000, 2))
    pooled = mixture_draws([a, b], [0.8, 0.2])
    from_b = pooled[:, 0] > 5
    # the heavier mode limits nothing: all 6,000 of its draws, 1,500 of the other's
    assert from_b.sum() == 1500 and (~from_b).sum() == 6000
    assert np.unique(pooled, axis=0).shape[0] == pooled.shape[0]
    # the lighter mode's run is the limit when its weight outruns its draws
    pooled = mixture_draws([a, b], [0.3, 0.7])
    assert (pooled[:, 0] > 5).sum() == 3000 and (pooled[:, 0] <= 5).sum() == 1286


class _Lik:
    n_model = 2

    def loo_matrix(self, theta):
        return np.zeros((theta.shape[0], 3))


def test_the_posterior_run_samples_every_mode_and_pools_by_weight(monkeypatch):
    """A fit with two modes 0.8 : 0.2 and one of 0.01: two runs, draws 4 : 1."""
    started = []

    def fake_run(log_post, u0, rng, settings):
        started.append(np.array(u0))
        kept = u0 + 0.01 * rng.standard_normal((16, 250, 2))
        return SimpleNamespace(kept=lambda: (kept, None))

    monkeypatch.setattr(fitting, "run_ensemble", fake_run)
    monkeypatch.setattr(fitting, "LogPosterior", lambda lik, space: None)
    space = SimpleNamespace(names=("a", "b"), from_unconstrained=lambda u: (u, 0.0))
    log_z = np.log([0.8, 0.2, 0.01])
    modes = tuple(
        PosteriorMode(np.array([float(i), 0.0]), LaplaceEvidence(lz, 0.0, 0.0, 0))
        for i, lz in enumerate(log_z)
    )
    fit = CandidateFit((), _Lik(), space, modes[0].u, 0.0, 0.0, evidence=modes[0].evidence,
                       modes=modes)  # fmt: skip
    assert fit.log_evidence == pytest.approx(np.log(1.01))
    sample_and_score(fit, np.random.default_rng(1))
    assert len(started) == 2  # the 1% mode is under SAMPLED_MIN_WEIGHT
    near = np.rint(fit.theta_draws[:, 0])
    assert (near == 0).sum() == 4000 and (near == 1).sum() == 1000 and (near == 2).sum() == 0
    assert fit.mode_draw_weights == pytest.approx((0.8 / 1.0, 0.2 / 1.0))
    assert fit.loo.n_samples <= fitting.LOO_MAX_DRAWS
