"""Fast tests of the truth simulator (physics sanity, metrics, determinism, file format)."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest

from truthsim import G
from truthsim.contact import BarrierContact, HuntCrossley
from truthsim.metrics import cfc_filter, olc, rebound_velocity, time_of_zero_velocity
from truthsim.rate import CowperSymonds
from truthsim.sets import generate
from truthsim.simulate import simulate
from truthsim.structure import CrushZone, ForceCrushTable
from truthsim.vehicle import REALISTIC_MECHANISMS, build_spec, draw_params

ROOT = Path(__file__).resolve().parents[1]
TRUTH = ROOT / "data" / "truth"


def _conservative_params() -> dict:
    p = draw_params(np.random.default_rng(3), realistic=False)
    p.update(c1=0.0, c2=0.0, engine_mount_zeta=0.0, wall_zeta=0.0, body_mode_zeta=0.0)
    p["fold_amplitude"] = 0.0
    return p


def test_energy_conserved_without_dissipation() -> None:
    """Linear elastic, bonded, undamped: kinetic + strain energy stays constant."""
    spec = build_spec("cons", _conservative_params(), ())
    sim = simulate(spec, t_end_s=0.12)
    keep = sim.t >= 0.0
    x, v = sim.x[:, keep], sim.v[:, keep]
    m = np.array(spec.masses)
    kinetic = 0.5 * (m[:, None] * v**2).sum(axis=0)
    xb, xs, xe, xc, xr = x
    strain = 0.5 * (
        spec.barrier.stiffness * xb**2 + spec.zone1.stiffness * (xs - xb) ** 2
        + spec.zone2.stiffness * (xc - xs) ** 2 + spec.mount_k * (xe - xs) ** 2
        + spec.body_k * (xr - xc) ** 2
    )  # fmt: skip
    total = kinetic + strain
    assert np.max(np.abs(total / total[0] - 1.0)) < 1e-5
    assert np.max(strain) > 0.5 * total[0]  # the crash really happened


def test_momentum_balance_full_physics() -> None:
    """The impulse the wall gives equals the loss of momentum of the whole car."""
    p = draw_params(np.random.default_rng(4), realistic=True)
    p["engine_gap_m"] = 0.2
    spec = build_spec("full", p, REALISTIC_MECHANISMS)
    sim = simulate(spec, t_end_s=0.2)
    m = np.array(spec.masses)
    momentum = m @ sim.v
    keep = sim.t >= 0.0
    t, f = sim.t[keep], sim.barrier_force_n[keep]
    impulse = np.concatenate([[0.0], np.cumsum(0.5 * (f[1:] + f[:-1]) * np.diff(t))])
    lost = momentum[keep][0] - momentum[keep]
    assert np.max(np.abs(lost - impulse)) < 2e-3 * momentum[keep][0]
    assert lost[-1] > momentum[keep][0]  # it stopped and rebounded
    # a unilateral wall never pulls
    assert np.min(sim.barrier_force_n) >= 0.0


def test_hysteretic_zone_keeps_permanent_set() -> None:
    zone = CrushZone(stiffness=1e6, hysteretic=True, unload_stiffness_ratio=4.0, d_ref=0.2)
    d_max = 0.4
    f_max = zone.static_force(d_max, d_max)
    d_p = zone.permanent_set(d_max)
    # unloading stiffness 4e6 (1 + 0.4/0.2) = 1.2e7; recovery 2 F / k_top = 2 * 4e5 / 1.2e7
    assert d_p == pytest.approx(d_max - 2 * 4e5 / 1.2e7, rel=1e-12)
    assert zone.static_force(d_p, d_max) == pytest.approx(0.0, abs=1e-9)
    assert zone.static_force(0.5 * (d_p + d_max), d_max) == pytest.approx(0.25 * f_max)
    assert zone.static_force(d_p - 0.01, d_max) == pytest.approx(-1e6 * 0.01)
    elastic = CrushZone(stiffness=1e6)
    assert elastic.permanent_set(d_max) == 0.0
    assert elastic.static_force(0.2, d_max) == pytest.approx(2e5)


def test_table_and_contacts() -> None:
    table = ForceCrushTable((0.0, 0.1, 0.3), (0.0, 1e5, 1.5e5))
    assert table.force(0.05) == pytest.approx(5e4)
    assert table.force(0.2) == pytest.approx(1.25e5)
    assert table.force(0.4) == pytest.approx(1.75e5)  # last slope continues
    wall = BarrierContact(1e8, 1e4, unilateral=True)
    assert wall.force(-0.01, -1.0) == 0.0
    assert wall.force(0.001, -20.0) == 0.0  # would pull: separates
    assert BarrierContact(1e8, 1e4, unilateral=False).force(-0.01, 0.0) == pytest.approx(-1e6)
    hc = HuntCrossley(0.1, 1e7, 0.2)
    assert hc.force(0.09, 5.0) == 0.0
    assert hc.force(0.11, 0.0) == pytest.approx(1e7 * 0.01**1.5)
    cs = CowperSymonds(40.4, 5.0, 1.0)
    assert cs.factor(40.4) == pytest.approx(2.0)
    assert cs.factor(-3.0) == 1.0


def test_olc_hand_case() -> None:
    """Constant vehicle deceleration A from v0: OLC = A * 0.6 / 0.47 (derived by hand).

    Free flight ends when A t1^2 / 2 = 0.065; matching velocities at t2 gives
    OLC = A t2 / (t2 - t1); the 300 mm condition gives A t1 t2 / 2 = 0.300, so
    t2 / t1 = 0.6 / 0.13 and OLC = A (0.6 / 0.13) / (0.6 / 0.13 - 1) = A 0.6 / 0.47.
    """
    a_dec, v0 = 200.0, 30.0
    t = np.arange(0.0, 0.2, 1e-5)
    v = v0 - a_dec * t
    assert olc(t, v, v0) == pytest.approx(a_dec * 0.6 / 0.47, rel=1e-4)
    # a vehicle that never decelerates loads no occupant
    assert np.isnan(olc(t, np.full(t.size, v0), v0))


def test_velocity_metrics() -> None:
    t = np.linspace(-0.01, 0.2, 2101)
    v = np.where(t < 0, 10.0, 10.0 - 200.0 * t)
    assert time_of_zero_velocity(t, v) == pytest.approx(0.05, abs=1e-9)
    assert rebound_velocity(t, np.maximum(v, -2.0)) == pytest.approx(2.0)


def test_cfc60_gain_corridor() -> None:
    """SAE J211 CFC 60: unit DC gain, about -3 dB at 100 Hz, strong attenuation at 1 kHz."""
    dt = 1e-4
    t = np.arange(0.0, 2.0, dt)
    mid = slice(5000, 15000)

    def gain(f: float) -> float:
        x = np.sin(2 * np.pi * f * t)
        return float(np.std(cfc_filter(x, dt)[mid]) / np.std(x[mid]))

    assert cfc_filter(np.full(1000, 3.0), dt) == pytest.approx(3.0)
    assert 10 ** (-4 / 20) <= gain(100.0) <= 10 ** (0.5 / 20)
    assert gain(10.0) == pytest.approx(1.0, abs=0.01)
    assert gain(1000.0) < 10 ** (-30 / 20)


def test_generated_set_is_loadable() -> None:
    """The committed set (regenerated byte for byte by the test below, so the generator
    is deterministic) loads with today's reader."""
    from bayescrash.recordings import load_recording

    a = TRUTH / "calibration"
    names = sorted(p.name for p in a.iterdir())
    assert {"cal_000.csv", "cal_000.json", "cal_000.truth.json", "truth_index.csv"} <= set(names)
    rec = load_recording(a / "cal_000.csv")
    body, engine = rec.channel("body"), rec.channel("engine")
    assert body.n_samples == engine.n_samples == 3500
    assert body.t0_s == pytest.approx(-0.05) and body.dt_s == pytest.approx(1e-4)
    assert rec.default_channel_id() == "body"
    assert rec.metadata.sensor_mass_for("body") == "m2"
    assert rec.metadata.sensor_mass_for("engine") == "m1"
    side = json.loads((a / "cal_000.json").read_text())
    truth = json.loads((a / "cal_000.truth.json").read_text())
    assert "static_crush_mm" not in side and "mechanisms" not in side
    assert rec.metadata.m1_kg + rec.metadata.m2_kg == pytest.approx(truth["test_mass_kg"], abs=0.2)
    # pre-trigger: noise about 0.1 g, quantized in steps of the channel's quantum
    g = body.values / G
    pre = g[:450]
    assert 0.06 < np.std(pre) < 0.16
    q = truth["params"]["comp_quantum_g"]
    assert np.max(np.abs(g / q - np.round(g / q))) < 1e-3
    # the recorded pulse integrates to about the true time of zero velocity
    v = truth["impact_speed_kmh"] / 3.6 + np.cumsum(np.where(body.time >= 0, body.values, 0)) * 1e-4
    t_zero = float(body.time[np.argmax(v <= 0)])
    assert t_zero == pytest.approx(truth["time_zero_velocity_s"], abs=0.004)


