"""Fit one candidate model to a recording, weigh its evidence and score it out of sample.

:func:`fit_map` (least squares refined to the posterior mode) fits a candidate and
:func:`laplace_evidence` approximates its marginal likelihood there (the decision);
:func:`sample_and_score` (short emcee run, PSIS-LOO) scores it out of sample. See
docs/diagnosis.md#fitting-a-candidate.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field

import arviz as az
import numpy as np
import scipy.optimize

from bayescrash.errors import InvalidParameterError
from bayescrash.inference.convergence import assess_convergence
from bayescrash.inference.designs import ParameterSpace
from bayescrash.inference.likelihood import CrashLikelihood, LogPosterior
from bayescrash.inference.lsq import fit_least_squares
from bayescrash.inference.parallel import fork_available
from bayescrash.inference.sampler import ChainResult, SamplerSettings, run_ensemble

#: Sampler caps of a candidate's scoring run (posterior draws for LOO only). Runs are
#: capped by steps, not wall time, so a diagnosis is reproducible for a seed.
SCORING_SETTINGS = SamplerSettings(min_steps=500, chunk=250, max_steps=750, max_wall_s=600.0)
#: Most posterior draws PSIS-LOO scores (each walker's kept draws evenly thinned): a
#: 2,400-step run keeps about 5,000 draws at a bulk ESS near 2,000, and their pointwise
#: terms (a precision matrix per draw under ``gp``) cost a tenth of the run.
LOO_MAX_DRAWS = 2000

_FD_STEP = 1e-4
#: Step (unconstrained units: 1% of a log-scaled parameter) of the Hessian of
#: :func:`laplace_evidence`; large enough that the integrators' round-off (1e-6 of the
#: log-likelihood) stays far below the second differences.
LAPLACE_STEP = 1e-2
#: Smallest curvature of the negative log posterior kept by :func:`laplace_evidence`
#: (an sd of 2 unconstrained units, wider than any prior); a direction flatter than this,
#: or curved upwards, means the mode search stopped short of a maximum.
LAPLACE_MIN_CURVATURE = 0.25


@dataclass(frozen=True)
class LaplaceEvidence:
    """Laplace approximation of a model's log marginal likelihood at its posterior mode.

    ``log_z = log p(u*) + (d/2) log(2 pi) + (1/2) log det(Sigma)``, with ``Sigma`` the
    inverse of the negative Hessian of the log posterior in the unconstrained space
    (priors normalised, Jacobian included), so ``log_z`` approximates ``log p(y | M)``.
    """

    log_z: float
    log_post_map: float
    log_det_cov: float
    n_floored: int

    @property
    def occam(self) -> float:
        """``log_z - log p(u*)``: the posterior volume term (negative when it shrinks)."""
        return self.log_z - self.log_post_map


@dataclass(eq=False)
class CandidateFit:
    """A fitted candidate (mode, and after scoring, draws and LOO)."""

    extensions: tuple[str, ...]
    likelihood: CrashLikelihood
    space: ParameterSpace
    u_map: np.ndarray
    log_post_map: float
    loglik_map: float
    chain: ChainResult | None = None
    theta_draws: np.ndarray | None = None
    loo: az.ELPDData | None = None
    notes: list[str] = field(default_factory=list)
    evidence: LaplaceEvidence | None = None

    def __post_init__(self) -> None:
        if self.evidence is None:
            # a mode on a bound is weighed 2 steps inside it, where the stencil fits
            lo, hi = self.space.unconstrained_bounds()
            u = np.clip(self.u_map, lo + 2 * LAPLACE_STEP, hi - 2 * LAPLACE_STEP)
            self.evidence = laplace_evidence(LogPosterior(self.likelihood, self.space), u)
            if self.evidence.n_floored:
                self.notes.append(
                    f"Laplace evidence: {self.evidence.n_floored} direction(s) of the mode "
                    f"flatter than curvature {LAPLACE_MIN_CURVATURE} (floored)"
                )

    @property
    def log_evidence(self) -> float:
        """Laplace log marginal likelihood (see :class:`LaplaceEvidence`)."""
        return self.evidence.log_z

    @property
    def label(self) -> str:
        """``"linear"`` or the extensions joined with ``+``."""
        return "+".join(self.extensions) or "linear"

    @property
    def theta_map(self) -> np.ndarray:
        """Posterior mode in physical units, shape (n_dim,)."""
        return self.space.from_unconstrained(self.u_map[None, :])[0][0]

    @property
    def n_dim(self) -> int:
        """Number of parameters (model and noise)."""
        return self.space.n_dim

    @property
    def elpd_i(self) -> np.ndarray:
        """Pointwise ELPD, shape (n_points,) (requires scoring)."""
        return np.asarray(self.loo.loo_i).ravel()

    @property
    def elpd(self) -> float:
        """Total ELPD (requires scoring)."""
        return float(self.loo.elpd_loo)

    @property
    def elpd_se(self) -> float:
        """Standard error of the total ELPD."""
        return float(self.loo.se)

    @property
    def pareto_k(self) -> np.ndarray:
        """Pareto k per point, shape (n_points,)."""
        return np.asarray(self.loo.pareto_k).ravel()

    def sampling(self) -> dict | None:
        """How the posterior was sampled, by the package's convergence rule (None: unsampled).

        :meth:`ConvergenceReport.to_dict` plus its one-line ``message``, ``stopped_by``
        (``"converged"``, ``"max_steps"`` or ``"max_wall_s"``) and ``wall_s``.
        """
        if self.chain is None:
            return None
        report = assess_convergence(self.chain, tuple(self.space.names))
        return {
            **report.to_dict(),
            "message": report.message(),
            "stopped_by": self.chain.stopped_by,
            "wall_s": self.chain.wall_s,
        }


def _gradient(f, u: np.ndarray) -> np.ndarray:
    """Central-difference gradient of a vectorised f at u (n,), in one batched call."""
    n = u.size
    steps = _FD_STEP * np.eye(n)
    vals = f(np.vstack([u + steps, u - steps]))
    with np.errstate(invalid="ignore"):  # -inf - -inf near a bound: NaN, masked by callers
        return (vals[:n] - vals[n:]) / (2 * _FD_STEP)


def laplace_evidence(
    log_post: Callable[[np.ndarray], np.ndarray], u_map: np.ndarray, step: float = LAPLACE_STEP
) -> LaplaceEvidence:
    """Laplace log evidence at the mode ``u_map`` (n_dim,) from a central-difference Hessian.

    ``log_post`` maps points (n, n_dim) to normalised log posterior densities (n,) (a
    :class:`LogPosterior`); all ``2 d^2 + 1`` points go to it in one batched call.
    Eigenvalues of the negative Hessian below :data:`LAPLACE_MIN_CURVATURE` (a flat or
    upward direction: the search stopped short of a maximum, or a parameter sits on a
    bound) are raised to it and counted in ``n_floored``.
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
    curv = np.linalg.eigvalsh(-0.5 * (hess + hess.T))
    n_floored = int(np.sum(curv < LAPLACE_MIN_CURVATURE))
    log_det_cov = -float(np.sum(np.log(np.maximum(curv, LAPLACE_MIN_CURVATURE))))
    log_z = float(f0) + 0.5 * d * np.log(2.0 * np.pi) + 0.5 * log_det_cov
    return LaplaceEvidence(log_z, float(f0), log_det_cov, n_floored)


