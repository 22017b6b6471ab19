"""Study files with [baseline], [changes] and [sweep]: parsing and errors naming the key."""

from __future__ import annotations

from pathlib import Path

import pytest

from bayescrash.resources import repo_root
from bayescrash.study.spec import StudySpecError, load_study, parse_study, study_path

CHANGES = {"changes": {"stiff": {"k1": {"scale": 2.0, "rel_sd": 0.1}}}}


def _error(data) -> str:
    with pytest.raises(StudySpecError) as info:
        parse_study(data, "bad", Path("."))
    return str(info.value)


def test_damping_study_has_both_sections():
    spec = load_study(study_path("damping"))
    assert spec.design_names == ("weak_damping", "strong_damping")  # the literal comparison
    strong = {v.name: v for v in spec.changes}["strong_damping"]
    c1 = {c.target: c for c in strong.changes}["c1"]
    assert (c1.mode, c1.value, c1.rel_sd) == ("scale", 3.76, 0.10)
    assert round(327000 / 87000, 2) == c1.value  # the seed's strong / weak damping ratio
    fast = {v.name: v for v in spec.changes}["strong_damping_64kmh"]
    assert fast.impact_speed_mps == pytest.approx(64 / 3.6)


@pytest.mark.parametrize(("name", "targets"), [("damping_sweep", ("c1",)),
                                               ("stiffness_sweep", ("k1", "k2"))])  # fmt: skip
def test_sweep_studies_have_a_log_grid_of_at_least_nine_points_through_one(name, targets):
    spec = load_study(study_path(name))
    f = spec.sweep.factors[0]
    assert spec.kind == "sweep" and f.targets == targets and len(f.values) >= 9
    assert (f.values[0], f.values[-1]) == (0.25, 4.0)
    assert f.values[len(f.values) // 2] == 1.0  # the middle point is the car as tested
    ratios = [b / a for a, b in zip(f.values, f.values[1:], strict=False)]
    assert max(ratios) == pytest.approx(min(ratios), rel=1e-9)  # log spacing


def test_v10146_study_resolves_the_shared_folder_beside_the_repository():
    spec = load_study(study_path("v10146"))
    assert spec.recording == (repo_root().parent / "shared" / "nhtsa" / "v10146").resolve()
    assert spec.channels == {"95": "m1", "93": "m2"} and not spec.designs


def test_a_two_factor_sweep_has_the_full_grid():
    factors = [
        {"targets": ["c1"], "from": 0.5, "to": 2.0, "points": 3},
        {"targets": ["k1", "k2"], "from": 1.0, "to": 2.0, "points": 2, "spacing": "linear"},
    ]
    spec = parse_study({"study": {"kind": "sweep"}, "sweep": {"factors": factors}})
    variants = spec.sweep.variants()
    assert spec.sweep.shape == (3, 2) and len(variants) == 6
    last = {c.target: c.value for c in variants[-1].changes}
    assert last == {"c1": 2.0, "k1": 2.0, "k2": 2.0}


@pytest.mark.parametrize(
    ("data", "key", "words"),
    [
        ({"changes": {"x": {"c1": {"scale": 2.0, "set": 1e5}}}}, "changes.x.c1", "exactly one"),
        ({"changes": {"x": {"c1": {"factor": 2.0}}}}, "changes.x.c1.factor", "allowed keys"),
        ({"changes": {"x": {"k3": {"scale": 2.0}}}}, "changes.x.k3", "k1, k2, c1, c2"),
        ({"changes": {"x": {"c1": {"scale": -1.0}}}}, "changes.x.c1.scale", "> 0"),
        ({"changes": {"x": {"c1": {"scale": 2.0, "rel_sd": -0.1}}}}, "changes.x.c1.rel_sd", ">="),
        ({"changes": {"x": {"description": "nothing"}}}, "changes.x", "changes nothing"),
        ({"changes": {"x": {"impact_speed_kmh": 0}}}, "changes.x.impact_speed_kmh", "> 0"),
        ({**CHANGES, "baseline": {"noise": "pink"}}, "baseline.noise", "'gp'"),
        ({**CHANGES, "baseline": {"prior": "soft"}}, "baseline.prior", "weak_damping"),
        ({**CHANGES, "baseline": {"extensions": ["gravity"]}}, "baseline.extensions",
         "plastic_unloading"),
        ({**CHANGES, "baseline": {"draws": 0}}, "baseline.draws", "integer >= 1"),
        ({"study": {"kind": "sweep"}}, "sweep", "[sweep]"),
        ({"study": {"kind": "sweep"}, "sweep": {"factors": []}}, "sweep.factors", "one or two"),
        ({"study": {"kind": "sweep"}, "sweep": {"factors": [{"targets": ["c3"], "from": 1,
          "to": 2}]}}, "sweep.factors[0].targets", "'c1'"),
        ({"study": {"kind": "sweep"}, "sweep": {"factors": [{"targets": ["c1"], "from": 2,
          "to": 1}]}}, "sweep.factors[0].from/to", "start < end"),
        ({**CHANGES, "sweep": {"factors": []}}, "sweep", "kind = 'sweep'"),
        ({"study": {"kind": "sweep"}, **CHANGES, "sweep": {"factors": [{"targets": ["c1"],
          "from": 1, "to": 2}]}}, "changes", "not used"),
        ({}, "designs", "[changes.NAME]"),
    ],
)  # fmt: skip
def test_bad_changes_name_the_key(data, key, words):
    msg = _error(data)
    assert repr(key) in msg and words in msg, msg


def test_an_extension_parameter_can_be_changed():
    from bayescrash.model.physics import get_extension

    name = get_extension("plastic_unloading").parameters[0].name
    data = {"baseline": {"extensions": ["plastic_unloading"]},
            "changes": {"x": {name: {"set": 5.0}}}}  # fmt: skip
    spec = parse_study(data, "ext", Path("."))
    assert spec.changes[0].changes[0].target == name
    assert "changes.x.unload_x" in _error({"changes": {"x": {"unload_x": {"set": 5.0}}}})


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"changes": {"x": {"c1": {"scale": 1e999}}}}, "changes.x.c1"),
        ({"changes": {"x": {"payload_kg": 1e999}}}, "changes.x"),
        ({"study": {"kind": "sweep"}, "sweep": {"factors": [{"targets": ["c1"], "from": 1,
          "to": 2, "points": 10**6}]}}, "sweep.factors[0].points"),
    ],
)  # fmt: skip
def test_values_out_of_range_name_the_key(data, key):
    assert repr(key) in _error(data)
