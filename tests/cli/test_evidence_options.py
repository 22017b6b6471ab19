"""The evidence options every fitting command shares map onto the likelihood's settings."""

import argparse

import pytest

from bayescrash.cli.options import add_evidence_options, likelihood_config


def _parse(*argv):
    p = argparse.ArgumentParser()
    add_evidence_options(p)
    return likelihood_config(p.parse_args(list(argv)))


def test_defaults_use_every_kind_of_evidence_and_the_front_bound():
    config = _parse()
    assert config.noise == "gp" and config.velocity is None
    assert config.static_crush and config.front_decel_bound


@pytest.mark.parametrize(
    ("flag", "field"),
    [("--no-static-crush", "static_crush"), ("--no-front-bound", "front_decel_bound")],
)
def test_each_switch_turns_one_thing_off(flag, field):
    config = _parse(flag)
    assert getattr(config, field) is False
    others = {"static_crush", "front_decel_bound"} - {field}
    assert all(getattr(config, f) for f in others)
