"""A physics mechanism registered from outside the package is tried by diagnose by default."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from bayescrash import CrashModel, Vehicle, diagnose
from bayescrash.diagnosis.fitting import SCORING_SETTINGS
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.physics import (
    BUILTIN_EXTENSIONS,
    Extension,
    ParameterSpec,
    candidate_names,
    register,
    registered_names,
    unregister,
)
from bayescrash.model.priors import LogNormal

BASE = np.array([1.9e6, 1.5e6, 8.7e4, 4.0e3])


@numba.njit
def _preload_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    return fs + p[po], fd


class ConstantPreload(Extension):
    """A constant crush force in the front structure (a test mechanism)."""

    name = "test_crush_preload"
    meaning = "a constant crush force adds to the front spring from first contact"
    phase = "onset"
    order = 15
    parameters = (ParameterSpec("preload_N", "N", 0.0, 1e6, LogNormal(1e5, 1.0), "preload", 0.0),)
    front_hook = _preload_hook


@pytest.fixture
def preload():
    register(ConstantPreload)
    yield ConstantPreload.name
    unregister(ConstantPreload.name)


def test_registered_mechanism_joins_the_default_candidates(preload):
    assert registered_names() == (*BUILTIN_EXTENSIONS, preload)


def _preload_recording(preload):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), [preload])
    return synthetic_recording(
        model, np.r_[BASE, 6e5], np.random.default_rng(5), masses=("m2",),
        noise_fraction=0.03, n_samples=1500,
    )  # fmt: skip


class _Stop(Exception):
    pass


def test_diagnose_offers_the_new_mechanism_by_default(preload, monkeypatch):
    """Without ``candidates`` the ranking receives every registered mechanism."""
    import bayescrash.diagnosis.run as run

    seen = {}

    def capture(make_fit, candidates, *args, **kwargs):
        seen["candidates"] = tuple(candidates)
        raise _Stop

    monkeypatch.setattr(run, "rank_mechanisms", capture)
    with pytest.raises(_Stop):
        diagnose(_preload_recording(preload), seed=1)
    assert seen["candidates"] == candidate_names() and preload in seen["candidates"]
    assert "rail_load_path" in registered_names() and "rail_load_path" not in seen["candidates"]


def test_diagnose_names_the_new_mechanism(preload):
    """Against a built-in rival, scored with the generator's own noise model (AR(1))."""
    ar1 = LikelihoodConfig(noise="ar1")
    d = diagnose(
        _preload_recording(preload), seed=1, pairs=False, posterior=SCORING_SETTINGS, config=ar1,
        candidates=(preload, "plastic_unloading"),
    ).to_json()  # fmt: skip
    assert {c["mechanism"] for c in d["candidates"]} == {preload, "plastic_unloading"}
    assert d["verdict"] == preload


@pytest.mark.slow
def test_diagnose_tries_and_names_the_new_mechanism_among_all(preload):
    """Every registered mechanism as candidate (first step only)."""
    ar1 = LikelihoodConfig(noise="ar1")
    d = diagnose(
        _preload_recording(preload), seed=1, pairs=False, posterior=SCORING_SETTINGS, config=ar1
    )
    d = d.to_json()
    assert preload in {c["mechanism"] for c in d["candidates"]}
    assert d["verdict"] == preload


@numba.njit
def _softer_link_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    return fs * (1.0 - p[po]), fd


class CrushableLink(Extension):
    """A link whose structure keeps a fraction of its largest closure (a test mechanism)."""

    name = "test_crushable_link"
    meaning = "the m1-m2 link is softer and keeps part of its largest closure"
    phase = "peak"
    parameters = (ParameterSpec("kept_fraction", "1", 0.0, 0.9, LogNormal(0.2, 0.5), "kept", 0.0),)
    link_hook = _softer_link_hook

    @classmethod
    def link_set(cls, closure_max, params):
        return params[:, 0] * closure_max


def test_a_set_declared_from_outside_is_counted_in_the_kept_crush():
    from bayescrash.propagation.propagate import kept_crush, separation_crush
    from bayescrash.signal.grid import TimeGrid

    register(CrushableLink)
    try:
        model = CrashModel(Vehicle(400.0, 1200.0, 15.6), [CrushableLink.name, "contact_separation"])
        theta = np.r_[BASE, 0.3][None, :]
        res = model.simulate(theta, TimeGrid(0.0, 1e-4, 3000), ("x1", "x2", "barrier_force"))
        closure = float(np.max(res["x2"] - res["x1"]))
        front = separation_crush(res["x1"], res["barrier_force"])[0]
        got = kept_crush(model, theta, res["x1"], res["x2"], res["barrier_force"])[0]
        assert closure > 0.05
        assert got == pytest.approx(front + 0.3 * closure, rel=1e-12)
    finally:
        unregister(CrushableLink.name)
