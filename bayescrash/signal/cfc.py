"""SAE J211/1 channel frequency class (CFC) filter.

A zero-phase 2-pole Butterworth low-pass run forward and backward, with reflected padding
at the ends. See docs/signal.md#cfc-filter for the design equations and end handling.
"""

from __future__ import annotations

import functools
import re

import numba
import numpy as np
from numpy.typing import ArrayLike
from scipy.signal import lfilter, lfilter_zi

from bayescrash.errors import InvalidParameterError
from bayescrash.signal.kinematics import _as_signal, _check_dt

__all__ = [
    "CFC_DESIGN_FACTOR",
    "cfc_coefficients",
    "cfc_filter",
    "cfc_filter_transpose",
    "cfc_frequency_response",
    "parse_cfc",
]

#: Ratio of the per-pass -3 dB design frequency to the CFC number (SAE J211/1 App. C).
CFC_DESIGN_FACTOR = 2.0775

#: Padding length at each end, in filter time constants.
_PAD_TIME_CONSTANTS = 10.0

_CFC_PATTERN = re.compile(r"^\s*(?:cfc[\s_\-]*)?([0-9]+(?:\.[0-9]*)?)\s*(?:hz)?\s*$", re.I)
_NONE_WORDS = frozenset({"none", "no", "off", "raw", "unfiltered", ""})


def parse_cfc(cfc: str | float | None) -> int | float | None:
    """Parse a channel frequency class.

    Parameters
    ----------
    cfc : str, int, float or None
        ``60``, ``"CFC60"``, ``"cfc 180"``, ``"CFC_600"``, ``"1000"``; ``None`` or
        ``"none"`` (also ``"raw"``, ``"off"``, ``"unfiltered"``, empty) for no filter.

    Returns
    -------
    int, float or None
        The CFC number (an ``int`` when integral, else a ``float``), or ``None``.

    Raises
    ------
    InvalidParameterError
        For a non-positive, non-finite or unparsable class (e.g. ``"CFC-abc"``).
    """
    if cfc is None:
        return None
    if isinstance(cfc, str):
        if cfc.strip().lower() in _NONE_WORDS:
            return None
        match = _CFC_PATTERN.match(cfc)
        if match is None:
            raise InvalidParameterError(
                f"cannot read a channel frequency class from {cfc!r}; "
                "use e.g. 'CFC60', 180 or 'none'"
            )
        value = float(match.group(1))
    elif isinstance(cfc, (bool, np.bool_)):
        raise InvalidParameterError(f"a channel frequency class cannot be a bool: {cfc!r}")
    else:
        try:
            value = float(cfc)
        except (TypeError, ValueError) as exc:
            raise InvalidParameterError(f"invalid channel frequency class {cfc!r}") from exc
    if not np.isfinite(value) or value <= 0.0:
        raise InvalidParameterError(f"channel frequency class must be > 0, got {cfc!r}")
    return int(value) if value.is_integer() else value


def _require_cfc(cfc: str | float) -> float:
    """Parse ``cfc`` and refuse 'no filter'."""
    value = parse_cfc(cfc)
    if value is None:
        raise InvalidParameterError(f"a channel frequency class is required, got {cfc!r}")
    return float(value)


def cfc_coefficients(dt: float, cfc: str | float) -> tuple[np.ndarray, np.ndarray]:
    """J211/1 coefficients of one 2-pole pass, in :mod:`scipy.signal` form.

    Parameters
    ----------
    dt : float
        Sample interval T (s), > 0.
    cfc : str or float
        Channel frequency class (see :func:`parse_cfc`).

    Returns
    -------
    b, a : numpy.ndarray, shape (3,)
        Numerator ``[a0, a1, a2]`` and denominator ``[1, -b1, -b2]`` (J211 writes the
        recursion with ``+ b1 Y[t-1] + b2 Y[t-2]``).

    Raises
    ------
    InvalidParameterError
        If ``dt`` or ``cfc`` is invalid, or ``2.0775 * cfc`` is not below Nyquist.
    """
    dt = _check_dt(dt)
    value = _require_cfc(cfc)
    f_design = CFC_DESIGN_FACTOR * value
    if f_design >= 0.5 / dt:
        raise InvalidParameterError(
            f"CFC {value:g} needs a design frequency {f_design:g} Hz below Nyquist "
            f"({0.5 / dt:g} Hz at dt = {dt:g} s); sample faster or pick a lower CFC"
        )
    wd = 2.0 * np.pi * f_design
    wa = np.sin(wd * dt / 2.0) / np.cos(wd * dt / 2.0)
    den = 1.0 + np.sqrt(2.0) * wa + wa**2
    a0 = wa**2 / den
    b1 = -2.0 * (wa**2 - 1.0) / den
    b2 = (-1.0 + np.sqrt(2.0) * wa - wa**2) / den
    return np.array([a0, 2.0 * a0, a0]), np.array([1.0, -b1, -b2])


