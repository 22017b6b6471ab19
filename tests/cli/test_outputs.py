"""Atomic output folders: staging, swap, manifest, lock (bayescrash/cli/outputs.py)."""

from __future__ import annotations

import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from bayescrash.cli import outputs, runner
from bayescrash.errors import OutputFolderError

ROOT = Path(__file__).resolve().parents[2]

#: A toy command through the real runner: writes N files (slowly), then commits.
TOY = textwrap.dedent(
    """\
    import argparse, sys, time
    from pathlib import Path
    from bayescrash.cli import runner

    def execute(args, parser):
        folder = runner.output(args.out, args)
        for i in range(args.files):
            (folder.stage / f"part{i}.txt").write_text(f"{args.tag} {i}\\n" * 2000)
            time.sleep(args.delay)
        folder.commit()
        return 0

    p = argparse.ArgumentParser()
    p.add_argument("--out", type=Path)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--tag", default="new")
    p.add_argument("--files", type=int, default=5)
    p.add_argument("--delay", type=float, default=0.0)
    sys.exit(runner.run("toy", p, execute))
    """
)


def _toy(tmp_path: Path, *args: str, env: dict | None = None, wait: bool = True):
    script = tmp_path / "toy.py"
    script.write_text(TOY)
    cmd = [sys.executable, str(script), *args]
    full_env = {**os.environ, "PYTHONPATH": str(ROOT), **(env or {})}
    if wait:
        return subprocess.run(cmd, env=full_env, capture_output=True, text=True, timeout=120)
    return subprocess.Popen(cmd, env=full_env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def _tags(out: Path) -> set[str]:
    return {p.read_text().split()[0] for p in out.glob("part*.txt")}


def test_manifest_lists_every_file_with_hash_seed_and_versions(tmp_path):
    out = tmp_path / "out"
    with outputs.output_folder(out, seed=7, argv=["x", "--seed", "7"], inputs=[__file__]) as f:
        (f.stage / "a.txt").write_text("a")
        (f.stage / "sub").mkdir()
        (f.stage / "sub" / "b.txt").write_text("b")
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["files"]) == {"a.txt", "sub/b.txt"}
    assert manifest["seed"] == 7 and manifest["command"][1:] == ["x", "--seed", "7"]
    assert {"bayescrash", "numpy", "emcee", "arviz"} <= set(manifest["versions"])
    assert __file__ in manifest["inputs"]
    assert outputs.verify(out)
    (out / "a.txt").write_text("changed")
    assert not outputs.verify(out)
    assert not list(tmp_path.glob("out.partial-*")) and not (tmp_path / "out.lock").exists()


def test_rerun_removes_stale_files_and_failure_keeps_old_result(tmp_path):
    out = tmp_path / "out"
    with outputs.output_folder(out) as f:
        (f.stage / "figure.png").write_text("old figure")
        (f.stage / "summary.json").write_text("{}")
    with outputs.output_folder(out) as f:
        (f.stage / "summary.json").write_text('{"new": 1}')
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "summary.json"]
    with pytest.raises(RuntimeError), outputs.output_folder(out) as f:
        (f.stage / "summary.json").write_text("half")
        raise RuntimeError("failed mid-run")
    assert json.loads((out / "summary.json").read_text()) == {"new": 1} and outputs.verify(out)
    assert not list(tmp_path.glob("out.partial-*"))


def test_lock_refuses_a_second_run_and_a_stale_lock_is_taken_over(tmp_path):
    out = tmp_path / "out"
    first = outputs.open_output(out)
    with pytest.raises(OutputFolderError, match="another run"):
        outputs.open_output(out)
    first.close()
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    (tmp_path / "out.lock").write_text(f"{dead.pid}\n")
    with outputs.output_folder(out) as f:
        (f.stage / "x").write_text("x")
    assert outputs.verify(out)


def test_second_concurrent_command_exits_2(tmp_path):
    out = tmp_path / "out"
    slow = _toy(tmp_path, "--out", str(out), env={outputs.PAUSE_ENV: "120"}, wait=False)
    try:
        deadline = time.time() + 60
        while not (tmp_path / "out.saving").exists() and time.time() < deadline:
            time.sleep(0.05)
        assert (tmp_path / "out.saving").exists(), "the first run never reached its save point"
        second = _toy(tmp_path, "--out", str(out), "--tag", "second")
        assert second.returncode == 2, second.stderr
        assert "another run" in second.stderr and "Traceback" not in second.stderr
    finally:
        slow.send_signal(signal.SIGKILL)
        slow.wait(10)
    assert not out.exists()  # the first run was killed before its swap: nothing half-written


