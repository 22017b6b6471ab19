"""The concealed-effect study: run the diagnosis on every recording and score it.

Only this module reads the ``NAME.truth.json`` files. See
docs/diagnosis.md#concealed-effect-study.
"""

from __future__ import annotations

import json
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import TYPE_CHECKING

from bayescrash.errors import BayescrashInputError
from bayescrash.model.physics import candidate_names

if TYPE_CHECKING:
    from bayescrash.inference.sampler import SamplerSettings

#: Verdicts a concealed case can have: none or a built-in diagnosis candidate.
LABELS: tuple[str, ...] = ("none", *candidate_names())


#: Channel selections of the study: the recording's primary accelerometer, or every
#: accelerometer its sidecar assigns to a mass.
CHANNEL_SELECTIONS: tuple[str, ...] = ("all", "primary")


def mapped_channels(path: str | Path) -> list[str] | None:
    """Every acceleration channel the sidecar's ``sensor_mass`` table assigns a mass.

    Returns choices such as ``["body:m2", "engine:m1"]``, or None (the primary
    accelerometer) when the sidecar gives one mass for every channel.
    """
    from bayescrash.recordings import load_recording

    rec = load_recording(path)
    table = rec.metadata.sensor_mass
    if isinstance(table, str):
        return None
    chosen = [
        f"{c.id}:{table[c.id]}"
        for c in rec.channels.values()
        if c.quantity == "acceleration" and c.id in table
    ]
    return chosen or None


def _diagnose_one(args: tuple[str, int, bool, SamplerSettings | None, str, bool]) -> dict:
    """Diagnose one recording (runs in a worker process); returns a flat result."""
    path, seed, pairs, posterior, selection, contact_bound = args
    import warnings

    from bayescrash.diagnosis.run import diagnose_recording
    from bayescrash.jsonutil import to_jsonable

    warnings.simplefilter("ignore")
    start = time.perf_counter()
    try:
        channels = mapped_channels(path) if selection == "all" else None
        caps = {} if posterior is None else {"posterior": posterior}
        result = diagnose_recording(
            path, channels=channels, seed=seed, pairs=pairs, contact_bound=contact_bound, **caps
        )
    except Exception as exc:  # one failed recording is scored as a miss; the rest go on
        summary = {"verdict": "error", "mechanisms": [], "candidates": [],
                   "error": f"{type(exc).__name__}: {exc}"}  # fmt: skip
    else:
        summary = to_jsonable(result.to_json())
    summary["wall_s"] = time.perf_counter() - start
    return {"name": Path(path).stem, "summary": summary}


def true_mechanisms(truth: dict) -> list[str]:
    """The mechanisms a truth file says were added, in either set format.

    ``data/concealed`` (made with the candidates' code) writes ``"mechanism"`` (one name
    or ``"none"``); ``data/truth`` (the independent truthsim) writes ``"mechanisms"``, a
    list that may hold two names.
    """
    if "mechanisms" in truth:
        return [str(m) for m in truth["mechanisms"]]
    mech = truth.get("mechanism") or "none"
    return [] if mech == "none" else [mech]


