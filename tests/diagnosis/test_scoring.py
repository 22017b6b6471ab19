"""sample_and_score: PSIS-LOO on a thinned subset, the posterior on every kept draw."""

from types import SimpleNamespace

import numpy as np
import pytest

from bayescrash.diagnosis import fitting
from bayescrash.diagnosis.fitting import LOO_MAX_DRAWS, CandidateFit, loo_stride
from bayescrash.diagnosis.modes import LaplaceEvidence


class _Lik:
    parameter_names = ("a", "b")

    def __init__(self):
        self.rows = []

    def loo_matrix(self, theta):
        self.rows.append(theta.shape[0])
        return -0.5 * np.log(2 * np.pi) - 0.5 * np.full((theta.shape[0], 5), 1.0)


def test_loo_scores_at_most_its_cap_and_the_posterior_keeps_every_draw(monkeypatch):
    n_chain, n_draw = 32, 200  # 6,400 kept draws
    kept = np.random.default_rng(0).standard_normal((n_chain, n_draw, 2))
    chain = SimpleNamespace(kept=lambda: (kept, None))
    monkeypatch.setattr(fitting, "run_ensemble", lambda *args, **kwargs: chain)
    monkeypatch.setattr(fitting, "LogPosterior", lambda lik, space: None)
    space = SimpleNamespace(names=("a", "b"), from_unconstrained=lambda u: (u, 0.0))
    lik = _Lik()
    fit = CandidateFit((), lik, space, np.zeros(2), 0.0, 0.0,
                       evidence=LaplaceEvidence(0.0, 0.0, 0.0, 0))  # fmt: skip
    fitting.sample_and_score(fit, np.random.default_rng(1))
    stride = loo_stride(n_chain, n_draw)
    assert stride == 4 and lik.rows == [n_chain * 50] and lik.rows[0] <= LOO_MAX_DRAWS
    assert fit.theta_draws.shape == (n_chain * n_draw, 2)
    np.testing.assert_array_equal(fit.theta_draws[:n_draw], kept[0])
    assert fit.loo.n_samples == n_chain * 50
    # every draw gives the same density, so LOO returns it: 5 units x -1.419
    assert fit.loo.elpd_loo == pytest.approx(5 * (-0.5 * np.log(2 * np.pi) - 0.5), rel=1e-12)


def test_short_runs_are_not_thinned():
    assert loo_stride(32, 40) == 1
    assert loo_stride(32, 63) == 2  # 2,016 draws: just over the cap
