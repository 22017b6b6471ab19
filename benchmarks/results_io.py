"""Benchmark results as JSON (``benchmarks/results/NAME.json``), the README table's source.

Each benchmark script calls :func:`write_result` with its measured row;
``benchmarks/render_readme_table.py`` turns the files into the README's table.
"""

from __future__ import annotations

import json
import platform
import time
from pathlib import Path

RESULTS = Path(__file__).resolve().parent / "results"
#: Table order.
ORDER = (
    "solver",
    "extended",
    "filter",
    "diagnosis",
    "compile",
    "calibration",
    "propagation",
    "coverage",
)


def write_result(
    name: str,
    benchmark: str,
    bayescrash: str,
    reference: str = "",
    ratio: str = "",
    target: str = "",
    measured: dict | None = None,
) -> Path:
    """Write one benchmark's row (text cells) and its raw numbers into ``results/NAME.json``."""
    RESULTS.mkdir(exist_ok=True)
    row = {
        "name": name,
        "source": f"measured by benchmarks/bench_{name}.py on {time.strftime('%Y-%m-%d')} "
        f"({platform.machine()}, {platform.python_version()})",
        "benchmark": benchmark,
        "bayescrash": bayescrash,
        "reference": reference,
        "ratio": ratio,
        "target": target,
        "measured": measured or {},
    }
    path = RESULTS / f"{name}.json"
    path.write_text(json.dumps(row, indent=2, ensure_ascii=False) + "\n")
    return path
