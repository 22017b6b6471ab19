"""The AR(1) multi-channel likelihood."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.stats

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.designs import get_design
from bayescrash.inference.likelihood import (
    CrashLikelihood,
    LikelihoodConfig,
    LogPosterior,
)
from bayescrash.inference.noise.ar1 import ar1_covariance, ar1_pointwise
from bayescrash.inference.observations import (
    observations_from_recording,
    parse_channel_spec,
)
from bayescrash.inference.residuals import decimation_step, filter_operator
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.solvers.response import Response
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal import cfc_filter

TRUTH = np.array([1.9e6, 1.48e6, 9.0e4, 5.0e3])


@pytest.fixture(scope="module")
def model():
    return CrashModel(Vehicle(430.0, 1289.0, 15.86))


@pytest.fixture(scope="module")
def likelihood(model):
    rec = synthetic_recording(model, TRUTH, np.random.default_rng(0))
    obs = observations_from_recording(rec, ["m1", "m2"])
    return CrashLikelihood(model, obs, LikelihoodConfig(noise="ar1"))


def test_ar1_equals_multivariate_normal():
    rng = np.random.default_rng(1)
    r = rng.standard_normal((3, 12))
    sigma, rho = np.array([0.5, 2.0, 1.0]), np.array([0.0, 0.6, 0.95])
    terms = ar1_pointwise(r, sigma, rho)
    for i in range(3):
        cov = ar1_covariance(12, sigma[i], rho[i])
        expected = scipy.stats.multivariate_normal(np.zeros(12), cov).logpdf(r[i])
        assert terms[i].sum() == pytest.approx(expected, rel=1e-10)


def test_decimation_step():
    assert decimation_step(1e-4, 60) == 40
    assert decimation_step(1e-4, 180) == 10
    assert decimation_step(1e-4, 1000) == 5
    assert decimation_step(1e-4, None) == 40
    assert decimation_step(1e-4, 60, 0.0005) == 5


def test_filter_operator_equals_filter_then_decimate():
    x = np.random.default_rng(2).standard_normal((2, 600))
    cols = np.arange(50, 550, 20)
    op = filter_operator(600, 1e-4, ["none", 60], cols)
    np.testing.assert_allclose(x @ op, cfc_filter(x, 1e-4, 60)[:, cols], atol=1e-12)
    op2 = filter_operator(600, 1e-4, [180, 60], cols)
    expected = cfc_filter(cfc_filter(x, 1e-4, 180), 1e-4, 60)[:, cols]
    np.testing.assert_allclose(x @ op2, expected, atol=1e-12)


def test_integrated_operator_equals_filter_then_trapezoid():
    """The velocity operator against scipy's cumulative trapezoid of the filtered signal."""
    from scipy.integrate import cumulative_trapezoid

    from bayescrash.inference.likelihood import _integrated_operator

    x = np.random.default_rng(3).standard_normal((2, 900))
    start, pick = 120, np.array([0, 1, 40, 333, 779])
    op = _integrated_operator(900, 1e-4, [180, 60], start, pick)
    filtered = cfc_filter(cfc_filter(x, 1e-4, 180), 1e-4, 60)
    expected = cumulative_trapezoid(filtered[:, start:], dx=1e-4, axis=1, initial=0.0)[:, pick]
    np.testing.assert_allclose(x @ op, expected, rtol=0, atol=1e-14)
    assert np.all(op[:, 0] == 0.0)  # no time, no velocity change


def test_parameters_and_grid(likelihood):
    assert likelihood.parameter_names == (
        "k1",
        "k2",
        "c1",
        "c2",
        "sigma_m1",
        "rho_m1",
        "sigma_m2",
        "rho_m2",
    )
    ch = likelihood.channels[0]
    assert np.allclose(np.diff(ch.times), 0.004) and ch.times[0] == pytest.approx(0.0)
    assert 0.146 < ch.times[-1] <= 0.15
    assert likelihood.term_names == ("acc_m1", "acc_m2")


