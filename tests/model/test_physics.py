"""The physics-extension registry: declarations, limits, composition, extensibility."""

from pathlib import Path

import numba
import numpy as np
import pytest

from bayescrash.errors import InvalidParameterError
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.physics import (
    BUILTIN_EXTENSIONS,
    PHASES,
    Extension,
    ParameterSpec,
    candidate_names,
    get_extension,
    mechanism_label,
    mechanism_of,
    register,
    registered_names,
    unregister,
)
from bayescrash.model.priors import LogNormal
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid

VEHICLE = Vehicle(400.0, 1200.0, 15.6)
BASE = np.array([1.9e6, 1.5e6, 8.7e4, 4.0e3])
GRID = TimeGrid(-0.01, 1e-4, 1600)
CONVENTIONS_NAMES = {
    "plastic_unloading",
    "contact_separation",
    "time_offset",
    "bottoming_out",
    "progressive_stiffness",
    "quadratic_damping",
    "sensor_filter",
}


def linear(outputs=("a1", "a2", "x1", "barrier_force")):
    return CrashModel(VEHICLE).simulate(BASE[None], GRID, outputs)


def peak_rel_diff(a, b, names=("a1", "a2")):
    return max(np.abs(a[n] - b[n]).max() / np.abs(b[n]).max() for n in names)


def test_builtins_registered_with_conventions_names():
    assert set(BUILTIN_EXTENSIONS) >= CONVENTIONS_NAMES
    assert set(registered_names()) >= set(BUILTIN_EXTENSIONS)
    # in the conventions' catalogue order (the diagnosis tries candidates in this order)
    assert BUILTIN_EXTENSIONS[:8] == (
        "plastic_unloading", "contact_separation", "time_offset", "bottoming_out",
        "progressive_stiffness", "quadratic_damping", "sensor_filter", "rate_hardening",
    )  # fmt: skip


def test_a_second_form_reports_as_its_catalogue_mechanism():
    assert mechanism_of("rate_hardening") == "quadratic_damping"
    assert mechanism_label("rate_hardening") == "quadratic_damping (as rate_hardening)"
    assert mechanism_label("quadratic_damping") == "quadratic_damping"
    for name in candidate_names():
        assert mechanism_of(name) in CONVENTIONS_NAMES, name


def test_builtins_are_discovered_from_the_package_modules():
    import bayescrash.model.physics as physics

    modules = {
        p.stem
        for p in Path(physics.__file__).parent.glob("*.py")
        if p.stem not in ("__init__", "base")
    }
    assert set(BUILTIN_EXTENSIONS) == modules


@pytest.mark.parametrize("name", sorted(CONVENTIONS_NAMES))
def test_declarations_complete(name):
    ext = get_extension(name)
    assert ext.meaning and "\n" not in ext.meaning
    assert ext.phase in PHASES
    assert ext.has_force_law() or ext.has_transform() or ext.contact_time_parameter
    for p in ext.parameters:
        assert p.unit and p.meaning and p.lower < p.upper
        draws = p.prior.sample(np.random.default_rng(0), 2000)
        assert (
            np.all((draws >= p.lower) & (draws <= p.upper))
            or np.mean((draws >= p.lower) & (draws <= p.upper)) > 0.97
        ), f"{p.name} prior mostly outside its bounds"
        assert p.lower <= p.neutral <= p.upper


@pytest.mark.parametrize(
    "name",
    [
        "plastic_unloading",
        "bottoming_out",
        "progressive_stiffness",
        "quadratic_damping",
        "time_offset",
        "sensor_filter",
    ],
)
def test_neutral_values_reproduce_linear_model(name):
    model = CrashModel(VEHICLE, [name])
    res = model.simulate(model.neutral_vector(BASE)[None], GRID, ("a1", "a2", "x1"))
    assert peak_rel_diff(res, linear()) < 1e-6


def test_unload_ratio_one_without_separation_is_linear():
    model = CrashModel(VEHICLE, ["plastic_unloading"])
    res = model.simulate(np.r_[BASE, 1.0][None], GRID, ("a1", "a2", "x1", "barrier_force"))
    assert peak_rel_diff(res, linear(), ("a1", "a2", "x1", "barrier_force")) < 1e-6
    assert res["permanent_crush_m"][0] == pytest.approx(0.0, abs=1e-12)


def test_plastic_unloading_keeps_permanent_crush():
    model = CrashModel(VEHICLE, ["plastic_unloading", "contact_separation"])
    res = model.simulate(np.r_[BASE, 8.0][None], GRID, ("x1",))
    x_max = res["x1"].max()
    assert res["permanent_crush_m"][0] == pytest.approx(x_max * (1 - 1 / 8.0), rel=1e-6)
    # the elastic model recovers fully and reports no permanent crush
    assert CrashModel(VEHICLE).simulate(BASE[None], GRID)["permanent_crush_m"][0] == 0.0