@functools.lru_cache(maxsize=64)
def _recursion(dt: float, cfc: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """:func:`cfc_coefficients` and their ``lfilter_zi``, read-only, kept per (dt, cfc).

    A sampler filters a batch at the same ``dt`` and class thousands of times; deriving
    the start state costs as much as filtering 20 rows of 40 samples.
    """
    b, a = cfc_coefficients(dt, cfc)
    zi = lfilter_zi(b, a)
    for arr in (b, a, zi):
        arr.setflags(write=False)
    return b, a, zi


def _padlen(n: int, dt: float, cfc: float) -> int:
    """Samples padded at each end: 10 filter time constants, at most n - 1."""
    tau = 1.0 / (np.sqrt(0.5) * 2.0 * np.pi * CFC_DESIGN_FACTOR * cfc)
    return int(min(n - 1, max(6, np.ceil(_PAD_TIME_CONSTANTS * tau / dt))))


def cfc_filter(
    x: ArrayLike, dt: float, cfc: str | float | None, padlen: int | None = None
) -> np.ndarray:
    """Filter a signal with the SAE J211/1 CFC filter (zero phase, 4 poles).

    Parameters
    ----------
    x : array_like, shape (n,) or (..., n)
        Signal(s), time along the last axis; at least 2 samples, all finite.
    dt : float
        Sample interval (s), > 0.
    cfc : str, float or None
        Channel frequency class: 60, 180, 600, 1000 or any positive number, or a
        string such as ``"CFC60"``. ``None``/``"none"`` returns an unfiltered copy.
    padlen : int, optional
        Samples of odd-reflection padding at each end (default: 10 filter time
        constants, at most ``n - 1``).

    Returns
    -------
    numpy.ndarray, shape like ``x``
        Filtered signal(s), same units as ``x``.

    Raises
    ------
    InvalidParameterError
        For ``dt <= 0``, a bad CFC, a CFC too high for ``dt`` or a bad ``padlen``.
    BayescrashInputError
        For a scalar, too short or non-finite ``x``.
    """
    dt = _check_dt(dt)
    value = parse_cfc(cfc)
    arr = _as_signal(x, name="x")
    if value is None:
        return arr.copy()
    b, a, zi = _recursion(dt, float(value))
    n = arr.shape[-1]
    if padlen is None:
        padlen = _padlen(n, dt, float(value))
    elif not 0 <= int(padlen) < n:
        raise InvalidParameterError(f"padlen must be in [0, {n - 1}], got {padlen!r}")
    rows = np.ascontiguousarray(arr.reshape(-1, n))
    return _filtfilt(rows, b, a, zi, int(padlen)).reshape(arr.shape)


@numba.njit(cache=True)
def _filtfilt(
    x: np.ndarray, b: np.ndarray, a: np.ndarray, zi: np.ndarray, pad: int
) -> np.ndarray:  # pragma: no cover - jit
    """Forward-backward 2-pole recursion of rows ``x`` (rows, n): :func:`scipy.signal.filtfilt`
    with ``padtype="odd"``, ``padlen=pad``, all rows advanced together (time outer, rows
    inner, so the recursion vectorizes across rows)."""
    rows, n = x.shape
    m = n + 2 * pad
    ext = np.empty((m, rows))  # the odd-reflected signal, time-major
    for k in range(n):
        for r in range(rows):
            ext[pad + k, r] = x[r, k]
    for k in range(pad):
        for r in range(rows):
            ext[k, r] = 2.0 * x[r, 0] - x[r, pad - k]
            ext[pad + n + k, r] = 2.0 * x[r, n - 1] - x[r, n - 2 - k]
    b0, b1, b2, a1, a2 = b[0], b[1], b[2], a[1], a[2]
    z0, z1 = np.empty(rows), np.empty(rows)
    for direction in range(2):  # forward, then backward over the forward pass's output
        first = 0 if direction == 0 else m - 1
        for r in range(rows):  # lfilter_zi scaled by the first sample of the pass
            z0[r], z1[r] = zi[0] * ext[first, r], zi[1] * ext[first, r]
        for j in range(m):
            k = j if direction == 0 else m - 1 - j
            for r in range(rows):  # direct form II transposed
                xi = ext[k, r]
                yi = b0 * xi + z0[r]
                z0[r] = b1 * xi - a1 * yi + z1[r]
                z1[r] = b2 * xi - a2 * yi
                ext[k, r] = yi
    out = np.empty((rows, n))
    for k in range(n):
        for r in range(rows):
            out[r, k] = ext[pad + k, r]
    return out


def cfc_filter_transpose(g: ArrayLike, dt: float, cfc: str | float | None) -> np.ndarray:
    """The transpose of :func:`cfc_filter` (default padding) applied to ``g``.

    :func:`cfc_filter` is linear, ``y = F x`` with ``F`` of shape (n, n); this returns
    ``F.T g``, so row ``j`` of ``F`` (how every input sample reaches output ``j``) costs
    one pass instead of the ``n`` passes of filtering every unit impulse. Each step of
    the zero-phase filter is transposed in reverse order: the crop, the backward and the
    forward recursion (a causal recursion with zero initial state transposes into the
    same recursion run backwards; the steady-state initial condition ``zi x[0]`` into a
    term on the first sample) and the odd-reflection padding.

    Parameters
    ----------
    g : array_like, shape (n,) or (m, n)
    dt : float
        Sample interval (s).
    cfc : str, float or None
        As :func:`cfc_filter` (None: the identity).

    Returns
    -------
    numpy.ndarray, shape like ``g``
    """
    dt = _check_dt(dt)
    value = parse_cfc(cfc)
    arr = np.atleast_2d(np.asarray(g, dtype=float))
    if value is None:
        return np.array(g, dtype=float, copy=True)
    b, a, zi = _recursion(dt, float(value))
    n = arr.shape[-1]
    p = _padlen(n, dt, float(value))
    big = n + 2 * p
    free = lfilter(b, a, np.zeros(big), zi=zi)[0]  # response to zi alone

    def recursion_t(v):  # transpose of the zero-state recursion, and of its zi x0 term
        out = lfilter(b, a, v[:, ::-1], axis=-1)[:, ::-1]
        out[:, 0] += v @ free
        return out

    padded = np.zeros((arr.shape[0], big))
    padded[:, p : p + n] = arr
    grad = recursion_t(padded[:, ::-1])  # the crop, the final reversal, the backward pass
    grad = recursion_t(grad[:, ::-1])  # the reversal between the passes, the forward pass
    out = grad[:, p : p + n].copy()
    left, right = grad[:, :p], grad[:, p + n :]
    k = np.arange(p)
    out[:, 0] += 2.0 * left.sum(axis=1)  # ext[k] = 2 x0 - x[p - k]
    out[:, p - k] -= left
    out[:, -1] += 2.0 * right.sum(axis=1)  # ext[p + n + k] = 2 x[n-1] - x[n-2-k]
    out[:, n - 2 - k] -= right
    return out.reshape(np.shape(g))


def cfc_frequency_response(f: ArrayLike, dt: float, cfc: str | float) -> np.ndarray:
    """Magnitude of the forward-backward CFC filter at frequencies ``f``.

    Parameters
    ----------
    f : array_like, any shape
        Frequencies (Hz), 0 <= f <= Nyquist.
    dt : float
        Sample interval (s), > 0.
    cfc : str or float
        Channel frequency class (see :func:`parse_cfc`).

    Returns
    -------
    numpy.ndarray, shape like ``f``
        Linear gain ``|H(f)|^2`` of the zero-phase pair (``20 log10`` for dB).
    """
    b, a = cfc_coefficients(dt, cfc)
    freq = np.asarray(f, dtype=float)
    if not np.all(np.isfinite(freq)) or np.any(freq < 0.0):
        raise InvalidParameterError("frequencies must be finite and >= 0 Hz")
    z1 = np.exp(-2j * np.pi * freq * dt)
    h = (b[0] + b[1] * z1 + b[2] * z1**2) / (a[0] + a[1] * z1 + a[2] * z1**2)
    return np.abs(h) ** 2
