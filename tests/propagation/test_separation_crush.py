"""separation_crush: the crush at which the car leaves the barrier.

Checked against the closed form of a Kelvin element on a rigid wall, against the set
of the plastic-unloading law (which the front reaches when its force returns to zero)
and on the edge cases of its definition.
"""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.propagate import separation_crush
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
