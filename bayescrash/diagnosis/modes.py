"""Posterior modes of a candidate: their Laplace evidence, which are distinct, how they mix.

A candidate's mode searches (several starts) can end in different basins of one
posterior. :func:`laplace_evidence` weighs each end point, :func:`distinct_modes` keeps
those a valley of log density separates (the hill-valley test, :func:`same_basin`), and
the candidate's evidence is the sum over them (:func:`log_evidence_of`): the mass of a
posterior is the sum of its modes' masses. Predictions mix the modes' draws by those
weights (:func:`mixture_draws`). See docs/diagnosis.md#several-modes.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

#: Step (unconstrained units: 1% of a log-scaled parameter) of the Hessian of
#: :func:`laplace_evidence`; large enough that the integrators' round-off (1e-6 of the
#: log-likelihood) stays far below the second differences.
LAPLACE_STEP = 1e-2
#: Smallest curvature of the negative log posterior kept by :func:`laplace_evidence`
#: (an sd of 2 unconstrained units, wider than any prior); a direction flatter than this,
#: or curved upwards, means the mode search stopped short of a maximum.
LAPLACE_MIN_CURVATURE = 0.25
#: Depth (nats) below the lower of two end points that the log density must reach on
#: the segment between them for the two to count as distinct modes (:func:`same_basin`).
VALLEY_DEPTH = 1.0
#: Interior points of the segment :func:`same_basin` evaluates.
VALLEY_POINTS = 9
#: End points whose log density lies this far (nats) under the best are not weighed:
#: their share of the mass would need a volume e^20 times larger to count.
MODE_LOG_POST_WINDOW = 20.0
#: Modes whose weight (their share of the evidence) is under this are dropped.
MIN_MODE_WEIGHT = 1e-3


@dataclass(frozen=True, eq=False)
class LaplaceEvidence:
    """Laplace approximation of a model's log marginal likelihood at its posterior mode.

    ``log_z = log p(u*) + (d/2) log(2 pi) + (1/2) log det(Sigma)``, with ``Sigma`` the
    inverse of the negative Hessian of the log posterior in the unconstrained space
    (priors normalised, Jacobian included), so ``log_z`` approximates ``log p(y | M)``.
    ``precision`` is that negative Hessian with its floored eigenvalues, shape
    (n_dim, n_dim) (None when it could not be evaluated).
    """

    log_z: float
    log_post_map: float
    log_det_cov: float
    n_floored: int
    precision: np.ndarray | None = field(default=None, repr=False)

    @property
    def occam(self) -> float:
        """``log_z - log p(u*)``: the posterior volume term (negative when it shrinks)."""
        return self.log_z - self.log_post_map


def laplace_evidence(
    log_post: Callable[[np.ndarray], np.ndarray], u_map: np.ndarray, step: float = LAPLACE_STEP
) -> LaplaceEvidence:
    """Laplace log evidence at the mode ``u_map`` (n_dim,) from a central-difference Hessian.

    ``log_post`` maps points (n, n_dim) to normalised log posterior densities (n,) (a
    :class:`~bayescrash.inference.likelihood.LogPosterior`); all ``2 d^2 + 1`` points go
    to it in one batched call. Eigenvalues of the negative Hessian below
    :data:`LAPLACE_MIN_CURVATURE` (a flat or upward direction: the search stopped short
    of a maximum, or a parameter sits on a bound) are raised to it and counted in
    ``n_floored``.
    """
    u = np.asarray(u_map, dtype=float)
    d = u.size
    eye = step * np.eye(d)
    pairs = [(i, j) for i in range(d) for j in range(i + 1, d)]
    rows = [u[None, :], u + eye, u - eye]
    for sa, sb in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        rows.append(np.array([u + sa * eye[i] + sb * eye[j] for i, j in pairs]).reshape(-1, d))
    vals = log_post(np.vstack(rows))
    if not np.all(np.isfinite(vals)):
        return LaplaceEvidence(-np.inf, float(vals[0]), np.nan, d)
    f0, fp, fm = vals[0], vals[1 : 1 + d], vals[1 + d : 1 + 2 * d]
    quad = vals[1 + 2 * d :].reshape(4, len(pairs))
    hess = np.diag((fp - 2.0 * f0 + fm) / step**2)
    for k, (i, j) in enumerate(pairs):
        hess[i, j] = hess[j, i] = (quad[0, k] - quad[1, k] - quad[2, k] + quad[3, k]) / (
            4.0 * step**2
        )
    curv, vecs = np.linalg.eigh(-0.5 * (hess + hess.T))
    n_floored = int(np.sum(curv < LAPLACE_MIN_CURVATURE))
    floored = np.maximum(curv, LAPLACE_MIN_CURVATURE)
    log_det_cov = -float(np.sum(np.log(floored)))
    log_z = float(f0) + 0.5 * d * np.log(2.0 * np.pi) + 0.5 * log_det_cov
    precision = (vecs * floored) @ vecs.T
    return LaplaceEvidence(log_z, float(f0), log_det_cov, n_floored, precision)


@dataclass(frozen=True, eq=False)
class PosteriorMode:
    """One mode of a candidate's posterior: where (unconstrained, (n_dim,)) and its weight."""

    u: np.ndarray
    evidence: LaplaceEvidence

    @property
    def log_post(self) -> float:
        """Log posterior density at the mode."""
        return self.evidence.log_post_map

    @property
    def log_z(self) -> float:
        """Laplace log mass of the mode's basin."""
        return self.evidence.log_z


