"""find_mode searches boxes around its start instead of jumping to the bounds."""

from __future__ import annotations

import numpy as np
import pytest

from bayescrash.diagnosis.fitting import find_mode

CENTRE = np.array([7.0, -3.0, 0.5])
SCALE = np.array([0.05, 0.5, 2.0])


class _Space:
    def unconstrained_bounds(self):
        return np.full(3, -50.0), np.full(3, 50.0)


class _SteepLogDensity:
    """A badly scaled, non-quadratic log density (thousands of units at the start)."""

    space = _Space()

    def __init__(self):
        self.points = []

    def __call__(self, u):
        u = np.atleast_2d(u)
        self.points.append(u.copy())
        z = (u - CENTRE) / SCALE
        return -500.0 * np.sum(z**2 + 0.1 * z**4, axis=1)


@pytest.mark.parametrize("box", [2.0, 0.75])
def test_mode_several_boxes_away_is_found(box):
    lp = _SteepLogDensity()
    mode = find_mode(lp, np.zeros(3), box=box, rounds=20)
    np.testing.assert_allclose(mode, CENTRE, atol=1e-4 * SCALE.max())
    # no evaluation strays further than one box beyond the path to the mode
    reach = np.abs(np.vstack(lp.points)).max(axis=0)
    assert np.all(reach <= np.abs(CENTRE) + box + 1e-3)


def test_without_a_box_the_first_line_search_reaches_the_bounds():
    """The failure the box prevents (the parameters' corners are the slow ones)."""
    lp = _SteepLogDensity()
    mode = find_mode(lp, np.zeros(3), box=np.inf)
    np.testing.assert_allclose(mode, CENTRE, atol=1e-4)
    assert np.abs(np.vstack(lp.points)).max() > 45.0


def test_rounds_cap_the_search():
    lp = _SteepLogDensity()
    mode = find_mode(lp, np.zeros(3), box=1.0, rounds=2)
    assert abs(mode[0]) <= 2.0 + 1e-9  # two boxes of 1 from 0 cannot reach 7
