"""The exact linear simulator against scipy's solve_ivp at tight tolerances."""

import numpy as np
import pytest
import scipy.integrate
import scipy.linalg

from bayescrash.errors import InvalidParameterError
from bayescrash.model.paper import TwoMassModel, state_matrices
from bayescrash.model.solvers.expm4 import expm_batched
from bayescrash.model.solvers.linear import simulate_linear
from bayescrash.model.solvers.response import OUTPUT_NAMES
from bayescrash.signal.grid import TimeGrid


def random_parameter_sets(rng, n):
    """Sets spanning soft to stiff: modal frequencies 10-400 rad/s, element damping
    ratios 0.01-2, mass ratios m2/m1 0.05-20 (rejection-sampled on the modes)."""
    sets = []
    while len(sets) < n:
        m1 = rng.uniform(100.0, 2000.0)
        m2 = m1 * np.exp(rng.uniform(np.log(0.05), np.log(20.0)))
        w1, w2 = np.exp(rng.uniform(np.log(10.0), np.log(400.0), size=2))
        z1, z2 = np.exp(rng.uniform(np.log(0.01), np.log(2.0), size=2))
        k1, k2 = w1**2 * m1, w2**2 * m2
        c1, c2 = 2 * z1 * np.sqrt(k1 * m1), 2 * z2 * np.sqrt(k2 * m2)
        model = TwoMassModel(m1, m2, k1, k2, c1, c2)
        w = model.modes().natural_frequencies_rad_s
        if w.min() >= 10.0 and w.max() <= 400.0:
            sets.append(model)
    return sets


def reference_solution(model, v0, grid):
    """solve_ivp Radau (exact Jacobian) at rtol=1e-11 from contact.

    DOP853 is not used: on the stiffest sets (a 1900 1/s pole) it drifts by 2e-5 of
    the peak even at rtol=1e-11, while Radau agrees with scipy's expm to 1e-10."""
    t = grid.times
    tc = t[t >= 0]
    sol = scipy.integrate.solve_ivp(
        lambda _, y: model.A @ y,
        (0.0, tc[-1]),
        [0.0, 0.0, v0, v0],
        method="Radau",
        jac=model.A,
        t_eval=tc,
        rtol=1e-11,
        atol=1e-14,
    )
    y = sol.y
    acc = model.A[2:] @ y
    pre = t[t < 0]
    full = {
        "x1": np.concatenate([v0 * pre, y[0]]),
        "x2": np.concatenate([v0 * pre, y[1]]),
        "v1": np.concatenate([np.full(pre.size, v0), y[2]]),
        "v2": np.concatenate([np.full(pre.size, v0), y[3]]),
        "a1": np.concatenate([np.zeros(pre.size), acc[0]]),
        "a2": np.concatenate([np.zeros(pre.size), acc[1]]),
        "barrier_force": np.concatenate([np.zeros(pre.size), model.k1 * y[0] + model.c1 * y[2]]),
    }
    return full


def check_against_reference(models):
    grid = TimeGrid(-0.05, 1e-4, 3500)
    v0 = 15.6
    for model in models:
        res = simulate_linear(model.theta, model.m1, model.m2, v0, grid)
        ref = reference_solution(model, v0, grid)
        peak_acc = max(np.abs(ref["a1"]).max(), np.abs(ref["a2"]).max())
        for name in ("a1", "a2"):
            err = np.abs(res[name][0] - ref[name]).max()
            assert err < 1e-7 * peak_acc, (name, model, err / peak_acc)
        for name in ("x1", "x2", "v1", "v2", "barrier_force"):
            scale = np.abs(ref[name]).max()
            assert np.abs(res[name][0] - ref[name]).max() < 1e-7 * scale, name


def test_against_solve_ivp_soft_to_stiff():
    check_against_reference(random_parameter_sets(np.random.default_rng(20261212), 4))


@pytest.mark.slow
def test_against_solve_ivp_many_sets():
    check_against_reference(random_parameter_sets(np.random.default_rng(1), 60))


def test_batched_equals_individual_and_varying_masses():
    rng = np.random.default_rng(7)
    models = random_parameter_sets(rng, 6)
    theta = np.array([m.theta for m in models])
    m1 = np.array([m.m1 for m in models])
    m2 = np.array([m.m2 for m in models])
    v0 = np.linspace(11.0, 17.0, 6)
    grid = TimeGrid(0.0, 2e-4, 700)
    batch = simulate_linear(theta, m1, m2, v0, grid)
    for i in range(6):
        one = simulate_linear(theta[i], m1[i], m2[i], v0[i], grid)
        for name in OUTPUT_NAMES:
            np.testing.assert_allclose(batch[name][i], one[name][0], rtol=1e-13, atol=1e-12)