def _index(kind: str) -> list[dict]:
    path = TRUTH / kind / "truth_index.csv"
    if not path.exists():
        pytest.skip(f"{path} not generated")
    with path.open(encoding="utf-8") as fh:
        return list(csv.DictReader(fh))


def test_calibration_set_lands_in_realistic_ranges() -> None:
    rows = _index("calibration")
    assert len(rows) >= 50
    ranges = (
        ("test_mass_kg", 1100, 2600),
        ("impact_speed_kmh", 40, 64),
        ("restitution", 0.05, 0.30),
        ("permanent_crush_m", 0.25, 0.65),
    )
    for key, lo, hi in ranges:
        x = np.array([float(r[key]) for r in rows])
        inside = np.mean((x >= lo) & (x <= hi))
        assert inside >= 0.9, (
            f"{key}: only {inside:.0%} in [{lo}, {hi}] (range {x.min()}-{x.max()})"
        )


def test_concealed_set_composition() -> None:
    rows = _index("concealed")
    mechs = [r["mechanisms"] for r in rows]
    singles = [m for m in mechs if m != "none" and "+" not in m]
    for name in ("plastic_unloading", "contact_separation", "time_offset", "bottoming_out",
                 "progressive_stiffness", "quadratic_damping", "sensor_filter"):  # fmt: skip
        assert singles.count(name) >= 4, name
    assert mechs.count("none") >= 8
    assert sum("+" in m for m in mechs) >= 8
    for r in rows:
        side = json.loads((TRUTH / "concealed" / f"{r['name']}.json").read_text())
        assert "mechanism" not in json.dumps(side)