def score(results: list[dict], data_dir: Path) -> dict:
    """Confusion matrix, accuracy, false alarms and parameter coverage against truth files.

    Recordings with at most one true mechanism enter the confusion matrix and the top-1
    accuracy (``none`` cases included, as the landed figures always were; a diagnosis
    that failed counts as a miss and is listed under ``errors``;
    ``top1_single_mechanism`` leaves them out). Recordings with two or more are scored
    apart: ``both_found`` when every true mechanism is among the diagnosis's
    ``mechanisms``, ``any_found`` when at least one is.
    """
    confusion = {t: dict.fromkeys(LABELS, 0) for t in LABELS}
    rows, multi, errors, covered, n_params = [], [], [], 0, 0
    for res in results:
        truth = json.loads((data_dir / f"{res['name']}.truth.json").read_text())
        mechs = true_mechanisms(truth)
        summary = res["summary"]
        verdict = summary["verdict"]
        if len(mechs) > 1:
            found = set(summary.get("mechanisms") or [])
            multi.append(
                {
                    "name": res["name"],
                    "truth": "+".join(mechs),
                    "mechanisms": sorted(found),
                    "both_found": set(mechs) <= found,
                    "any_found": bool(set(mechs) & found),
                    "wall_s": summary["wall_s"],
                }
            )
            continue
        true_mech = mechs[0] if mechs else "none"
        if verdict == "error":
            errors.append({"name": res["name"], "truth": true_mech, "error": summary["error"]})
        else:
            confusion[true_mech][verdict] += 1
        row = {
            "name": res["name"],
            "truth": true_mech,
            "verdict": verdict,
            "correct": verdict == true_mech,
            "wall_s": summary["wall_s"],
        }
        if verdict == true_mech and true_mech != "none":
            post = summary["extended"]["parameters"]
            for pname, value in (truth.get("mechanism_parameters") or {}).items():
                if pname in post:
                    inside = post[pname]["q05"] <= value <= post[pname]["q95"]
                    covered += inside
                    n_params += 1
                    row[f"{pname}_covered"] = bool(inside)
        best = summary["candidates"][0] if summary["candidates"] else {}
        row["best_candidate"] = best.get("mechanism")
        row["best_form"] = best.get("extension")
        row["best_log_bf"] = best.get("delta_log_evidence")
        row["best_delta_elpd"] = best.get("delta_elpd")
        row["best_delta_elpd_se"] = best.get("delta_elpd_se")
        rows.append(row)
    n = len(rows)
    none_rows = [r for r in rows if r["truth"] == "none"]
    single = [r for r in rows if r["truth"] != "none"]
    return {
        "n_recordings": n,
        "top1_accuracy": sum(r["correct"] for r in rows) / n if n else float("nan"),
        "top1_single_mechanism": (
            sum(r["correct"] for r in single) / len(single) if single else float("nan")
        ),
        "n_single_mechanism": len(single),
        "false_alarms": sum(r["verdict"] != "none" for r in none_rows),
        "n_no_mechanism": len(none_rows),
        "parameter_coverage": covered / n_params if n_params else float("nan"),
        "n_parameters_scored": n_params,
        "confusion": confusion,
        "rows": rows,
        "n_multi_mechanism": len(multi),
        "both_found": sum(r["both_found"] for r in multi),
        "any_found": sum(r["any_found"] for r in multi),
        "multi_rows": multi,
        "errors": errors,
    }


def confusion_markdown(scores: dict) -> str:
    """The confusion matrix as a Markdown table (rows: truth, columns: verdict)."""
    used = [
        lab
        for lab in LABELS
        if any(scores["confusion"][t][lab] for t in LABELS)
        or any(scores["confusion"][lab].values())
    ]
    short = {lab: lab.replace("_", " ") for lab in used}
    head = "| truth \\ verdict | " + " | ".join(short[c] for c in used) + " |"
    sep = "|---" * (len(used) + 1) + "|"
    body = [
        f"| {short[t]} | " + " | ".join(str(scores["confusion"][t][c]) for c in used) + " |"
        for t in used
        if any(scores["confusion"][t].values())
    ]
    coverage = (
        f"{100 * scores['parameter_coverage']:.0f}% ({scores['n_parameters_scored']} parameters)"
        if scores["n_parameters_scored"]
        else "not scored (the truth files name no candidate parameters)"
    )
    tail = (
        f"\n\nTop-1 accuracy {100 * scores['top1_accuracy']:.0f}% "
        f"({sum(r['correct'] for r in scores['rows'])}/{scores['n_recordings']}), "
        f"false alarms {scores['false_alarms']}/{scores['n_no_mechanism']} on the "
        f"no-mechanism recordings, parameter coverage {coverage}."
    )
    if scores.get("n_multi_mechanism"):
        tail += (
            f" Two-mechanism recordings: both found in {scores['both_found']}/"
            f"{scores['n_multi_mechanism']}, at least one in {scores['any_found']}/"
            f"{scores['n_multi_mechanism']}."
        )
    return "\n".join([head, sep, *body]) + tail


