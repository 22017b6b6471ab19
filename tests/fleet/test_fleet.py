"""Fleet runs on dask.distributed: the table, the error row, resume, a killed worker."""

from __future__ import annotations

import json
import os
import signal
import threading
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from bayescrash.errors import BayescrashInputError
from bayescrash.fleet import expand_inputs, run_fleet
from bayescrash.fleet.cache import content_hash, read_done
from bayescrash.fleet.table import to_frame, write_table
from bayescrash.recordings import write_recording_csv

#: Tiny sampler runs: the fleet machinery is under test, not the sampler.
OPTIONS = {"quick": True, "max_steps": 200, "max_wall_s": 5.0}


def _fleet(folder: Path, make_pulse, n_good: int = 7) -> Path:
    """``n_good`` short synthetic CSV recordings (different k1) and one corrupt one."""
    folder.mkdir(parents=True, exist_ok=True)
    for i in range(n_good):
        theta = (1.6e6 + 1.5e5 * i, 1.48e6, 9e4, 5e3)
        write_recording_csv(make_pulse(i, theta=theta, n_samples=1500), folder / f"t{i:02d}.csv")
    (folder / "broken.csv").write_text("time_s,accel_mps2\n0.0,1.0\nnot,a number\n")
    sidecar = {"test_mass_kg": 1719, "impact_speed_mps": 15.9}
    (folder / "broken.json").write_text(json.dumps(sidecar))
    return folder


def test_expand_inputs_folders_lists_and_ids(tmp_path, make_pulse):
    a, b = tmp_path / "a", tmp_path / "b" / "deep"
    b.mkdir(parents=True)
    a.mkdir()
    write_recording_csv(make_pulse(0, n_samples=800), a / "x.csv")
    write_recording_csv(make_pulse(1, n_samples=800), b / "x.csv")
    (tmp_path / "list.txt").write_text("# two tests\nb/deep/x.csv\n\na/x.csv  # again\n")
    tests = expand_inputs([tmp_path / "list.txt", a])  # a/x.csv given twice: counted once
    assert [t.test_id for t in tests] == ["x", "x-2"]
    assert tests[0].path == (b / "x.csv").resolve()
    assert [p.name for p in tests[1].files] == ["x.csv", "x.json"]
    assert [t.test_id for t in expand_inputs([tmp_path])] == ["x", "x-2"]
    with pytest.raises(BayescrashInputError):
        expand_inputs([tmp_path / "missing"])
    with pytest.raises(BayescrashInputError):
        expand_inputs([tmp_path / "b" / "deep" / "x.json"])  # a sidecar alone is no recording


def test_content_hash_covers_files_and_settings(tmp_path):
    f = tmp_path / "r.csv"
    f.write_text("1")
    h = content_hash([f], {"task": "calibrate", "seed": 0})
    assert h == content_hash([f], {"seed": 0, "task": "calibrate"})
    assert h != content_hash([f], {"task": "calibrate", "seed": 1})
    f.write_text("2")
    assert h != content_hash([f], {"task": "calibrate", "seed": 0})


def test_table_stores_mixed_rating_columns(tmp_path):
    rows = [
        {"test_id": "b", "error": "", "rating": 0.8, "k1_mean": 1.0},
        {"test_id": "a", "error": "RecordingError: bad", "rating": "poor"},
    ]
    write_table(rows, tmp_path)
    df = pd.read_parquet(tmp_path / "fleet.parquet")
    assert list(df["test_id"]) == ["a", "b"]
    assert list(df.columns[:3]) == ["test_id", "error", "rating"]
    assert list(df["rating"]) == ["poor", "0.8"]
    assert list(df["error"]) == ["RecordingError: bad", ""]
    assert pd.read_csv(tmp_path / "fleet.csv").shape == (2, 4)
    assert to_frame([]).empty