#: Half-width (unconstrained units) of the box each round of :func:`find_mode` searches.
MODE_BOX = 2.0
#: Most rounds of :func:`find_mode` (each re-centres the box on the previous round's end).
MODE_ROUNDS = 6


def find_mode(
    log_post: LogPosterior, u0: np.ndarray, box: float = MODE_BOX, rounds: int = MODE_ROUNDS
) -> np.ndarray:
    """Posterior mode in unconstrained space, by L-BFGS-B from ``u0`` (n_dim,).

    Each round searches a box of half-width ``box`` around its start (inside the
    parameters' bounds); a round that ends on a face of its box is continued from
    there, up to ``rounds`` rounds. Without the box the first line search of a badly
    scaled start (thousands of log-likelihood units, e.g. a new parameter at its prior
    median) jumps to the corners of the bounds, where the integrator needs 100-400
    internal steps per output step and 88% of the screening's work was spent.
    """
    lo, hi = log_post.space.unconstrained_bounds()
    span = np.where(np.isfinite(hi - lo), hi - lo, 1.0)
    lo_in = np.where(np.isfinite(lo), lo + 1e-6 * span, -np.inf)
    hi_in = np.where(np.isfinite(hi), hi - 1e-6 * span, np.inf)
    u0 = np.clip(u0, lo_in, hi_in)

    def neg(u):
        val = log_post(u[None, :])[0]
        return -val if np.isfinite(val) else 1e300

    def neg_grad(u):
        g = _gradient(log_post, np.clip(u, lo_in + _FD_STEP, hi_in - _FD_STEP))
        return np.where(np.isfinite(g), -g, 0.0)

    best, best_val = u0, neg(u0)
    for _ in range(rounds):
        b_lo, b_hi = np.maximum(lo_in, best - box), np.minimum(hi_in, best + box)
        sol = scipy.optimize.minimize(
            neg,
            best,
            jac=neg_grad,
            method="L-BFGS-B",
            bounds=scipy.optimize.Bounds(b_lo, b_hi),
            options={"maxiter": 200},
        )
        value = neg(sol.x)
        if not value < best_val:
            break
        best, best_val = sol.x, value
        tol = 1e-6 * box
        on_face = ((best - b_lo < tol) & (b_lo > lo_in)) | ((b_hi - best < tol) & (b_hi < hi_in))
        if not on_face.any():
            break
    return best


