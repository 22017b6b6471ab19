"""The extended model's kernels are generated modules that numba caches on disk.

docs/solvers.md#compiled-kernels-and-their-cache.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import numba
import numpy as np
import pytest

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics import Extension, register, unregister
from bayescrash.model.solvers import _rk4_template, kernel_cache
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid

BASE = np.array([1.8e6, 1.4e6, 1.8e4, 7.0e3])

_PROBE = textwrap.dedent(
    """
    import json, sys, time
    import numpy as np
    from bayescrash.model.crash_model import CrashModel
    from bayescrash.model.solvers.kernel_cache import kernel_for
    from bayescrash.model.vehicle import Vehicle
    from bayescrash.signal.grid import TimeGrid
    model = CrashModel(Vehicle(375.0, 1125.0, 15.6), ("plastic_unloading",))
    theta = model.neutral_vector(np.array([1.8e6, 1.4e6, 1.8e4, 7.0e3]))
    theta[4] = 20.0
    t0 = time.perf_counter()
    resp = model.simulate(theta[None, :], TimeGrid(0.0, 1e-4, 1501))
    wall = time.perf_counter() - t0
    stats = kernel_for(model).stats
    print(json.dumps({"hits": sum(stats.cache_hits.values()),
                      "misses": sum(stats.cache_misses.values()), "wall": wall,
                      "a2": resp["a2"][0].tolist()}))
    """
)


def _probe(cache: str) -> dict:
    env = dict(os.environ, BAYESCRASH_CACHE_DIR=cache)
    out = subprocess.run(
        [sys.executable, "-c", _PROBE], env=env, capture_output=True, text=True, check=True
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.slow
def test_a_second_process_loads_the_compiled_kernel_from_disk(tmp_path):
    """First process compiles (a cache miss) and writes; the second only loads it."""
    cache = str(tmp_path / "cache")
    first, second = _probe(cache), _probe(cache)
    assert first["misses"] == 1 and first["hits"] == 0
    assert second["hits"] == 1 and second["misses"] == 0
    assert second["a2"] == first["a2"]  # the loaded code computes the same
    files = list((tmp_path / "cache" / "kernels").glob("rk4_*.py"))
    assert len(files) == 1 and "plastic_unloading" in files[0].read_text()


def test_cache_directory_follows_the_environment(tmp_path, monkeypatch):
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(tmp_path / "c"))
    assert kernel_cache.cache_dir() == tmp_path / "c" / "kernels"
    assert (tmp_path / "c" / "kernels").is_dir()
    monkeypatch.delenv(kernel_cache.CACHE_ENV)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path / "xdg"))
    assert kernel_cache.cache_dir() == tmp_path / "xdg" / "bayescrash" / "kernels"


def test_unwritable_cache_directory_falls_back_to_the_temp_dir(tmp_path, monkeypatch):
    blocked = tmp_path / "file"
    blocked.write_text("a file where the directory should be")
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(blocked))
    monkeypatch.setattr(kernel_cache.tempfile, "gettempdir", lambda: str(tmp_path / "tmp"))
    path = kernel_cache.cache_dir()
    assert path.parent.parent == tmp_path / "tmp" and path.is_dir()


def test_generated_module_composes_the_hooks_with_their_offsets():
    model = CrashModel(Vehicle(375.0, 1125.0, 15.6), ("plastic_unloading", "bottoming_out"))
    source, hooks, cacheable = kernel_cache.generated_source(model)
    assert cacheable
    assert list(hooks) == ["_link_0_bottoming_out", "_front_1_plastic_unloading"]
    # bottoming_out (first by order) has two parameters and no history: plastic
    # unloading's history starts at 0 and its parameter at 4 + 2
    assert "_front_1_plastic_unloading(fs, fd, x, v, h, 0, p, 6, commit)" in source
    assert "_link_0_bottoming_out(fs, fd, x, v, h, 0, p, 4, commit)" in source
    assert source.startswith(kernel_cache.inspect.getsource(_rk4_template).rstrip())


def test_extensions_outside_the_integrator_share_the_hooks_kernel():
    """A time offset or sensor filter adds no hook: the combination needs no compile."""
    vehicle = Vehicle(375.0, 1125.0, 15.6)
    alone = kernel_cache.kernel_for(CrashModel(vehicle, ("plastic_unloading",)))
    for extra in (("time_offset",), ("sensor_filter",), ("time_offset", "sensor_filter")):
        model = CrashModel(vehicle, ("plastic_unloading", *extra))
        assert kernel_cache.kernel_for(model) is alone
    other = kernel_cache.kernel_for(CrashModel(vehicle, ("plastic_unloading", "bottoming_out")))
    assert other is not alone
    # the shared kernel computes what the combination means: a time offset of zero and
    # a sensor filter at its neutral value change nothing
    grid = TimeGrid(0.0, 1e-4, 1201)
    theta = CrashModel(vehicle, ("plastic_unloading",)).neutral_vector(BASE)
    theta[4] = 20.0
    ref = CrashModel(vehicle, ("plastic_unloading",)).simulate(theta[None, :], grid)["a2"]
    both = CrashModel(vehicle, ("plastic_unloading", "time_offset", "sensor_filter"))
    full = both.neutral_vector(BASE)
    full[4] = 20.0
    np.testing.assert_array_equal(both.simulate(full[None, :], grid)["a2"], ref)


def test_hook_without_readable_source_compiles_in_memory_only(tmp_path, monkeypatch):
    """A hook made by exec has no file: the kernel still runs, nothing is cached."""
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(tmp_path / "cache"))
    namespace: dict = {"numba": numba}
    exec(
        "@numba.njit\ndef hook(fs, fd, x, v, h, ho, p, po, commit):\n    return 0.5 * fs, fd\n",
        namespace,
    )

    class HalfFront(Extension):
        name = "test_half_front"
        meaning = "the front spring is half as stiff (a test mechanism)"
        phase = "loading"
        order = 99
        parameters = ()
        front_hook = namespace["hook"]

    _check_half_front_compiled_in_memory(HalfFront, tmp_path / "cache")


def _check_half_front_compiled_in_memory(extension: type, cache) -> None:
    """Registered, ``extension`` (a front spring half as stiff) computes the paper's
    model with k1 halved, and its kernel leaves no module in ``cache``."""
    register(extension)
    try:
        model = CrashModel(Vehicle(375.0, 1125.0, 15.6), (extension.name,))
        assert not kernel_cache.generated_source(model)[2]
        grid = TimeGrid(0.0, 1e-4, 1201)
        half = model.simulate(BASE[None, :], grid)["a2"]
        softer = BASE * np.array([0.5, 1.0, 1.0, 1.0])
        plain = CrashModel(Vehicle(375.0, 1125.0, 15.6)).simulate(softer[None, :], grid)["a2"]
        np.testing.assert_allclose(half, plain, rtol=1e-6, atol=1e-6 * np.abs(plain).max())
        assert not list((cache / "kernels").glob("rk4_*.py"))
    finally:
        unregister(extension.name)


def test_a_changed_hook_source_gets_its_own_module(tmp_path, monkeypatch):
    """The module name hashes the hooks' sources: editing a hook cannot load stale code."""
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(tmp_path / "cache"))
    names = []
    for factor in ("0.5", "0.25"):
        mod = tmp_path / f"hookmod_{factor.replace('.', '')}.py"
        mod.write_text(
            "import numba\n\n\n@numba.njit(cache=True)\n"
            "def hook(fs, fd, x, v, h, ho, p, po, commit):\n"
            f"    return {factor} * fs, fd\n"
        )
        monkeypatch.syspath_prepend(str(tmp_path))
        hook = __import__(mod.stem).hook

        class Scaled(Extension):
            name = "test_scaled_front"
            meaning = "a scaled front spring (a test mechanism)"
            phase = "loading"
            order = 99
            parameters = ()
            front_hook = hook

        register(Scaled)
        try:
            model = CrashModel(Vehicle(375.0, 1125.0, 15.6), (Scaled.name,))
            kernel_cache.kernel_for(model)
        finally:
            unregister(Scaled.name)
        names.append(sorted(p.name for p in (tmp_path / "cache" / "kernels").glob("rk4_*.py")))
    assert len(names[0]) == 1 and len(names[1]) == 2


