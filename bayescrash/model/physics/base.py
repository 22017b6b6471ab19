"""What a physics extension declares, and how extensions plug into the simulators.

Holds :class:`Extension`, :class:`ParameterSpec` and the registry (:func:`register`).
See docs/physics.md#extension-hooks for the hook signatures and their order, and
docs/extending.md#a-physics-mechanism for adding one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.model.priors import Prior

#: The force-hook attributes of an extension, one per element in element order:
#: 1 barrier-m1 (front), 2 m1-m2 (link), 3 barrier-m2 (rails).
FORCE_HOOKS: tuple[str, ...] = ("front_hook", "link_hook", "rail_hook")

#: Crash phases an extension can declare (where its effect shows in the pulse).
PHASES: tuple[str, ...] = ("onset", "loading", "peak", "unloading", "rebound", "whole_pulse")


@dataclass(frozen=True)
class ParameterSpec:
    """One parameter of a model: the base model's or an extension's.

    Attributes
    ----------
    name : str
        Unique name (used as a column name in posteriors and reports).
    unit : str
        SI unit, e.g. ``"N/m"`` or ``"1"`` for dimensionless.
    lower, upper : float
        Physical bounds; the prior's support lies inside them.
    prior : Prior
        Default prior (see :mod:`bayescrash.model.priors`).
    meaning : str
        One line a design reviewer understands.
    neutral : float
        Value at which the parameter's extension has no effect (NaN if none).
    """

    name: str
    unit: str
    lower: float
    upper: float
    prior: Prior
    meaning: str
    neutral: float = float("nan")

    def __post_init__(self) -> None:
        if not self.lower < self.upper:
            raise InvalidParameterError(f"{self.name}: lower bound must be below upper bound")


class Extension:
    """Base class of physics extensions; subclasses set the class attributes."""

    name: ClassVar[str] = ""
    #: The catalogue mechanism (docs/conventions.md) this extension is a form of, when
    #: that is not its own name: verdicts and ``diagnosis.json`` report the mechanism.
    mechanism: ClassVar[str] = ""
    meaning: ClassVar[str] = ""
    phase: ClassVar[str] = "whole_pulse"
    parameters: ClassVar[tuple[ParameterSpec, ...]] = ()
    order: ClassVar[int] = 50
    #: Position in the catalogue (docs/conventions.md order); extensions registered
    #: from outside the package keep the default and follow in registration order.
    rank: ClassVar[int] = 1000
    n_history: ClassVar[int] = 0
    front_hook: ClassVar[Callable | None] = None
    link_hook: ClassVar[Callable | None] = None
    #: Force hook of element 3, the rails from the barrier to m2 (absent in the
    #: paper's chain); its base spring and damper forces are zero.
    rail_hook: ClassVar[Callable | None] = None
    #: Name of a parameter that moves first contact on the recording's clock (s);
    #: the simulators then start the impact at that time, exactly.
    contact_time_parameter: ClassVar[str | None] = None
    #: True when the extension describes how the recording sees the car (its clock,
    #: its sensor) rather than the car: predictions of the car
    #: (:meth:`CrashModel.car_parameters`) set its parameters to their neutral values.
    describes_recording: ClassVar[bool] = False
    #: False for an extension the diagnosis does not try by default (one that changes
    #: what the model's masses stand for rather than adding a mechanism to them).
    diagnosis_candidate: ClassVar[bool] = True
    #: Another candidate this form contains as a limit (a soft front of vanishing depth
    #: is a contact separation): when that candidate alone scores within the decision
    #: bar of this one, the diagnosis names it instead (docs/diagnosis.md#the-decision-rule).
    reduces_to: ClassVar[str | None] = None

    @classmethod
    def history_init(cls) -> np.ndarray:
        """Initial history variables at contact, shape (n_history,)."""
        return np.zeros(cls.n_history)

    @classmethod
    def transform(cls, histories: dict, params: np.ndarray, grid) -> dict:
        """Signal transform of simulated histories (identity unless overridden).

        Parameters
        ----------
        histories : dict of str to ndarray, each shape (n_sets, n_samples)
        params : ndarray, shape (n_sets, len(parameters))
        grid : TimeGrid

        Returns
        -------
        dict of str to ndarray, same shapes
        """
        return histories

    @classmethod
    def permanent_crush(cls, history: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Permanent crush this extension leaves (m), shape (n_sets,); zero by default.

        Parameters
        ----------
        history : ndarray, shape (n_sets, n_history)
            The extension's history variables at the end of the simulation.
        params : ndarray, shape (n_sets, len(parameters))
        """
        return np.zeros(history.shape[0])

    @classmethod
    def link_set(cls, closure_max: np.ndarray, params: np.ndarray) -> np.ndarray:
        """Set the m1-m2 link keeps after the crash (m), shape (n_sets,); zero by default.

        The link's elastic spring gives back all its closure; an extension whose
        link law stands for structure that crushes (a bottoming out's stop) reports the
        part of the largest closure that structure keeps. Read by
        :func:`bayescrash.propagation.propagate.kept_crush`
        (docs/diagnosis.md#predicted-quantities).

        Parameters
        ----------
        closure_max : ndarray, shape (n_sets,)
            Largest closure of the link, ``max(x2 - x1)`` (m).
        params : ndarray, shape (n_sets, len(parameters))
        """
        return np.zeros(np.shape(closure_max)[0])

    @classmethod
    def stiffening(cls, params: np.ndarray, v0: float) -> tuple:
        """Bounds on what the extension adds to the fastest rate (for the step size).

        Parameters
        ----------
        params : ndarray, shape (n_sets, len(parameters))
        v0 : float
            Impact speed (m/s).

        Returns
        -------
        front, link : ndarray or float
            Factors on k1 and k2 (>= 1 where the law stiffens).
        damping : ndarray or float
            Damping added to c1 (N.s/m).
        """
        return 1.0, 1.0, 0.0

    @classmethod
    def has_force_law(cls) -> bool:
        """True when the extension changes the equations of motion."""
        return any(getattr(cls, h) is not None for h in FORCE_HOOKS)

    @classmethod
    def has_transform(cls) -> bool:
        """True when the extension transforms the simulated signals."""
        return cls.transform.__func__ is not Extension.transform.__func__

    @classmethod
    def parameter_names(cls) -> tuple[str, ...]:
        """Names of the extension's parameters, in order."""
        return tuple(p.name for p in cls.parameters)


