"""Model-form allowance: the conformal correction's guarantee, and how it widens."""

from types import SimpleNamespace

import numpy as np
import pytest

from bayescrash.propagation import model_form
from bayescrash.propagation.model_form import (
    allowance,
    allowance_key,
    channel_configuration,
    conformal_correction,
)


def test_correction_is_the_kth_smallest_score():
    lo, hi = np.zeros(10), np.ones(10)
    y = np.array([0.5] * 8 + [1.25, 2.0])  # scores -0.5 (x8), 0.25, 1.0
    # k = ceil(11 * 0.9) = 10: the largest score
    assert conformal_correction(lo, hi, y, 0.9) == pytest.approx(1.0)
    # k = ceil(11 * 0.8) = 9: the second largest
    assert conformal_correction(lo, hi, y, 0.8) == pytest.approx(0.25)
    # too few cases for the coverage asked: no finite correction
    assert conformal_correction(lo[:5], hi[:5], y[:5], 0.9) == np.inf


def test_corrected_intervals_cover_as_promised():
    """A biased, overconfident predictor: 90% after the correction, averaged over splits."""
    rng = np.random.default_rng(11)
    n_cal, n_new, covered, raw = 200, 2000, [], []
    for _ in range(100):
        x = rng.uniform(0, 1, n_cal + n_new)
        y = 2.0 * x + 0.3 + 0.4 * rng.standard_normal(x.size)  # the truth
        centre = 2.0 * x  # a model 0.3 low, claiming an sd of 0.05
        lo, hi = centre - 1.645 * 0.05, centre + 1.645 * 0.05
        q = conformal_correction(lo[:n_cal], hi[:n_cal], y[:n_cal])
        new = slice(n_cal, None)
        covered.append(np.mean((lo[new] - q <= y[new]) & (y[new] <= hi[new] + q)))
        raw.append(np.mean((lo[new] <= y[new]) & (y[new] <= hi[new])))
    # exact expectation ceil(201 * 0.9) / 201 = 0.9005 (conditional sd 0.02 per split)
    assert 0.893 < np.mean(covered) < 0.915
    assert np.mean(raw) < 0.2  # what the correction repairs


@pytest.fixture
def table(monkeypatch):
    fitted = {
        "fitted_on": "test rows",
        "corrections": {
            "barrier_force_peak_N": {"compartment": {"correction": 0.1, "n": 20}},
            "barrier_force_peak_time_s": {
                "compartment": {"correction": 0.015, "n": 20},
                "engine": {"correction": -0.002, "n": 20},
            },
            "at_sensor.crush_at_rebound_end_m": {"compartment": {"correction": 0.03, "n": 20}},
            "permanent_crush_m": {
                "compartment/bottoming_out": {"correction": 0.12, "n": 15},
                "compartment/no_bottoming_out": {"correction": 0.02, "n": 33},
            },
        },
    }
    monkeypatch.setattr(model_form, "_table", lambda: fitted)


def test_allowance_widens_on_its_scale(table):
    force = allowance("barrier_force_peak_N", "compartment", 400e3, 500e3)
    assert force["q05"] == pytest.approx(400e3 * np.exp(-0.1))
    assert force["q95"] == pytest.approx(500e3 * np.exp(0.1))
    assert (force["scale"], force["n"], force["fitted_on"]) == ("log", 20, "test rows")
    t = allowance("barrier_force_peak_time_s", "compartment", 0.010, 0.030)
    assert (t["q05"], t["q95"], t["scale"]) == (0.0, pytest.approx(0.045), "linear")
    # a negative correction (intervals already too wide) does not narrow them
    e = allowance("barrier_force_peak_time_s", "engine", 0.040, 0.050)
    assert (e["q05"], e["q95"], e["correction"]) == (0.040, 0.050, 0.0)
    assert allowance("barrier_force_peak_N", "compartment+engine", 1.0, 2.0) is None
    # a crush widens in metres and not below zero; an interval that is not finite has none
    c = allowance("at_sensor.crush_at_rebound_end_m", "compartment", 0.02, 0.40)
    assert (c["q05"], c["q95"], c["scale"]) == (0.0, pytest.approx(0.43), "linear")
    assert allowance("at_sensor.crush_at_rebound_end_m", "compartment", np.nan, 0.4) is None