@pytest.mark.parametrize(
    "kind, name",
    [
        ("concealed", "tc_000"),
        # 45 s (a full realistic car with its static crush): run with the slow tests
        pytest.param("calibration", "cal_000", marks=pytest.mark.slow),
    ],
)
def test_committed_first_case_reproduces(tmp_path: Path, kind: str, name: str) -> None:
    """The first committed case of each set regenerates byte for byte (seed 2026)."""
    committed = TRUTH / kind
    if not (committed / f"{name}.csv").exists():
        pytest.skip(f"{committed} not generated")
    generate(kind, 2026, tmp_path, limit=1, verbose=False)
    for suffix in (".csv", ".json", ".truth.json"):
        new, old = (tmp_path / f"{name}{suffix}"), (committed / f"{name}{suffix}")
        if new.read_bytes() != old.read_bytes():
            _assert_same_numbers(new, old)


#: Largest difference, relative to each quantity's largest magnitude, between a case
#: regenerated on another numpy/scipy build and the committed one: the adaptive DOP853
#: integrator (rtol 1e-7) may take other steps when a library's last digits differ.
#: Measured on numpy 2.4.6 / scipy 1.17.1 (2026-12-22), the whole concealed set: at
#: most 6.2e-5 (tc_016, plastic unloading and contact separation, whose events move
#: with the steps: its ringing above 100 Hz; its rebound 2.1e-5); cal_000 1e-5. A
#: changed seed or parameter moves them by percents.
REGENERATED_RTOL = 2e-4
#: Largest share of a recorded channel's samples whose ADC code may differ (by one
#: step): where the signal sits within round-off of half a step, the code flips.
#: Measured as above: at most 39 of 3,500 samples (1.1%, tc_016's body channel).
REGENERATED_FLIPS = 0.02


