"""The per-side model-form correction that was tried and not adopted
(benchmarks/model_form_allowance.py compare; docs/calibration.md#model-form-allowance)."""

import json

import numpy as np
import pytest

from bayescrash.propagation.model_form import conformal_correction
from bayescrash.resources import repo_root
from tests.conftest import BENCHMARKS_DIR, benchmark_module


@pytest.fixture(scope="module")
def bench():
    with benchmark_module("model_form_allowance") as module:
        yield module


def flat(tree, prefix=""):
    """A nested dict of numbers (and lists of numbers) as one flat dict."""
    out = {}
    for k, v in tree.items():
        if isinstance(v, dict):
            out.update(flat(v, f"{prefix}{k}/"))
        elif isinstance(v, list):
            out.update({f"{prefix}{k}/{i}": x for i, x in enumerate(v)})
        else:
            out[f"{prefix}{k}"] = v
    return out


def test_each_side_takes_its_own_quantile(bench):
    lo, hi = np.zeros(19), np.ones(19)
    # below: scores lo - y = 0.3 on one case, -0.5 on the rest; above: 0.2 on one
    y = np.array([-0.3, 1.2] + [0.5] * 17)
    # k = ceil(20 * 0.95) = 19 of 19: each side's largest score
    assert bench.per_side(lo, hi, y, 0.9) == pytest.approx((0.3, 0.2))
    # 18 cases are too few for a 95% quantile a side
    assert bench.per_side(lo[:18], hi[:18], y[:18], 0.9) == (np.inf, np.inf)
    # every truth above its interval, by 0.1-1.9: the lower side is negative, the
    # interval [0, 1] moves up to [1.1, 2.9]
    high = 1.0 + np.linspace(0.1, 1.9, 19)
    assert bench.per_side(lo, hi, high, 0.9) == pytest.approx((-1.1, 1.9))
    # every truth at 1.5: [1.5, 1.5] would narrow it, so both sides are raised by 0.5
    # to [1.0, 2.0], the posterior's width moved to the truth
    assert bench.per_side(lo, hi, np.full(19, 1.5), 0.9) == pytest.approx((-1.0, 1.0))


def test_per_side_covers_as_promised_and_beats_symmetric_on_a_biased_model(bench):
    """A model 0.3 low claiming an sd of 0.05: both forms cover 90% on average over
    splits; the per-side one with a narrower interval (the bias is moved, not widened)."""
    rng = np.random.default_rng(5)
    n_cal, n_new = 200, 2000
    cov_side, cov_sym, w_side, w_sym = [], [], [], []
    for _ in range(100):
        x = rng.uniform(0, 1, n_cal + n_new)
        y = 2.0 * x + 0.3 + 0.4 * rng.standard_normal(x.size)
        lo, hi = 2.0 * x - 0.08225, 2.0 * x + 0.08225
        cal, new = slice(None, n_cal), slice(n_cal, None)
        a, b = bench.per_side(lo[cal], hi[cal], y[cal], 0.9)
        q = conformal_correction(lo[cal], hi[cal], y[cal], 0.9)
        cov_side.append(np.mean((lo[new] - a <= y[new]) & (y[new] <= hi[new] + b)))
        cov_sym.append(np.mean((lo[new] - q <= y[new]) & (y[new] <= hi[new] + q)))
        w_side.append(a + b)
        w_sym.append(2 * q)
    assert 0.895 < np.mean(cov_side) < 0.92 and 0.893 < np.mean(cov_sym) < 0.915
    assert np.mean(w_side) < 0.85 * np.mean(w_sym)


def test_the_stored_comparison_is_what_the_stored_rows_give(bench, tmp_path):
    """model_form_compare_report.json recomputed from the committed development and
    report rows and the two v10146 diagnoses; and the finding that rejected the form:
    on v10146 with both channels the per-side crush interval excludes the DPD mean."""
    stored_path = BENCHMARKS_DIR / "results" / "truth" / "model_form_compare_report.json"
    stored = json.loads(stored_path.read_text())
    out = tmp_path / "again.json"
    argv = ["compare", "--fit", *stored["fit"], "--on", *stored["on"], "--diagnosis",
            *stored["diagnoses"], "--out", str(out)]  # fmt: skip
    root = repo_root()
    argv = [a if a.startswith("--") or a == "compare" else str(root / a) for a in argv]
    argv[argv.index("--out") + 1] = str(out)
    assert bench.main(argv) == 0
    again = json.loads(out.read_text())
    assert flat(again["summary"]) == pytest.approx(flat(stored["summary"]))
    for path, real in stored["diagnoses"].items():
        assert flat(again["diagnoses"][str(root / path)]) == pytest.approx(flat(real))
    two = stored["diagnoses"]["benchmarks/results/evidence/v10146_95m1_93m2_6000_diagnosis.json"]
    dpd_mean = 0.456
    lo, hi = two["permanent_crush_m"]["symmetric"]
    assert lo < dpd_mean < hi
    lo, hi = two["permanent_crush_m"]["per_side"]
    assert dpd_mean < lo
