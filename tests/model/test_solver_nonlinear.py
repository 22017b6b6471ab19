"""The compiled extended-model integrator against the exact solver and solve_ivp.

The solve_ivp reference is written independently here, in plain numpy, from the
force laws the extension modules document (not from their hooks).
"""

import numpy as np
import pytest
import scipy.integrate
import scipy.signal

from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics.progressive_stiffness import REFERENCE_CRUSH_M
from bayescrash.model.solvers.nonlinear import simulate_extended
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid

VEHICLE = Vehicle(420.0, 1180.0, 15.6)
BASE = np.array([1.9e6, 1.5e6, 8.7e4, 4.0e3])
GRID = TimeGrid(-0.01, 1e-4, 1700)


def reference(extensions: dict, base=BASE, vehicle=VEHICLE, grid=GRID):
    """solve_ivp RK45, rtol=1e-10, max_step=1e-5, with max crush as an extra state."""
    k1, k2, c1, c2 = base
    m1, m2, v0 = vehicle.m1_kg, vehicle.m2_kg, vehicle.v0_mps

    soft = extensions.get("soft_front", 0.0)

    def spring1(x):
        # a soft front carries nothing over its depth, then the paper's spring on the rest
        if soft > 0.0 and x < soft:
            return 0.0
        beta = extensions.get("progressive_stiffness")
        if beta is None or x <= 0:
            return k1 * (x - soft)
        return k1 * (x - soft) * max(1.0 + beta * x / REFERENCE_CRUSH_M, 0.1)

    def damper1(x, v):
        # with a soft front the damper comes in over 10 mm beyond the depth, as the
        # smoothstep 3 s^2 - 2 s^3 of the crush s past the depth (in units of 10 mm)
        if soft <= 0.0:
            return c1 * v
        s = min(max(x - soft, 0.0) / 0.01, 1.0)
        return c1 * v * s * s * (3.0 - 2.0 * s)

    def forces(y):
        x1, x2, v1, v2, xmax = y
        fs1, fd1 = spring1(x1), damper1(x1, v1)
        if "rate_hardening" in extensions and v1 > 0 and fs1 > 0:
            # Cowper-Symonds 1 + beta (v / 10 m/s)^(1/5) on the loading curve, with v
            # shifted by 0.1 m/s and renormalised so that its slope stays finite at v = 0
            g = ((v1 + 0.1) ** 0.2 - 0.1**0.2) / (10.1**0.2 - 0.1**0.2)
            fs1 *= 1.0 + extensions["rate_hardening"] * g
        if "quadratic_damping" in extensions:
            fd1 += extensions["quadratic_damping"] * v1 * abs(v1)
        r = extensions.get("plastic_unloading")
        if r is not None and x1 < xmax and xmax > 0 and spring1(xmax) > 0:
            fmax = spring1(xmax)
            fs1 = fmax - r * fmax / xmax * (xmax - x1)
        if "contact_separation" in extensions and (x1 < 0 or fs1 + fd1 <= 0):
            fs1 = fd1 = 0.0
        d, w = x2 - x1, v2 - v1
        fs2 = k2 * d
        if "bottoming_out" in extensions:
            gap, ratio = extensions["bottoming_out"]
            fs2 += ratio * k2 * max(d - gap, 0.0)
        return fs1 + fd1, fs2 + c2 * w

    def rhs(_, y):
        f1, f2 = forces(y)
        loading = y[0] >= y[4] - 1e-15 and y[2] > 0
        return [y[2], y[3], (f2 - f1) / m1, -f2 / m2, y[2] if loading else 0.0]

    t = grid.times
    tc = t[t >= 0]
    sol = scipy.integrate.solve_ivp(
        rhs, (0.0, tc[-1]), [0, 0, v0, v0, 0], t_eval=tc, rtol=1e-10, atol=1e-12, max_step=1e-5
    )
    acc = np.array([rhs(0, y)[2:4] for y in sol.y.T]).T
    pre = np.zeros((2, t.size - tc.size))
    return np.concatenate([pre, acc], axis=1), sol.y


