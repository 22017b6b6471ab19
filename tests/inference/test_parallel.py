"""SplitDensity: walkers' densities shared by forked processes give the same chain."""

from __future__ import annotations

import functools
import os
import time

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.inference import sampler as sampler_module
from bayescrash.inference.assembly import assemble
from bayescrash.inference.calibrate import DEFAULT_WINDOW_S
from bayescrash.inference.likelihood import LogPosterior
from bayescrash.inference.parallel import (
    PROBE_CALLS,
    SPLIT_KEPT_BELOW,
    SplitDensity,
    fork_available,
)
from bayescrash.inference.sampler import SamplerSettings, run_ensemble

pytestmark = pytest.mark.skipif(not fork_available(), reason="needs fork")


def _gaussian(x: np.ndarray) -> np.ndarray:
    """An anisotropic Gaussian: the value of a row depends on that row only."""
    scale = np.array([1.0, 0.1, 3.0])
    return -0.5 * np.sum((x / scale) ** 2, axis=1)


def _pid(x: np.ndarray) -> np.ndarray:
    return np.full(x.shape[0], float(os.getpid()))


def _slow(x: np.ndarray) -> np.ndarray:
    """A density that costs 3 ms per row (asleep, so it needs no free core)."""
    time.sleep(0.003 * x.shape[0])
    return _gaussian(x)


def _mostly_fixed_cost(x: np.ndarray) -> np.ndarray:
    """10 ms a call whatever its rows, 0.1 ms a row: a split saves about 3%."""
    time.sleep(0.010 + 0.0001 * x.shape[0])
    return _gaussian(x)


def _fails_on_positive_first_coordinate(x: np.ndarray) -> np.ndarray:
    if np.any(x[:, 0] > 0):
        raise ValueError("a row with x0 > 0")
    return np.zeros(x.shape[0])


def test_rows_are_shared_by_the_processes_and_returned_in_order():
    x = np.random.default_rng(0).standard_normal((7, 3))
    with SplitDensity(_gaussian, 3) as density:
        for n in (7, 2, 1):  # more rows than processes, fewer, one
            assert np.array_equal(density(x[:n]), _gaussian(x[:n]))
    with SplitDensity(_pid, 2) as density:
        pids = density(x)
    # np.array_split: rows 0-3 in this process, 4-6 in the worker
    assert np.all(pids[:4] == os.getpid())
    assert len(set(pids[4:])) == 1 and pids[4] != os.getpid()


def test_an_error_in_a_worker_is_raised_here_and_the_workers_stop():
    x = np.zeros((4, 3))
    x[3, 0] = 1.0  # in the worker's block
    with SplitDensity(_fails_on_positive_first_coordinate, 2) as density:
        with pytest.raises(ValueError, match="x0 > 0"):
            density(x)
        workers = [proc for proc, _ in density._workers]
        assert np.array_equal(density(np.zeros((4, 3))), np.zeros(4))  # still serving
    assert not any(proc.is_alive() for proc in workers)


def test_jobs_below_one_are_refused():
    with pytest.raises(InvalidParameterError):
        SplitDensity(_gaussian, 0)
    with pytest.raises(InvalidParameterError, match="probe_calls"):
        SplitDensity(_gaussian, 2, probe_calls=-1)
    with pytest.raises(InvalidParameterError):
        SamplerSettings(jobs=0)


def test_a_chain_sampled_with_two_processes_equals_the_chain_of_one(monkeypatch):
    settings = SamplerSettings(min_steps=60, chunk=60, max_steps=60, progress=False)
    always_split = functools.partial(SplitDensity, probe_calls=0)
    runs = {}
    for jobs in (1, 2):
        s = SamplerSettings(**{**vars(settings), "jobs": jobs})
        with monkeypatch.context() as m:
            m.setattr(sampler_module, "SplitDensity", always_split)
            runs[jobs] = run_ensemble(_gaussian, np.full(3, 0.5), np.random.default_rng(4), s)
    assert (runs[1].processes, runs[2].processes) == (1, 2)
    assert np.array_equal(runs[1].chain, runs[2].chain)
    assert np.array_equal(runs[1].log_prob, runs[2].log_prob)


