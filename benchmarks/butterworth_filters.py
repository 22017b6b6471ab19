"""A sensor filter from a generator the candidates do not share: causal Butterworth filters.

The ``sensor_filter`` candidate is a first-order lag; truthsim hides a compliant mount
and ``data/concealed`` the candidates' own lag. A recording that was low-pass filtered
digitally is more likely to have met a Butterworth filter of higher order. This script
takes the no-mechanism cars of a truthsim concealed set (default: the development set
``data/truth-dev/concealed``, seed 77; never the report set), passes every channel of
each through ``scipy.signal.lfilter`` with a causal Butterworth design (started at rest
on the first 5 ms' mean, as a sensor at rest), writes the filtered recordings with
truth files naming ``sensor_filter``, and runs the concealed study on them
(docs/physics.md#sensor_filter--the-recording-lags-and-smooths-the-true-motion).

It also prints each filter's gain and group delay at 10, 30 and 60 Hz (the band that
survives CFC60): where the gain is 1, a filter is a pure delay there, which the
accelerations cannot tell from a time offset.

    python benchmarks/butterworth_filters.py [--set DIR] [--out DIR] [--jobs N] [--contact-bound]

Results: ``benchmarks/results/decision/butterworth_dev.json`` (the study's summary;
``butterworth_dev_contact_bound.json`` with ``--contact-bound``, which bounds first
contact by each recording's departure from its pre-contact noise).
"""

from __future__ import annotations

import argparse
import datetime
import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
from scipy import signal

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_SET = ROOT / "data" / "truth-dev" / "concealed"
RESULTS = ROOT / "benchmarks" / "results" / "decision"
#: (order, cut-off Hz) of the causal Butterworth designs applied.
FILTERS = ((2, 100.0), (4, 150.0))
#: Frequencies (Hz) at which gain and group delay are reported.
BAND_HZ = (10.0, 30.0, 60.0)
REST_S = 0.005
#: Sample rate (Hz) at which the designs' gain and delay are reported (truthsim's).
REPORT_FS_HZ = 1.0e4


def filter_response(order: int, cutoff_hz: float, fs: float) -> dict:
    """Gain and group delay (ms) of the digital design at :data:`BAND_HZ`."""
    b, a = signal.butter(order, cutoff_hz, fs=fs)
    _, delay = signal.group_delay((b, a), w=list(BAND_HZ), fs=fs)
    _, h = signal.freqz(b, a, worN=list(BAND_HZ), fs=fs)
    return {
        "gain": np.abs(h).round(4).tolist(),
        "group_delay_ms": (delay / fs * 1e3).round(3).tolist(),
    }


def write_filtered_set(source: Path, out: Path) -> list[str]:
    """Write every no-mechanism car of ``source`` through each of :data:`FILTERS` into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    names = []
    for truth_path in sorted(source.glob("*.truth.json")):
        truth = json.loads(truth_path.read_text())
        if truth.get("mechanisms"):
            continue
        stem = truth_path.name.removesuffix(".truth.json")
        data = pd.read_csv(source / f"{stem}.csv")
        meta = json.loads((source / f"{stem}.json").read_text())
        t = data["time_s"].to_numpy()
        fs = 1.0 / float(np.median(np.diff(t)))
        for order, cutoff in FILTERS:
            b, a = signal.butter(order, cutoff, fs=fs)
            filtered = data.copy()
            for col in data.columns[1:]:
                x = data[col].to_numpy()
                rest = x[t < t[0] + REST_S].mean()
                filtered[col], _ = signal.lfilter(b, a, x, zi=signal.lfilter_zi(b, a) * rest)
            name = f"bw{order}_{int(cutoff)}_{stem}"
            filtered.to_csv(out / f"{name}.csv", index=False, float_format="%.6g")
            how = f"causal Butterworth order {order} at {cutoff:g} Hz (scipy lfilter)"
            meta_out = dict(meta, title=name, source=f"{meta.get('source', stem)} + {how}")
            (out / f"{name}.json").write_text(json.dumps(meta_out, indent=1))
            truth_out = dict(truth, name=name, mechanisms=["sensor_filter"], filter=how)
            (out / f"{name}.truth.json").write_text(json.dumps(truth_out, indent=1))
            names.append(name)
    return names


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--set", type=Path, default=DEFAULT_SET, help="truthsim concealed set")
    parser.add_argument("--out", type=Path, default=ROOT / "reports" / "butterworth")
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--contact-bound", action="store_true", help="diagnose with the bound")
    parser.add_argument("--result", type=Path, default=None, help="result file (see above)")
    args = parser.parse_args(argv)
    suffix = "_contact_bound" if args.contact_bound else ""
    args.result = args.result or RESULTS / f"butterworth_dev{suffix}.json"
    if not args.set.is_dir():
        print(f"no such set: {args.set} (python -m truthsim.make_sets --set concealed "
              "--seed 77 --out data/truth-dev/concealed)", file=sys.stderr)  # fmt: skip
        return 2
    responses = {f"order {o} at {c:g} Hz": filter_response(o, c, REPORT_FS_HZ) for o, c in FILTERS}
    for label, response in responses.items():
        print(f"Butterworth {label}, at {BAND_HZ} Hz:", response)
    recordings = args.out / "recordings"
    shutil.rmtree(recordings, ignore_errors=True)
    names = write_filtered_set(args.set, recordings)
    print(f"{len(names)} filtered recordings in {recordings}")
    study = args.out / f"study{suffix}"
    cmd = [sys.executable, "-m", "bayescrash.study", "concealed", str(recordings),
           "--short-final", "--jobs", str(args.jobs), "--out", str(study)]  # fmt: skip
    if args.contact_bound:
        cmd.append("--contact-bound")
    subprocess.run(cmd, check=True)
    summary = json.loads((study / "summary.json").read_text())
    rows = [json.loads(line) for line in (study / "diagnoses.jsonl").read_text().splitlines()]
    result = {
        "generated_by": f"python benchmarks/butterworth_filters.py --set {args.set}"
        f"{' --contact-bound' if args.contact_bound else ''}, {datetime.date.today().isoformat()}",
        "mode": summary["mode"],
        "filters": responses,
        "top1_accuracy": summary["top1_accuracy"],
        "n_recordings": summary["n_recordings"],
        "confusion": summary["confusion"],
        "rows": [
            {
                "name": r["name"],
                "verdict": r["summary"]["verdict"],
                "mechanisms": r["summary"]["mechanisms"],
                "parameters": {
                    k: v["mean"]
                    for k, v in (r["summary"].get("extended") or {}).get("parameters", {}).items()
                    if k in ("filter_tau_s", "t_offset_s")
                },
            }
            for r in rows
        ],
        "wall_s": summary["wall_s"],
    }
    args.result.parent.mkdir(parents=True, exist_ok=True)
    args.result.write_text(json.dumps(result, indent=1) + "\n")
    top1, n = summary["top1_accuracy"], summary["n_recordings"]
    print(f"top-1 {top1:.0%} of {n}; written to {args.result}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