_REGISTRY: dict[str, type[Extension]] = {}


def register(ext: type[Extension]) -> type[Extension]:
    """Class decorator adding an extension to the registry (checks its declaration)."""
    if not ext.name or not ext.meaning:
        raise InvalidParameterError(f"{ext.__name__} must declare a name and a meaning")
    if ext.phase not in PHASES:
        raise InvalidParameterError(f"{ext.name}: phase {ext.phase!r} not in {PHASES}")
    if not (ext.has_force_law() or ext.has_transform() or ext.contact_time_parameter):
        raise InvalidParameterError(
            f"{ext.name}: declares neither force hooks, a transform nor a contact time"
        )
    if ext.contact_time_parameter and ext.contact_time_parameter not in ext.parameter_names():
        raise InvalidParameterError(f"{ext.name}: contact_time_parameter is not a parameter")
    _REGISTRY[ext.name] = ext
    return ext


def unregister(name: str) -> None:
    """Remove an extension (for tests that register temporary ones)."""
    _REGISTRY.pop(name, None)


def get_extension(name: str) -> type[Extension]:
    """The registered extension called ``name``; a clear error lists the known ones."""
    try:
        return _REGISTRY[name]
    except KeyError:
        raise InvalidParameterError(
            f"unknown physics extension {name!r}; known: {sorted(_REGISTRY)}"
        ) from None


def mechanism_of(name: str) -> str:
    """The catalogue mechanism extension ``name`` reports as (its own name by default)."""
    return get_extension(name).mechanism or name


def reduced_form(name: str) -> str | None:
    """The candidate extension ``name`` contains as a limit (``Extension.reduces_to``).

    None when it has none, or when ``name`` is not registered (made-up candidates of
    the selection's tests).
    """
    ext = _REGISTRY.get(name)
    return None if ext is None else ext.reduces_to


def mechanism_label(name: str) -> str:
    """``"mechanism"``, or ``"mechanism (as form)"`` for a second form of a mechanism."""
    mechanism = mechanism_of(name)
    return mechanism if mechanism == name else f"{mechanism} (as {name})"


def candidate_names() -> tuple[str, ...]:
    """Registered extensions the diagnosis tries by default (``diagnosis_candidate``)."""
    return tuple(n for n in registered_names() if _REGISTRY[n].diagnosis_candidate)


def registered_names() -> tuple[str, ...]:
    """Names of all registered extensions: by ``rank``, then in registration order."""
    order = {name: i for i, name in enumerate(_REGISTRY)}
    return tuple(sorted(_REGISTRY, key=lambda n: (_REGISTRY[n].rank, order[n])))