def test_precontact_samples_and_off_grid_contact():
    """Before contact the car coasts; a grid whose samples straddle t=0 is still exact."""
    model = TwoMassModel(400.0, 1200.0, 1.9e6, 1.5e6, 8.7e4, 4.0e3)
    grid = TimeGrid(-0.00503, 1e-4, 800)  # contact falls between samples
    res = simulate_linear(model.theta, model.m1, model.m2, 15.0, grid)
    t = grid.times
    pre = t < 0
    np.testing.assert_allclose(res["x1"][0, pre], 15.0 * t[pre])
    assert np.all(res["a1"][0, pre] == 0.0) and np.all(res["barrier_force"][0, pre] == 0.0)
    ref = reference_solution(model, 15.0, grid)
    peak = np.abs(ref["a1"]).max()
    assert np.abs(res["a1"][0] - ref["a1"]).max() < 1e-7 * peak


def test_grid_entirely_before_contact():
    res = simulate_linear([1e6, 1e6, 1e4, 1e4], 500.0, 900.0, 10.0, TimeGrid(-0.01, 1e-3, 5))
    np.testing.assert_allclose(res["v2"][0], 10.0)
    np.testing.assert_allclose(res["x2"][0], 10.0 * (-0.01 + 1e-3 * np.arange(5)))


def test_output_selection_and_errors():
    grid = TimeGrid(0.0, 1e-4, 100)
    res = simulate_linear([1e6, 1e6, 1e4, 1e4], 500.0, 900.0, 10.0, grid, outputs=("a2",))
    assert res.available == ("a2",) and res["a2"].shape == (1, 100)
    with pytest.raises(KeyError, match="a1"):
        res["a1"]
    with pytest.raises(InvalidParameterError, match="unknown outputs"):
        simulate_linear([1e6, 1e6, 1e4, 1e4], 500.0, 900.0, 10.0, grid, outputs=("jerk",))
    with pytest.raises(InvalidParameterError, match="v0"):
        simulate_linear([1e6, 1e6, 1e4, 1e4], 500.0, 900.0, -3.0, grid)
    with pytest.raises(InvalidParameterError, match="m2"):
        simulate_linear([1e6, 1e6, 1e4, 1e4], 500.0, [1.0, 2.0], 3.0, grid)


def test_energy_balance():
    """Kinetic + elastic energy lost equals the work dissipated in the dampers."""
    model = TwoMassModel(400.0, 1200.0, 1.9e6, 1.5e6, 8.7e4, 4.0e3)
    grid = TimeGrid(0.0, 2e-5, 10001)
    r = simulate_linear(model.theta, model.m1, model.m2, 15.0, grid)
    x1, x2, v1, v2 = (r[n][0] for n in ("x1", "x2", "v1", "v2"))
    energy = 0.5 * (
        model.m1 * v1**2 + model.m2 * v2**2 + model.k1 * x1**2 + model.k2 * (x2 - x1) ** 2
    )
    power = model.c1 * v1**2 + model.c2 * (v2 - v1) ** 2
    dissipated = scipy.integrate.cumulative_simpson(power, x=grid.times, initial=0.0)
    np.testing.assert_allclose(energy + dissipated, energy[0], rtol=1e-9)


def test_compiled_expm_matches_scipy():
    rng = np.random.default_rng(11)
    models = random_parameter_sets(rng, 50)
    a = np.array([m.A for m in models])
    # at recording steps the two agree to rounding; at a 20 ms step (7 squarings)
    # both methods carry ~1e-13 of squaring error
    for dt, tol in ((1e-5, 1e-14), (1e-4, 1e-14), (1e-3, 1e-13), (0.02, 2e-12)):
        ours = expm_batched(a, dt)
        ref = scipy.linalg.expm(a * dt)
        scale = np.abs(ref).max(axis=(1, 2))
        assert (np.abs(ours - ref).max(axis=(1, 2)) / scale).max() < tol, dt


def test_state_matrices_consistent_with_solver():
    theta = np.array([[1.9e6, 1.5e6, 8.7e4, 4.0e3]])
    a = state_matrices(theta, 400.0, 1200.0)[0]
    grid = TimeGrid(0.0, 1e-4, 3)
    r = simulate_linear(theta, 400.0, 1200.0, 15.0, grid)
    y1 = scipy.linalg.expm(a * 1e-4) @ np.array([0, 0, 15.0, 15.0])
    np.testing.assert_allclose([r[n][0, 1] for n in ("x1", "x2", "v1", "v2")], y1, rtol=1e-12)