def fit_map(
    lik: CrashLikelihood,
    space: ParameterSpace,
    extensions: Sequence[str],
    rng: np.random.Generator,
    n_starts: int = 3,
) -> CandidateFit:
    """Least-squares seed refined to the posterior mode (see module docstring)."""
    with np.errstate(all="ignore"):
        lsq = fit_least_squares(lik, space, rng, n_starts)
    seed = np.array([[lsq.values()[n] for n in space.names]])
    seed = np.clip(seed, space.lower + 1e-9 * np.abs(space.lower) + 1e-12, space.upper * (1 - 1e-9))
    log_post = LogPosterior(lik, space)
    u_map = find_mode(log_post, space.to_unconstrained(seed)[0])
    theta = space.from_unconstrained(u_map[None, :])[0]
    return CandidateFit(
        tuple(extensions),
        lik,
        space,
        u_map,
        float(log_post(u_map[None, :])[0]),
        float(lik.loglike(theta)[0]),
    )


def _start_values(spec, prior) -> list[float]:
    """Starting values of a new extension parameter: its prior median and near-neutral."""
    median = float(np.median(prior.sample(np.random.default_rng(0), 501)))
    out = [median]
    if np.isfinite(spec.neutral):
        span = spec.upper - spec.lower
        out.append(float(np.clip(spec.neutral, spec.lower + 0.02 * span, spec.upper - 0.02 * span)))
    return out


def fit_from_parent(
    lik: CrashLikelihood,
    space: ParameterSpace,
    extensions: Sequence[str],
    parent_mode: Mapping[str, float],
) -> CandidateFit:
    """Posterior mode of a model that adds parameters to a fitted parent.

    ``parent_mode`` is the parent's mode by parameter name (:func:`mode_by_name`). The
    shared parameters start there; each new parameter starts at its prior median and,
    separately, near its neutral value (the parent's fit).
    """
    known = dict(parent_mode)
    new = [i for i, n in enumerate(space.names) if n not in known]
    options = [_start_values(space.specs[i], space.priors[i]) for i in new]
    n_starts = max((len(o) for o in options), default=1)
    log_post = LogPosterior(lik, space)
    best = None
    for k in range(n_starts):
        theta = np.array([known.get(n, np.nan) for n in space.names])
        for i, opts in zip(new, options, strict=True):
            theta[i] = opts[min(k, len(opts) - 1)]
        u = find_mode(log_post, space.to_unconstrained(theta[None, :])[0])
        value = float(log_post(u[None, :])[0])
        if best is None or value > best[1]:
            best = (u, value)
    u_map, value = best
    theta = space.from_unconstrained(u_map[None, :])[0]
    return CandidateFit(tuple(extensions), lik, space, u_map, value, float(lik.loglike(theta)[0]))


