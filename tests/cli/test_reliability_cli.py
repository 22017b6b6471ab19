"""The commands on hostile options, output folders and real data (docs/reliability.md)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from bayescrash.cli import outputs
from bayescrash.cli.calibrate import main as calibrate
from bayescrash.cli.diagnose import main as diagnose
from bayescrash.cli.study import main as study
from bayescrash.recordings import write_recording_csv

ROOT = Path(__file__).resolve().parents[2]
TIMING = ("wall_s", "sampling_wall_s", "ess_bulk_per_s", "processes")  # the machine's


@pytest.fixture(scope="module")
def csv_path(tmp_path_factory, make_pulse):
    rec = make_pulse(4, masses=("m2",))
    path, _ = write_recording_csv(rec, tmp_path_factory.mktemp("rec") / "pulse.csv")
    return path


@pytest.mark.parametrize(
    ("options", "words"),
    [
        (["--seed", "-1"], "--seed"),
        (["--seed", "99999999999999999999999"], "--seed"),
        (["--cfc", "123"], "--cfc"),
        (["--max-steps", "0"], "--max-steps"),
        (["--max-wall", "-1"], "--max-wall"),
        (["--max-wall", "nan"], "--max-wall"),
        (["--walkers", "2"], "--walkers"),
    ],
)
def test_option_ranges_exit_2_before_any_work(csv_path, tmp_path, capsys, options, words):
    start = time.perf_counter()
    assert calibrate([str(csv_path), "--out", str(tmp_path / "o"), *options]) == 2
    err = capsys.readouterr().err
    assert words in err and "Traceback" not in err
    assert time.perf_counter() - start < 5 and not (tmp_path / "o").exists()


def test_seed_range_is_checked_by_every_command(tmp_path, capsys):
    assert diagnose(["x.csv", "--seed", "-1", "--out", str(tmp_path / "d")]) == 2
    assert study(["damping", "--seed", "-5", "--out", str(tmp_path / "s")]) == 2
    assert capsys.readouterr().err.count("--seed") == 2


def test_out_that_is_a_file_fails_at_once_in_every_command(csv_path, tmp_path, capsys):
    afile = tmp_path / "a_file"
    afile.write_text("x")
    assert calibrate([str(csv_path), "--out", str(afile)]) == 2
    assert diagnose([str(csv_path), "--out", str(afile)]) == 2
    assert study(["damping", "--quick", "--out", str(afile)]) == 2
    err = capsys.readouterr().err
    assert err.count("not a folder") == 3 and "Traceback" not in err


def test_wall_capped_runs_with_one_seed_agree(csv_path, tmp_path):
    summaries = []
    for name in ("a", "b"):
        out = tmp_path / name
        args = [str(csv_path), "--quick", "--max-wall", "0.001", "--no-figures", "--seed", "2"]
        assert calibrate([*args, "--out", str(out)]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["stopped_by"] == "max_wall_s" and "--max-steps" in s["reproduce"]
        summaries.append({k: v for k, v in s.items() if k not in TIMING})
    assert summaries[0] == summaries[1]


def test_kill_during_save_then_rerun_without_figures(csv_path, tmp_path):
    out = tmp_path / "out"
    base = [str(csv_path), "--quick", "--max-steps", "400", "--seed", "1", "--out", str(out)]
    assert calibrate(base) == 0
    before = {p.name for p in out.iterdir()}
    assert any(n.endswith(".png") for n in before) and outputs.verify(out)
    env = {**os.environ, "PYTHONPATH": str(ROOT), outputs.PAUSE_ENV: "60"}
    cmd = [sys.executable, "-m", "bayescrash.calibrate", *base, "--no-figures", "--seed", "9"]
    proc = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    marker = tmp_path / "out.saving"
    deadline = time.time() + 300
    while not marker.exists() and time.time() < deadline and proc.poll() is None:
        time.sleep(0.05)
    assert marker.exists(), "the run never reached its save point"
    proc.send_signal(signal.SIGKILL)
    proc.wait(10)
    assert {p.name for p in out.iterdir()} == before and outputs.verify(out)  # old, complete
    assert calibrate([*base, "--no-figures"]) == 0
    after = {p.name for p in out.iterdir()}
    assert after == {"manifest.json", "posterior.nc", "summary.json"} and outputs.verify(out)
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["seed"] == 1 and str(csv_path) in manifest["inputs"]


def test_v10146_engine_channel_alone_runs(v10146_path, tmp_path):
    out = tmp_path / "v95"
    args = [str(v10146_path), "--channel", "95:m1", "--quick", "--no-figures", "--out", str(out)]
    assert calibrate(args) == 0
    assert json.loads((out / "summary.json").read_text())["n_steps"] >= 300
