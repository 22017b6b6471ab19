"""Forward models: the paper's two-mass model plus any subset of physics extensions.

:class:`CrashModel` is what a likelihood calls; it picks the simulator and applies
signal transforms. See docs/physics.md#extensions.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from bayescrash.errors import InvalidParameterError
from bayescrash.model.paper import PARAMETER_NAMES
from bayescrash.model.physics import BASE_PARAMETERS, get_extension
from bayescrash.model.physics.base import Extension, ParameterSpec
from bayescrash.model.solvers.linear import simulate_linear
from bayescrash.model.solvers.response import OUTPUT_NAMES, Response
from bayescrash.model.vehicle import Vehicle
from bayescrash.signal.grid import TimeGrid


class CrashModel:
    """The paper's model for one vehicle, optionally extended.

    Parameters
    ----------
    vehicle : Vehicle
        Masses and impact speed (held fixed; they are measured, not calibrated).
    extensions : sequence of str
        Names of registered physics extensions to add (order is irrelevant: they
        are applied in their declared ``order``).
    """

    def __init__(self, vehicle: Vehicle, extensions: Sequence[str] = ()) -> None:
        self.vehicle = vehicle
        names = list(dict.fromkeys(extensions))
        if len(names) != len(extensions):
            raise InvalidParameterError(f"extension listed twice in {list(extensions)}")
        exts = [get_extension(n) for n in names]
        self.extensions: tuple[type[Extension], ...] = tuple(sorted(exts, key=lambda e: e.order))
        self.parameters: tuple[ParameterSpec, ...] = BASE_PARAMETERS + tuple(
            p for e in self.extensions for p in e.parameters
        )
        clash = {p.name for p in self.parameters}
        if len(clash) != len(self.parameters):
            raise InvalidParameterError("two extensions declare the same parameter name")

    # -- description ----------------------------------------------------------------
    @property
    def extension_names(self) -> tuple[str, ...]:
        """Names of the active extensions, in application order."""
        return tuple(e.name for e in self.extensions)

    @property
    def parameter_names(self) -> tuple[str, ...]:
        """Column names of a parameter vector: ``k1, k2, c1, c2`` then extensions'."""
        return tuple(p.name for p in self.parameters)

    @property
    def n_parameters(self) -> int:
        """Length of a parameter vector."""
        return len(self.parameters)

    @property
    def lower_bounds(self) -> np.ndarray:
        """Physical lower bounds, shape (n_parameters,)."""
        return np.array([p.lower for p in self.parameters])

    @property
    def upper_bounds(self) -> np.ndarray:
        """Physical upper bounds, shape (n_parameters,)."""
        return np.array([p.upper for p in self.parameters])

    @property
    def is_linear(self) -> bool:
        """True when no extension changes the equations of motion."""
        return not any(e.has_force_law() for e in self.extensions)

    def extension_slices(self) -> dict[str, slice]:
        """Column slice of each extension's parameters in a parameter vector."""
        out, start = {}, len(PARAMETER_NAMES)
        for e in self.extensions:
            out[e.name] = slice(start, start + len(e.parameters))
            start += len(e.parameters)
        return out

    def neutral_vector(self, base: np.ndarray) -> np.ndarray:
        """``base`` (k1, k2, c1, c2) extended with every extension's neutral values."""
        tail = [p.neutral for e in self.extensions for p in e.parameters]
        return np.concatenate([np.asarray(base, dtype=float), tail])

    def with_extensions(self, extensions: Sequence[str]) -> CrashModel:
        """The same vehicle with a different set of extensions."""
        return CrashModel(self.vehicle, extensions)

    def __repr__(self) -> str:
        exts = ", ".join(self.extension_names) or "linear"
        return f"CrashModel({exts}; m1={self.vehicle.m1_kg:g} kg, m2={self.vehicle.m2_kg:g} kg)"

    # -- simulation -----------------------------------------------------------------
    def check_theta(self, theta: np.ndarray) -> np.ndarray:
        """Validate a batch of parameter vectors, shape (n_sets, n_parameters)."""
        arr = np.atleast_2d(np.asarray(theta, dtype=float))
        if arr.ndim != 2 or arr.shape[1] != self.n_parameters:
            raise InvalidParameterError(
                f"parameter vectors must have shape (n_sets, {self.n_parameters}) with columns "
                f"{self.parameter_names}, got {np.shape(theta)}"
            )
        return arr

    def in_bounds(self, theta: np.ndarray) -> np.ndarray:
        """Boolean mask of parameter vectors inside the physical bounds, shape (n_sets,)."""
        arr = self.check_theta(theta)
        ok = np.all((arr >= self.lower_bounds) & (arr <= self.upper_bounds), axis=1)
        return ok & np.all(np.isfinite(arr), axis=1)

    def car_parameters(self, theta: np.ndarray) -> np.ndarray:
        """The car's own motion: ``theta`` with the recording's extensions made neutral.

        Extensions that describe the recording rather than the car (a clock offset, a
        sensor filter: ``describes_recording``) get their neutral values, so contact is
        at t = 0 and the accelerations are the masses' own. Predictions of the car
        (:func:`bayescrash.propagation.propagate.propagate`) use this; a prediction of
        the recording keeps ``theta`` as it is.

        Parameters
        ----------
        theta : ndarray, shape (n_sets, n_parameters)

        Returns
        -------
        ndarray, shape (n_sets, n_parameters)
            A copy.
        """
        out = self.check_theta(theta).copy()
        slices = self.extension_slices()
        for ext in self.extensions:
            if ext.describes_recording:
                out[:, slices[ext.name]] = [p.neutral for p in ext.parameters]
        return out

    def link_set(self, theta: np.ndarray, closure_max: np.ndarray) -> np.ndarray:
        """Set the m1-m2 link keeps after the crash (m): the extensions' link sets, summed.

        Zero for the paper's elastic link (:meth:`Extension.link_set`); each extension
        reports the set of the structure its link law adds, so their sets add.

        Parameters
        ----------
        theta : ndarray, shape (n_sets, n_parameters)
        closure_max : ndarray, shape (n_sets,)
            Largest closure of the link, ``max(x2 - x1)`` over the crash (m).

        Returns
        -------
        ndarray, shape (n_sets,)
        """
        theta = self.check_theta(theta)
        closure_max = np.asarray(closure_max, dtype=float)
        if closure_max.shape != (theta.shape[0],):
            raise InvalidParameterError(
                f"closure_max must have shape ({theta.shape[0]},), got {closure_max.shape}"
            )
        total = np.zeros(theta.shape[0])
        slices = self.extension_slices()
        for ext in self.extensions:
            total += ext.link_set(closure_max, theta[:, slices[ext.name]])
        return total

    def contact_time_parameters(self) -> tuple[str, ...]:
        """Names of the parameters that move first contact (their sum is the contact time)."""
        return tuple(e.contact_time_parameter for e in self.extensions if e.contact_time_parameter)

    def contact_times(self, theta: np.ndarray) -> np.ndarray:
        """Time of first contact per set (s), from contact-time parameters; shape (n_sets,)."""
        t_contact = np.zeros(theta.shape[0])
        for ext in self.extensions:
            if ext.contact_time_parameter:
                t_contact += theta[:, self.parameter_names.index(ext.contact_time_parameter)]
        return t_contact

    def simulate(
        self,
        theta: np.ndarray,
        grid: TimeGrid,
        outputs: Sequence[str] = OUTPUT_NAMES,
        out: np.ndarray | None = None,
    ) -> Response:
        """Simulate a batch of parameter vectors.

        Parameters
        ----------
        theta : ndarray, shape (n_sets, n_parameters)
        grid : TimeGrid
        outputs : sequence of str
            Histories wanted (names from ``OUTPUT_NAMES``).
        out : ndarray, shape (n_outputs, n_sets, n_samples), optional
            Output buffer reused by the exact linear simulator (hot loops); ignored
            by extended models.

        Returns
        -------
        Response
            Histories of shape (n_sets, n_samples) and the scalar
            ``permanent_crush_m``, shape (n_sets,) (zero for an elastic front);
            models with force laws also give ``rebound_velocity_mps``.
        """
        theta = self.check_theta(theta)
        base = theta[:, : len(PARAMETER_NAMES)]
        v = self.vehicle
        t_contact = self.contact_times(theta)
        if self.is_linear:
            response = simulate_linear(
                base, v.m1_kg, v.m2_kg, v.v0_mps, grid, outputs, out=out, t_contact=t_contact
            )
        else:
            from bayescrash.model.solvers.nonlinear import simulate_extended

            response = simulate_extended(self, theta, grid, outputs, t_contact=t_contact)
        scalars = dict(response.scalars) or {"permanent_crush_m": np.zeros(theta.shape[0])}
        histories = dict(response.histories)
        for ext in self.extensions:
            if ext.has_transform():
                histories = ext.transform(
                    histories, theta[:, self.extension_slices()[ext.name]], grid
                )
        return Response(grid=response.grid, histories=histories, scalars=scalars)