def test_a_changed_imported_constant_changes_the_module(monkeypatch):
    """A constant a hook imports from another module is frozen into the kernel: it is hashed."""
    from bayescrash.model.physics import soft_front

    model = CrashModel(Vehicle(375.0, 1125.0, 15.6), ("soft_front",))
    before = kernel_cache.generated_source(model)[0]
    assert "DAMPER_ENGAGE_M=0.01" in kernel_cache._constants_of(soft_front.front_hook)
    monkeypatch.setattr(soft_front, "DAMPER_ENGAGE_M", 0.02)
    after = kernel_cache.generated_source(model)[0]
    assert before != after  # a new digest, so a new module: the old kernel is not loaded
    monkeypatch.undo()
    assert kernel_cache.generated_source(model)[0] == before


def test_a_changed_imported_helper_changes_the_module(tmp_path, monkeypatch):
    """A jitted helper a hook imports is compiled into the kernel: its source is hashed.

    The stand-in reads no constant, as the real helper, so only its source differs.
    """
    from bayescrash.model.physics import soft_front

    mod = tmp_path / "linear_engagement.py"
    mod.write_text(
        "import numba\n\n\n@numba.njit(cache=True)\n"
        "def damper_engagement(s):\n"
        "    return min(max(s, 0.0), 1.0)\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    linear = __import__(mod.stem).damper_engagement
    model = CrashModel(Vehicle(375.0, 1125.0, 15.6), ("soft_front",))
    before = kernel_cache.generated_source(model)[0]
    monkeypatch.setattr(soft_front, "damper_engagement", linear)
    assert kernel_cache.generated_source(model)[0] != before
    monkeypatch.undo()
    assert kernel_cache.generated_source(model)[0] == before


def test_a_helper_without_readable_source_compiles_in_memory_only(tmp_path, monkeypatch):
    """A hook in a file that calls a helper made by exec: the helper's changes could not
    be detected, so the kernel is not cached on disk (as for a hook without a file)."""
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(tmp_path / "cache"))
    mod = tmp_path / "hook_calling_helper.py"
    mod.write_text(
        "import numba\n\nhelper = None\n\n\n@numba.njit(cache=True)\n"
        "def hook(fs, fd, x, v, h, ho, p, po, commit):\n"
        "    return helper(fs), fd\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    module = __import__(mod.stem)
    namespace: dict = {"numba": numba}
    exec("@numba.njit\ndef helper(f):\n    return 0.5 * f\n", namespace)
    module.helper = namespace["helper"]

    class HelpedFront(Extension):
        name = "test_helped_front"
        meaning = "the front spring is half as stiff, by a helper (a test mechanism)"
        phase = "loading"
        order = 99
        parameters = ()
        front_hook = module.hook

    assert kernel_cache._constants_of(module.hook) is None
    _check_half_front_compiled_in_memory(HelpedFront, tmp_path / "cache")
