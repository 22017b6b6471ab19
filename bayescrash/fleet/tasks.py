"""One coarse fleet task: one recording in, one table row and a folder of outputs out.

:func:`run_task` runs on a Dask worker (or in-process); it takes a :class:`TaskSpec`
of plain values and paths (nothing large travels to the worker) and returns the
test's row as a flat ``dict``. It never raises for a bad recording: the row then
has its ``error`` set and the rest of the fleet goes on.

Outputs in ``OUT/tests/<test id>/``: ``calibrate`` writes ``posterior.nc`` and
``summary.json``; ``diagnose`` writes ``diagnosis.json``; both write ``row.json``,
the reporter's files and, last, ``done.json`` (:mod:`bayescrash.fleet.cache`).
"""

from __future__ import annotations

import os
import re
import time
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from bayescrash.errors import BayescrashInputError
from bayescrash.fleet.cache import atomic_write, atomic_write_json, write_done
from bayescrash.jsonutil import to_jsonable
from bayescrash.recordings.plausibility import setup_record

#: The tasks a fleet can run.
TASKS = ("calibrate", "diagnose")
#: Environment that keeps BLAS/OpenMP/numba single-threaded in a worker process.
SINGLE_THREAD_ENV = {
    "OMP_NUM_THREADS": "1",
    "OPENBLAS_NUM_THREADS": "1",
    "MKL_NUM_THREADS": "1",
    "NUMBA_NUM_THREADS": "1",
}
#: Statistics of every posterior summary in the table.
STATS = ("mean", "sd", "q05", "q95")
#: Filter of the recorded channel before its pulse metrics (SAE J211 vehicle pulse).
PULSE_CFC = "CFC60"
#: Pulse metrics of the recorded channel copied into the table (``pulse_`` prefix).
PULSE_KEYS = (
    "peak_accel_mps2",
    "peak_time_s",
    "delta_v_mps",
    "dynamic_crush_m",
    "rebound_velocity_mps",
    "clip_3ms_mps2",
    "olc_mps2",
)

#: ``reporter(task, result, summary, out_dir) -> list of file names written``.
Reporter = Callable[[str, object, dict, Path], list]


@dataclass(frozen=True)
class TaskSpec:
    """What one task needs (picklable; travels to the worker).

    Attributes
    ----------
    task : str
        ``"calibrate"`` or ``"diagnose"``.
    test_id : str
    path : str
        The recording (a path the worker can read).
    out_dir : str
        The test's output folder ``OUT/tests/<test id>``.
    digest : str
        Content hash of inputs and settings, stored in the done-marker.
    options : mapping
        ``channels`` (list or None), ``seed``, ``prior``, ``quick``, ``max_steps``,
        ``max_wall_s``.
    reporter : callable, optional
        Writes the per-test report (a module-level function, so it pickles by name).
    """

    task: str
    test_id: str
    path: str
    out_dir: str
    digest: str
    options: Mapping[str, object] = field(default_factory=dict)
    reporter: Reporter | None = None


def single_threaded() -> None:
    """Keep this process's BLAS/OpenMP on one thread (one task per core).

    Only fills in the variables a worker was not started with; the calibration and
    the diagnosis also limit BLAS themselves (``single_threaded_blas``). Numba is
    left alone: its kernels here are serial, and touching its thread pool once it
    is imported (``set_num_threads``, a changed ``NUMBA_NUM_THREADS``) makes its
    next compilation fail; workers get ``NUMBA_NUM_THREADS=1`` at start instead.
    """
    for key, value in SINGLE_THREAD_ENV.items():
        if key != "NUMBA_NUM_THREADS":
            os.environ.setdefault(key, value)


def model_year(*texts: str) -> int | None:
    """A model year written at the start of a vehicle description (``2014 HONDA ...``)."""
    for text in texts:
        m = re.match(r"\s*((?:19|20)\d{2})\b", text or "")
        if m:
            return int(m.group(1))
    return None


def _flatten_stats(row: dict, prefix: str, stats: Mapping[str, Mapping]) -> None:
    for name, s in stats.items():
        for key in STATS:
            if isinstance(s, Mapping) and key in s:
                row[f"{prefix}{name}_{key}"] = float(s[key])


