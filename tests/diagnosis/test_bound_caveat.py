"""The caution when an extension parameter's posterior sits against a physical bound."""

from types import SimpleNamespace

import numpy as np

from bayescrash.diagnosis.run import BOUND_SHARE, bound_caveat
from bayescrash.model.physics import BASE_PARAMETERS, get_extension


def _fit(extension: str, column: np.ndarray) -> SimpleNamespace:
    """A final fit whose one extension parameter has the draws ``column``."""
    specs = BASE_PARAMETERS + get_extension(extension).parameters
    base = np.tile([2e6, 1.5e6, 1e5, 1.5e4], (column.size, 1))
    return SimpleNamespace(
        space=SimpleNamespace(names=tuple(s.name for s in specs), specs=specs),
        likelihood=SimpleNamespace(n_model=len(specs)),
        theta_draws=np.column_stack([base, column]),
        theta_map=None,
    )


def test_a_posterior_against_the_upper_bound_is_cautioned():
    rng = np.random.default_rng(3)
    # v10146's channel 093 alone: a soft depth of 383 mm [359, 398] under a 0.4 m bound
    (text,) = bound_caveat(_fit("soft_front", rng.uniform(0.355, 0.399, 400)))
    assert "soft_depth_m" in text and "upper bound of 0.4 m" in text
    # 0.4 m less 2.5% of the range is 0.39: an interval ending at 0.385 is not against it
    assert 0.4 - BOUND_SHARE * 0.4 > 0.385
    assert bound_caveat(_fit("soft_front", rng.uniform(0.15, 0.385, 400))) == []


def test_a_posterior_at_the_neutral_bound_is_not_cautioned():
    """A soft depth near zero says the effect is small, not that the form is strained."""
    rng = np.random.default_rng(4)
    assert bound_caveat(_fit("soft_front", rng.uniform(0.0, 0.004, 400))) == []


def test_a_lower_bound_that_is_not_neutral_is_cautioned():
    """The front may soften to a tenth of its stiffness at most (beta >= -0.9)."""
    rng = np.random.default_rng(5)
    (text,) = bound_caveat(_fit("progressive_stiffness", rng.uniform(-0.9, -0.7, 400)))
    assert "stiffness_beta" in text and "lower bound of -0.9" in text
    assert bound_caveat(_fit("progressive_stiffness", rng.normal(0.5, 0.2, 400))) == []