def test_a_stratified_quantity_takes_its_strata_correction(table):
    """The permanent crush's allowance depends on whether a bottoming out is named."""
    mechanisms = ["bottoming_out", "contact_separation"]
    assert allowance_key("permanent_crush_m", "compartment", mechanisms) == (
        "compartment/bottoming_out"
    )
    deep = allowance("permanent_crush_m", "compartment", 0.30, 0.34, mechanisms)
    assert (deep["q05"], deep["q95"]) == (pytest.approx(0.18), pytest.approx(0.46))
    assert (deep["key"], deep["n"]) == ("compartment/bottoming_out", 15)
    plain = allowance("permanent_crush_m", "compartment", 0.30, 0.34, ["contact_separation"])
    assert (plain["q05"], plain["q95"]) == (pytest.approx(0.28), pytest.approx(0.36))
    none = allowance("permanent_crush_m", "compartment", 0.30, 0.34, [])
    assert none["key"] == "compartment/no_bottoming_out"
    # none fitted for this configuration; a quantity without strata keys by configuration
    assert allowance("permanent_crush_m", "compartment+engine", 0.3, 0.34, mechanisms) is None
    assert allowance_key("barrier_force_peak_N", "compartment", mechanisms) == "compartment"
    with pytest.raises(ValueError, match="mechanisms"):
        allowance("permanent_crush_m", "compartment", 0.30, 0.34)


def test_channel_configuration():
    def lik(*masses):
        return SimpleNamespace(channels=[SimpleNamespace(obs=SimpleNamespace(mass=m))
                                         for m in masses])  # fmt: skip

    assert channel_configuration(lik("m2")) == "compartment"
    assert channel_configuration(lik("m1", "m2")) == "compartment+engine"
    assert channel_configuration(lik("m1")) == "engine"
    assert channel_configuration(lik("m2", "barrier")) == "barrier"


def test_an_entry_may_carry_its_own_provenance(table, monkeypatch):
    fitted = model_form._table()
    fitted["corrections"]["withheld.velocity_mps"] = {
        "compartment": {"correction": 0.8, "n": 24, "fitted_on": "another run"}
    }
    assert model_form.correction("withheld.velocity_mps", "compartment") == {
        "correction": 0.8, "n": 24, "fitted_on": "another run"
    }  # fmt: skip
    assert model_form.correction("barrier_force_peak_N", "compartment")["fitted_on"] == "test rows"


def test_withheld_band_widens_by_its_allowance(table):
    from bayescrash.propagation.withheld import VelocityBand, bundled_allowance

    model_form._table()["corrections"]["withheld.velocity_mps"] = {
        "compartment": {"correction": 0.5, "n": 24, "times_s": [0.0, 0.1],
                        "allowance_mps": [0.0, 1.0]}
    }  # fmt: skip
    t = np.array([0.0, 0.05, 0.1, 0.2])
    # interpolated in time, its end value beyond the fitted window
    np.testing.assert_allclose(bundled_allowance("compartment", t), [0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(bundled_allowance("engine", t), 0.0)  # none fitted
    band = VelocityBand(t, np.array([0.0, 1.2, -0.4, 0.9]), np.zeros(4), np.ones(4), 0.5)
    # inside [0, 1]: 0.0 and 0.9; inside [-0.5, 1.5]: all four
    assert band.coverage_posterior == 0.5 and band.coverage == 1.0
    assert band.mean_width == pytest.approx(2.0)
    d = band.as_dict()
    assert (d["mean_width_posterior_mps"], d["allowance_mean_mps"], d["n"]) == (1.0, 0.5, 4)
