"""Coverage of 90 % credible intervals on 50 synthetic recordings (slow: ~15-25 min).

The recordings carry AR(1) noise, so the likelihood that matches their generator is
``ar1``; the default ``gp`` likelihood reads the noise level off 50 ms of pre-contact
samples and under-covers k1 and c2 here (docs/calibration.md#coverage-honest-spreads).
"""

from __future__ import annotations

import pytest

from bayescrash.inference.coverage import coverage_study
from bayescrash.inference.likelihood import LikelihoodConfig


@pytest.mark.slow
def test_ninety_percent_intervals_cover_the_truth():
    res = coverage_study(
        n_recordings=50, design="weak_damping", seed=0,
        likelihood_config=LikelihoodConfig(noise="ar1"),
    )  # fmt: skip
    assert res["n_converged"] >= 48
    for name, row in res["table"].items():
        assert 0.80 <= row["coverage"] <= 0.97, (name, row)