def _assert_same_numbers(new: Path, old: Path) -> None:
    """Not the same bytes: the same case to the integrator's tolerance, or fail.

    Bit identity is promised on one platform only (docs/truth_simulator.md, the
    determinism paragraph): on 2026-12-22 (numpy 2.4, scipy 1.17) cal_000 came out
    with 4 of its 3,500 body samples one ADC step (0.0305 g) apart and its barrier
    force within 1e-5 of its peak. A changed seed, parameter or generator moves far
    more than that.
    """
    if new.name == "truth_index.csv":  # text and rounded derived numbers, one row a case
        rows = [list(csv.DictReader(p.open())) for p in (new, old)]
        assert len(rows[0]) == len(rows[1]), new.name
        for x, y in zip(*rows, strict=True):
            assert x.keys() == y.keys(), new.name
            for key, value in y.items():
                try:
                    expected = float(value)
                except ValueError:
                    assert x[key] == value, (y["name"], key)
                    continue
                # printed to 4-5 significant digits: the last one may round the other way
                assert float(x[key]) == pytest.approx(expected, rel=1e-3, abs=1e-4), (
                    y["name"],
                    key,
                )
        return
    if new.suffix == ".csv":
        a, b = (np.loadtxt(p, delimiter=",", skiprows=1) for p in (new, old))
        assert a.shape == b.shape, new.name
        np.testing.assert_array_equal(a[:, 0], b[:, 0])  # the time axis
        for col in range(1, a.shape[1]):
            # one ADC code: the median gap between recorded values (the smallest gap
            # is shorter where large values are printed with fewer decimals)
            step = np.median(np.diff(np.unique(b[:, col])))
            differ = a[:, col] != b[:, col]
            assert differ.mean() <= REGENERATED_FLIPS, (new.name, col, int(differ.sum()))
            # one code apart, not two (printing may round either value by < 0.1 code)
            assert np.abs(a[differ, col] - b[differ, col]).max(initial=0.0) <= 1.5 * step
        return

    def walk(x, y, where):
        if isinstance(y, dict):
            assert isinstance(x, dict) and x.keys() == y.keys(), where
            for key in y:
                walk(x[key], y[key], f"{where}.{key}")
        elif isinstance(y, list) and y and all(isinstance(v, (int, float)) for v in y):
            xa, ya = np.asarray(x, dtype=float), np.asarray(y, dtype=float)
            scale = max(np.abs(ya).max(), 1e-300)
            np.testing.assert_allclose(xa, ya, rtol=0, atol=REGENERATED_RTOL * scale, err_msg=where)
        elif isinstance(y, list):
            assert isinstance(x, list) and len(x) == len(y), where
            for i, (u, v) in enumerate(zip(x, y, strict=True)):
                walk(u, v, f"{where}[{i}]")
        elif isinstance(y, float):
            assert x == pytest.approx(y, rel=REGENERATED_RTOL, abs=1e-12), where
        else:
            assert x == y, where

    walk(json.loads(new.read_text()), json.loads(old.read_text()), new.name)