def _ratings(row: dict, summary: Mapping) -> None:
    """Copy ``rating`` entries of a task's JSON, when it has any (scalars only)."""

    def walk(prefix: str, value: object) -> None:
        if isinstance(value, Mapping):
            for k, v in value.items():
                walk(f"{prefix}_{k}", v)
        elif isinstance(value, (str, int, float, bool)) or value is None:
            row[prefix] = value

    for key, value in summary.items():
        if "rating" in str(key):
            walk(key, value)


def _recording_columns(rec, channel_id: str | None) -> dict:
    from bayescrash.signal.cfc import cfc_filter
    from bayescrash.signal.metrics import pulse_metrics

    meta = rec.metadata
    row: dict = {
        "test_number": meta.test_number or "",
        "title": meta.title,
        "vehicle": meta.vehicle,
        "model_year": model_year(meta.vehicle, meta.title),
        "test_mass_kg": float(meta.test_mass_kg),
        "impact_speed_mps": float(meta.impact_speed_mps),
    }
    setup = setup_record(meta)
    # the EV5 code, else the header's own words (ISO-MME Type / Subtype of the test)
    row["test_configuration"] = (setup or {}).get("configuration") or (setup or {}).get(
        "stated_as", ""
    )
    row["setup_findings"] = " | ".join(setup["findings"]) if setup else ""
    cid = channel_id if channel_id is not None else rec.default_channel_id()
    ch = rec.channel(cid)
    row["pulse_channel"] = str(cid)
    # a recording already filtered (metadata.filter) is not filtered again
    cfc = PULSE_CFC if str(meta.filter).lower() == "none" else None
    accel = cfc_filter(ch.values, ch.dt_s, cfc)
    row["pulse_filter"] = cfc or str(meta.filter)
    metrics = pulse_metrics(accel, ch.dt_s, meta.impact_speed_mps, ch.t0_s).as_dict()
    for key in PULSE_KEYS:
        row[f"pulse_{key}"] = float(metrics[key])
    return row


def _options(spec: TaskSpec) -> dict:
    o = {"channels": None, "seed": 0, "prior": "default", "quick": False}
    o.update(spec.options)
    return o


def _calibrate(spec: TaskSpec, out: Path) -> tuple[dict, list[str]]:
    from bayescrash.inference.calibrate import QUICK_SETTINGS, calibrate
    from bayescrash.inference.sampler import SamplerSettings
    from bayescrash.recordings import load_recording

    o = _options(spec)
    base = QUICK_SETTINGS if o["quick"] else SamplerSettings()
    settings = SamplerSettings(
        chunk=min(base.chunk, o.get("max_steps") or base.chunk),
        min_steps=min(base.min_steps, o.get("max_steps") or base.min_steps),
        max_steps=o.get("max_steps") or base.max_steps,
        max_wall_s=o.get("max_wall_s") or base.max_wall_s,
    )
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # non-convergence is a table column, not a warning
        result = calibrate(
            spec.path, o["channels"], o["prior"], seed=o["seed"], sampler=settings, quick=o["quick"]
        )
    s = result.summary
    atomic_write(out / "posterior.nc", lambda tmp: result.idata.to_netcdf(str(tmp)))
    atomic_write_json(out / "summary.json", s)
    outputs = ["posterior.nc", "summary.json"]
    channels = s["channels"]
    rec = load_recording(spec.path, [c["id"] for c in channels])
    row = _recording_columns(rec, channels[0]["id"])
    row["channels"] = ";".join(f"{c['id']}:{c['mass']}" for c in channels)
    _flatten_stats(row, "", s["parameters"])
    _flatten_stats(row, "", s["noise_parameters"])
    row.update(
        converged=bool(s["converged"]),
        rhat_max=float(s["rhat_max"]),
        ess_bulk_min=float(s["ess_bulk_min"]),
        stopped_by=str(s["stopped_by"]),
    )
    fit = s["fit"][channels[0]["name"]]
    row["fit_rmse_mps2"] = float(fit["rmse_mps2"])
    row["fit_rel_rmse"] = float(fit["rmse_mps2"] / max(fit["data_rms_mps2"], 1e-12))
    _ratings(row, s)
    if spec.reporter is not None:
        outputs += list(spec.reporter("calibrate", result, s, out))
    return row, outputs