def write_scores(results: list[dict], data_dir: Path, out_dir: Path, extra: dict) -> dict:
    """Score ``results`` and write summary.json, diagnoses.json and confusion.md."""
    scores = {**score(results, data_dir), **extra, "data_dir": str(data_dir)}
    out_dir.mkdir(parents=True, exist_ok=True)
    (out_dir / "summary.json").write_text(json.dumps(scores, indent=2, default=float) + "\n")
    (out_dir / "diagnoses.json").write_text(json.dumps(results, indent=1, default=float) + "\n")
    (out_dir / "confusion.md").write_text(confusion_markdown(scores) + "\n")
    return scores


def rescore(out_dir: Path, data_dir: Path) -> dict:
    """Score the diagnoses saved by an earlier run again (e.g. after a scoring fix)."""
    results = json.loads((out_dir / "diagnoses.json").read_text())
    old = json.loads((out_dir / "summary.json").read_text())
    return write_scores(results, data_dir, out_dir, {"wall_s": old["wall_s"], "mode": old["mode"]})


def run_concealed(
    data_dir: Path,
    out_dir: Path,
    seed: int,
    jobs: int,
    limit: int | None,
    pairs: bool = True,
    posterior: SamplerSettings | None = None,
    channels: str = "all",
    contact_bound: bool = False,
) -> dict:
    """Diagnose every scorable recording in ``data_dir``; write the scores into ``out_dir``.

    ``pairs``, ``posterior`` and ``contact_bound`` are passed to
    :func:`~bayescrash.diagnosis.run.diagnose_recording` (the second step; the caps of
    the reported model's run: None for the default long ones, ``--short-final`` passes
    the scoring caps; first contact bounded by the recording's departure from its
    pre-contact noise).
    ``channels`` is one of :data:`CHANNEL_SELECTIONS`: ``"all"`` diagnoses each
    recording on every accelerometer its sidecar maps to a mass
    (:func:`mapped_channels`), ``"primary"`` on its primary accelerometer only.

    A recording is scorable when ``NAME.csv`` has its sidecar ``NAME.json`` and its
    truth file ``NAME.truth.json`` (read only for scoring, after every diagnosis).
    """
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise BayescrashInputError(f"concealed set {data_dir}: no such folder")
    paths = sorted(
        p
        for p in data_dir.glob("*.csv")
        if p.with_suffix(".json").exists() and p.with_suffix(".truth.json").exists()
    )[:limit]
    if not paths:
        raise BayescrashInputError(
            f"no scorable recordings in {data_dir} (NAME.csv with NAME.json and NAME.truth.json)"
        )
    if channels not in CHANNEL_SELECTIONS:
        raise BayescrashInputError(
            f"channels must be one of {', '.join(CHANNEL_SELECTIONS)}, got {channels!r}"
        )
    tasks = [(str(p), seed, pairs, posterior, channels, contact_bound) for p in paths]
    start = time.perf_counter()
    out_dir.mkdir(parents=True, exist_ok=True)
    log = out_dir / "diagnoses.jsonl"  # one line per finished recording, as they finish
    log.write_text("")
    if jobs > 1:
        with ProcessPoolExecutor(max_workers=jobs) as pool:
            results = list(_progress(pool.map(_diagnose_one, tasks), len(tasks), log))
    else:
        results = list(_progress(map(_diagnose_one, tasks), len(tasks), log))
    mode = (
        ("pairs weighed" if pairs else "first step only")
        + (
            ", full-length reported posteriors"
            if posterior is None
            else f", reported posteriors capped at {posterior.max_steps} steps"
        )
        + (", every mapped accelerometer" if channels == "all" else ", primary accelerometer")
        + (", first contact bounded" if contact_bound else "")
    )
    return write_scores(
        results, data_dir, out_dir, {"wall_s": time.perf_counter() - start, "mode": mode}
    )


def _progress(iterable, total, log: Path):
    for i, item in enumerate(iterable, 1):
        with log.open("a") as fh:
            fh.write(json.dumps(item, default=float) + "\n")
        print(
            f"  [{i}/{total}] {item['name']}: {item['summary']['verdict']} "
            f"({item['summary']['wall_s']:.0f} s)",
            file=sys.stderr,
            flush=True,
        )
        yield item


__all__ = [
    "LABELS",
    "confusion_markdown",
    "rescore",
    "run_concealed",
    "score",
    "true_mechanisms",
]
