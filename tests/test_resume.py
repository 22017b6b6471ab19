"""Checkpoint and resume: a killed run continues and ends exactly where an uninterrupted one does.

See docs/reliability.md#checkpoint-and-resume.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from bayescrash.errors import CheckpointError, CheckpointMismatchError
from bayescrash.inference.checkpoint import Checkpoint, load_state, problem_key
from bayescrash.inference.sampler import SamplerSettings, run_ensemble

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = SamplerSettings(n_walkers=8, min_steps=40, chunk=20, max_steps=200, max_wall_s=600)


def _kill_when_saved(module_argv: list[str], saved, cwd) -> int:
    """Run ``python -m MODULE ARGS``, SIGKILL it once ``saved`` exists; its return code.

    Fails (with the process' stderr) if it ends or 300 s pass before ``saved`` appears.
    """
    env = {**os.environ, "PYTHONPATH": str(ROOT), "CI": "1"}
    proc = subprocess.Popen([sys.executable, "-m", *module_argv], env=env, cwd=cwd,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)  # fmt: skip
    deadline = time.monotonic() + 300
    try:
        while not saved.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert saved.exists(), proc.stderr.read().decode() if proc.poll() is not None else ""
        proc.send_signal(signal.SIGKILL)
        proc.wait(30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        proc.stderr.close()
    return proc.returncode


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


@pytest.mark.parametrize("bit_generator", [np.random.PCG64, np.random.MT19937, np.random.Philox])
def test_any_bit_generator_resumes(tmp_path, bit_generator):
    def rng():
        return np.random.Generator(bit_generator(11))

    full_rng = rng()
    full = run_ensemble(_gauss, np.zeros(3), full_rng, SETTINGS)
    ck = Checkpoint(tmp_path / "run.npz", "k")
    with pytest.raises(_Killed):
        run_ensemble(_killed_after(1 + 2 * 50), np.zeros(3), rng(), SETTINGS, checkpoint=ck)
    resumed_rng = rng()
    resumed = run_ensemble(
        _gauss, np.zeros(3), resumed_rng, SETTINGS, checkpoint=Checkpoint(ck.path, "k", True)
    )
    _same(full, resumed)
    assert np.array_equal(resumed_rng.random(3), full_rng.random(3))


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


# -- the command line --------------------------------------------------------------------


@pytest.fixture(scope="module")
def csv_path(tmp_path_factory, make_pulse):
    from bayescrash.recordings import write_recording_csv

    path, _ = write_recording_csv(make_pulse(3), tmp_path_factory.mktemp("rec") / "pulse.csv")
    return path


def _argv(csv, out, *extra):
    return [str(csv), "--quick", "--max-steps", "900", "--max-wall", "600", "--seed", "4",
            "--no-figures", "--out", str(out), *extra]  # fmt: skip


def _posterior(out):
    from bayescrash.inference.convergence import az

    idata = az.from_netcdf(str(out / "posterior.nc"))
    groups = ("posterior", "log_likelihood", "posterior_predictive")
    return {(g, v): np.asarray(idata[g][v]) for g in groups for v in idata[g].data_vars}


@pytest.mark.slow
def test_killed_calibration_resumes_to_the_uninterrupted_chain(csv_path, tmp_path, capsys):
    """SIGKILL after a checkpoint, ``--resume``: the same chain, sample for sample (~30 s)."""
    from bayescrash.cli.calibrate import main

    whole, killed = tmp_path / "whole", tmp_path / "killed"
    # --resume without a checkpoint: a notice, then an ordinary run from scratch
    assert main(_argv(csv_path, whole, "--resume")) == 0
    assert "no checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "whole.checkpoint").exists()  # deleted after the save

    saved = tmp_path / "killed.checkpoint" / "calibrate.npz"
    command = ["bayescrash.calibrate", *_argv(csv_path, killed)]
    returncode = _kill_when_saved(command, saved, tmp_path)
    assert returncode == -signal.SIGKILL
    assert not killed.exists()  # nothing half-written
    with np.load(saved) as data:
        steps_at_kill, stopped = data["chain"].shape[0], str(data["stopped_by"])
    assert stopped == "" and 300 <= steps_at_kill < 900

    assert main(_argv(csv_path, killed, "--resume")) == 0
    assert "resuming from the checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "killed.checkpoint").exists()
    a, b = _posterior(whole), _posterior(killed)
    assert a.keys() == b.keys()
    assert all(np.array_equal(a[k], b[k]) for k in a)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (whole, killed))
    assert sa["n_steps"] == sb["n_steps"] == 900 and sa["parameters"] == sb["parameters"]
    print(f"killed after {steps_at_kill} of 900 steps; resumed equals uninterrupted")


def test_mismatched_checkpoint_exits_2_before_any_computation(csv_path, tmp_path, capsys):
    from bayescrash.cli.calibrate import main
    from bayescrash.cli.resume import PROBLEM

    out = tmp_path / "out"
    folder = tmp_path / "out.checkpoint"
    folder.mkdir()
    (folder / PROBLEM).write_text(json.dumps({"key": "0" * 64, "command": ["calibrate", "x"]}))
    (folder / "calibrate.npz").write_bytes(b"the other run's sampler state")
    t0 = time.perf_counter()
    assert main(_argv(csv_path, out, "--resume")) == 2
    err = capsys.readouterr().err
    assert "error" in err and "different problem" in err and "calibrate x" in err
    assert time.perf_counter() - t0 < 10 and not out.exists()
    assert (folder / PROBLEM).is_file()  # the other problem's checkpoint is kept
    assert not (tmp_path / "out.lock").exists()


def test_other_seed_is_another_problem(csv_path, tmp_path):
    import argparse

    from bayescrash.cli.calibrate import build_parser
    from bayescrash.cli.resume import run_key

    def key(*extra):
        args: argparse.Namespace = build_parser().parse_args(_argv(csv_path, tmp_path, *extra))
        return run_key("calibrate", args, [csv_path])

    base = key()
    assert key("--resume", "--max-wall", "5", "--out", str(tmp_path / "x")) == base
    assert key("--seed", "5") != base and key("--prior", "weak_damping") != base
    copy = tmp_path / "copy.csv"
    copy.write_bytes(csv_path.read_bytes().replace(b"\n", b"\r\n", 1))
    assert run_key("calibrate", build_parser().parse_args(_argv(copy, tmp_path)), [copy]) != base


def test_unreadable_problem_file_exits_2(csv_path, tmp_path, capsys):
    from bayescrash.cli.calibrate import main

    folder = tmp_path / "out.checkpoint"
    folder.mkdir()
    (folder / "problem.json").write_text("{not json")
    (folder / "calibrate.npz").write_bytes(b"state")
    assert main(_argv(csv_path, tmp_path / "out", "--resume")) == 2
    assert "cannot be read" in capsys.readouterr().err


def test_help_documents_resume(capsys):
    from bayescrash.cli.calibrate import main

    assert main(["--help"]) == 0
    out = capsys.readouterr().out
    assert "--resume" in out and "checkpoint" in out


# -- the study command -------------------------------------------------------------------


@pytest.mark.slow
def test_killed_study_resumes_to_the_uninterrupted_result(tmp_path, csv_path, capsys):
    """SIGKILL while the second design samples, ``--resume``: the same posteriors (~40 s)."""
    from bayescrash.cli.study import main
    from tests.conftest import QUICK_STUDY

    study = tmp_path / "quick.toml"
    text = QUICK_STUDY.format(rec=csv_path.as_posix(), title="resume")
    study.write_text(text.replace("max_wall_s = 3.0", "max_wall_s = 600.0"))
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    argv = ["--study", str(study), "--quick", "--seed", "2", "--out"]
    assert main([*argv, str(whole)]) == 0
    second = tmp_path / "killed.checkpoint" / "01-strong_damping.npz"
    returncode = _kill_when_saved(["bayescrash.study", *argv, str(killed)], second, tmp_path)
    assert returncode == -signal.SIGKILL and not killed.exists()
    with np.load(tmp_path / "killed.checkpoint" / "00-weak_damping.npz") as data:
        assert str(data["stopped_by"]) != ""  # the first design had finished
    with np.load(second) as data:
        steps_at_kill = data["chain"].shape[0]
        assert str(data["stopped_by"]) == "" and steps_at_kill < 300
    assert main([*argv, str(killed), "--resume"]) == 0
    assert "resuming from the checkpoint" in capsys.readouterr().err
    assert not (tmp_path / "killed.checkpoint").exists()
    for name in ("weak_damping", "strong_damping"):
        a, b = (_posterior_file(d / f"posterior_{name}.nc") for d in (whole, killed))
        assert a.keys() == b.keys(), name
        # the draws exactly; the stored log densities to their last digits, since each
        # run's probe decides afresh whether a batch is split (BLAS round-off by batch size)
        lp = ("sample_stats", "lp")
        assert all(np.array_equal(a[k], b[k]) for k in a if k != lp), name
        np.testing.assert_allclose(a[lp], b[lp], rtol=1e-12, atol=0.0)
    sa, sb = (json.loads((d / "summary.json").read_text()) for d in (whole, killed))
    for name in ("weak_damping", "strong_damping"):
        assert sa[name]["posterior"] == sb[name]["posterior"], name
    print(f"study killed at step {steps_at_kill} of design 2; resumed equals uninterrupted")


def _posterior_file(path):
    from bayescrash.inference.convergence import az

    idata = az.from_netcdf(str(path))
    return {(g, v): np.asarray(idata[g][v]) for g in idata.groups() for v in idata[g].data_vars}


def test_study_help_documents_resume(capsys):
    from bayescrash.cli.study import main

    assert main(["--help"]) == 0
    assert "--resume" in capsys.readouterr().out


def test_concealed_refuses_resume(capsys):
    from bayescrash.cli.study import main

    assert main(["concealed", "--resume"]) == 2
    assert "--resume" in capsys.readouterr().err