def test_the_probe_keeps_one_process_for_a_cheap_density_and_stops_the_workers():
    x = np.random.default_rng(3).standard_normal((16, 3))
    with SplitDensity(_gaussian, 2) as density:
        workers = [proc for proc, _ in density._workers]
        for _ in range(2 * PROBE_CALLS + 1):  # one untimed call of each kind first
            assert density.jobs == 2
            assert np.array_equal(density(x), _gaussian(x))
        assert density.jobs == 2 and len(density.probe["split"]) == PROBE_CALLS
        assert np.array_equal(density(x), _gaussian(x))  # the last timed call
        assert density.jobs == 1 and len(density.probe["single"]) == PROBE_CALLS
        assert not density._workers and not any(proc.is_alive() for proc in workers)
        assert np.array_equal(density(x), _gaussian(x))
    # the cost that decided: the pipes' round trip against a call of microseconds
    assert np.median(density.probe["split"]) > np.median(density.probe["single"])


def test_the_probe_keeps_the_split_where_rows_are_costly():
    x = np.random.default_rng(3).standard_normal((8, 3))
    with SplitDensity(_slow, 2) as density:
        for _ in range(2 * PROBE_CALLS + 2):
            assert np.array_equal(density(x), _gaussian(x))
        assert density.jobs == 2 and density.probe_calls == 0
        assert all(proc.is_alive() for proc, _ in density._workers)
        # 8 rows at 3 ms: 24 ms in one process, 12 ms split (and the pipes' 0.3 ms)
        ratio = np.median(density.probe["split"]) / np.median(density.probe["single"])
        assert 0.4 < ratio < 0.8


def test_a_split_that_saves_a_few_percent_is_not_kept():
    x = np.random.default_rng(3).standard_normal((8, 3))
    with SplitDensity(_mostly_fixed_cost, 2) as density:
        for _ in range(2 * PROBE_CALLS + 2):
            density(x)
        assert density.jobs == 1 and not density._workers
    ratio = np.median(density.probe["split"]) / np.median(density.probe["single"])
    assert SPLIT_KEPT_BELOW < ratio < 1.5  # above 1 where the pipes cost more than it saves


def test_a_cheap_chain_reports_the_one_process_it_kept():
    settings = SamplerSettings(min_steps=60, chunk=60, max_steps=60, progress=False, jobs=2)
    result = run_ensemble(_gaussian, np.full(3, 0.5), np.random.default_rng(4), settings)
    assert result.processes == 1


def test_real_posterior_values_do_not_depend_on_the_split(paper_vehicle, make_pulse):
    """The crash likelihood of a row does not depend on the rows that share its batch.

    Only BLAS kernels that differ with the batch's size could change a value: by
    less than 1e-12 of it.
    """
    rec = make_pulse(3, masses=("m1", "m2"))
    problem = assemble(rec, ["m1", "m2"], DEFAULT_WINDOW_S, ("plastic_unloading",), None, "default")
    log_post = LogPosterior(problem.likelihood, problem.space)
    u = problem.space.to_unconstrained(problem.space.sample_prior(np.random.default_rng(2), 9))
    whole = log_post(u)
    assert np.isfinite(whole).sum() >= 5
    with SplitDensity(log_post, 2) as density:
        split = density(u)
    np.testing.assert_allclose(split, whole, rtol=1e-12, atol=0.0)


def _split_in_a_daemon(queue) -> None:
    x = np.random.default_rng(1).standard_normal((6, 3))
    with SplitDensity(_pid, 2) as density:
        queue.put((density.jobs, set(density(x).tolist()) == {float(os.getpid())}))


def test_a_daemonic_process_which_may_not_fork_evaluates_in_itself():
    import multiprocessing

    ctx = multiprocessing.get_context("fork")
    queue = ctx.Queue()
    proc = ctx.Process(target=_split_in_a_daemon, args=(queue,), daemon=True)
    proc.start()
    jobs, all_here = queue.get(timeout=60)
    proc.join(timeout=10)
    assert jobs == 1 and all_here
