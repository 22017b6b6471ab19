"""Slow: regenerate the committed concealed set from a clean clone and compare it.

Byte for byte, or on another numpy/scipy build the same numbers to the integrator's
tolerance (``test_truthsim._assert_same_numbers``).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_truthsim import _assert_same_numbers

ROOT = Path(__file__).resolve().parents[1]
COMMITTED = ROOT / "data" / "truth" / "concealed"


@pytest.mark.slow
def test_regenerate_concealed_from_clean_clone(tmp_path: Path) -> None:
    if not (COMMITTED / "truth_index.csv").exists():
        pytest.skip("no committed concealed set")
    clone = tmp_path / "clone"
    subprocess.run(["git", "clone", "-q", str(ROOT), str(clone)], check=True)
    out = tmp_path / "out"
    env = {**os.environ, "PYTHONPATH": str(clone), "OMP_NUM_THREADS": "1"}
    subprocess.run(
        [sys.executable, "-m", "truthsim.make_sets", "--set", "concealed", "--seed", "2026",
         "--out", str(out)],
        check=True, cwd=clone, env=env, capture_output=True, timeout=1800,
    )  # fmt: skip
    committed = sorted(p.name for p in COMMITTED.iterdir() if p.name != "README.md")
    assert sorted(p.name for p in out.iterdir()) == committed
    for name in committed:
        if (out / name).read_bytes() != (COMMITTED / name).read_bytes():
            # another numpy/scipy build: the same numbers to the integrator's tolerance
            _assert_same_numbers(out / name, COMMITTED / name)
