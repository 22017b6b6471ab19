"""Named prior designs and the parameter space a calibration samples in.

:class:`Design`, the paper's designs, :func:`design_from_mapping` for study files and
:class:`ParameterSpace` (priors, bounds, transforms). See docs/calibration.md#prior-designs
and docs/calibration.md#transforms.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np
from scipy.special import ndtr

from bayescrash.errors import InvalidParameterError
from bayescrash.model.physics.base import ParameterSpec
from bayescrash.model.priors import LogNormal, Prior, TruncatedNormal, Uniform

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


@dataclass(frozen=True)
class Design:
    """A named set of priors, by parameter name.

    Attributes
    ----------
    name : str
        Design name (``"weak_damping"``, ...).
    priors : mapping of str to Prior
        Priors of the parameters the design names; others use their spec default.
    description : str
        One line for reports.
    """

    name: str
    priors: Mapping[str, Prior] = field(default_factory=dict)
    description: str = ""

    def __post_init__(self) -> None:
        object.__setattr__(self, "priors", MappingProxyType(dict(self.priors)))

    def prior_for(self, spec: ParameterSpec) -> Prior:
        """The prior of ``spec`` under this design, truncated to the spec's bounds."""
        prior = self.priors.get(spec.name, spec.prior)
        if isinstance(prior, TruncatedNormal):
            lower, upper = max(prior.lower, spec.lower), min(prior.upper, spec.upper)
            if not lower < upper:
                raise InvalidParameterError(
                    f"design {self.name!r}: prior of {spec.name} lies outside its physical "
                    f"bounds [{spec.lower:g}, {spec.upper:g}]"
                )
            prior = TruncatedNormal(prior.mean, prior.sd, lower, upper)
        elif isinstance(prior, LogNormal):
            lower, upper = max(prior.lower, spec.lower, 0.0), min(prior.upper, spec.upper)
            if (lower, upper) != (prior.lower, prior.upper):
                prior = LogNormal(prior.median, prior.sigma, lower, upper)
        return prior

    def resolve(self, specs: Sequence[ParameterSpec]) -> ParameterSpace:
        """The parameter space of ``specs`` (model then noise parameters) under this design."""
        specs = tuple(specs)
        return ParameterSpace(specs, tuple(self.prior_for(s) for s in specs), self.name)

    def describe(self) -> dict[str, str]:
        """Parameter name -> one-line prior description."""
        return {k: p.describe() for k, p in self.priors.items()}


def _paper(c1: float, c2: float, k1: float, k2: float, text: str, name: str) -> Design:
    priors = {
        "k1": TruncatedNormal(k1, 200000.0, 0.0),
        "k2": TruncatedNormal(k2, 15000.0, 0.0),
        "c1": TruncatedNormal(c1, 10000.0, 0.0),
        "c2": TruncatedNormal(c2, 1500.0, 0.0),
    }
    return Design(name, priors, text)


_K1, _K2 = 1895790.0, 1479080.0
_WEAK_C1, _WEAK_C2 = 87000.0, 4000.0

#: The built-in designs. The stiffness designs keep the weak-damping priors on c1, c2
#: (the seed's Table 3 is garbled; see docs/calibration.md).
DESIGNS: Mapping[str, Design] = MappingProxyType(
    {
        "default": Design("default", {}, "weakly informative log-normal priors (BASE_PARAMETERS)"),
        "weak_damping": _paper(
            _WEAK_C1, _WEAK_C2, _K1, _K2, "seed Table 2, weak damping", "weak_damping"
        ),
        "strong_damping": _paper(
            327000.0, 16000.0, _K1, _K2, "seed Table 2, strong damping", "strong_damping"
        ),
        "weak_stiffness": _paper(
            _WEAK_C1, _WEAK_C2, 995790.0, 779080.0, "seed Table 3, weak springs", "weak_stiffness"
        ),
        "strong_stiffness": _paper(
            _WEAK_C1,
            _WEAK_C2,
            3695790.0,
            2879080.0,
            "seed Table 3, strong springs",
            "strong_stiffness",
        ),
    }
)


