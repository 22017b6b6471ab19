"""The rail load path (Kamal's topology) against an independent solve_ivp reference.

The reference is written here from the law docs/physics.md states (rails from the
barrier to m2, elastic-plastic, never pulling; m1 meets the barrier after a gap), not
from the extension's hooks.
"""

import numpy as np
import pytest
import scipy.integrate

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics import candidate_names, get_extension
from bayescrash.model.physics.rail_load_path import DAMPER_ENGAGE_M
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid

VEHICLE = Vehicle(430.0, 1289.0, 15.86)
BASE = np.array([2.0e6, 2.0e5, 8.0e3, 5.0e3])
GRID = TimeGrid(-0.01, 1e-4, 1300)


def reference(rail_ratio, gap, unload):
    """solve_ivp RK45 at rtol 1e-10 with the rails' maximum crush as a fifth state."""
    k1, k2, c1, c2 = BASE
    m1, m2, v0 = VEHICLE.m1_kg, VEHICLE.m2_kg, VEHICLE.v0_mps
    kr = rail_ratio * k1

    def forces(y):
        x1, x2, v1, v2, xmax = y
        s = min(max((x1 - gap) / DAMPER_ENGAGE_M, 0.0), 1.0)
        ramp = 1.0 if gap <= 0 else s * s * (3.0 - 2.0 * s)  # smoothstep engagement
        f_engine = k1 * (x1 - gap) + ramp * c1 * v1 if x1 >= gap else 0.0
        f_unload = max(kr * xmax - unload * kr * (xmax - x2), 0.0)
        f_rail = kr * x2 if x2 >= xmax else f_unload
        f_link = k2 * (x2 - x1) + c2 * (v2 - v1)
        return f_engine, f_link, f_rail

    def rhs(_, y):
        fe, fl, fr = forces(y)
        loading = y[1] >= y[4] - 1e-15 and y[3] > 0
        return [y[2], y[3], (fl - fe) / m1, -(fl + fr) / m2, y[3] if loading else 0.0]

    t = GRID.times[GRID.times >= 0]
    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, t[-1]), [0, 0, v0, v0, 0], t_eval=t, rtol=1e-10, atol=1e-12, max_step=1e-5
    )
    acc = np.array([rhs(0, y)[2:4] for y in sol.y.T]).T
    force = np.array([f[0] + f[2] for f in map(forces, sol.y.T)])
    return acc, force, sol.y


@pytest.mark.parametrize("params", [(0.25, 0.25, 8.0), (1.0, 0.05, 30.0), (0.1, 0.4, 2.0)])
def test_against_solve_ivp(params):
    model = CrashModel(VEHICLE, ["rail_load_path"])
    res = model.simulate(np.r_[BASE, params][None], GRID, ("a1", "a2", "barrier_force"))
    acc, force, _ = reference(*params)
    after = GRID.times >= 0
    for i, name in enumerate(("a1", "a2")):
        peak = np.abs(acc[i]).max()
        assert np.abs(res[name][0, after] - acc[i]).max() < 1e-4 * peak, name
    assert np.abs(res["barrier_force"][0, after] - force).max() < 1e-4 * force.max()
    # the rails' set is not the car's crush (element 1 keeps none without plastic unloading)
    assert res["permanent_crush_m"][0] == 0.0


def test_engine_moves_freely_until_the_gap_closes():
    model = CrashModel(VEHICLE, ["rail_load_path"])
    res = model.simulate(np.r_[BASE, 0.3, 0.25, 5.0][None], GRID, ("x1", "a1", "a2"))
    x1, a1, a2 = res["x1"][0], res["a1"][0], res["a2"][0]
    before = (GRID.times > 0) & (x1 < 0.05)
    # the rails decelerate the compartment at once; the engine only through its mounts
    assert np.all(a2[before][1:] < 0) and np.all(np.diff(a2[before]) < 0)
    assert np.abs(a1[before]).max() < 0.2 * np.abs(a2[before]).max()
    # the barrier force starts at zero: no damper step at contact
    force = model.simulate(np.r_[BASE, 0.3, 0.25, 5.0][None], GRID, ("barrier_force",))
    assert force["barrier_force"][0, GRID.times >= 0][0] == 0.0


def test_neutral_values_reproduce_the_chain():
    chain = CrashModel(VEHICLE).simulate(BASE[None], GRID, ("a1", "a2"))
    model = CrashModel(VEHICLE, ["rail_load_path"])
    res = model.simulate(model.neutral_vector(BASE)[None], GRID, ("a1", "a2"))
    for name in ("a1", "a2"):
        assert np.abs(res[name] - chain[name]).max() < 1e-6 * np.abs(chain[name]).max()


def test_permanent_crush_is_element_1s_set():
    both = CrashModel(VEHICLE, ["rail_load_path", "plastic_unloading"])
    theta = np.r_[BASE, 0.3, 0.25, 5.0, 20.0][None]
    res = both.simulate(theta, GRID, ("x1", "x2"))
    # plastic unloading's set on the engine's element: x1_max (1 - 1/r), r = 20
    expected = res["x1"][0].max() * (1 - 1 / 20.0)
    assert res["permanent_crush_m"][0] == pytest.approx(expected, rel=2e-3)
    assert res["permanent_crush_m"][0] < 0.9 * res["x2"][0].max()


def test_not_a_diagnosis_candidate():
    assert get_extension("rail_load_path").diagnosis_candidate is False
    assert "rail_load_path" not in candidate_names()