def log_evidence_of(modes: Sequence[PosteriorMode]) -> float:
    """Log of the summed Laplace masses of ``modes`` (the candidate's log evidence)."""
    log_z = np.array([m.log_z for m in modes])
    top = log_z.max()
    if not np.isfinite(top):
        return float(top)
    return float(top + np.log(np.sum(np.exp(log_z - top))))


def mode_weights(modes: Sequence[PosteriorMode]) -> np.ndarray:
    """Each mode's share of the summed evidence, shape (n_modes,), summing to 1."""
    log_z = np.array([m.log_z for m in modes])
    if not np.isfinite(log_z.max()):
        out = np.zeros(log_z.size)
        out[0] = 1.0
        return out
    w = np.exp(log_z - log_z.max())
    return w / w.sum()


def same_basin(
    log_post: Callable[[np.ndarray], np.ndarray],
    a: PosteriorMode,
    b: PosteriorMode,
    depth: float = VALLEY_DEPTH,
    n_points: int = VALLEY_POINTS,
) -> bool:
    """Whether ``a`` and ``b`` are one mode: no valley ``depth`` nats deep between them.

    The log density is evaluated at ``n_points`` evenly spaced interior points of the
    segment from ``a.u`` to ``b.u`` (one batched call); two searches that stopped at
    different points of one basin see no dip below the lower end, two modes a valley.
    """
    if np.allclose(a.u, b.u, rtol=0.0, atol=1e-6):
        return True
    t = np.linspace(0.0, 1.0, n_points + 2)[1:-1, None]
    vals = log_post(a.u[None, :] + t * (b.u - a.u)[None, :])
    vals = np.where(np.isfinite(vals), vals, -np.inf)
    return bool(vals.min() >= min(a.log_post, b.log_post) - depth)


def distinct_modes(
    log_post: Callable[[np.ndarray], np.ndarray],
    points: Sequence[np.ndarray],
    weigh: Callable[[np.ndarray], LaplaceEvidence],
    known: Sequence[PosteriorMode] = (),
) -> tuple[PosteriorMode, ...]:
    """The distinct modes among mode-search end points, most massive first.

    Parameters
    ----------
    log_post : callable
        Log posterior density of points (n, n_dim) (unconstrained).
    points : sequence of ndarray, each (n_dim,)
        End points of mode searches.
    weigh : callable
        The Laplace evidence at a point (:func:`laplace_evidence`, the point moved inside
        the bounds as the caller needs); called once per mode kept.
    known : sequence of PosteriorMode
        Modes already weighed (another fit of the same model), pooled with ``points``.

    Returns
    -------
    tuple of PosteriorMode
        Sorted by Laplace mass. Candidates are taken highest density first; one in the
        basin of a mode already kept (:func:`same_basin`) is dropped, as are those more
        than :data:`MODE_LOG_POST_WINDOW` nats under the best and modes under
        :data:`MIN_MODE_WEIGHT` of the total. Never empty when ``points`` or ``known``
        is not.
    """
    values = log_post(np.vstack(points)) if len(points) else np.empty(0)
    pool = [(m.log_post, m.u, m.evidence) for m in known]
    pool += [(float(v), np.asarray(u, float), None) for v, u in zip(values, points, strict=True)]
    pool.sort(key=lambda p: -p[0] if np.isfinite(p[0]) else np.inf)
    kept: list[PosteriorMode] = []
    for value, u, evidence in pool:
        if kept and not value >= pool[0][0] - MODE_LOG_POST_WINDOW:
            break
        probe = PosteriorMode(u, LaplaceEvidence(np.nan, value, np.nan, 0))
        if any(same_basin(log_post, m, probe) for m in kept):
            continue
        kept.append(PosteriorMode(u, evidence if evidence is not None else weigh(u)))
    kept.sort(key=lambda m: -m.log_z if np.isfinite(m.log_z) else np.inf)
    if len(kept) > 1:
        w = mode_weights(kept)
        kept = [m for m, wi in zip(kept, w, strict=True) if wi >= MIN_MODE_WEIGHT]
    return tuple(kept)


def mixture_draws(draws: Sequence[np.ndarray], weights: Sequence[float]) -> np.ndarray:
    """Pool each mode's posterior draws in proportion to its weight.

    Parameters
    ----------
    draws : sequence of ndarray, each (n_j, n_dim)
        Draws of each mode (from a sampler run started there).
    weights : sequence of float
        The modes' weights (renormalised here).

    Returns
    -------
    ndarray, shape (n, n_dim)
        Evenly spaced draws of each mode, ``n_j`` of mode ``j`` in proportion to its
        weight, as many in all as the modes' runs allow (no draw used twice); the most
        massive mode's first.
    """
    w = np.asarray(weights, dtype=float)
    w = w / w.sum()
    sizes = np.array([d.shape[0] for d in draws], dtype=float)
    total = float(np.min(sizes[w > 0] / w[w > 0]))
    out = []
    for d, wj in zip(draws, w, strict=True):
        n = round(wj * total)
        if n > 0:
            out.append(d[np.linspace(0, d.shape[0] - 1, n).round().astype(int)])
    return np.vstack(out)
