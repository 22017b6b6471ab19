"""separation_crush and kept_crush: the crush a tested car leaves the barrier with.

Checked against the closed form of a Kelvin element on a rigid wall, against the set
of the plastic-unloading law (which the front reaches when its force returns to zero),
against a loop over one trajectory for the link's set of a bottoming out, and on the
edge cases of their definitions.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.propagate import kept_crush, propagate, separation_crush
from bayescrash.signal.grid import TimeGrid


def test_kelvin_element_leaves_the_wall_where_its_force_turns_tensile():
    # one mass m on a spring k and damper c hitting a wall at v0: x = A e^-at sin(wt);
    # the force k x + c x' vanishes where tan(w t) = -c w / (k - c a), in (pi/2, pi)
    m, k, c, v0 = 1000.0, 1.0e6, 2.0e4, 15.0
    a = c / (2 * m)
    w = np.sqrt(k / m - a * a)
    dt = 1e-5
    t = np.arange(0.0, 0.2, dt)
    x = (v0 / w) * np.exp(-a * t) * np.sin(w * t)
    v = (v0 / w) * np.exp(-a * t) * (w * np.cos(w * t) - a * np.sin(w * t))
    force = k * x + c * v
    t_sep = (np.pi - np.arctan(c * w / (k - c * a))) / w
    x_sep = (v0 / w) * np.exp(-a * t_sep) * np.sin(w * t_sep)
    got = separation_crush(x[None], force[None])[0]
    assert x_sep > 0.05 * x.max()  # the damper makes it leave well before x = 0
    assert got == pytest.approx(x_sep, abs=np.abs(v).max() * dt)


def test_a_plastic_front_leaves_at_its_permanent_set():
    vehicle = Vehicle(400.0, 1200.0, 15.6)
    model = CrashModel(vehicle, ["plastic_unloading", "contact_separation"])
    grid = TimeGrid(-0.01, 1e-4, 3000)
    # without a damper the unloading line reaches zero force at the law's set; with one,
    # the damper's pull (c1 v1 < 0 in rebound) frees the front before it gets there
    theta = np.array(
        [[1.9e6, 1.5e6, 1.0, 4.0e3, 6.0], [1.2e6, 1.5e6, 1.0, 4.0e3, 3.0],
         [1.9e6, 1.5e6, 8.7e4, 4.0e3, 6.0], [1.2e6, 1.5e6, 4.0e4, 4.0e3, 3.0]]
    )  # fmt: skip
    res = model.simulate(theta, grid, ("x1", "v1", "barrier_force"))
    got = separation_crush(res["x1"], res["barrier_force"])
    law = res["permanent_crush_m"]
    step = np.abs(res["v1"]).max(axis=1) * grid.dt_s
    assert np.all(law > 0.1)
    assert np.all(np.abs(got[:2] - law[:2]) <= step[:2])
    assert np.all((got[2:] > law[2:] + 3 * step[2:]) & (got[2:] < res["x1"][2:].max(axis=1)))


def test_an_elastic_front_is_read_where_it_leaves_not_at_zero():
    vehicle = Vehicle(400.0, 1200.0, 15.6)
    model = CrashModel(vehicle, ["contact_separation"])
    grid = TimeGrid(-0.01, 1e-4, 3000)
    res = model.simulate(np.array([[1.9e6, 1.5e6, 8.7e4, 4.0e3]]), grid, ("x1", "barrier_force"))
    got = separation_crush(res["x1"], res["barrier_force"])[0]
    assert res["permanent_crush_m"][0] == 0.0  # the law springs back fully
    i = int(np.argmax(res["x1"][0]))
    first_free = i + int(np.flatnonzero(res["barrier_force"][0, i:] <= 0.0)[0])
    assert got == res["x1"][0, first_free]
    assert 0.0 < got < res["x1"][0].max()


def test_a_front_still_pushing_at_the_end_is_read_at_the_last_sample():
    x = np.linspace(0.0, 0.5, 50)[None]
    assert separation_crush(x, np.ones_like(x))[0] == 0.5
    with pytest.raises(InvalidParameterError, match="same shape"):
        separation_crush(x, np.ones((1, 49)))


def _bottoming(gap_m: float):
    model = CrashModel(Vehicle(400.0, 1200.0, 15.6), ["bottoming_out", "contact_separation"])
    theta = np.array([[1.2e6, 1.5e6, 4.0e4, 4.0e3, gap_m, 5.0]])
    grid = TimeGrid(-0.01, 1e-4, 3000)
    return model, theta, model.simulate(theta, grid, ("x1", "x2", "barrier_force"))


def test_a_bottoming_out_keeps_the_closure_beyond_its_gap():
    model, theta, res = _bottoming(0.05)
    x1, x2, force = res["x1"][0], res["x2"][0], res["barrier_force"][0]
    # reference by a loop: the front where it leaves the wall, plus the stop's crush
    i = int(np.argmax(x1))
    j = next((k for k in range(i, x1.size) if force[k] <= 0.0), x1.size - 1)
    closure = max(x2[k] - x1[k] for k in range(x1.size))
    expected = x1[j] + max(closure - 0.05, 0.0)
    assert closure - 0.05 > 0.02  # the gap closes by more than 2 cm: the case is not empty
    got = kept_crush(model, theta, res["x1"], res["x2"], res["barrier_force"])
    assert got[0] == pytest.approx(expected, rel=1e-12)
    assert got[0] > separation_crush(res["x1"], res["barrier_force"])[0] + 0.02
    # propagate's separation_crush_m is the same reading, of the car's motion from t = 0
    car = model.simulate(theta, TimeGrid(0.0, 1e-4, 3000), ("x1", "x2", "barrier_force"))
    reference = kept_crush(model, theta, car["x1"], car["x2"], car["barrier_force"])
    met = propagate(theta, model.vehicle, 1e-4, 3000, model=model)
    assert met["separation_crush_m"][0] == pytest.approx(reference[0], rel=1e-9)
    assert met["separation_crush_m"][0] == pytest.approx(got[0], abs=2e-3)


def test_an_unreached_gap_and_an_elastic_link_keep_nothing():
    model, theta, res = _bottoming(1.0)  # the neutral gap: never closes
    got = kept_crush(model, theta, res["x1"], res["x2"], res["barrier_force"])
    assert got[0] == separation_crush(res["x1"], res["barrier_force"])[0]
    linear = CrashModel(model.vehicle)
    assert linear.link_set(theta[:, :4], np.array([0.4]))[0] == 0.0
    with pytest.raises(InvalidParameterError, match="shape of x1"):
        kept_crush(model, theta, res["x1"], res["x2"][:, :-1], res["barrier_force"])
    with pytest.raises(InvalidParameterError, match="closure_max"):
        model.link_set(theta, np.array([0.1, 0.2]))