CASES = {
    "plastic_unloading": ({"plastic_unloading": 6.0}, [6.0]),
    "contact_separation": ({"contact_separation": True}, []),
    "plastic+separation": ({"plastic_unloading": 6.0, "contact_separation": True}, [6.0]),
    "bottoming_out": ({"bottoming_out": (0.02, 30.0)}, [0.02, 30.0]),
    "progressive_stiffness": ({"progressive_stiffness": 1.5}, [1.5]),
    "quadratic_damping": ({"quadratic_damping": 3000.0}, [3000.0]),
    "rate_hardening": ({"rate_hardening": 0.6}, [0.6]),
    "rate+plastic": ({"rate_hardening": 0.6, "plastic_unloading": 6.0}, [0.6, 6.0]),
    "soft_front": ({"soft_front": 0.08}, [0.08]),
    "soft+plastic+separation": (
        {"soft_front": 0.08, "plastic_unloading": 6.0, "contact_separation": True},
        [0.08, 6.0],
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_against_solve_ivp(case):
    laws, params = CASES[case]
    names = list(laws)
    model = CrashModel(VEHICLE, names)
    theta = np.r_[BASE, params][None]
    res = model.simulate(theta, GRID, ("a1", "a2", "x1"))
    ref_acc, ref_y = reference(laws)
    # with rate hardening, plastic unloading starts from the force of the last loading
    # step, where the rate factor has not quite fallen to 1 (measured 4e-4 of the peak)
    tol = 1e-3 if {"rate_hardening", "plastic_unloading"} <= set(laws) else 1e-4
    for i, name in enumerate(("a1", "a2")):
        peak = np.abs(ref_acc[i]).max()
        assert np.abs(res[name][0] - ref_acc[i]).max() < tol * peak, case
    if "plastic_unloading" in laws:
        expected = ref_y[4].max() * (1 - 1 / laws["plastic_unloading"])
        assert res["permanent_crush_m"][0] == pytest.approx(expected, rel=1e-4)
    elif "soft_front" in laws:  # an elastic main structure keeps the crushed bumper
        assert res["permanent_crush_m"][0] == pytest.approx(laws["soft_front"], rel=1e-9)


def test_no_extension_agrees_with_exact_linear_solver():
    model = CrashModel(VEHICLE)
    grid = TimeGrid(-0.05, 1e-4, 3500)
    theta = np.array([BASE, BASE * [2, 0.5, 3, 4], BASE * [0.5, 2, 0.3, 10]])
    exact = model.simulate(theta, grid)
    rk4 = simulate_extended(model, theta, grid)
    for name in ("x1", "x2", "v1", "v2", "a1", "a2", "barrier_force"):
        peak = np.abs(exact[name]).max(axis=1, keepdims=True)
        assert np.all(np.abs(rk4[name] - exact[name]) < 1e-6 * peak), name


def test_off_grid_contact_agrees_with_exact_solver():
    model = CrashModel(VEHICLE)
    grid = TimeGrid(-0.05, 1e-4, 1200)
    exact = model.simulate(BASE[None], grid)
    for t_contact in (0.00037, -0.0021):
        lin = CrashModel(VEHICLE).simulate(BASE[None], grid)
        from bayescrash.model.solvers.linear import simulate_linear

        lin = simulate_linear(
            BASE, VEHICLE.m1_kg, VEHICLE.m2_kg, VEHICLE.v0_mps, grid, t_contact=t_contact
        )
        rk4 = simulate_extended(model, BASE[None], grid, t_contact=t_contact)
        peak = np.abs(exact["a1"]).max()
        assert np.abs(rk4["a1"] - lin["a1"]).max() < 1e-6 * peak


def test_batched_equals_individual():
    model = CrashModel(VEHICLE, ["plastic_unloading", "bottoming_out"])
    theta = np.array([np.r_[BASE, 4.0, 0.05, 10.0], np.r_[BASE * 1.3, 9.0, 0.02, 40.0]])
    both = model.simulate(theta, GRID, ("a2",))
    for i in range(2):
        one = model.simulate(theta[i : i + 1], GRID, ("a2",))
        np.testing.assert_allclose(both["a2"][i], one["a2"][0], rtol=1e-12, atol=1e-9)
        assert both["permanent_crush_m"][i] == one["permanent_crush_m"][0]


def test_sensor_filter_matches_scipy_lfilter():
    model = CrashModel(VEHICLE, ["sensor_filter"])
    tau = 0.0015
    res = model.simulate(np.r_[BASE, tau][None], GRID, ("a1",))
    raw = CrashModel(VEHICLE).simulate(BASE[None], GRID, ("a1",))["a1"][0]
    alpha = np.exp(-GRID.dt_s / tau)
    ref, _ = scipy.signal.lfilter([1 - alpha], [1, -alpha], raw, zi=[alpha * raw[0]])
    np.testing.assert_allclose(res["a1"][0], ref, rtol=1e-10, atol=1e-9)


def test_rebound_velocity_reported():
    model = CrashModel(VEHICLE, ["plastic_unloading", "contact_separation"])
    elastic = model.simulate(np.r_[BASE, 1.0][None], GRID, ("v1", "v2"))
    plastic = model.simulate(np.r_[BASE, 10.0][None], GRID, ("v1", "v2"))
    # plastic unloading returns less energy: slower rebound
    assert elastic["rebound_velocity_mps"][0] < plastic["rebound_velocity_mps"][0] < 0
    vcg = (VEHICLE.m1_kg * elastic["v1"] + VEHICLE.m2_kg * elastic["v2"]) / VEHICLE.test_mass_kg
    assert elastic["rebound_velocity_mps"][0] == pytest.approx(vcg.min(), rel=1e-12)


def test_a_soft_front_is_a_late_contact_in_the_accelerations_but_not_in_the_crush():
    """Depth d with no damper to ramp in == contact d / v0 late, against the exact solver.

    Until the front unloads back past the depth: below it the soft front carries nothing,
    where the paper's spring would pull the car back.
    """
    depth = 0.12
    base = np.r_[BASE[0], BASE[1], 1e2, BASE[3]]  # c1 at its lower bound: no ramp to speak of
    soft = CrashModel(VEHICLE, ["soft_front"]).simulate(np.r_[base, depth][None], GRID)
    from bayescrash.model.solvers.linear import simulate_linear

    late = simulate_linear(
        base, VEHICLE.m1_kg, VEHICLE.m2_kg, VEHICLE.v0_mps, GRID, t_contact=depth / VEHICLE.v0_mps
    )
    x1 = soft["x1"][0]
    engaged = np.arange(x1.size) < np.argmax(x1) + np.argmax(x1[np.argmax(x1) :] < depth)
    assert 0.3 * x1.size < engaged.sum() < x1.size  # the front unloads past it in the grid
    # engagement falls inside an integration step, where the fixed-step integrator
    # meets the kink (measured 5e-3 of the peak in a1); a missing k1 d shift is 100%
    for name in ("a1", "a2"):
        peak = np.abs(late[name]).max()
        assert np.abs(soft[name][0] - late[name].ravel())[engaged].max() < 1e-2 * peak, name
    # the same pulse, but the soft front's crush counts the depth
    np.testing.assert_allclose(soft["x1"][0].max(), late["x1"].max() + depth, rtol=1e-3)
    assert soft["permanent_crush_m"][0] == pytest.approx(depth)


def test_the_soft_fronts_damper_engagement_keeps_the_default_step_accurate():
    """Default step against a tenth of it, through the engagement of a large damper.

    With the damper ramped in linearly over 10 mm its force rate jumped at both ends of
    the ramp, and the default step missed the fine one by 7e-5 of the peak (2026-12-25:
    up to 2 nats of log-likelihood on NHTSA v10146's two channels); the smoothstep
    engagement keeps the integrator's order: 8e-6 measured.
    """
    vehicle = Vehicle(600.0, 1119.0, 15.86)
    grid = TimeGrid(-0.01, 1e-4, 2600)
    model = CrashModel(vehicle, ["soft_front"])
    theta = np.array([[2.26e6, 2.36e6, 1.12e5, 3.84e4, 0.084]])  # c1 v0 = 1.8 MN
    default = simulate_extended(model, theta, grid, ("a1", "a2"))
    fine = simulate_extended(model, theta, grid, ("a1", "a2"), max_step=1e-5)
    for name in ("a1", "a2"):
        peak = np.abs(fine[name]).max()
        assert np.abs(default[name] - fine[name]).max() < 2e-5 * peak, name