def test_pointwise_sums_to_joint_and_vectorised_equals_looped(likelihood):
    rng = np.random.default_rng(3)
    theta = np.tile(np.r_[TRUTH, 10.0, 0.7, 8.0, 0.6], (5, 1))
    theta[:, :4] *= np.exp(0.05 * rng.standard_normal((5, 4)))
    pw = likelihood.pointwise(theta)
    joint = likelihood.loglike(theta)
    np.testing.assert_allclose(sum(v.sum(axis=1) for v in pw.values()), joint, rtol=1e-12)
    looped = np.array([likelihood.loglike(t[None, :])[0] for t in theta])
    np.testing.assert_allclose(joint, looped, rtol=1e-12)
    assert pw["acc_m1"].shape == (5, likelihood.channels[0].times.size)


def test_truth_beats_a_wrong_model(likelihood):
    good = np.r_[TRUTH, 10.0, 0.7, 8.0, 0.6]
    bad = good.copy()
    bad[0] *= 1.5
    assert likelihood.loglike(good[None])[0] > likelihood.loglike(bad[None])[0] + 50


def test_log_posterior_is_minus_inf_outside_bounds(likelihood):
    space = get_design("default").resolve(likelihood.parameter_specs())
    post = LogPosterior(likelihood, space)
    theta = np.array([np.r_[TRUTH, 10.0, 0.7, 8.0, 0.6], np.r_[TRUTH, 10.0, 0.7, 8.0, 0.6]])
    u = space.to_unconstrained(theta)
    u[1, 0] = np.log(1e12)  # k1 above its physical bound
    lp = post(u)
    assert np.isfinite(lp[0]) and lp[1] == -np.inf


def test_iid_noise_has_no_rho(model):
    rec = synthetic_recording(model, TRUTH, np.random.default_rng(0), masses=("m2",))
    obs = observations_from_recording(rec)
    lik = CrashLikelihood(model, obs, LikelihoodConfig(noise="iid"))
    assert lik.parameter_names[-1] == "sigma_m2"


class _CrushModel(CrashModel):
    """Linear model that also reports a permanent crush (= crush at the last sample)."""

    @property
    def is_linear(self):
        return False

    def simulate(self, theta, grid, outputs=("x1",)):
        resp = super().simulate(theta, grid, tuple(dict.fromkeys((*outputs, "x1"))))
        return Response(resp.grid, resp.histories, {"permanent_crush_m": resp["x1"][:, -1]})


def test_static_crush_term(model):
    crush_model = _CrushModel(model.vehicle)
    rec = synthetic_recording(crush_model, TRUTH, np.random.default_rng(0), masses=("m2",))
    obs = observations_from_recording(rec)
    ar1 = LikelihoodConfig(noise="ar1")
    lik = CrashLikelihood(crush_model, obs, ar1, static_crush_mm=np.array([400.0, 500.0]))
    assert lik.crush_observed_m == pytest.approx(0.45)
    # sd: 10 mm measurement and the profile's spread (sd of 400 and 500 mm) in quadrature
    sd = np.hypot(0.010, np.std([0.4, 0.5], ddof=1))
    assert lik.crush_sd_m == pytest.approx(sd)
    theta = np.r_[TRUTH, 8.0, 0.6][None, :]
    pw = lik.pointwise(theta)
    assert pw["static_crush"].shape == (1, 1)
    sim = crush_model.simulate(TRUTH[None], lik.sim_grid)["permanent_crush_m"][0]
    expected = scipy.stats.norm(0.45, sd).logpdf(sim)
    assert pw["static_crush"][0, 0] == pytest.approx(expected)
    off_config = LikelihoodConfig(noise="ar1", static_crush=False)
    off = CrashLikelihood(crush_model, obs, off_config, [400.0])
    assert off.crush_observed_m is None and "static_crush" not in off.pointwise(theta)
    # an elastic model predicts no permanent crush and is scored on it all the same;
    # one crush value gets the smallest allowance, 5% of the crush
    elastic = CrashLikelihood(model, obs, ar1, static_crush_mm=[400.0])
    term = elastic.pointwise(np.r_[TRUTH, 8.0, 0.6][None, :])["static_crush"][0, 0]
    assert term == pytest.approx(scipy.stats.norm(0.4, np.hypot(0.010, 0.020)).logpdf(0.0))


