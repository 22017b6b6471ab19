"""Baseline + changes: a design as a change of the calibrated car, with common draws.

A :class:`DesignChange` scales or sets one model parameter (k1, k2, c1, c2 or an
extension parameter), optionally with its own uncertainty; a :class:`Variant` groups a
design's changes and its test conditions (impact speed, payload). :func:`common_draws`
picks the baseline posterior draws and the restraint draws once; :func:`propagate_variant`
pushes the same draws through every variant, so each design is compared with the same
car, and :func:`paired` and :func:`variance_split` summarise the result. See
docs/studies.md#baseline--changes.
"""

from __future__ import annotations

import zlib
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.model.crash_model import CrashModel
from bayescrash.model.vehicle import Vehicle
from bayescrash.propagation.occupant import RestraintPriors
from bayescrash.propagation.propagate import propagate
from bayescrash.signal.grid import TimeGrid

__all__ = [
    "MODES",
    "CommonDraws",
    "DesignChange",
    "Variant",
    "apply_variant",
    "common_draws",
    "improvement_sense",
    "load_names",
    "paired",
    "propagate_variant",
    "stream",
    "variance_split",
]

#: How a change acts on its target: multiply the calibrated value, or replace it.
MODES = ("scale", "set")


def stream(seed: int, label: str) -> np.random.Generator:
    """The random stream ``label`` of a study seeded with ``seed``.

    Each use of randomness has its own stream (``"cars"``, ``"restraint"``,
    ``"change:c1"``), so adding a design or a draw elsewhere never shifts another's.
    """
    return np.random.default_rng([int(seed), zlib.crc32(label.encode("utf-8"))])


