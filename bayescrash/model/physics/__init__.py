"""Physics the paper's linear model leaves out, as a registry of small extensions.

Importing this package discovers and registers the built-in extensions (one module
each, named as in docs/conventions.md); one registered from outside with
:func:`register` is used like them. :mod:`bayescrash.model.physics.base` says what an
extension declares; docs/extending.md how to add one.
"""

from __future__ import annotations

import importlib
import pkgutil

from bayescrash.model.physics.base import (
    PHASES,
    Extension,
    ParameterSpec,
    candidate_names,
    get_extension,
    mechanism_label,
    mechanism_of,
    reduced_form,
    register,
    registered_names,
    unregister,
)
from bayescrash.model.priors import LogNormal

#: The paper's four parameters with weakly informative default priors (the
#: ``default`` design): log-normal, median near the paper's regression scale, a
#: factor e (sigma = 1) either way, bounded to physically possible values.
BASE_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec(
        "k1", "N/m", 1e4, 1e9, LogNormal(2.0e6, 1.0, 1e4, 1e9), "front structure stiffness"
    ),
    ParameterSpec("k2", "N/m", 1e4, 1e9, LogNormal(1.5e6, 1.0, 1e4, 1e9), "m1-m2 link stiffness"),
    ParameterSpec(
        "c1", "N.s/m", 1e2, 1e8, LogNormal(1.0e5, 1.0, 1e2, 1e8), "front structure damping"
    ),
    ParameterSpec("c2", "N.s/m", 1e1, 1e8, LogNormal(1.5e4, 1.5, 1e1, 1e8), "m1-m2 link damping"),
)

# Every module of this package except ``base`` defines and registers one extension.
for _module in pkgutil.iter_modules(__path__):
    if _module.name != "base":
        importlib.import_module(f"{__name__}.{_module.name}")

#: The extensions shipped with the package, discovered above, in catalogue order.
BUILTIN_EXTENSIONS: tuple[str, ...] = registered_names()

__all__ = [
    "BASE_PARAMETERS",
    "BUILTIN_EXTENSIONS",
    "PHASES",
    "Extension",
    "ParameterSpec",
    "candidate_names",
    "get_extension",
    "mechanism_label",
    "mechanism_of",
    "reduced_form",
    "register",
    "registered_names",
    "unregister",
]
