"""A physics mechanism registered from outside the package is tried by diagnose by default."""

from __future__ import annotations

import numba
import numpy as np
import pytest

from bayescrash import CrashModel, Vehicle, diagnose
from bayescrash.inference.likelihood import LikelihoodConfig
from bayescrash.inference.synthetic import synthetic_recording
from bayescrash.model.physics import (
    BUILTIN_EXTENSIONS,
    Extension,
    ParameterSpec,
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


def test_diagnose_tries_and_names_the_new_mechanism(preload):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), [preload])
    rec = synthetic_recording(
        model, np.r_[BASE, 6e5], np.random.default_rng(5), masses=("m2",),
        noise_fraction=0.03, n_samples=1500,
    )  # fmt: skip
    # default candidates: every registered mechanism (first greedy step only, to stay
    # quick), scored with the generator's own noise model (AR(1))
    ar1 = LikelihoodConfig(noise="ar1")
    d = diagnose(rec, seed=1, greedy=False, refine=False, config=ar1).to_json()
    assert preload in {c["mechanism"] for c in d["candidates"]}
    assert d["verdict"] == preload
