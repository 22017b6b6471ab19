"""Shared pytest fixtures."""

from __future__ import annotations

import importlib
import sys
from contextlib import contextmanager
from pathlib import Path

import matplotlib
import pytest

# the library never selects a backend (only bayescrash.cli does); tests draw to files
matplotlib.use("Agg")

#: The real NHTSA test 10146 (EV5 export), kept beside the repository in ../shared.
V10146_DIR = Path(__file__).resolve().parents[1].parent / "shared" / "nhtsa" / "v10146"


@pytest.fixture(scope="session")
def v10146_path() -> Path:
    """Folder of the NHTSA v10146 EV5 export; skips when ../shared is absent."""
    if not (V10146_DIR / "v10146.EV5").is_file():
        pytest.skip(f"NHTSA test data not found at {V10146_DIR} (../shared beside the repo)")
    return V10146_DIR


#: The benchmark scripts (a development tool, not installed with the package).
BENCHMARKS_DIR = Path(__file__).resolve().parents[1] / "benchmarks"


@contextmanager
def benchmark_module(name: str):
    """Import ``benchmarks/<name>.py`` for a test; skips when the scripts are absent."""
    if not (BENCHMARKS_DIR / f"{name}.py").exists():
        pytest.skip("the benchmark scripts are not installed with the package")
    sys.path.insert(0, str(BENCHMARKS_DIR))
    try:
        yield importlib.import_module(name)
    finally:
        sys.path.remove(str(BENCHMARKS_DIR))


#: The bundled reconstruction's vehicle class: m1, m2 (kg) and impact speed (m/s).
PAPER_VEHICLE = (430.0, 1289.0, 15.86)
#: k1, k2, c1, c2 of a typical synthetic pulse (SI).
TYPICAL_THETA = (1.9e6, 1.48e6, 9e4, 5e3)


@pytest.fixture(scope="session")
def paper_vehicle():
    """The two-mass vehicle most synthetic tests use."""
    from bayescrash.model.vehicle import Vehicle

    return Vehicle(*PAPER_VEHICLE)


@pytest.fixture(scope="session")
def make_pulse(paper_vehicle):
    """``make_pulse(seed, masses=("m2",), theta=TYPICAL_THETA, **kw)``: a synthetic Recording."""
    import numpy as np

    from bayescrash.inference.synthetic import synthetic_recording
    from bayescrash.model.crash_model import CrashModel

    model = CrashModel(paper_vehicle)

    def make(seed: int, masses=("m2",), theta=TYPICAL_THETA, **kwargs):
        rng = np.random.default_rng(seed)
        return synthetic_recording(model, np.asarray(theta), rng, masses=masses, **kwargs)

    return make


#: A study small enough for a quick run of the whole study command on one recording.
QUICK_STUDY = """
[study]
title = "{title}"
[recording]
path = "{rec}"
channels = {{ m2 = "m2" }}
[designs]
compare = ["weak_damping", "strong_damping"]
[sampler.quick]
n_starts = 1
min_steps = 100
chunk = 100
max_steps = 300
max_wall_s = 3.0
[propagation]
quick_prior_draws = 300
posterior_draws = 300
band_draws = 20
horizon_s = 0.15
"""


@pytest.fixture(scope="session")
def write_quick_study():
    """``write_quick_study(path, recording, title)``: write :data:`QUICK_STUDY` to ``path``."""

    def write(path: Path, recording: Path, title: str = "synthetic quick study") -> Path:
        path.write_text(QUICK_STUDY.format(rec=Path(recording).as_posix(), title=title))
        return path

    return write
