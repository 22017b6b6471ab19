"""Checkpoint and resume: a killed run continues and ends exactly where an uninterrupted one does.

See docs/reliability.md#checkpoint-and-resume.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import CheckpointError, CheckpointMismatchError
from bayescrash.inference.checkpoint import Checkpoint, load_state, problem_key
from bayescrash.inference.sampler import SamplerSettings, run_ensemble

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = SamplerSettings(n_walkers=8, min_steps=40, chunk=20, max_steps=200, max_wall_s=600)


def _gauss(u):
    return -0.5 * np.sum(np.asarray(u) ** 2 / np.array([1.0, 4.0, 0.25]), axis=1)


class _Killed(Exception):
    pass


def _killed_after(calls: int):
    """A log density that raises (a stand-in for SIGKILL) after ``calls`` evaluations."""
    count = [0]

    def log_prob(u):
        count[0] += 1
        if count[0] > calls:
            raise _Killed
        return _gauss(u)

    return log_prob


def _same(a, b) -> None:
    assert np.array_equal(a.chain, b.chain)
    assert np.array_equal(a.log_prob, b.log_prob)
    assert np.array_equal(a.acceptance, b.acceptance)
    assert np.array_equal(a.tau, b.tau)
    assert (a.burn, a.thin, a.stopped_by, a.n_steps) == (b.burn, b.thin, b.stopped_by, b.n_steps)


def test_run_ensemble_resumes_sample_for_sample(tmp_path):
    u0 = np.array([0.1, -0.2, 0.05])
    rng_full = np.random.default_rng(7)
    full = run_ensemble(_gauss, u0, rng_full, SETTINGS)
    after_full = rng_full.random(4)  # the caller's later draws must be the same too
    ck = Checkpoint(tmp_path / "ck" / "run.npz", problem_key("gauss", 7))
    # the ball takes one evaluation, each DE step two (the two halves): die in step ~95
    with pytest.raises(_Killed):
        run_ensemble(
            _killed_after(1 + 2 * 95), u0, np.random.default_rng(7), SETTINGS, checkpoint=ck
        )
    partial = load_state(ck.path, next(iter(_keys(ck.path))))
    assert partial.iteration == 80 and partial.stopped_by == ""  # the last chunk boundary
    assert np.array_equal(partial.chain, full.chain[:80])
    rng_resumed = np.random.default_rng(7)
    resumed = run_ensemble(
        _gauss, u0, rng_resumed, SETTINGS, checkpoint=Checkpoint(ck.path, ck.key, resume=True)
    )
    _same(full, resumed)
    assert np.array_equal(rng_resumed.random(4), after_full)
    # the finished run left a finished checkpoint: resuming it again takes no step
    final = load_state(ck.path, next(iter(_keys(ck.path))))
    assert final.stopped_by == full.stopped_by and final.iteration == full.n_steps
    never = _killed_after(0)  # any evaluation would raise
    again = run_ensemble(
        never, u0, np.random.default_rng(7), SETTINGS, checkpoint=Checkpoint(ck.path, ck.key, True)
    )
    _same(full, again)


def _keys(path):
    with np.load(path) as data:
        yield str(data["key"])


def test_checkpoint_file_is_replaced_atomically(tmp_path):
    ck = Checkpoint(tmp_path / "run.npz", "k")
    run_ensemble(_gauss, np.zeros(3), np.random.default_rng(1), SETTINGS, checkpoint=ck)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["run.npz"]  # no temporary left


def test_resume_without_checkpoint_starts_from_scratch(tmp_path):
    full = run_ensemble(_gauss, np.zeros(3), np.random.default_rng(2), SETTINGS)
    ck = Checkpoint(tmp_path / "none.npz", "k", resume=True)
    _same(
        full, run_ensemble(_gauss, np.zeros(3), np.random.default_rng(2), SETTINGS, checkpoint=ck)
    )


@pytest.mark.parametrize(
    "change",
    [
        {"key": "another problem"},
        {"seed": 8},
        {"settings": SamplerSettings(n_walkers=8, min_steps=40, chunk=20, max_steps=220)},
        {"u0": np.array([0.2, -0.2, 0.05])},
    ],
)
def test_mismatched_checkpoint_is_refused(tmp_path, change):
    u0 = np.array([0.1, -0.2, 0.05])
    path = tmp_path / "run.npz"
    run_ensemble(_gauss, u0, np.random.default_rng(7), SETTINGS, checkpoint=Checkpoint(path, "p"))
    ck = Checkpoint(path, change.get("key", "p"), resume=True)
    rng = np.random.default_rng(change.get("seed", 7))
    with pytest.raises(CheckpointMismatchError, match="different problem"):
        run_ensemble(
            _gauss, change.get("u0", u0), rng, change.get("settings", SETTINGS), checkpoint=ck
        )


def test_wall_cap_may_differ_on_resume(tmp_path):
    path = tmp_path / "run.npz"
    full = run_ensemble(_gauss, np.zeros(3), np.random.default_rng(3), SETTINGS)
    with pytest.raises(_Killed):
        run_ensemble(
            _killed_after(1 + 2 * 70), np.zeros(3), np.random.default_rng(3), SETTINGS,
            checkpoint=Checkpoint(path, "p"),
        )  # fmt: skip
    longer = SamplerSettings(n_walkers=8, min_steps=40, chunk=20, max_steps=200, max_wall_s=9e3)
    resumed = run_ensemble(
        _gauss,
        np.zeros(3),
        np.random.default_rng(3),
        longer,
        checkpoint=Checkpoint(path, "p", True),
    )
    _same(full, resumed)


def test_unreadable_checkpoint_is_a_named_error(tmp_path):
    path = tmp_path / "run.npz"
    path.write_bytes(b"PK\x03\x04 not a checkpoint")
    with pytest.raises(CheckpointError, match="cannot be read"):
        run_ensemble(
            _gauss, np.zeros(3), np.random.default_rng(3), SETTINGS,
            checkpoint=Checkpoint(path, "p", resume=True),
        )  # fmt: skip