@dataclass(frozen=True)
class DesignChange:
    """One parameter change relative to the calibrated car.

    Attributes
    ----------
    target : str
        Model parameter (``k1``, ``k2``, ``c1``, ``c2`` or an extension's).
    mode : {"scale", "set"}
        ``scale``: the calibrated value times ``value``; ``set``: ``value`` itself (SI).
    value : float
        Scale factor or absolute value, > 0.
    rel_sd : float
        The change's own uncertainty: the result is multiplied by a log-normal
        factor of median 1 and log-sd ``rel_sd`` (about the relative sd for small
        values); 0 for an exact change.
    """

    target: str
    mode: str
    value: float
    rel_sd: float = 0.0

    def __post_init__(self) -> None:
        if self.mode not in MODES:
            raise InvalidParameterError(f"change mode must be 'scale' or 'set', got {self.mode!r}")
        if not (np.isfinite(self.value) and self.value > 0):
            raise InvalidParameterError(
                f"change of {self.target}: value must be > 0, got {self.value!r}"
            )
        if not (np.isfinite(self.rel_sd) and self.rel_sd >= 0):
            raise InvalidParameterError(
                f"change of {self.target}: rel_sd must be >= 0, got {self.rel_sd!r}"
            )

    def apply(self, values: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Changed values of the target.

        Parameters
        ----------
        values : ndarray, shape (n,)
            The target's calibrated values, one per car draw.
        rng : np.random.Generator
            The change's own stream (used only when ``rel_sd > 0``).

        Returns
        -------
        ndarray, shape (n,)
        """
        values = np.asarray(values, dtype=float)
        new = values * self.value if self.mode == "scale" else np.full_like(values, self.value)
        if self.rel_sd > 0:
            new = new * np.exp(self.rel_sd * rng.standard_normal(values.shape))
        return new

    def describe(self) -> str:
        """``"c1 x 3.76 +/- 10%"`` or ``"c1 = 3.2e+05 +/- 10%"``."""
        op = "x" if self.mode == "scale" else "="
        sd = f" +/- {100 * self.rel_sd:.3g}%" if self.rel_sd > 0 else ""
        return f"{self.target} {op} {self.value:.4g}{sd}"


@dataclass(frozen=True)
class Variant:
    """A design expressed as changes of the calibrated car and of the test.

    Attributes
    ----------
    name : str
    changes : tuple of DesignChange
        At most one change per target.
    impact_speed_mps : float or None
        Test at another impact speed (None: the recording's).
    payload_kg : float
        Mass added to the compartment-side mass m2 (kg, >= 0).
    description : str
    """

    name: str
    changes: tuple[DesignChange, ...] = ()
    impact_speed_mps: float | None = None
    payload_kg: float = 0.0
    description: str = ""

    def __post_init__(self) -> None:
        targets = [c.target for c in self.changes]
        if len(set(targets)) != len(targets):
            raise InvalidParameterError(f"variant {self.name!r} changes a parameter twice")
        if self.impact_speed_mps is not None and not self.impact_speed_mps > 0:
            raise InvalidParameterError(f"variant {self.name!r}: impact speed must be > 0")
        if not (np.isfinite(self.payload_kg) and self.payload_kg >= 0):
            raise InvalidParameterError(f"variant {self.name!r}: payload_kg must be >= 0")

    @property
    def changes_conditions(self) -> bool:
        """True when the variant changes the test (speed or mass), not only the car."""
        return self.impact_speed_mps is not None or self.payload_kg > 0

    def model(self, base: CrashModel) -> CrashModel:
        """``base`` with this variant's impact speed and payload."""
        v = base.vehicle
        if not self.changes_conditions:
            return base
        speed = v.v0_mps if self.impact_speed_mps is None else self.impact_speed_mps
        return CrashModel(Vehicle(v.m1_kg, v.m2_kg + self.payload_kg, speed), base.extension_names)

    def describe(self) -> str:
        """One line: the changes and conditions."""
        parts = [c.describe() for c in self.changes]
        if self.impact_speed_mps is not None:
            parts.append(f"impact speed {3.6 * self.impact_speed_mps:.4g} km/h")
        if self.payload_kg > 0:
            parts.append(f"payload +{self.payload_kg:g} kg on m2")
        return "; ".join(parts) or "no change"


def apply_variant(
    theta: np.ndarray, names: Sequence[str], variant: Variant, seed: int
) -> np.ndarray:
    """Parameter draws of ``variant`` from the baseline draws.

    Parameters
    ----------
    theta : ndarray, shape (n_cars, n_parameters)
        Baseline posterior draws, columns ``names``.
    names : sequence of str
        Parameter names of the columns.
    variant : Variant
    seed : int
        Study seed: change ``c`` of target ``p`` draws its uncertainty from
        ``stream(seed, "change:p")``, the same in every variant and sweep point.

    Returns
    -------
    ndarray, shape (n_cars, n_parameters)
        A copy; unchanged columns are the baseline's exactly.
    """
    out = np.array(theta, dtype=float, copy=True)
    names = list(names)
    for change in variant.changes:
        if change.target not in names:
            raise InvalidParameterError(
                f"variant {variant.name!r} changes {change.target!r}, not a parameter of the "
                f"calibrated model ({', '.join(names)})"
            )
        j = names.index(change.target)
        out[:, j] = change.apply(out[:, j], stream(seed, f"change:{change.target}"))
    return out


@dataclass(frozen=True, eq=False)
class CommonDraws:
    """The draws every variant shares.

    Attributes
    ----------
    indices : ndarray of int, shape (n_cars,)
        Rows of the baseline posterior draws used as "the car".
    theta : ndarray, shape (n_cars, n_parameters)
        Those rows.
    restraint : ndarray, shape (n_cars, n_restraint, 3)
        Restraint draws (columns ``RESTRAINT_COLUMNS``), ``n_restraint`` per car draw.
    """

    indices: np.ndarray
    theta: np.ndarray
    restraint: np.ndarray

    @property
    def n_cars(self) -> int:
        """Number of car (posterior) draws."""
        return int(self.indices.size)

    @property
    def n_restraint(self) -> int:
        """Restraint draws per car draw."""
        return int(self.restraint.shape[1])


def common_draws(
    posterior: np.ndarray,
    n_cars: int,
    n_restraint: int,
    restraint: RestraintPriors,
    seed: int,
) -> CommonDraws:
    """Draw the car and restraint samples once (streams ``"cars"`` and ``"restraint"``).

    Parameters
    ----------
    posterior : ndarray, shape (n_draws, n_parameters)
        Baseline posterior draws (chains flattened).
    n_cars : int
        Car draws; drawn without replacement when the posterior has enough draws.
    n_restraint : int
        Restraint draws per car draw (>= 2 for the variance split).
    restraint : RestraintPriors
    seed : int

    Returns
    -------
    CommonDraws
    """
    posterior = np.atleast_2d(np.asarray(posterior, dtype=float))
    if n_cars < 1 or n_restraint < 1:
        raise InvalidParameterError("n_cars and n_restraint must be >= 1")
    m = posterior.shape[0]
    idx = stream(seed, "cars").choice(m, size=n_cars, replace=n_cars > m)
    rs = restraint.sample(stream(seed, "restraint"), n_cars * n_restraint)
    return CommonDraws(idx, posterior[idx], rs.reshape(n_cars, n_restraint, 3))


def propagate_variant(
    common: CommonDraws,
    variant: Variant,
    names: Sequence[str],
    model: CrashModel,
    grid: TimeGrid,
    compartment: str,
    occupant_mass_kg: float,
    window: tuple[float, float],
    seed: int,
) -> dict[str, np.ndarray]:
    """Every metric of ``variant`` on the common draws.

    Parameters
    ----------
    common : CommonDraws
    variant : Variant
    names : sequence of str
        Parameter names of ``common.theta``'s columns (``model.parameter_names``).
    model : CrashModel
        The calibrated (baseline) model.
    grid : TimeGrid
        Analysis grid from t = 0.
    compartment : {"m1", "m2"}
    occupant_mass_kg : float
    window : (float, float)
        Window of the ``window_mean_*`` metrics (s).
    seed : int
        Study seed (the changes' own streams).

    Returns
    -------
    dict of str to ndarray
        Metric -> values, shape (n_cars, n_restraint): row i is car draw i, column j
        its restraint draw j (the same in every variant).
    """
    theta = apply_variant(common.theta, names, variant, seed)
    m = variant.model(model)
    rows = np.repeat(theta, common.n_restraint, axis=0)
    out = propagate(
        rows, m.vehicle, grid.dt_s, grid.n_samples, compartment,
        common.restraint.reshape(-1, 3), occupant_mass_kg, window, model=m,
    )  # fmt: skip
    return {k: v.reshape(common.n_cars, common.n_restraint) for k, v in out.items()}


def load_names(compartment: str) -> tuple[str, ...]:
    """The loads a design review compares (occupant, compartment pulse, crush)."""
    return (
        "olc_mps2",
        "chest_decel_peak_mps2",
        "chest_clip3ms_mps2",
        f"peak_accel_{compartment}_mps2",
        f"mean_accel_{compartment}_mps2",
        "dynamic_crush_m",
        "permanent_crush_m",
    )


def improvement_sense(metric: str) -> float:
    """+1 when a lower value is better; -1 for accelerations (negative: higher is better)."""
    return -1.0 if "accel" in metric else 1.0


def paired(design: np.ndarray, baseline: np.ndarray, metric: str) -> dict[str, float]:
    """Summary of the paired difference ``design - baseline`` over common draws.

    Parameters
    ----------
    design, baseline : ndarray, shape (n_cars, n_restraint)
        The same metric under the design and the baseline, same draws row by row.
    metric : str
        Metric name (decides the sense of an improvement, :func:`improvement_sense`).

    Returns
    -------
    dict
        ``mean, sd, q05, q50, q95`` of the difference (metric units), ``p_improvement``
        (share of draws where the design is strictly better), ``p_worse`` (strictly
        worse) and ``n`` (draws where both are finite).
    """
    d = (np.asarray(design, dtype=float) - np.asarray(baseline, dtype=float)).ravel()
    d = d[np.isfinite(d)]
    if d.size == 0:
        nan = float("nan")
        return {"mean": nan, "sd": nan, "q05": nan, "q50": nan, "q95": nan,
                "p_improvement": nan, "p_worse": nan, "n": 0}  # fmt: skip
    s = improvement_sense(metric) * d
    q05, q50, q95 = np.quantile(d, [0.05, 0.5, 0.95])
    return {
        "mean": float(d.mean()), "sd": float(d.std(ddof=1)) if d.size > 1 else 0.0,
        "q05": float(q05), "q50": float(q50), "q95": float(q95),
        "p_improvement": float(np.mean(s < 0)), "p_worse": float(np.mean(s > 0)),
        "n": int(d.size),
    }  # fmt: skip


def variance_split(values: np.ndarray) -> dict[str, float]:
    """How much of a load's spread comes from the car and how much from the restraint.

    Law of total variance with the unbiased one-way ANOVA estimators: with ``R``
    restraint draws per car draw, ``Var_restraint = E[Var(load | car)]`` is the mean
    within-car variance, and ``Var_car = Var(E[load | car])`` is the variance of the
    per-car means minus ``Var_restraint / R`` (clipped at 0).

    Parameters
    ----------
    values : ndarray, shape (n_cars, n_restraint)
        Car draws with all-finite rows are used.

    Returns
    -------
    dict
        ``var_total, var_car, var_restraint`` (units squared), ``car_share``,
        ``restraint_share`` (they sum to 1), ``n_cars``.
    """
    v = np.asarray(values, dtype=float)
    v = v[np.all(np.isfinite(v), axis=1)]
    nan = float("nan")
    if v.shape[0] < 2 or v.shape[1] < 2:
        return {"var_total": nan, "var_car": nan, "var_restraint": nan,
                "car_share": nan, "restraint_share": nan, "n_cars": int(v.shape[0])}  # fmt: skip
    within = float(np.mean(np.var(v, axis=1, ddof=1)))
    car = max(float(np.var(v.mean(axis=1), ddof=1)) - within / v.shape[1], 0.0)
    total = car + within
    share = car / total if total > 0 else nan
    return {
        "var_total": total, "var_car": car, "var_restraint": within,
        "car_share": share, "restraint_share": 1.0 - share if total > 0 else nan,
        "n_cars": int(v.shape[0]),
    }  # fmt: skip