def test_fleet_of_eight_on_two_workers_table_error_row_and_rerun(tmp_path, make_pulse):
    from bayescrash.report.fleet import write_fleet_report

    inputs, out = _fleet(tmp_path / "in", make_pulse), tmp_path / "out"
    run = run_fleet([inputs], "calibrate", out, OPTIONS, workers=2, progress=False,
                    fleet_reporter=write_fleet_report)  # fmt: skip
    assert run.n_run == 8 and run.n_skipped == 0 and run.n_failed == 1
    assert run.dashboard.startswith("http")
    df = pd.read_parquet(out / "fleet.parquet")
    assert len(df) == 8 and sorted(df["test_id"]) == ["broken"] + [f"t{i:02d}" for i in range(7)]
    bad = df.set_index("test_id").loc["broken"]
    assert bad["error"].startswith("RecordingError") and "broken.csv" in bad["error"]
    good = df[df["test_id"] != "broken"]
    assert (good["error"] == "").all()
    for col in ("k1_mean", "k1_sd", "k1_q05", "k1_q95", "c2_mean", "test_mass_kg",
                "impact_speed_mps", "pulse_peak_accel_mps2", "pulse_olc_mps2", "rhat_max",
                "ess_bulk_min", "wall_s"):  # fmt: skip
        assert np.isfinite(good[col].to_numpy(float)).all(), col
    assert (good["channels"] == "m2:m2").all() and set(good["converged"]) <= {True, False}
    assert (good["k1_q05"] < good["k1_mean"]).all() and (good["k1_mean"] < good["k1_q95"]).all()
    # two worker processes shared the work
    assert good["worker_pid"].nunique() == 2
    # k1 was varied across the fleet: the calibrated means follow it
    k1 = good.sort_values("test_id")["k1_mean"].to_numpy()
    assert np.corrcoef(np.arange(7), k1)[0, 1] > 0.5
    # the posteriors along a test dimension
    import arviz as az

    post = az.from_netcdf(out / "posteriors.nc").posterior
    assert list(post["test"].values) == [f"t{i:02d}" for i in range(7)]
    assert post["k1"].dims[:1] == ("test",)
    assert np.allclose(post["k1"].mean(("chain", "draw")).values, k1, rtol=1e-9)
    assert (out / "report.html").is_file() and "broken" in (out / "report.html").read_text()
    assert (out / "fleet.csv").is_file()
    markers = {p: p.stat().st_mtime_ns for p in out.glob("tests/*/done.json")}
    assert len(markers) == 8  # a bad recording is final too: rerunning cannot help
    assert read_done(out / "tests" / "t00", "not the hash") is None

    # rerun: nothing computed, no cluster started, the same table
    again = run_fleet([inputs], "calibrate", out, OPTIONS, workers=2, progress=False)
    assert again.n_run == 0 and again.n_skipped == 8 and again.dashboard == ""
    assert {p: p.stat().st_mtime_ns for p in markers} == markers
    pd.testing.assert_frame_equal(pd.read_parquet(out / "fleet.parquet"), df)

    # a changed recording and an incomplete folder run again, the rest are kept
    write_recording_csv(make_pulse(99, n_samples=1500), inputs / "t03.csv")
    (out / "tests" / "t05" / "posterior.nc").unlink()
    third = run_fleet([inputs], "calibrate", out, OPTIONS, workers=1, progress=False)
    assert third.n_run == 2 and third.n_skipped == 6


def _kill_a_busy_worker(address: str, killed: dict, stop: threading.Event) -> None:
    """Wait until some worker runs a fleet task, then SIGKILL that worker's process."""
    from distributed import Client

    with Client(address, timeout=30, set_as_default=False) as client:
        pids = client.run(os.getpid)
        while not stop.is_set():
            busy = {w: keys for w, keys in client.processing().items() if keys}
            if busy:
                worker, keys = next(iter(busy.items()))
                time.sleep(0.5)  # fresh workers spend seconds importing: still mid-task
                os.kill(pids[worker], signal.SIGKILL)
                killed.update(pid=pids[worker], keys=list(keys), at_ns=time.time_ns())
                return
            time.sleep(0.05)


def test_a_worker_killed_mid_task_is_replaced_and_the_fleet_completes(tmp_path, make_pulse):
    from distributed import LocalCluster

    inputs = _fleet(tmp_path / "in", make_pulse, n_good=4)
    killed: dict = {}
    stop = threading.Event()
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=":0") as cluster:  # fmt: skip
        killer = threading.Thread(
            target=_kill_a_busy_worker, args=(cluster.scheduler_address, killed, stop)
        )
        killer.start()
        try:
            run = run_fleet([inputs], "calibrate", tmp_path / "out", OPTIONS,
                            scheduler=cluster.scheduler_address, progress=False)  # fmt: skip
        finally:
            stop.set()
            killer.join(timeout=60)
    assert killed, "the test never saw a busy worker to kill"
    df = pd.read_parquet(tmp_path / "out" / "fleet.parquet")
    assert len(df) == 5 and run.n_failed == 1
    assert (df[df["test_id"] != "broken"]["error"] == "").all()
    # the tests queued on the killed worker that it had not finished when it was killed were
    # retried and finished on a live worker; whatever kept the dead worker's pid (the corrupt
    # recording fails at once, maybe during the half-second wait) was finished before the kill
    keys = killed["keys"]
    queued = [t for t in df["test_id"] if any(f"bayescrash-fleet-{t}-" in k for k in keys)]
    done_ns = {
        t: (tmp_path / "out" / "tests" / t / "done.json").stat().st_mtime_ns for t in df["test_id"]
    }
    rerun = [t for t in queued if done_ns[t] > killed["at_ns"]]
    assert rerun, (killed, done_ns)
    pid = df.set_index("test_id")["worker_pid"]
    assert killed["pid"] not in set(pid.loc[rerun])
    assert all(done_ns[t] <= killed["at_ns"] for t in pid.index[pid == killed["pid"]])
    assert len(list((tmp_path / "out").glob("tests/*/done.json"))) == 5


