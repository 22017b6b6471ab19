"""The seed paper's two-mass, two-spring, two-damper barrier model.

State-space matrices of ``barrier -(k1, c1)- m1 -(k2, c2)- m2``. See
docs/physics.md#the-papers-model (equations, signs, the seed's misprinted ``Y'``).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from bayescrash.errors import InvalidParameterError

#: Names of the four calibrated parameters, in the order used by every parameter array.
PARAMETER_NAMES: tuple[str, ...] = ("k1", "k2", "c1", "c2")

#: SI units of the model's parameters.
PARAMETER_UNITS: dict[str, str] = {
    "m1": "kg",
    "m2": "kg",
    "k1": "N/m",
    "k2": "N/m",
    "c1": "N.s/m",
    "c2": "N.s/m",
}

#: The paper's least-squares values (Section 3.1), for side-by-side reports.
PAPER_REGRESSION: dict[str, float] = {
    "k1": 4692741.0,
    "k2": 1925740.0,
    "c1": 108636.0,
    "c2": 52409.0,
}


def _check_positive_finite(name: str, value: float) -> float:
    value = float(value)
    if not np.isfinite(value):
        raise InvalidParameterError(f"{name} must be finite, got {value!r}")
    if value <= 0.0:
        unit = PARAMETER_UNITS.get(name, "")
        raise InvalidParameterError(f"{name} must be positive, got {value!r} {unit}".rstrip())
    return value


@dataclass(frozen=True)
class ModalProperties:
    """Modal description of the two-mass model.

    Attributes
    ----------
    natural_frequencies_rad_s : ndarray, shape (2,)
        Undamped natural frequencies ``omega_i`` from ``det(K - omega^2 M) = 0``,
        ascending.
    damping_ratios : ndarray, shape (2,)
        Classical modal damping ratios ``zeta_i = phi_i^T C phi_i / (2 omega_i)``
        with mass-normalised undamped mode shapes ``phi_i``. Exact when the damping
        is proportional (``C = a M + b K``); otherwise the standard approximation
        that ignores modal coupling through ``C``.
    mode_shapes : ndarray, shape (2, 2)
        Mass-normalised undamped mode shapes, one per column.
    eigenvalues : ndarray, shape (4,), complex
        Exact eigenvalues of ``A`` (poles of the damped system), sorted by magnitude.
    """

    natural_frequencies_rad_s: np.ndarray
    damping_ratios: np.ndarray
    mode_shapes: np.ndarray
    eigenvalues: np.ndarray

    @property
    def natural_frequencies_hz(self) -> np.ndarray:
        """Undamped natural frequencies in Hz, shape (2,)."""
        return self.natural_frequencies_rad_s / (2.0 * np.pi)


@dataclass(frozen=True)
class TwoMassModel:
    """The paper's linear two-mass barrier model with validated parameters.

    Parameters
    ----------
    m1, m2 : float
        Masses (kg). ``m1`` is next to the barrier.
    k1, k2 : float
        Stiffness of the front element (barrier to m1) and the link m1-m2 (N/m).
    c1, c2 : float
        Damping of the front element and of the link (N.s/m).

    Raises
    ------
    InvalidParameterError
        If any value is non-finite or not positive.
    """

    m1: float
    m2: float
    k1: float
    k2: float
    c1: float
    c2: float

    def __post_init__(self) -> None:
        for f in fields(self):
            object.__setattr__(self, f.name, _check_positive_finite(f.name, getattr(self, f.name)))

    @classmethod
    def from_theta(cls, theta: np.ndarray, m1: float, m2: float) -> TwoMassModel:
        """Build from a parameter vector ``[k1, k2, c1, c2]`` (shape (4,)) and masses."""
        theta = np.asarray(theta, dtype=float)
        if theta.shape != (4,):
            raise InvalidParameterError(
                f"theta must have shape (4,) [k1,k2,c1,c2], got {theta.shape}"
            )
        return cls(m1=m1, m2=m2, k1=theta[0], k2=theta[1], c1=theta[2], c2=theta[3])

    @property
    def theta(self) -> np.ndarray:
        """The calibrated parameters ``[k1, k2, c1, c2]``, shape (4,)."""
        return np.array([self.k1, self.k2, self.c1, self.c2])

    @property
    def total_mass(self) -> float:
        """``m1 + m2`` (kg)."""
        return self.m1 + self.m2

    # -- matrices -----------------------------------------------------------------
    @property
    def mass_matrix(self) -> np.ndarray:
        """Mass matrix M, shape (2, 2)."""
        return np.diag([self.m1, self.m2])

    @property
    def stiffness_matrix(self) -> np.ndarray:
        """Stiffness matrix K, shape (2, 2)."""
        return np.array([[self.k1 + self.k2, -self.k2], [-self.k2, self.k2]])

    @property
    def damping_matrix(self) -> np.ndarray:
        """Damping matrix C (of the equations of motion, not the output map), shape (2, 2)."""
        return np.array([[self.c1 + self.c2, -self.c2], [-self.c2, self.c2]])

    @property
    def A(self) -> np.ndarray:
        """State matrix, shape (4, 4), as printed in the paper."""
        return state_matrices(self.theta[None, :], self.m1, self.m2)[0]

    @property
    def B(self) -> np.ndarray:
        """Input matrix for ``F = [F1, F2]``, shape (4, 2)."""
        return np.array([[0.0, 0.0], [0.0, 0.0], [1.0 / self.m1, 0.0], [0.0, 1.0 / self.m2]])

    @property
    def C(self) -> np.ndarray:
        """Output matrix selecting the displacements ``X = [x1, x2]``, shape (2, 4)."""
        return np.array([[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0]])

    # -- modes --------------------------------------------------------------------
    def eigenvalues(self) -> np.ndarray:
        """Eigenvalues of ``A`` (the damped poles), shape (4,), sorted by magnitude."""
        lam = np.linalg.eigvals(self.A)
        return lam[np.lexsort((lam.imag, np.abs(lam)))]

    def modes(self) -> ModalProperties:
        """Natural frequencies, damping ratios and mode shapes of both modes."""
        m_inv_sqrt = np.diag(1.0 / np.sqrt([self.m1, self.m2]))
        k_tilde = m_inv_sqrt @ self.stiffness_matrix @ m_inv_sqrt
        omega_sq, vecs = np.linalg.eigh(k_tilde)
        shapes = m_inv_sqrt @ vecs  # mass-normalised: phi^T M phi = I
        omega = np.sqrt(omega_sq)
        modal_c = np.einsum("ji,jk,ki->i", shapes, self.damping_matrix, shapes)
        zeta = modal_c / (2.0 * omega)
        return ModalProperties(omega, zeta, shapes, self.eigenvalues())

    # -- frequency domain ---------------------------------------------------------
    def resolvent(self, s: complex | np.ndarray) -> np.ndarray:
        """The resolvent ``(sI - A)^-1``.

        Parameters
        ----------
        s : complex or ndarray of complex, shape (n,)
            Laplace variable(s).

        Returns
        -------
        ndarray, shape (4, 4) or (n, 4, 4), complex
        """
        s_arr = np.atleast_1d(np.asarray(s, dtype=complex))
        eye = np.eye(4)[None, :, :]
        res = np.linalg.inv(s_arr[:, None, None] * eye - self.A[None, :, :])
        return res[0] if np.ndim(s) == 0 else res

    def transfer_function(self, s: complex | np.ndarray) -> np.ndarray:
        """Transfer matrix ``G(s) = C (sI - A)^-1 B`` from ``F = [F1, F2]`` to ``[x1, x2]``.

        Returns
        -------
        ndarray, shape (2, 2) or (n, 2, 2), complex
            ``G[..., i, j]`` is the response of ``x_i`` to force ``F_j`` (m/N).
        """
        return self.C @ self.resolvent(s) @ self.B

    def frequency_response(self, omega_rad_s: np.ndarray) -> np.ndarray:
        """``G(i omega)`` for real angular frequencies, shape (n, 2, 2), complex."""
        return self.transfer_function(1j * np.atleast_1d(np.asarray(omega_rad_s, dtype=float)))

    # -- forces -------------------------------------------------------------------
    def barrier_force(self, x1: np.ndarray, v1: np.ndarray) -> np.ndarray:
        """Force the barrier feels, ``k1 x1 + c1 x1'`` (N), positive when pushed.

        Parameters
        ----------
        x1, v1 : ndarray, shape (...,)
            Crush (m) and velocity (m/s) of the front mass.
        """
        return self.k1 * np.asarray(x1) + self.c1 * np.asarray(v1)


def validate_theta(theta: np.ndarray, names: tuple[str, ...] = PARAMETER_NAMES) -> np.ndarray:
    """Check a batch of parameter sets and return it as a float array.

    Parameters
    ----------
    theta : array_like, shape (n_sets, n_params) or (n_params,)
        Parameter sets (columns in the order of ``names``).

    Returns
    -------
    ndarray, shape (n_sets, n_params)

    Raises
    ------
    InvalidParameterError
        On a wrong shape or a non-finite or non-positive entry; the message names the
        parameter and the first offending set.
    """
    arr = np.atleast_2d(np.asarray(theta, dtype=float))
    if arr.ndim != 2 or arr.shape[1] != len(names):
        raise InvalidParameterError(
            f"parameter sets must have shape (n_sets, {len(names)}) with columns {names}, "
            f"got {np.shape(theta)}"
        )
    bad = ~np.isfinite(arr) | (arr <= 0.0)
    if bad.any():
        row, col = np.argwhere(bad)[0]
        raise InvalidParameterError(
            f"{names[col]} must be positive and finite; "
            f"set {row} has {names[col]}={arr[row, col]!r}"
        )
    return arr


def state_matrices(theta: np.ndarray, m1: float | np.ndarray, m2: float | np.ndarray) -> np.ndarray:
    """Batched state matrices ``A`` of the paper's model.

    Parameters
    ----------
    theta : ndarray, shape (n_sets, 4)
        Columns ``k1, k2, c1, c2``.
    m1, m2 : float or ndarray, shape (n_sets,)
        Masses (kg).

    Returns
    -------
    ndarray, shape (n_sets, 4, 4)
    """
    k1, k2, c1, c2 = np.asarray(theta, dtype=float).T
    m1, m2 = np.asarray(m1, dtype=float), np.asarray(m2, dtype=float)  # broadcast below
    a = np.zeros((k1.size, 4, 4))
    a[:, 0, 2] = 1.0
    a[:, 1, 3] = 1.0
    a[:, 2, 0] = -(k1 + k2) / m1
    a[:, 2, 1] = k2 / m1
    a[:, 2, 2] = -(c1 + c2) / m1
    a[:, 2, 3] = c2 / m1
    a[:, 3, 0] = k2 / m2
    a[:, 3, 1] = -k2 / m2
    a[:, 3, 2] = c2 / m2
    a[:, 3, 3] = -c2 / m2
    return a
