"""Tests of the SAE J211/1 CFC filter.

Reference points (SAE J211/1 MAR95, section 4 and Appendix C): the channel class
number equals F_H (Hz); the response stays within +/-0.5 dB up to F_H and within
+0.5/-1 dB at F_H; the nominal -3 dB frequency is F_N = 5/3 CFC (100, 300, 1000,
1650 Hz for CFC 60, 180, 600, 1000), where the corridor is +0.5/-4 dB; beyond it the
4-pole filter rolls off at 24 dB/octave. The Appendix C design is a bilinear 2-pole
Butterworth at 2.0775 CFC run forward and backward.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.signal import butter

from bayescrash.errors import BayescrashInputError, InvalidParameterError
from bayescrash.signal import (
    cfc_coefficients,
    cfc_filter,
    cfc_filter_transpose,
    cfc_frequency_response,
    parse_cfc,
)

DT = 1e-4
CLASSES = (60, 180, 600, 1000)


def gain_db(f, cfc, dt=DT):
    return 20.0 * np.log10(cfc_frequency_response(f, dt, cfc))


def minus_3db_frequency(cfc, dt=DT):
    return brentq(lambda f: gain_db(f, cfc, dt) - 20.0 * np.log10(np.sqrt(0.5)), cfc, 0.49 / dt)


@pytest.mark.parametrize("cfc", CLASSES)
def test_coefficients_match_bilinear_butterworth(cfc):
    b, a = cfc_coefficients(DT, cfc)
    b_ref, a_ref = butter(2, 2.0775 * cfc, fs=1.0 / DT)
    np.testing.assert_allclose(b, b_ref, rtol=1e-12)
    np.testing.assert_allclose(a, a_ref, rtol=1e-12, atol=1e-15)
    assert b.sum() / a.sum() == pytest.approx(1.0, rel=1e-12)  # unit DC gain


@pytest.mark.parametrize("cfc", CLASSES)
def test_passband_inside_j211_corridor(cfc):
    f = np.geomspace(0.1, cfc, 400)
    g = gain_db(f, cfc)
    assert np.all(g <= 0.5) and np.all(g >= -0.5)
    assert -1.0 <= gain_db(cfc, cfc) <= 0.5
    assert -4.0 <= gain_db(5.0 / 3.0 * cfc, cfc) <= 0.5


@pytest.mark.parametrize("cfc", CLASSES)
def test_minus_3db_point_near_f_n(cfc):
    f3 = minus_3db_frequency(cfc)
    # Bilinear warping moves it up near Nyquist: +5 % for CFC 1000 at 10 kHz.
    assert f3 == pytest.approx(5.0 / 3.0 * cfc, rel=0.06)
    # Exact prediction: each pass is -3 dB at 2.0775 CFC (prewarped), so the pair is
    # -3 dB where tan(pi f T) = (sqrt2 - 1)^(1/4) tan(pi 2.0775 CFC T).
    warped = (np.sqrt(2.0) - 1.0) ** 0.25 * np.tan(np.pi * 2.0775 * cfc * DT)
    assert f3 == pytest.approx(np.arctan(warped) / (np.pi * DT), rel=1e-9)


@pytest.mark.parametrize("cfc", (60, 180))
def test_minus_3db_point_at_high_sample_rate(cfc):
    assert minus_3db_frequency(cfc) == pytest.approx(5.0 / 3.0 * cfc, rel=0.005)


@pytest.mark.parametrize("cfc", CLASSES)
def test_stopband_rolls_off(cfc):
    f_n = 5.0 / 3.0 * cfc
    f = np.linspace(f_n, 0.45 / DT, 500)
    # Below a -9 dB/octave line from (F_N, +0.5 dB): the corridor's mildest slope.
    assert np.all(gain_db(f, cfc) <= 0.5 - 9.0 * np.log2(f / f_n) + 1e-9)
    if 4 * f_n < 0.45 / DT:  # a 4-pole roll-off: >= 20 dB from 2 F_N to 4 F_N
        assert gain_db(2 * f_n, cfc) - gain_db(4 * f_n, cfc) >= 20.0
        assert gain_db(4 * f_n, cfc) <= -40.0


@pytest.mark.parametrize("cfc", CLASSES)
@pytest.mark.parametrize("ratio", (0.25, 1.0, 5.0 / 3.0, 3.0))
def test_measured_sine_gain_matches_response(cfc, ratio):
    f = ratio * cfc
    if f > 0.4 / DT:
        pytest.skip("too close to Nyquist")
    t = np.arange(0.0, 1.0, DT)
    y = cfc_filter(np.sin(2 * np.pi * f * t), DT, cfc)
    mid = slice(t.size // 4, 3 * t.size // 4)
    basis = np.column_stack([np.sin(2 * np.pi * f * t[mid]), np.cos(2 * np.pi * f * t[mid])])
    (s, c), *_ = np.linalg.lstsq(basis, y[mid], rcond=None)
    assert np.hypot(s, c) == pytest.approx(cfc_frequency_response(f, DT, cfc), abs=2e-4)
    assert abs(c) < 1e-3  # zero phase: no quadrature component


@pytest.mark.parametrize("cfc", CLASSES)
def test_zero_phase_keeps_peak_time_of_symmetric_pulse(cfc):
    t = np.arange(-0.05, 0.15, DT)
    x = -300.0 * np.exp(-0.5 * ((t - 0.04) / 0.004) ** 2)
    y = cfc_filter(x, DT, cfc)
    assert t[np.argmin(y)] == pytest.approx(0.04, abs=0.5 * DT)
    centre = np.argmin(np.abs(t - 0.04))
    np.testing.assert_allclose(y[centre - 300 : centre], y[centre + 300 : centre : -1], atol=1e-6)


def test_end_handling_keeps_constants_and_ramps():
    np.testing.assert_allclose(cfc_filter(np.full(40, 3.0), DT, 60), 3.0, rtol=1e-12)
    t = np.arange(0.0, 0.2, DT)
    np.testing.assert_allclose(cfc_filter(100.0 * t, DT, 60), 100.0 * t, atol=1e-4)


def test_batched_filter_equals_rows():
    rng = np.random.default_rng(1)
    x = rng.normal(size=(2, 3, 500))
    y = cfc_filter(x, DT, "CFC180")
    for i in range(2):
        for j in range(3):
            np.testing.assert_allclose(y[i, j], cfc_filter(x[i, j], DT, 180), rtol=1e-12)


@pytest.mark.parametrize(
    ("shape", "dt", "cfc", "padlen"),
    [
        ((20, 2601), 1e-4, 60, None),
        ((2601,), 1e-4, 180, None),
        ((3, 4, 500), 1e-3, 60, 7),
        ((5, 9), DT, 1000, None),
        ((2, 50), DT, 60, 0),
    ],
)
def test_filter_is_scipy_filtfilt_with_odd_padding(shape, dt, cfc, padlen):
    """The compiled forward-backward recursion against scipy's ``filtfilt`` (the same
    J211 coefficients, odd padding of 10 time constants, at most n - 1; ``lfilter_zi``
    start), including padding as long as the signal and none."""
    from scipy.signal import filtfilt

    x = np.random.default_rng(4).normal(size=shape).cumsum(axis=-1)
    tau = 1.0 / (np.sqrt(0.5) * 2.0 * np.pi * 2.0775 * cfc)
    pad = min(shape[-1] - 1, max(6, int(np.ceil(10 * tau / dt)))) if padlen is None else padlen
    ref = filtfilt(*cfc_coefficients(dt, cfc), x, axis=-1, padtype="odd", padlen=pad)
    got = cfc_filter(x, dt, cfc, padlen=padlen)
    assert got.shape == x.shape
    np.testing.assert_allclose(got, ref, rtol=0, atol=1e-12 * np.abs(ref).max())


def test_string_classes_and_no_filter():
    x = np.random.default_rng(2).normal(size=300)
    np.testing.assert_array_equal(cfc_filter(x, DT, "CFC60"), cfc_filter(x, DT, 60))
    unfiltered = cfc_filter(x, DT, "none")
    np.testing.assert_array_equal(unfiltered, x)
    assert unfiltered is not x


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("CFC60", 60),
        ("cfc 180", 180),
        ("CFC_600", 600),
        ("1000", 1000),
        (60, 60),
        (60.0, 60),
        (42.5, 42.5),
        ("none", None),
        ("None", None),
        (None, None),
    ],
)
def test_parse_cfc(text, expected):
    assert parse_cfc(text) == expected
    if expected is not None:
        assert type(parse_cfc(text)) is type(expected)


@pytest.mark.parametrize("bad", ["CFC-abc", "abc", "-60", "CFC0", 0, -60, float("nan"), True])
def test_parse_cfc_rejects(bad):
    with pytest.raises(InvalidParameterError):
        parse_cfc(bad)


def test_bad_filter_arguments_raise_named_errors():
    x = np.zeros(100)
    for dt in (0.0, -1e-4, float("nan")):
        with pytest.raises(InvalidParameterError):
            cfc_filter(x, dt, 60)
    for cfc in (0, -180, "CFC-abc"):
        with pytest.raises(InvalidParameterError):
            cfc_filter(x, DT, cfc)
    with pytest.raises(InvalidParameterError, match="Nyquist"):
        cfc_filter(x, 1e-3, 1000)  # 2077.5 Hz design frequency above 500 Hz Nyquist
    with pytest.raises(BayescrashInputError):
        cfc_filter(np.array([1.0, np.nan, 2.0]), DT, 60)
    with pytest.raises(BayescrashInputError):
        cfc_filter(1.0, DT, 60)
    with pytest.raises(InvalidParameterError):
        cfc_frequency_response([-1.0], DT, 60)
    with pytest.raises(InvalidParameterError):
        cfc_filter(x, DT, 60, padlen=100)


@pytest.mark.parametrize("n, cfc", [(3000, 60), (700, 180), (400, 1000), (40, 60), (7, 60)])
def test_transpose_satisfies_the_dot_product_identity(n, cfc):
    """<F x, g> = <x, F.T g> for the filter F, including padding as long as the signal."""
    rng = np.random.default_rng(n)
    x, g = rng.standard_normal((3, n)), rng.standard_normal((4, n))
    lhs = cfc_filter(x, DT, cfc) @ g.T
    rhs = x @ cfc_filter_transpose(g, DT, cfc).T
    np.testing.assert_allclose(rhs, lhs, rtol=1e-11, atol=1e-12 * np.abs(lhs).max())
    # a single signal keeps its shape; no filter is the identity
    assert cfc_filter_transpose(g[0], DT, cfc).shape == (n,)
    np.testing.assert_array_equal(cfc_filter_transpose(g, DT, None), g)


def test_transpose_rows_are_the_rows_of_the_filter_matrix():
    """Row j of F (every unit impulse filtered, column j kept) is F.T applied to e_j."""
    n = 300
    impulses = cfc_filter(np.eye(n), DT, 60)  # row i: F e_i, so impulses[i, j] = F[j, i]
    units = np.eye(n)[[0, 17, 150, 299]]
    np.testing.assert_allclose(
        cfc_filter_transpose(units, DT, 60), impulses[:, [0, 17, 150, 299]].T, atol=1e-14
    )