def mode_by_name(fit: CandidateFit) -> dict[str, float]:
    """``fit``'s posterior mode in physical units, by parameter name."""
    return {n: float(v) for n, v in zip(fit.space.names, fit.theta_map, strict=True)}


class ModeFitter:
    """Posterior modes of candidate models on one recording.

    ``fitter(extensions, parent)`` fits one: the baseline (``parent`` None) by the
    multi-start least squares of :func:`fit_map`, a candidate warm-started from its
    parent's mode (:func:`fit_from_parent`). ``fitter.many(requests)`` fits several
    warm-started ones at once, in ``jobs`` forked processes when ``jobs > 1``: the
    same modes and evidences as one by one (each fit is deterministic), in about
    ``1/jobs`` of the time (docs/diagnosis.md#fitting-a-candidate).

    Parameters
    ----------
    vehicle : Vehicle
    observations : Observations
    config : LikelihoodConfig
    static_crush_mm : ndarray or None
        The measured crush profile, shape (n_points,), scored in every model.
    rng : np.random.Generator
        Drives the baseline's multi-start least squares.
    n_starts : int
    jobs : int
        Worker processes of :meth:`many` (1: in this process).
    """

    def __init__(self, vehicle, observations, config, static_crush_mm, rng, n_starts=3, jobs=1):
        self.vehicle, self.observations, self.config = vehicle, observations, config
        self.static_crush_mm, self.rng, self.n_starts = static_crush_mm, rng, n_starts
        if int(jobs) < 1:
            raise InvalidParameterError(f"jobs must be at least 1, got {jobs}")
        self.jobs = int(jobs)

    def _problem(self, extensions: Sequence[str]):
        from bayescrash.inference.assembly import likelihood_and_space

        return likelihood_and_space(
            self.vehicle, self.observations, extensions, self.config, self.static_crush_mm
        )

    def __call__(
        self, extensions: Sequence[str], parent: CandidateFit | None = None
    ) -> CandidateFit:
        lik, space = self._problem(extensions)
        if parent is None:
            return fit_map(lik, space, extensions, self.rng, self.n_starts)
        return fit_from_parent(lik, space, extensions, mode_by_name(parent))

    def many(
        self,
        requests: Sequence[tuple[Sequence[str], CandidateFit]],
        done: Callable[[int], None] = lambda _: None,
    ) -> list[CandidateFit]:
        """Fit every ``(extensions, parent)`` of ``requests`` (parents not None), in order.

        ``done(i)`` is called as request ``i`` is fitted, in order (progress messages).
        Where processes cannot be forked (Windows, a daemonic worker process:
        :func:`~bayescrash.inference.parallel.fork_available`), they are fitted in this one.
        """
        import multiprocessing

        if self.jobs == 1 or len(requests) < 2 or not fork_available():
            return fit_in_order(self, requests, done)
        from concurrent.futures import ProcessPoolExecutor

        tasks = [(tuple(e), mode_by_name(p)) for e, p in requests]
        with ProcessPoolExecutor(
            min(self.jobs, len(tasks)),
            mp_context=multiprocessing.get_context("fork"),  # inherits the compiled kernels
            initializer=_adopt_fitter,
            initargs=(self,),
        ) as pool:
            out = []
            for i, (u_map, log_post, loglik, evidence, notes) in enumerate(
                pool.map(_fit_in_worker, tasks)
            ):
                extensions = tasks[i][0]
                lik, space = self._problem(extensions)
                out.append(
                    CandidateFit(
                        extensions,
                        lik,
                        space,
                        u_map,
                        log_post,
                        loglik,
                        notes=notes,
                        evidence=evidence,
                    )
                )
                done(i)
        return out