def test_fleet_command_usage_errors(tmp_path, capsys):
    from bayescrash.cli.main import main

    assert main(["fleet", "--help"]) == 0
    assert "dask scheduler" in capsys.readouterr().out
    assert main(["fleet", str(tmp_path / "missing")]) == 2
    assert "no such file" in capsys.readouterr().err
    (tmp_path / "empty").mkdir()
    assert main(["fleet", str(tmp_path / "empty")]) == 2
    assert main(["fleet", str(tmp_path), "--task", "nonsense"]) == 2
    assert main(["fleet", str(tmp_path), "--workers", "0"]) == 2


def test_fleet_command_end_to_end(tmp_path, make_pulse):
    import subprocess
    import sys

    inputs = _fleet(tmp_path / "in", make_pulse, n_good=2)
    out = tmp_path / "out"
    argv = [sys.executable, "-m", "bayescrash", "fleet", str(inputs), "--task", "calibrate",
            "--quick", "--max-steps", "200", "--max-wall", "5", "--workers", "1",
            "--out", str(out), "--no-progress"]  # fmt: skip
    done = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert done.returncode == 1, done.stderr  # one test failed: its row says why
    assert "dask dashboard: http" in done.stdout and "FAILED broken: RecordingError" in done.stdout
    assert "3 tests: 3 run now, 0 already complete, 1 with an error" in done.stdout
    for name in ("fleet.parquet", "fleet.csv", "posteriors.nc", "report.html"):
        assert (out / name).is_file(), name
    assert (out / "tests" / "t00" / "report.html").is_file()
    again = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert "0 run now, 3 already complete" in again.stdout and "dashboard" not in again.stdout


@pytest.mark.slow
def test_diagnose_fleet_rows_carry_verdict_mechanisms_and_predictions(tmp_path, make_pulse):
    from bayescrash.report.fleet import write_fleet_report, write_test_report

    inputs = _fleet(tmp_path / "in", make_pulse, n_good=1)
    run = run_fleet([inputs], "diagnose", tmp_path / "out", {"seed": 0}, workers=2,
                    progress=False, reporter=write_test_report,
                    fleet_reporter=write_fleet_report)  # fmt: skip
    rows = {r["test_id"]: r for r in run.rows}
    assert rows["broken"]["error"] and rows["t00"]["error"] == ""
    good = rows["t00"]
    assert good["verdict"] in ("none", *good["mechanisms"].split(";"))
    for key in ("k1_mean", "k1_q95", "pred_barrier_force_peak_N_mean", "fit_rmse_mps2"):
        assert np.isfinite(good[key]), key
    # a compartment-channel fit: the barrier force peak with the model-form allowance
    assert good["model_form_barrier_force_peak_N_q05"] <= good["pred_barrier_force_peak_N_q05"]
    assert good["model_form_barrier_force_peak_N_q95"] >= good["pred_barrier_force_peak_N_q95"]
    # and the compartment sensor's permanent crush with its allowance
    crush = [k[: -len("_q05")] for k in good if k.startswith("model_form_sensor_")
             and k.endswith("crush_at_rebound_end_m_q05")]  # fmt: skip
    assert len(crush) == 1, sorted(good)
    sensor = crush[0].replace("model_form_sensor_", "sensor_")
    assert good[f"{crush[0]}_q05"] <= good[f"{sensor}_q05"]
    assert good[f"{crush[0]}_q95"] > good[f"{sensor}_q95"]
    # and the occupant on that channel's pulse
    chest = sensor.replace("sensor_", "occupant_").replace(
        "crush_at_rebound_end_m", "chest_decel_peak_mps2"
    )
    assert 0 < good[f"{chest}_q05"] < good[f"{chest}_mean"] < good[f"{chest}_q95"]
    assert (tmp_path / "out" / "tests" / "t00" / "diagnosis.json").is_file()
    assert (tmp_path / "out" / "tests" / "t00" / "report.html").is_file()
    assert "Mechanisms found" in (tmp_path / "out" / "report.html").read_text()