def get_design(name: str | Design) -> Design:
    """The built-in design called ``name`` (a :class:`Design` is returned unchanged)."""
    if isinstance(name, Design):
        return name
    try:
        return DESIGNS[name]
    except KeyError:
        raise InvalidParameterError(
            f"unknown prior design {name!r}; known designs: {', '.join(DESIGNS)}"
        ) from None


#: Distribution keywords of a study-file prior and the keys each needs (then optional).
_DIST_KEYS: dict[str, tuple[tuple[str, ...], tuple[str, ...]]] = {
    "normal": (("mean", "sd"), ("lower", "upper")),
    "lognormal": (("median", "sigma"), ("lower", "upper")),
    "uniform": (("lower", "upper"), ()),
}


def _number(entry: Mapping, key: str, where: str) -> float:
    value = entry[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise InvalidParameterError(f"{where}: {key!r} must be a number, got {value!r}")
    return float(value)


def prior_from_mapping(entry: Mapping, where: str = "prior") -> Prior:
    """One prior from ``{"dist": "normal", "mean": ..., "sd": ...}`` (or lognormal, uniform).

    A ``normal`` prior may give ``lower``/``upper``; it is always truncated to the
    parameter's physical bounds when resolved.
    """
    if not isinstance(entry, Mapping):
        raise InvalidParameterError(f"{where}: expected a table with a 'dist' key, got {entry!r}")
    dist = str(entry.get("dist", "")).lower()
    if dist not in _DIST_KEYS:
        raise InvalidParameterError(
            f"{where}: 'dist' must be one of {', '.join(_DIST_KEYS)}, got {entry.get('dist')!r}"
        )
    required, optional = _DIST_KEYS[dist]
    missing = [k for k in required if k not in entry]
    extra = [k for k in entry if k not in (*required, *optional, "dist")]
    if missing or extra:
        bad = f"missing {missing}" if missing else f"unknown keys {extra}"
        allowed = ", ".join(("dist", *required, *optional))
        raise InvalidParameterError(f"{where}: {bad}; a {dist} prior takes: {allowed}")
    v = {k: _number(entry, k, where) for k in (*required, *optional) if k in entry}
    if dist == "normal":
        return TruncatedNormal(v["mean"], v["sd"], v.get("lower", -np.inf), v.get("upper", np.inf))
    if dist == "lognormal":
        return LogNormal(v["median"], v["sigma"], v.get("lower", 0.0), v.get("upper", np.inf))
    return Uniform(v["lower"], v["upper"])


def design_from_mapping(name: str, mapping: Mapping, description: str = "") -> Design:
    """A design from a study-file table ``{param: {"dist": ..., ...}, ...}``.

    Raises
    ------
    InvalidParameterError
        Naming the bad parameter key and the allowed distributions and keys.
    """
    if not isinstance(mapping, Mapping):
        raise InvalidParameterError(f"design {name!r}: expected a table of priors by parameter")
    priors = {
        str(k): prior_from_mapping(e, f"design {name!r}, parameter {k!r}")
        for k, e in mapping.items()
    }
    return Design(name, priors, description or f"study-defined design {name!r}")


# -- fast vectorised log densities ------------------------------------------------------
def _gaussian_row(prior: Prior) -> tuple[bool, float, float, float] | None:
    """``(of_log, loc, scale, log_const)`` of a prior that is a truncated normal of x or log x.

    ``log_const`` includes the truncation mass (computed on the side of the mean with no
    cancellation); None for any other prior.
    """
    if isinstance(prior, TruncatedNormal):
        a, b = (prior.lower - prior.mean) / prior.sd, (prior.upper - prior.mean) / prior.sd
        mass = ndtr(-a) - ndtr(-b) if a > 0 else ndtr(b) - ndtr(a)
        return False, prior.mean, prior.sd, -np.log(prior.sd) - _LOG_SQRT_2PI - np.log(mass)
    if isinstance(prior, LogNormal):
        mu, sd = float(np.log(prior.median)), prior.sigma
        cdf = [ndtr((np.log(v) - mu) / sd) if v > 0 else 0.0 for v in (prior.lower, prior.upper)]
        return True, mu, sd, -np.log(sd) - _LOG_SQRT_2PI - np.log(cdf[1] - cdf[0])
    return None


class _PriorTerms:
    """The log prior of every column: normal and log-normal columns in one array pass.

    The log prior is evaluated for every walker of every step, so the TruncatedNormal
    and LogNormal columns (all of the built-in priors) are one array expression; any
    other prior (Uniform, or one defined outside the package) uses its own ``logpdf``.
    Tests check the sum against each prior's ``logpdf``.
    """

    def __init__(self, priors: tuple[Prior, ...]) -> None:
        rows = {j: _gaussian_row(p) for j, p in enumerate(priors)}
        gauss = [j for j, r in rows.items() if r is not None]
        self._idx = np.array(gauss, dtype=int)
        table = np.array([rows[j] for j in gauss], dtype=float).reshape(len(gauss), 4)
        self._of_log = table[:, 0].astype(bool)
        self._loc, self._scale, self._const = table[:, 1], table[:, 2], table[:, 3]
        self._lo = np.array([priors[j].lower for j in gauss], dtype=float)
        self._hi = np.array([priors[j].upper for j in gauss], dtype=float)
        self._others = [(j, priors[j].logpdf) for j, r in rows.items() if r is None]

    def __call__(self, theta: np.ndarray) -> np.ndarray:
        """Summed log prior, theta (n, n_dim) -> (n,); -inf outside a prior's range."""
        total = np.zeros(theta.shape[0])
        if self._idx.size:
            x = theta[:, self._idx]
            with np.errstate(divide="ignore", invalid="ignore"):
                tx = np.where(self._of_log, np.log(x), x)
                z = (tx - self._loc) / self._scale
                vals = self._const - 0.5 * z * z - np.where(self._of_log, tx, 0.0)
            inside = (x >= self._lo) & (x <= self._hi) & (~self._of_log | (x > 0))
            total += np.where(inside.all(axis=1), vals.sum(axis=1), -np.inf)
        for j, logpdf in self._others:
            total += logpdf(theta[:, j])
        return total


class ParameterSpace:
    """Priors, bounds and the unconstrained transform of a calibration's parameters.

    Parameters
    ----------
    specs : tuple of ParameterSpec
        Model parameters then noise parameters, in parameter-vector order.
    priors : tuple of Prior
        One prior per spec (already truncated to the bounds).
    design_name : str
        Name of the design the priors came from.
    """

    def __init__(
        self, specs: tuple[ParameterSpec, ...], priors: tuple[Prior, ...], design_name: str
    ) -> None:
        if len(specs) != len(priors):
            raise InvalidParameterError("one prior per parameter is required")
        self.specs, self.priors, self.design_name = specs, priors, design_name
        self.names: tuple[str, ...] = tuple(s.name for s in specs)
        self.lower = np.array([s.lower for s in specs], dtype=float)
        self.upper = np.array([s.upper for s in specs], dtype=float)
        self.kinds: tuple[str, ...] = tuple(
            _kind(lo, up) for lo, up in zip(self.lower, self.upper, strict=False)
        )
        self._prior_terms = _PriorTerms(priors)

    @property
    def n_dim(self) -> int:
        """Number of parameters."""
        return len(self.specs)

    def index(self, name: str) -> int:
        """Column of parameter ``name``."""
        return self.names.index(name)

    def in_bounds(self, theta: np.ndarray) -> np.ndarray:
        """Mask of rows inside the physical bounds, theta (n, n_dim) -> (n,)."""
        theta = np.atleast_2d(theta)
        ok = (theta >= self.lower) & (theta <= self.upper) & np.isfinite(theta)
        return np.all(ok, axis=1)

    def log_prior(self, theta: np.ndarray) -> np.ndarray:
        """Log prior density in physical units, theta (n, n_dim) -> (n,); -inf out of bounds."""
        theta = np.atleast_2d(np.asarray(theta, dtype=float))
        return np.where(self.in_bounds(theta), self._prior_terms(theta), -np.inf)

    def sample_prior(self, rng: np.random.Generator, n: int) -> np.ndarray:
        """``n`` prior draws, shape (n, n_dim)."""
        return np.column_stack([p.sample(rng, n) for p in self.priors])

    def to_unconstrained(self, theta: np.ndarray) -> np.ndarray:
        """Physical ``theta`` (..., n_dim) -> unconstrained ``u`` (same shape)."""
        theta = np.asarray(theta, dtype=float)
        u = np.empty_like(theta)
        with np.errstate(divide="ignore", invalid="ignore"):
            for j, kind in enumerate(self.kinds):
                x, lo, up = theta[..., j], self.lower[j], self.upper[j]
                if kind == "log":
                    u[..., j] = np.log(x)
                elif kind == "logit":
                    p = (x - lo) / (up - lo)
                    u[..., j] = np.log(p) - np.log1p(-p)
                elif kind == "log_shift":
                    u[..., j] = np.log(x - lo)
                else:
                    u[..., j] = x
        return u

    def from_unconstrained(self, u: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Unconstrained ``u`` (n, n_dim) -> (physical theta (n, n_dim), log|dx/du| (n,))."""
        u = np.atleast_2d(np.asarray(u, dtype=float))
        theta = np.empty_like(u)
        log_jac = np.zeros(u.shape[0])
        for j, kind in enumerate(self.kinds):
            uj, lo, up = u[:, j], self.lower[j], self.upper[j]
            if kind == "log":
                theta[:, j] = np.exp(uj)
                log_jac += uj
            elif kind == "logit":
                s = 0.5 * (1.0 + np.tanh(0.5 * uj))  # overflow-free sigmoid
                theta[:, j] = lo + (up - lo) * s
                log_jac += np.log(up - lo) - np.logaddexp(0.0, uj) - np.logaddexp(0.0, -uj)
            elif kind == "log_shift":
                theta[:, j] = lo + np.exp(uj)
                log_jac += uj
            else:
                theta[:, j] = uj
        return theta, log_jac

    def unconstrained_bounds(self) -> tuple[np.ndarray, np.ndarray]:
        """Bounds of ``u`` implied by the physical bounds, each shape (n_dim,)."""
        lo, hi = np.full(self.n_dim, -np.inf), np.full(self.n_dim, np.inf)
        m = self.kinds_array("log")
        lo[m], hi[m] = np.log(self.lower[m]), np.log(self.upper[m])
        return lo, hi

    def with_upper_bound(self, name: str, upper: float) -> ParameterSpace:
        """This space with parameter ``name``'s upper bound lowered to ``upper``.

        Its prior is truncated there too (renormalised on what is left); a bound at or
        above the present one returns the space itself.
        """
        j = self.index(name)
        spec, prior = self.specs[j], self.priors[j]
        if not upper < spec.upper:
            return self
        if not upper > spec.lower:
            raise InvalidParameterError(
                f"{name}: upper bound {upper:g} is not above its lower bound {spec.lower:g}"
            )
        specs = list(self.specs)
        priors = list(self.priors)
        specs[j] = dataclasses.replace(spec, upper=float(upper))
        if hasattr(prior, "upper"):
            priors[j] = dataclasses.replace(prior, upper=min(prior.upper, float(upper)))
        return ParameterSpace(tuple(specs), tuple(priors), self.design_name)

    def kinds_array(self, kind: str) -> np.ndarray:
        """Boolean mask of parameters with transform ``kind``, shape (n_dim,)."""
        return np.array([k == kind for k in self.kinds])

    def describe(self) -> dict[str, str]:
        """Parameter name -> prior description."""
        return {n: p.describe() for n, p in zip(self.names, self.priors, strict=False)}


def _kind(lower: float, upper: float) -> str:
    if np.isfinite(lower) and lower > 0:
        return "log"
    if np.isfinite(lower) and np.isfinite(upper):
        return "logit"
    if np.isfinite(lower):
        return "log_shift"
    return "identity"