def test_channel_choices():
    assert parse_channel_spec("95:m1") == ("95", "m1")
    assert parse_channel_spec(93) == ("93", None)
    with pytest.raises(InvalidParameterError, match="m1, m2"):
        parse_channel_spec("95:m3")
    with pytest.raises(InvalidParameterError, match="no channel id"):
        parse_channel_spec(":m1")


def test_front_decel_bound_term_is_a_half_normal_beyond_the_bound():
    from bayescrash.inference import likelihood

    BOUND, SCALE = likelihood.FRONT_DECEL_BOUND_MPS2, likelihood.FRONT_DECEL_SCALE_MPS2
    front_decel_term = likelihood.front_decel_term
    np.testing.assert_allclose([BOUND, SCALE], [150 * 9.80665, 25 * 9.80665])
    peaks = np.array([0.0, 50 * 9.80665, BOUND, BOUND + SCALE, BOUND + 2 * SCALE])
    np.testing.assert_allclose(front_decel_term(peaks)[:, 0], [0, 0, 0, -0.5, -2.0], atol=1e-12)


def test_front_decel_bound_reads_the_unrecorded_front_mass(model):
    """Compartment channel only: the front mass's CFC60 peak is still read and bounded,
    from 10 ms after contact on (the Kelvin front's c1 v0 step at contact is left out).

    Reference: the model's a1 filtered by scipy's ``filtfilt`` with the J211 coefficients
    and the signal module's padding, and read every 1 ms from 10 ms after contact to the
    end of the window.
    """
    from scipy.signal import filtfilt

    from bayescrash.inference.likelihood import FRONT_DECEL_GROUP, front_decel_term
    from bayescrash.signal import cfc_coefficients

    g0 = 9.80665
    rec = synthetic_recording(model, TRUTH, np.random.default_rng(0), masses=("m2",))
    obs = observations_from_recording(rec)
    soft = CrashModel(model.vehicle, ["soft_front"])
    lik = CrashLikelihood(soft, obs, LikelihoodConfig(noise="ar1"))
    assert "a1" in lik.outputs and lik.front_bound()["group"] == FRONT_DECEL_GROUP
    assert FRONT_DECEL_GROUP not in lik.evidence_kinds()  # prior knowledge, not data
    # the paper's front with a damper 3.6 times the seed's strong one (its c1 v0 step
    # at contact), and a soft front that meets a stiff damper after 300 mm (at 19 ms)
    stiff = TRUTH * [1, 1, 13, 1]
    theta = np.array([np.r_[stiff, 0.0, 8.0, 0.6], np.r_[stiff, 0.3, 8.0, 0.6]])
    terms, _, scalars = lik.evaluate(theta)
    g = lik.sim_grid
    raw = soft.simulate(theta[:, :5], g, ("a1",))["a1"]
    pad = int(np.ceil(10 / (np.sqrt(0.5) * 2 * np.pi * 2.0775 * 60) / g.dt_s))  # 10 tau
    a1 = filtfilt(*cfc_coefficients(g.dt_s, 60), raw, axis=-1, padtype="odd", padlen=pad)
    on_ms = np.isclose(np.mod(np.rint(g.times / g.dt_s), round(0.001 / g.dt_s)), 0)
    keep = on_ms & (g.times >= 0.010 - 1e-9) & (g.times <= obs[0].window[1] + 1e-9)
    expected = np.max(-a1[:, keep], axis=1)
    np.testing.assert_allclose(scalars["front_decel_peak_mps2"], expected, rtol=1e-6)
    assert np.max(-a1[0]) > 300 * g0  # the step at contact, not counted
    assert expected[0] < 150 * g0 < expected[1]
    np.testing.assert_allclose(terms[FRONT_DECEL_GROUP], front_decel_term(expected))
    assert terms[FRONT_DECEL_GROUP][0, 0] == 0.0 and terms[FRONT_DECEL_GROUP][1, 0] < -1.0
    # switched off: no term, and the front mass is not simulated for it
    off = CrashLikelihood(soft, obs, LikelihoodConfig(noise="ar1", front_decel_bound=False))
    assert "a1" not in off.outputs and FRONT_DECEL_GROUP not in off.pointwise(theta)
    assert off.front_bound() is None
    np.testing.assert_allclose(
        lik.loglike(theta) - off.loglike(theta), terms[FRONT_DECEL_GROUP][:, 0], atol=1e-9
    )
