"""Study files: parse and validate a ``studies/NAME.toml`` into a :class:`StudySpec`.

A bad file raises :class:`StudySpecError` naming the key. See
docs/studies.md#study-file-format-toml.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomllib

from bayescrash.errors import BayescrashInputError, StudySpecError
from bayescrash.inference.designs import DESIGNS, Design, design_from_mapping, get_design
from bayescrash.model.paper import PARAMETER_NAMES
from bayescrash.propagation.occupant import RestraintPriors
from bayescrash.propagation.propagate import METRIC_NAMES
from bayescrash.resources import STUDIES, default_recording_path, repo_root, study_names
from bayescrash.study.changes import MODES, DesignChange, Variant

__all__ = [
    "KINDS",
    "OCCUPANT_METRICS",
    "REPO_PREFIX",
    "SAMPLER_KEYS",
    "BaselineCar",
    "StudySpec",
    "StudySpecError",
    "SweepFactor",
    "SweepSpec",
    "load_study",
    "parse_study",
    "study_path",
]

#: Study kinds.
KINDS = ("designs", "paper", "sweep")
#: A recording path starting with this resolves against the repository (the folder
#: holding the ``bayescrash`` package), e.g. ``repo:../shared/nhtsa/v10146``.
REPO_PREFIX = "repo:"
#: Metrics that can be the headline occupant load.
OCCUPANT_METRICS = ("olc_mps2", "chest_decel_peak_mps2", "chest_clip3ms_mps2")
#: Keys of ``[sampler]`` (and ``[sampler.quick]``) and their types.
SAMPLER_KEYS: dict[str, type] = {
    "n_starts": int, "n_walkers": int, "chunk": int, "min_steps": int, "max_steps": int,
    "max_wall_s": float, "min_tau_multiple": float, "tau_rtol": float, "moves": str,
}  # fmt: skip
_MASSES = ("m1", "m2")


def study_path(name: str) -> Path:
    """The bundled ``studies/NAME.toml``; the error lists the available study names."""
    path = STUDIES / f"{name}.toml"
    if not path.is_file():
        raise StudySpecError(
            f"no study named {name!r}; available: {', '.join(study_names()) or 'none'} "
            "(or pass --study FILE)"
        )
    return path


@dataclass(frozen=True)
class BaselineCar:
    """How the baseline car is calibrated and sampled (``[baseline]``).

    Attributes
    ----------
    prior : str
        Prior design of the one baseline calibration (default ``"default"``).
    extensions : tuple of str
        Physics extensions of the calibrated model.
    noise : str
        Noise model of the likelihood (default ``"gp"``, the package default).
    draws, quick_draws : int
        Car draws (posterior sample indices shared by every design), full and --quick.
    restraint_per_car : int
        Restraint draws per car draw (the variance split needs >= 2).
    """

    prior: str = "default"
    extensions: tuple[str, ...] = ()
    noise: str = "gp"
    draws: int = 2000
    quick_draws: int = 400
    restraint_per_car: int = 4


@dataclass(frozen=True)
class SweepFactor:
    """One swept design factor: scale ``targets`` together by each grid value.

    Attributes
    ----------
    targets : tuple of str
        Parameters multiplied by the factor (``("k1", "k2")``: scaled together).
    values : tuple of float
        The grid, increasing.
    spacing : {"log", "linear"}
    rel_sd : float
        Uncertainty of each change (as :class:`DesignChange`).
    """

    targets: tuple[str, ...]
    values: tuple[float, ...]
    spacing: str = "log"
    rel_sd: float = 0.0

    @property
    def label(self) -> str:
        """``"c1 scale"`` or ``"k1, k2 scale"``."""
        return f"{', '.join(self.targets)} scale"


@dataclass(frozen=True)
class SweepSpec:
    """A sweep over one or two factors (``[sweep]``); two factors give their full grid."""

    factors: tuple[SweepFactor, ...]

    @property
    def shape(self) -> tuple[int, ...]:
        """Grid shape, one axis per factor."""
        return tuple(len(f.values) for f in self.factors)

    def points(self) -> list[tuple[float, ...]]:
        """Grid points in C order (the last factor varies fastest)."""
        return [
            tuple(f.values[i] for f, i in zip(self.factors, idx, strict=True))
            for idx in np.ndindex(*self.shape)
        ]

    def variants(self) -> tuple[Variant, ...]:
        """One :class:`Variant` per grid point, in :meth:`points` order."""
        out = []
        for point in self.points():
            changes = tuple(
                DesignChange(t, "scale", v, f.rel_sd)
                for f, v in zip(self.factors, point, strict=True)
                for t in f.targets
            )
            name = ", ".join(f"{f.label} {v:.4g}" for f, v in zip(self.factors, point, strict=True))
            out.append(Variant(name, changes))
        return tuple(out)


@dataclass(frozen=True)
class StudySpec:
    """A validated study (units SI; see docs/studies.md for every key)."""

    name: str
    title: str
    kind: str
    description: str
    recording: Path
    channels: Mapping[str, str] | None
    fit_window_s: tuple[float, float]
    m1_kg: float | None
    m2_kg: float | None
    designs: tuple[Design, ...]
    baseline: str
    sampler: Mapping[str, Any]
    sampler_quick: Mapping[str, Any]
    prior_draws: int
    posterior_draws: int
    quick_prior_draws: int
    band_draws: int
    horizon_s: float
    mean_window_s: tuple[float, float]
    headline: str
    metrics: tuple[str, ...]
    compartment: str
    restraint: RestraintPriors
    output_dir: Path | None
    source: Path | None = None
    extra: Mapping[str, Any] = field(default_factory=dict)
    baseline_car: BaselineCar = field(default_factory=BaselineCar)
    changes: tuple[Variant, ...] = ()
    sweep: SweepSpec | None = None

    @property
    def design_names(self) -> tuple[str, ...]:
        """Names of the compared designs, in file order."""
        return tuple(d.name for d in self.designs)

    def channel_choices(self) -> list[str] | None:
        """Channel choices ``"ID:MASS"`` for the calibration (None: recording default)."""
        if self.channels is None:
            return None
        return [f"{k}:{v}" for k, v in self.channels.items()]


# -- small validators ----------------------------------------------------------------


def _fail(key: str, message: str) -> StudySpecError:
    return StudySpecError(f"study file key {key!r}: {message}")


def _check_keys(table: Any, where: str, allowed: Mapping[str, Any] | tuple) -> dict:
    if not isinstance(table, Mapping):
        raise _fail(where, f"must be a table, got {type(table).__name__}")
    unknown = [k for k in table if k not in allowed]
    if unknown:
        raise _fail(
            f"{where}.{unknown[0]}" if where else unknown[0],
            f"unknown key; allowed keys of [{where or 'top level'}]: {', '.join(allowed)}",
        )
    return dict(table)


def _number(value: Any, key: str, lo: float = 0.0, strict: bool = True) -> float:
    ok = isinstance(value, int | float) and not isinstance(value, bool)
    if not ok or not (value > lo if strict else value >= lo) or value != value:
        rel = ">" if strict else ">="
        raise _fail(key, f"must be a number {rel} {lo:g}, got {value!r}")
    return float(value)


def _integer(value: Any, key: str, lo: int = 1) -> int:
    if not isinstance(value, int) or isinstance(value, bool) or value < lo:
        raise _fail(key, f"must be an integer >= {lo}, got {value!r}")
    return int(value)


def _choice(value: Any, key: str, allowed: tuple[str, ...]) -> str:
    if value not in allowed:
        raise _fail(key, f"must be one of {', '.join(map(repr, allowed))}, got {value!r}")
    return str(value)


def _pair(value: Any, key: str, lo: float = 0.0) -> tuple[float, float]:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise _fail(key, f"must be a list of two numbers [start, end], got {value!r}")
    a, b = (_number(v, key, lo, strict=False) for v in value)
    if not a < b:
        raise _fail(key, f"needs start < end, got {value!r}")
    return a, b


def _text(value: Any, key: str) -> str:
    if not isinstance(value, str):
        raise _fail(key, f"must be a string, got {value!r}")
    return value


# -- sections --------------------------------------------------------------------------


def _recording(table: dict, base: Path) -> tuple[Path, dict | None, tuple[float, float]]:
    t = _check_keys(table, "recording", ("path", "channels", "fit_window_s"))
    raw = _text(t.get("path", "default"), "recording.path")
    if raw == "default":
        path = default_recording_path()
    elif raw.startswith(REPO_PREFIX):
        path = (repo_root() / raw.removeprefix(REPO_PREFIX)).resolve()
    else:
        path = Path(raw).expanduser()
        path = path if path.is_absolute() else base / path
    channels = None
    if "channels" in t:
        ch = t["channels"]
        if not isinstance(ch, Mapping) or not ch:
            raise _fail("recording.channels", "must be a table channel-id = 'm1' or 'm2'")
        channels = {str(k): _choice(v, f"recording.channels.{k}", _MASSES) for k, v in ch.items()}
    window = _pair(t.get("fit_window_s", [0.0, 0.15]), "recording.fit_window_s", lo=-1.0)
    return path, channels, window


def _designs(table: Any) -> tuple[tuple[Design, ...], str]:
    t = _check_keys(table, "designs", ("compare", "baseline", "define"))
    defined: dict[str, Design] = {}
    define = t.get("define", {})
    if not isinstance(define, Mapping):
        raise _fail("designs.define", "must be a table of [designs.define.NAME] prior tables")
    for name, priors in define.items():
        if not isinstance(priors, Mapping):
            raise _fail(f"designs.define.{name}", "must be a table of priors by parameter")
        bad = [k for k in priors if k not in ("k1", "k2", "c1", "c2")]
        if bad:
            raise _fail(
                f"designs.define.{name}.{bad[0]}", "unknown parameter; allowed: k1, k2, c1, c2"
            )
        try:
            defined[name] = design_from_mapping(name, priors)
        except BayescrashInputError as exc:
            raise _fail(f"designs.define.{name}", str(exc)) from None
    compare = t.get("compare")
    if not isinstance(compare, list) or len(compare) < 1:
        raise _fail("designs.compare", "missing or empty: a list of design names to compare")
    allowed = (*DESIGNS, *defined)
    designs = []
    for name in compare:
        if name not in allowed:
            raise _fail(
                "designs.compare", f"unknown design {name!r}; allowed: {', '.join(allowed)}"
            )
        designs.append(defined[name] if name in defined else get_design(name))
    if len(set(compare)) != len(compare):
        raise _fail("designs.compare", f"lists a design twice: {compare!r}")
    baseline = _choice(t.get("baseline", compare[0]), "designs.baseline", tuple(compare))
    return tuple(designs), baseline


def _sampler(table: Any, where: str) -> dict[str, Any]:
    t = _check_keys(table, where, (*SAMPLER_KEYS, "quick") if where == "sampler" else SAMPLER_KEYS)
    out: dict[str, Any] = {}
    for key, value in t.items():
        if key == "quick":
            continue
        kind, full = SAMPLER_KEYS[key], f"{where}.{key}"
        if kind is int:
            out[key] = _integer(value, full)
        elif kind is float:
            out[key] = _number(value, full)
        else:
            out[key] = _choice(value, full, ("de", "stretch"))
    return out


_PROPAGATION: dict[str, Callable[[Any, str], Any]] = {
    "prior_draws": _integer,
    "posterior_draws": _integer,
    "quick_prior_draws": _integer,
    "band_draws": lambda v, k: _integer(v, k, 10),
    "horizon_s": _number,
    "mean_window_s": _pair,
}
_PROPAGATION_DEFAULTS = {
    "prior_draws": 20000, "posterior_draws": 20000, "quick_prior_draws": 4000,
    "band_draws": 400, "horizon_s": 0.2, "mean_window_s": (0.07, 0.14),
}  # fmt: skip


def _occupant(table: Any) -> tuple[str, RestraintPriors]:
    keys = ("compartment", "mass_kg", "stiffness_npm", "slack_m", "damping_ratio")
    t = _check_keys(table, "occupant", keys)
    comp = _choice(t.get("compartment", "m2"), "occupant.compartment", _MASSES)
    kw: dict[str, Any] = {}
    if "mass_kg" in t:
        kw["mass_kg"] = _number(t["mass_kg"], "occupant.mass_kg")
    for k in keys[2:]:
        if k in t:
            kw[k] = _pair(t[k], f"occupant.{k}")
    try:
        return comp, RestraintPriors(**kw)
    except BayescrashInputError as exc:
        raise _fail("occupant", str(exc)) from None


def _metrics(table: Any) -> tuple[str, tuple[str, ...]]:
    t = _check_keys(table, "metrics", ("headline", "report"))
    headline = _choice(t.get("headline", "olc_mps2"), "metrics.headline", OCCUPANT_METRICS)
    report = t.get("report", list(METRIC_NAMES))
    if not isinstance(report, list) or not report:
        raise _fail(
            "metrics.report", f"must be a list of metric names from: {', '.join(METRIC_NAMES)}"
        )
    for m in report:
        _choice(m, "metrics.report", METRIC_NAMES)
    return headline, tuple(report)


def _masses(table: Any) -> tuple[float | None, float | None]:
    t = _check_keys(table, "masses", ("m1_kg", "m2_kg"))
    return tuple(_number(t[k], f"masses.{k}") if k in t else None for k in ("m1_kg", "m2_kg"))


def _paper(table: Any) -> dict[str, Any]:
    t = _check_keys(table, "paper", ("calibrate",))
    if "calibrate" in t and not isinstance(t["calibrate"], bool):
        raise _fail("paper.calibrate", f"must be true or false, got {t['calibrate']!r}")
    return t


_BASELINE_KEYS = ("prior", "extensions", "noise", "draws", "quick_draws", "restraint_per_car")


def _baseline(table: Any) -> BaselineCar:
    from bayescrash.inference.noise import noise_model_names
    from bayescrash.model.physics import registered_names

    t = _check_keys(table, "baseline", _BASELINE_KEYS)
    prior = _choice(t.get("prior", "default"), "baseline.prior", tuple(DESIGNS))
    ext = t.get("extensions", [])
    if not isinstance(ext, list):
        raise _fail("baseline.extensions", f"must be a list of extension names, got {ext!r}")
    for name in ext:
        _choice(name, "baseline.extensions", registered_names())
    if len(set(ext)) != len(ext):
        raise _fail("baseline.extensions", f"lists an extension twice: {ext!r}")
    noise = _choice(t.get("noise", "gp"), "baseline.noise", noise_model_names())
    counts = {k: _integer(t[k], f"baseline.{k}") for k in _BASELINE_KEYS[3:] if k in t}
    return BaselineCar(prior, tuple(ext), noise, **counts)


def _parameter_names(car: BaselineCar) -> tuple[str, ...]:
    from bayescrash.model.physics import get_extension

    ext = tuple(p.name for e in car.extensions for p in get_extension(e).parameters)
    return (*PARAMETER_NAMES, *ext)


_CONDITION_KEYS = ("description", "impact_speed_kmh", "payload_kg")


def _change(entry: Any, key: str) -> DesignChange:
    t = _check_keys(entry, key, (*MODES, "rel_sd"))
    modes = [m for m in MODES if m in t]
    if len(modes) != 1:
        raise _fail(key, "needs exactly one of 'scale' (x calibrated value) or 'set' (SI value)")
    mode = modes[0]
    value = _number(t[mode], f"{key}.{mode}")
    rel_sd = _number(t.get("rel_sd", 0.0), f"{key}.rel_sd", strict=False)
    try:
        return DesignChange(key.rsplit(".", 1)[-1], mode, value, rel_sd)
    except BayescrashInputError as exc:
        raise _fail(key, str(exc)) from None


def _changes(table: Any, names: tuple[str, ...]) -> tuple[Variant, ...]:
    if not isinstance(table, Mapping) or not table:
        raise _fail("changes", "must hold one [changes.NAME] table per design")
    out = []
    for name, entry in table.items():
        where = f"changes.{name}"
        t = _check_keys(entry, where, (*_CONDITION_KEYS, *names))
        changes = tuple(_change(t[k], f"{where}.{k}") for k in names if k in t)
        speed = t.get("impact_speed_kmh")
        speed = None if speed is None else _number(speed, f"{where}.impact_speed_kmh") / 3.6
        payload = _number(t.get("payload_kg", 0.0), f"{where}.payload_kg", strict=False)
        if not changes and speed is None and payload == 0:
            raise _fail(where, f"changes nothing; give a parameter ({', '.join(names)}), "
                               "impact_speed_kmh or payload_kg")  # fmt: skip
        text = _text(t.get("description", ""), f"{where}.description")
        try:
            out.append(Variant(str(name), changes, speed, payload, text))
        except BayescrashInputError as exc:
            raise _fail(where, str(exc)) from None
    return tuple(out)


#: Largest grid per sweep factor.
MAX_SWEEP_POINTS = 101
_FACTOR_KEYS = ("targets", "from", "to", "points", "spacing", "rel_sd")


def _sweep(table: Any, names: tuple[str, ...]) -> SweepSpec:
    t = _check_keys(table, "sweep", ("factors",))
    factors = t.get("factors")
    if not isinstance(factors, list) or not 1 <= len(factors) <= 2:
        raise _fail("sweep.factors", "needs one or two [[sweep.factors]] tables")
    out = []
    for i, entry in enumerate(factors):
        where = f"sweep.factors[{i}]"
        f = _check_keys(entry, where, _FACTOR_KEYS)
        targets = f.get("targets")
        if not isinstance(targets, list) or not targets:
            raise _fail(f"{where}.targets", f"must be a list of parameters from {names}")
        for target in targets:
            _choice(target, f"{where}.targets", names)
        lo, hi = _pair([f.get("from"), f.get("to")], f"{where}.from/to")
        if lo <= 0:
            raise _fail(f"{where}.from", "scale factors must be > 0")
        n = _integer(f.get("points", 9), f"{where}.points", 2)
        if n > MAX_SWEEP_POINTS:
            raise _fail(f"{where}.points", f"at most {MAX_SWEEP_POINTS} points, got {n}")
        spacing = _choice(f.get("spacing", "log"), f"{where}.spacing", ("log", "linear"))
        grid = np.geomspace(lo, hi, n) if spacing == "log" else np.linspace(lo, hi, n)
        rel_sd = _number(f.get("rel_sd", 0.0), f"{where}.rel_sd", strict=False)
        values = tuple(float(f"{v:.12g}") for v in grid)  # 0.25..4 (odd n) has exactly 1.0
        out.append(SweepFactor(tuple(targets), values, spacing, rel_sd))
    swept = [t for f in out for t in f.targets]
    if len(set(swept)) != len(swept):
        raise _fail("sweep.factors", "two factors scale the same parameter")
    return SweepSpec(tuple(out))


# -- entry points -------------------------------------------------------------------------

_TOP = ("study", "recording", "masses", "designs", "sampler", "propagation", "metrics",
        "occupant", "output", "paper", "baseline", "changes", "sweep")  # fmt: skip


def parse_study(
    data: Mapping[str, Any], name: str = "study", base: Path | None = None
) -> StudySpec:
    """Validate a parsed TOML mapping.

    Parameters
    ----------
    data : mapping
        The TOML content.
    name : str
        Fallback study name (the file stem).
    base : Path, optional
        Folder relative paths are resolved against (the study file's folder).

    Raises
    ------
    StudySpecError
        Naming the bad key and the allowed values.
    """
    base = base or Path.cwd()
    top = _check_keys(data, "", _TOP)
    study = _check_keys(top.get("study", {}), "study", ("name", "title", "kind", "description"))
    name = _text(study.get("name", name), "study.name")
    kind = _choice(study.get("kind", "designs"), "study.kind", KINDS)
    _check_sections(kind, top)
    path, channels, fit_window = _recording(top.get("recording", {}), base)
    designs, baseline = _designs(top["designs"]) if "designs" in top else ((), "")
    if kind == "designs" and designs and len(designs) < 2:
        raise _fail("designs.compare", "a design study compares at least two designs")
    car = _baseline(top.get("baseline", {}))
    names = _parameter_names(car)
    changes = _changes(top["changes"], names) if "changes" in top else ()
    sweep = _sweep(top["sweep"], names) if "sweep" in top else None
    sampler = _sampler(top.get("sampler", {}), "sampler")
    quick = _sampler(dict(top.get("sampler", {})).get("quick", {}), "sampler.quick")
    prop_t = _check_keys(top.get("propagation", {}), "propagation", _PROPAGATION)
    prop = {k: _PROPAGATION[k](v, f"propagation.{k}") for k, v in prop_t.items()}
    prop = {**_PROPAGATION_DEFAULTS, **prop}
    headline, metrics = _metrics(top.get("metrics", {}))
    compartment, restraint = _occupant(top.get("occupant", {}))
    m1, m2 = _masses(top.get("masses", {}))
    out_t = _check_keys(top.get("output", {}), "output", ("dir",))
    out_dir = Path(_text(out_t["dir"], "output.dir")) if "dir" in out_t else None
    return StudySpec(
        name=name, title=_text(study.get("title", name), "study.title"), kind=kind,
        description=_text(study.get("description", ""), "study.description"),
        recording=path, channels=channels, fit_window_s=fit_window, m1_kg=m1, m2_kg=m2,
        designs=designs, baseline=baseline, sampler=sampler, sampler_quick=quick,
        prior_draws=prop["prior_draws"], posterior_draws=prop["posterior_draws"],
        quick_prior_draws=prop["quick_prior_draws"], band_draws=prop["band_draws"],
        horizon_s=prop["horizon_s"], mean_window_s=tuple(prop["mean_window_s"]),
        headline=headline, metrics=metrics, compartment=compartment, restraint=restraint,
        output_dir=out_dir, extra=_paper(top.get("paper", {})),
        baseline_car=car, changes=changes, sweep=sweep,
    )  # fmt: skip


def _check_sections(kind: str, top: Mapping[str, Any]) -> None:
    """Which tables each kind needs (designs: [designs] and/or [changes]; sweep: [sweep])."""
    if kind == "sweep":
        if "sweep" not in top:
            raise _fail("sweep", "a kind = 'sweep' study needs a [sweep] table with factors")
        for other in ("designs", "changes"):
            if other in top:
                raise _fail(other, "not used by a kind = 'sweep' study (use kind = 'designs')")
        return
    if "sweep" in top:
        raise _fail("sweep", "only a kind = 'sweep' study has a [sweep] table")
    if kind == "paper" and "designs" not in top:
        raise _fail("designs", "missing table [designs] with compare = [design names]")
    if "designs" not in top and "changes" not in top:
        raise _fail(
            "designs",
            "missing table [designs] with compare = [design names] "
            "(or [changes.NAME] tables for baseline + changes)",
        )


def load_study(path: str | Path) -> StudySpec:
    """Read and validate a study file (TOML)."""
    path = Path(path)
    if not path.is_file():
        raise StudySpecError(f"study file {path} does not exist")
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except tomllib.TOMLDecodeError as exc:
        raise StudySpecError(f"{path}: not valid TOML: {exc}") from None
    except UnicodeDecodeError:
        raise StudySpecError(f"{path}: not a UTF-8 text file") from None
    spec = parse_study(data, path.stem, path.resolve().parent)
    return _with_source(spec, path)


def _with_source(spec: StudySpec, path: Path) -> StudySpec:
    from dataclasses import replace

    return replace(spec, source=path.resolve())