def test_contact_separation_never_pulls():
    model = CrashModel(VEHICLE, ["contact_separation"])
    res = model.simulate(BASE[None], GRID, ("barrier_force",))
    assert res["barrier_force"].min() >= 0.0
    assert linear()["barrier_force"].min() < -1e4  # the paper's model pulls the car back


def test_unreached_gap_never_engages_bottoming():
    lin = linear(("a1", "a2", "x1", "x2"))
    closure = (lin["x2"] - lin["x1"]).max()
    model = CrashModel(VEHICLE, ["bottoming_out"])
    res = model.simulate(np.r_[BASE, closure * 1.01, 50.0][None], GRID, ("a1", "a2"))
    assert peak_rel_diff(res, lin) < 1e-9
    engaged = model.simulate(np.r_[BASE, closure * 0.5, 50.0][None], GRID, ("a1", "a2"))
    assert peak_rel_diff(engaged, lin) > 1e-2


def test_progressive_stiffness_direction():
    model = CrashModel(VEHICLE, ["progressive_stiffness"])
    stiff = model.simulate(np.r_[BASE, 2.0][None], GRID, ("x1",))["x1"].max()
    soft = model.simulate(np.r_[BASE, -0.5][None], GRID, ("x1",))["x1"].max()
    assert soft > linear()["x1"].max() > stiff


def test_time_offset_shifts_signal():
    model = CrashModel(VEHICLE, ["time_offset"])
    res = model.simulate(np.r_[BASE, 0.003][None], GRID, ("a2",))
    lin = linear(("a2",))
    np.testing.assert_allclose(res["a2"][0, 30:], lin["a2"][0, :-30], rtol=1e-9, atol=1e-9)
    # a sub-sample offset is exact too: compare with the linear model on a shifted grid
    res = model.simulate(np.r_[BASE, 0.00123][None], GRID, ("a1",))
    shifted = TimeGrid(GRID.t0_s - 0.00123, GRID.dt_s, GRID.n_samples)
    ref = CrashModel(VEHICLE).simulate(BASE[None], shifted, ("a1",))
    np.testing.assert_allclose(res["a1"], ref["a1"], rtol=1e-9, atol=1e-6)


def test_sensor_filter_lags_and_smooths():
    model = CrashModel(VEHICLE, ["sensor_filter"])
    res = model.simulate(np.r_[BASE, 0.002][None], GRID, ("a1",))
    lin = linear(("a1",))
    assert np.abs(res["a1"]).max() < np.abs(lin["a1"]).max()
    assert np.argmin(res["a1"][0]) > np.argmin(lin["a1"][0])


def test_model_parameter_layout_and_order():
    model = CrashModel(VEHICLE, ["contact_separation", "plastic_unloading", "time_offset"])
    assert model.extension_names == ("plastic_unloading", "contact_separation", "time_offset")
    assert model.parameter_names == ("k1", "k2", "c1", "c2", "unload_ratio", "t_offset_s")
    assert model.extension_slices()["time_offset"] == slice(5, 6)
    with pytest.raises(InvalidParameterError, match="unknown physics extension"):
        CrashModel(VEHICLE, ["warp_drive"])
    with pytest.raises(InvalidParameterError, match="shape"):
        model.simulate(BASE[None], GRID)


@numba.njit
def _preload_hook(fs, fd, x, v, h, ho, p, po, commit):  # pragma: no cover - jit
    return fs + p[po], fd


def test_registering_a_new_extension_needs_no_other_change():
    @register
    class ConstantPreload(Extension):
        name = "test_constant_preload"
        meaning = "a constant crush force adds to the front spring"
        phase = "loading"
        order = 15
        parameters = (
            ParameterSpec("preload_N", "N", 0.0, 1e6, LogNormal(1e5, 1.0), "preload", 0.0),
        )
        front_hook = _preload_hook

    try:
        model = CrashModel(VEHICLE, ["test_constant_preload", "contact_separation"])
        assert "preload_N" in model.parameter_names
        neutral = model.simulate(np.r_[BASE, 0.0][None], GRID, ("a1",))
        loaded = model.simulate(np.r_[BASE, 2e5][None], GRID, ("a1",))
        # a 200 kN preload on 400 kg adds ~500 m/s^2 at first contact
        step = loaded["a1"][0, 101] - neutral["a1"][0, 101]  # just after contact
        assert step == pytest.approx(-2e5 / 400.0, rel=0.05)
    finally:
        unregister("test_constant_preload")
    assert "test_constant_preload" not in registered_names()


def test_register_rejects_incomplete_declarations():
    class NoPhysics(Extension):
        name = "test_nothing"
        meaning = "does nothing"

    with pytest.raises(InvalidParameterError, match="neither"):
        register(NoPhysics)

    class BadPhase(Extension):
        name = "test_bad_phase"
        meaning = "x"
        phase = "lunch"
        front_hook = _preload_hook

    with pytest.raises(InvalidParameterError, match="phase"):
        register(BadPhase)
