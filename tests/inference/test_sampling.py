"""Sampling, diagnostics and InferenceData: recovery, determinism, convergence flags."""

from __future__ import annotations

import json

import numpy as np
import pytest

from bayescrash.errors import ConvergenceWarning
from bayescrash.inference.calibrate import calibrate
from bayescrash.inference.convergence import az, chain_stats
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.sampler import SamplerSettings, burn_and_thin, progress_enabled
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle

TRUTH = np.array([2.2e6, 1.3e6, 7.0e4, 8.0e3])
SHORT = SamplerSettings(min_steps=200, max_steps=200, chunk=100)
AR1 = LikelihoodConfig(noise="ar1")


@pytest.fixture(scope="module")
def recording():
    model = CrashModel(Vehicle(430.0, 1289.0, 15.86))
    return synthetic_recording(model, TRUTH, np.random.default_rng(23), noise_fraction=0.05)


@pytest.fixture(scope="module")
def result(recording):
    # the recording's noise is AR(1): calibrate with the generator's own noise model
    return calibrate(recording, ["m1", "m2"], seed=11, likelihood_config=AR1)


def test_recovers_known_parameters(result):
    assert result.converged, result.convergence.message()
    s = result.summary
    for name, truth in zip(("k1", "k2", "c1", "c2"), TRUTH, strict=False):
        p = s["parameters"][name]
        assert p["q05"] <= truth <= p["q95"], (name, truth, p)
        assert p["sd"] > 0
    assert s["rhat_max"] < 1.01 and s["ess_bulk_min"] > 400
    d = s["diagnostics"]
    assert d["n_steps"] >= 50 * max(d["tau"].values())
    assert 0.1 < d["acceptance_mean"] < 0.9
    assert set(s["noise_parameters"]) == {"sigma_m1", "rho_m1", "sigma_m2", "rho_m2"}


def test_netcdf_round_trip(result, tmp_path):
    paths = result.save(tmp_path)
    idata = az.from_netcdf(str(paths["posterior"]))
    for group in (
        "posterior",
        "log_likelihood",
        "sample_stats",
        "observed_data",
        "posterior_predictive",
    ):
        assert group in idata.groups(), group
    np.testing.assert_array_equal(idata.posterior["k1"].values, result.idata.posterior["k1"].values)
    ll = idata.log_likelihood["acc_m1"]
    assert ll.dims[-1] == "time_acc_m1" and ll.shape[:2] == idata.posterior["k1"].shape
    assert np.allclose(np.diff(ll["time_acc_m1"].values), 0.004)
    assert {"acc_m1", "acc_m1_model"} <= set(idata.posterior_predictive.data_vars)
    assert "lp" in idata.sample_stats
    summary = json.loads(paths["summary"].read_text())
    assert summary["converged"] is True
    assert set(summary["parameters"]["c2"]) == {"mean", "sd", "q05", "q95"}


def test_same_seed_gives_identical_draws_and_short_run_is_flagged(recording, tmp_path):
    runs = []
    for _ in range(2):
        with pytest.warns(ConvergenceWarning, match="NOT CONVERGED"):
            runs.append(
                calibrate(
                    recording, ["m2"], seed=5, sampler=SHORT, n_starts=1, likelihood_config=AR1
                )
            )
    a, b = (r.idata.posterior for r in runs)
    for name in ("k1", "c2", "sigma_m2", "rho_m2"):
        np.testing.assert_array_equal(a[name].values, b[name].values)
    with pytest.warns(ConvergenceWarning):
        other = calibrate(
            recording, ["m2"], seed=6, sampler=SHORT, n_starts=1, likelihood_config=AR1
        )
    assert not np.array_equal(other.idata.posterior["k1"].values, a["k1"].values)
    assert runs[0].summary["converged"] is False
    paths = runs[0].save(tmp_path)
    assert json.loads(paths["summary"].read_text())["converged"] is False
    assert runs[0].summary["diagnostics"]["reasons"]


def test_chain_stats_and_burn_thin():
    rng = np.random.default_rng(0)
    stats = chain_stats(rng.standard_normal((8, 500, 2)))
    assert np.all(stats["rhat"] < 1.02) and np.all(stats["ess_bulk"] > 2000)
    stuck = np.zeros((4, 100, 1))
    stuck[:2] += 1.0
    stuck += 0.01 * rng.standard_normal(stuck.shape)
    assert chain_stats(stuck)["rhat"][0] > 1.5
    assert burn_and_thin(np.array([10.0, 20.0]), 1000) == (40, 5)


def test_progress_bar_disabled_on_ci(monkeypatch):
    monkeypatch.setenv("CI", "true")
    assert progress_enabled() is False
    assert progress_enabled(True) is True


def test_extended_model_runs_through_the_same_pipeline(recording):
    with pytest.warns(ConvergenceWarning):
        res = calibrate(recording, ["m2"], extensions=["time_offset"], sampler=SHORT, n_starts=1)
    assert "t_offset_s" in res.summary["parameters"]
    assert res.idata.posterior["t_offset_s"].shape == res.idata.posterior["k1"].shape
