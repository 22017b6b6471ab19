"""The Laplace evidence of the diagnosis, against densities whose normaliser is known."""

import numpy as np
import pytest
from scipy.special import gammaln

from bayescrash.diagnosis.fitting import find_mode
from bayescrash.diagnosis.modes import LAPLACE_MIN_CURVATURE, laplace_evidence


def test_exact_for_a_correlated_gaussian():
    """A quadratic log density: the Laplace formula is exact (central differences too)."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(4, 4))
    prec = a @ a.T + 4 * np.eye(4)
    mu = rng.normal(size=4)
    log_c = -7.3

    def log_post(u):
        d = np.atleast_2d(u) - mu
        return log_c - 0.5 * np.einsum("ni,ij,nj->n", d, prec, d)

    ev = laplace_evidence(log_post, mu)
    _, logdet = np.linalg.slogdet(prec)
    expected = log_c + 2 * np.log(2 * np.pi) - 0.5 * logdet
    assert ev.log_z == pytest.approx(expected, abs=1e-6)
    assert ev.n_floored == 0
    assert ev.occam == pytest.approx(expected - log_c, abs=1e-6)


@pytest.mark.parametrize("shape", [3.0, 10.0, 40.0])
def test_matches_stirling_on_a_log_gamma_density(shape):
    """u = log x with x ~ Gamma(a): normalised (log Z = 0); Laplace gives Stirling's Gamma(a).

    The independent reference is the analytic error of Stirling's formula,
    log Z_laplace = log(sqrt(2 pi) a^(a - 1/2) e^-a / Gamma(a)), about -1/(12 a).
    """

    def log_post(u):
        u = np.atleast_2d(u)[:, 0]
        return shape * u - np.exp(u) - gammaln(shape)

    u_map = find_mode(_Wrapped(log_post), np.array([0.3]))
    ev = laplace_evidence(log_post, u_map)
    stirling = 0.5 * np.log(2 * np.pi) + (shape - 0.5) * np.log(shape) - shape - gammaln(shape)
    assert u_map[0] == pytest.approx(np.log(shape), abs=1e-4)
    assert ev.log_z == pytest.approx(stirling, abs=2e-4)
    assert abs(ev.log_z) < 0.1  # and the approximation is close to the truth, 0


def test_a_flat_direction_is_floored_and_counted():
    """An unbounded flat direction has no maximum: its curvature is raised to the floor."""

    def log_post(u):
        u = np.atleast_2d(u)
        return -0.5 * u[:, 0] ** 2 + 0.0 * u[:, 1]

    ev = laplace_evidence(log_post, np.zeros(2))
    assert ev.n_floored == 1
    expected = np.log(2 * np.pi) - 0.5 * np.log(LAPLACE_MIN_CURVATURE)
    assert ev.log_z == pytest.approx(expected, abs=1e-6)


def test_a_non_finite_density_gives_minus_infinity():
    """A mode where the density is not finite cannot be weighed."""

    def log_post(u):
        return np.full(np.atleast_2d(u).shape[0], -np.inf)

    ev = laplace_evidence(log_post, np.zeros(3))
    assert ev.log_z == -np.inf


class _Wrapped:
    """A bare log density with the ``space`` that :func:`find_mode` asks for (no bounds)."""

    def __init__(self, f):
        self.f = f

        class _Space:
            @staticmethod
            def unconstrained_bounds():
                return np.array([-np.inf]), np.array([np.inf])

        self.space = _Space()

    def __call__(self, u):
        return self.f(u)
