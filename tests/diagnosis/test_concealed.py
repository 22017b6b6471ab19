"""The committed concealed-effect set: coverage, concealment, variety, determinism, no leaks."""

from __future__ import annotations

import csv
import importlib.util
import json
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from bayescrash.model.physics import candidate_names, mechanism_of
from bayescrash.recordings import load_recording

FOLDER = Path(__file__).resolve().parents[2] / "data" / "concealed"
TRUTH_KEYS = {
    "mechanism", "mechanism_parameters", "base_parameters", "noise", "effect_noise_rms_ratio",
    "ls_rmse_noise_ratio", "target_effect_ratio", "ls_fit", "k1", "k2", "c1", "c2",
}  # fmt: skip


def _names() -> list[str]:
    return sorted(p.name[: -len(".truth.json")] for p in FOLDER.glob("*.truth.json"))


@pytest.fixture(scope="module")
def truths() -> dict[str, dict]:
    return {n: json.loads((FOLDER / f"{n}.truth.json").read_text()) for n in _names()}


def _load_script():
    spec = importlib.util.spec_from_file_location("make_concealed", FOLDER / "make_concealed.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_coverage(truths):
    # every catalogue mechanism (a second form such as rate_hardening is one of them)
    mechanisms = {mechanism_of(n) for n in candidate_names()}
    counts = Counter(t["mechanism"] for t in truths.values())
    for mech in mechanisms:
        assert counts[mech] >= 3, mech
    assert counts["none"] >= 3
    assert set(counts) <= {*mechanisms, "none"}


def test_effects_are_concealed(truths):
    for name, t in truths.items():
        if t["mechanism"] != "none":
            assert 0.9 <= t["effect_noise_rms_ratio"] <= 2.1, name
        assert 0.9 <= t["ls_rmse_noise_ratio"] <= 1.7, name


def test_index_matches_truth_files(truths):
    with (FOLDER / "truth_index.csv").open() as fh:
        rows = list(csv.DictReader(fh))
    assert sorted(r["name"] for r in rows) == sorted(truths)
    for r in rows:
        t = truths[r["name"]]
        assert r["mechanism"] == t["mechanism"]
        assert float(r["effect_noise_rms_ratio"]) == pytest.approx(
            t["effect_noise_rms_ratio"], abs=1e-3
        )


def test_sidecars_do_not_leak_truth(truths):
    mechanisms = {*candidate_names()}
    for name in truths:
        side = json.loads((FOLDER / f"{name}.json").read_text())
        assert not TRUTH_KEYS & set(side), name
        text = json.dumps(side).lower()
        assert not any(m in text or m.replace("_", " ") in text for m in mechanisms), name
        assert "static_crush_mm" not in side
        assert name.startswith("concealed_")


def test_recordings_load_and_vary(truths):
    masses, speeds, sensors, kinds, rhos, fronts, grids = [], [], set(), set(), [], [], set()
    for name, t in truths.items():
        rec = load_recording(FOLDER / f"{name}.csv")
        chan = rec.channel(rec.default_channel_id())
        assert chan.dt_s == 1e-4
        assert chan.n_samples == t["grid"]["n_samples"]
        assert rec.metadata.sensor_mass == t["sensor_mass"]
        masses.append(rec.metadata.test_mass_kg)
        speeds.append(rec.metadata.impact_speed_mps * 3.6)
        fronts.append(rec.metadata.m1_kg / rec.metadata.test_mass_kg)
        sensors.add(t["sensor_mass"])
        kinds.add(t["noise"]["kind"])
        if t["noise"]["kind"] == "ar1":
            rhos.append(t["noise"]["rho"])
        grids.add((chan.t0_s, chan.n_samples))
    assert min(masses) >= 1100.0 and max(masses) <= 2600.0 and max(masses) - min(masses) > 800.0
    assert min(speeds) >= 40.0 and max(speeds) <= 64.0 and max(speeds) - min(speeds) > 10.0
    assert min(fronts) >= 0.15 and max(fronts) <= 0.35
    assert sensors == {"m1", "m2"}
    assert kinds == {"white", "ar1"}
    assert all(0.3 <= r <= 0.95 for r in rhos)
    assert len(grids) >= 2


def test_generator_is_deterministic(tmp_path):
    module = _load_script()
    a, b = tmp_path / "a", tmp_path / "b"
    module.generate(a, seed=7, per_mechanism=1, n_none=1, limit=2)
    module.generate(b, seed=7, per_mechanism=1, n_none=1, limit=2)
    files = sorted(p.name for p in a.iterdir())
    assert len(files) == 7  # 2 x (csv, json, truth.json) + truth_index.csv
    for name in files:
        assert (a / name).read_bytes() == (b / name).read_bytes(), name


#: Fields of a truth file that an optimizer computes (the paper's least-squares fit
#: of the recording): their last digits depend on the machine's floating point and
#: BLAS, so they are compared to 1e-6 relative, everything else exactly.
OPTIMIZER_FIELDS = ("ls_fit", "ls_rmse_mps2", "ls_rmse_noise_ratio")


def test_committed_set_regenerates_first_recording(tmp_path):
    module = _load_script()
    module.generate(tmp_path, limit=1)
    for suffix in (".csv", ".json"):
        name = f"concealed_000{suffix}"
        assert (tmp_path / name).read_bytes() == (FOLDER / name).read_bytes(), name
    made = json.loads((tmp_path / "concealed_000.truth.json").read_text())
    kept = json.loads((FOLDER / "concealed_000.truth.json").read_text())
    for key in OPTIMIZER_FIELDS:
        got, want = made.pop(key), kept.pop(key)
        if isinstance(want, dict):
            assert got.keys() == want.keys()
            got, want = [got[k] for k in want], list(want.values())
        np.testing.assert_allclose(got, want, rtol=1e-6, err_msg=key)
    assert made == kept