def _diagnose(spec: TaskSpec, out: Path) -> tuple[dict, list[str]]:
    from bayescrash.diagnosis.run import diagnose_recording
    from bayescrash.propagation.sensor import OCCUPANT_LOADS, SENSOR_METRICS

    o = _options(spec)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        result = diagnose_recording(spec.path, o["channels"], seed=o["seed"])
    s = to_jsonable(result.to_json())
    atomic_write_json(out / "diagnosis.json", s)
    outputs = ["diagnosis.json"]
    fit = result.ranking.baseline
    names = [c.obs.channel_id for c in fit.likelihood.channels]
    row = _recording_columns(result.recording, names[0])
    row["channels"] = ";".join(f"{c.obs.channel_id}:{c.obs.mass}" for c in fit.likelihood.channels)
    _flatten_stats(row, "", s["extended"]["all_parameters"])
    row["verdict"] = s["verdict"]
    row["mechanisms"] = ";".join(s["mechanisms"])
    row["baseline_rmse_mps2"] = float(s["baseline"]["rmse_mps2"])
    row["fit_rmse_mps2"] = float(s["extended"]["rmse_mps2"])
    row["delta_elpd"] = float(s["final_vs_baseline"]["delta_elpd"])
    for key in ("converged", "rhat_max", "ess_bulk_min"):
        if key in s:
            row[key] = s[key]
    _flatten_stats(row, "pred_", s["predicted"].get("spreads", {}))
    _flatten_stats(row, "model_form_", s["predicted"].get("model_form", {}))
    for name, block in s["predicted"].get("at_sensor", {}).items():
        _flatten_stats(row, f"sensor_{name}_", {k: block[k] for k in SENSOR_METRICS})
        _flatten_stats(row, f"model_form_sensor_{name}_", block.get("model_form", {}))
        occupant = block.get("occupant", {})
        _flatten_stats(row, f"occupant_{name}_", {k: occupant[k] for k in OCCUPANT_LOADS
                                                   if k in occupant})  # fmt: skip
    _ratings(row, s)
    if spec.reporter is not None:
        outputs += list(spec.reporter("diagnose", result, s, out))
    return row, outputs


def run_task(spec: TaskSpec) -> dict:
    """Run one test and write its folder; returns its table row.

    Parameters
    ----------
    spec : TaskSpec

    Returns
    -------
    dict
        Flat row: ``test_id``, ``task``, ``path``, recording columns, posterior
        summaries ``<param>_<stat>``, convergence flags, pulse metrics, ratings when
        the task's JSON has them, ``wall_s``, ``error`` (``""`` when the test ran),
        ``worker_pid``. A bad recording gives a row with ``error`` set (and, since
        rerunning cannot help, a done-marker); any other failure gives an error row
        without a marker, so a rerun tries again.
    """
    if spec.task not in TASKS:
        raise ValueError(f"unknown fleet task {spec.task!r}; choose from {TASKS}")
    single_threaded()
    start = time.perf_counter()
    out = Path(spec.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    (out / "done.json").unlink(missing_ok=True)  # incomplete until written again
    head = {"test_id": spec.test_id, "task": spec.task, "path": spec.path}
    try:
        run = _calibrate if spec.task == "calibrate" else _diagnose
        body, outputs = run(spec, out)
        error, final = "", True
    except Exception as exc:
        body, outputs = {}, []
        error = f"{type(exc).__name__}: {exc}".strip()
        final = isinstance(exc, BayescrashInputError)
        (out / "error.txt").write_text(traceback.format_exc())
    row = {**head, **body, "wall_s": time.perf_counter() - start, "error": error}
    row["worker_pid"] = os.getpid()
    row = {k: (None if isinstance(v, float) and not np.isfinite(v) else v) for k, v in row.items()}
    atomic_write_json(out / "row.json", row)
    if final:
        write_done(out, spec.digest, row, [*outputs, "row.json"])
    return row