def fit_in_order(
    make_fit: Callable[..., CandidateFit],
    requests: Sequence[tuple[Sequence[str], CandidateFit | None]],
    done: Callable[[int], None] = lambda _: None,
) -> list[CandidateFit]:
    """``make_fit(extensions, parent)`` for every request, one by one, calling ``done(i)``."""
    out = []
    for i, (extensions, parent) in enumerate(requests):
        out.append(make_fit(extensions, parent))
        done(i)
    return out


_WORKER_FITTER: ModeFitter | None = None


def _adopt_fitter(fitter: ModeFitter) -> None:
    global _WORKER_FITTER
    _WORKER_FITTER = fitter


def _fit_in_worker(task: tuple[tuple[str, ...], dict[str, float]]):
    extensions, parent_mode = task
    lik, space = _WORKER_FITTER._problem(extensions)
    fit = fit_from_parent(lik, space, extensions, parent_mode)
    return fit.u_map, fit.log_post_map, fit.loglik_map, fit.evidence, fit.notes


def sample_and_score(
    fit: CandidateFit, rng: np.random.Generator, settings: SamplerSettings = SCORING_SETTINGS
) -> CandidateFit:
    """Short emcee run from the mode, then PSIS-LOO of the draws (fills ``fit`` in place)."""
    log_post = LogPosterior(fit.likelihood, fit.space)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        chain = run_ensemble(log_post, fit.u_map, rng, settings)
    kept_u, _ = chain.kept()
    n_chain, n_draw, n_dim = kept_u.shape
    theta, _ = fit.space.from_unconstrained(kept_u.reshape(-1, n_dim))
    scored = kept_u[:, :: loo_stride(n_chain, n_draw)]
    theta_loo, _ = fit.space.from_unconstrained(scored.reshape(-1, n_dim))
    loglik = fit.likelihood.loo_matrix(theta_loo)
    fit.chain, fit.theta_draws = chain, theta
    fit.loo = loo_from_matrix(loglik.reshape(n_chain, scored.shape[1], -1))
    return fit


def loo_stride(n_chain: int, n_draw: int, max_draws: int = LOO_MAX_DRAWS) -> int:
    """Thinning of each walker's kept draws so that PSIS-LOO scores at most ``max_draws``."""
    return max(1, -(-n_chain * n_draw // max_draws))


def loo_from_matrix(loglik: np.ndarray) -> az.ELPDData:
    """ArviZ PSIS-LOO of a (n_chain, n_draw, n_points) pointwise log-likelihood."""
    with warnings.catch_warnings():
        # short scoring runs can keep fewer draws than walkers (arviz warns about the
        # shape); Pareto-k warnings are reported explicitly in the results
        warnings.simplefilter("ignore")
        idata = az.from_dict(log_likelihood={"y": loglik}, posterior={"dummy": loglik[..., 0]})
        return az.loo(idata, pointwise=True, var_name="y")


def elpd_difference(a: CandidateFit, b: CandidateFit) -> tuple[float, float]:
    """ELPD of ``a`` minus ``b`` and the standard error of the difference.

    The standard error comes from the paired differences of the time units (samples
    or blocks); the static-crush unit, one measured value, adds its difference to
    the sum but not to the spread (one value has no sample variance). See
    docs/diagnosis.md#scoring-on-all-the-evidence.
    """
    diff = a.elpd_i - b.elpd_i
    timed = a.likelihood.unit_groups() != "static_crush"
    d = diff[timed]
    return float(diff.sum()), float(np.sqrt(d.size * np.var(d)))


def evidence_breakdown(a: CandidateFit, b: CandidateFit) -> dict[str, float]:
    """ELPD difference of ``a`` over ``b`` by evidence group (channel id, static crush)."""
    diff = a.elpd_i - b.elpd_i
    groups = a.likelihood.unit_groups()
    return {str(g): float(diff[groups == g].sum()) for g in dict.fromkeys(groups)}