def test_out_that_is_a_file_or_read_only_fails_at_once(tmp_path):
    afile = tmp_path / "file"
    afile.write_text("x")
    res = _toy(tmp_path, "--out", str(afile))
    assert res.returncode == 2 and "not a folder" in res.stderr and "Traceback" not in res.stderr
    ro = tmp_path / "ro"
    ro.mkdir()
    ro.chmod(0o500)
    try:
        if os.access(ro, os.W_OK):
            pytest.skip("running as root: permissions are not enforced")
        res = _toy(tmp_path, "--out", str(ro / "out"))
        assert res.returncode == 2 and "not writable" in res.stderr
    finally:
        ro.chmod(0o700)


def test_kill_during_save_leaves_the_old_complete_result(tmp_path):
    out = tmp_path / "out"
    assert _toy(tmp_path, "--out", str(out), "--tag", "old").returncode == 0
    proc = _toy(
        tmp_path, "--out", str(out), "--files", "2", env={outputs.PAUSE_ENV: "30"}, wait=False
    )
    marker = tmp_path / "out.saving"
    deadline = time.time() + 60
    while not marker.exists() and time.time() < deadline:
        time.sleep(0.02)
    assert marker.exists(), "the run never reached the save point"
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert _tags(out) == {"old"} and outputs.verify(out)
    # the next run takes over the dead run's lock and cleans its staging folder
    assert _toy(tmp_path, "--out", str(out), "--files", "2").returncode == 0
    assert _tags(out) == {"new"} and outputs.verify(out)
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "part0.txt", "part1.txt"]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith("out")] == ["out"]


def test_kill_at_random_times_leaves_old_or_new_complete_result(tmp_path):
    out = tmp_path / "out"
    assert _toy(tmp_path, "--out", str(out), "--tag", "old", "--files", "8").returncode == 0
    rng = random.Random(14)
    seen = set()
    for _ in range(8):
        proc = _toy(tmp_path, "--out", str(out), "--files", "8", "--delay", "0.01", wait=False)
        time.sleep(rng.uniform(0.0, 0.8))
        proc.send_signal(signal.SIGKILL)
        proc.wait(10)
        tags = _tags(out)
        assert tags in ({"old"}, {"new"}), tags
        assert outputs.verify(out)
        seen.add(tags.pop())
    assert "old" in seen or "new" in seen


def test_bounded_message():
    assert runner.bounded("x" * 10) == "x" * 10
    cut = runner.bounded("y" * 10_000)
    assert len(cut) < 2100 and "more characters" in cut


def test_a_folder_holding_files_no_command_wrote_is_refused_and_kept(tmp_path):
    """The swap deletes the previous folder whole: a folder with a user's own files (or
    an earlier result a user added a file to) is refused before any work, and keeps them;
    an empty folder and an earlier result of a command are written over."""
    out = tmp_path / "out"
    out.mkdir()
    (out / "notes.txt").write_text("mine")
    (out / "data").mkdir()
    (out / "data" / "run.csv").write_text("1,2")
    with pytest.raises(OutputFolderError, match=r"data/run.csv, notes.txt\)"):
        outputs.open_output(out)
    assert (out / "notes.txt").read_text() == "mine" and (out / "data" / "run.csv").exists()
    assert not list(tmp_path.glob("out.partial-*")) and not (tmp_path / "out.lock").exists()
    empty = tmp_path / "empty"
    empty.mkdir()
    with outputs.output_folder(empty) as f:
        (f.stage / "summary.json").write_text("{}")
    with outputs.output_folder(empty) as f:  # an earlier result of its own
        (f.stage / "summary.json").write_text('{"again": 1}')
    assert outputs.verify(empty)
    (empty / "my_edit.md").write_text("a user's file beside the result")
    with pytest.raises(OutputFolderError, match=r"my_edit\.md"):
        outputs.open_output(empty)
    assert json.loads((empty / "summary.json").read_text()) == {"again": 1}


def test_the_current_folder_is_refused_with_exit_2(tmp_path, monkeypatch):
    """``--out .`` would swap the working folder itself away; refused, exit 2."""
    work = tmp_path / "work"
    work.mkdir()
    monkeypatch.chdir(work)
    for out in (".", str(tmp_path)):
        with pytest.raises(OutputFolderError, match="current folder"):
            outputs.open_output(out)
    done = _toy(tmp_path, "--out", ".", "--files", "1")
    assert done.returncode == 2 and "current folder" in done.stderr
