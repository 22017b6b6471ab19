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

from bayescrash.diagnosis.modes import (
    LAPLACE_MIN_CURVATURE,
    LAPLACE_STEP,
    LaplaceEvidence,
    PosteriorMode,
    distinct_modes,
    laplace_evidence,
    log_evidence_of,
    mixture_draws,
    mode_weights,
)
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


@dataclass(eq=False)
class CandidateFit:
    """A fitted candidate: its modes, and after scoring, draws and LOO.

    ``u_map``, ``log_post_map``, ``loglik_map`` and ``evidence`` describe the primary
    mode, the most massive of ``modes`` (docs/diagnosis.md#several-modes); the
    candidate's :attr:`log_evidence` sums them all. ``mode_chains`` holds one sampler
    run per mode sampled (the primary's is ``chain``) and ``mode_draw_weights`` the
    weights their draws were pooled by.
    """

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
    modes: tuple[PosteriorMode, ...] = ()
    mode_chains: list[ChainResult] = field(default_factory=list)
    mode_draw_weights: tuple[float, ...] = ()

    def __post_init__(self) -> None:
        if self.evidence is None:
            self.evidence = weigh_mode(LogPosterior(self.likelihood, self.space), self.space)(
                self.u_map
            )
        if not self.modes:
            self.modes = (PosteriorMode(np.asarray(self.u_map, dtype=float), self.evidence),)
        n_floored = max(m.evidence.n_floored for m in self.modes)
        if n_floored and not any(n.startswith("Laplace evidence:") for n in self.notes):
            self.notes.append(
                f"Laplace evidence: {n_floored} direction(s) of a mode "
                f"flatter than curvature {LAPLACE_MIN_CURVATURE} (floored)"
            )

    @classmethod
    def from_modes(
        cls,
        extensions: Sequence[str],
        likelihood: CrashLikelihood,
        space: ParameterSpace,
        modes: Sequence[PosteriorMode],
        notes: Sequence[str] = (),
    ) -> CandidateFit:
        """A fit whose primary mode is ``modes[0]`` (the most massive)."""
        top = modes[0]
        theta = space.from_unconstrained(top.u[None, :])[0]
        return cls(
            tuple(extensions),
            likelihood,
            space,
            top.u,
            top.log_post,
            float(likelihood.loglike(theta)[0]),
            notes=list(notes),
            evidence=top.evidence,
            modes=tuple(modes),
        )

    @property
    def log_evidence(self) -> float:
        """Laplace log marginal likelihood, summed over the modes."""
        return log_evidence_of(self.modes)

    @property
    def mode_weights(self) -> np.ndarray:
        """Each mode's share of the evidence, shape (n_modes,)."""
        return mode_weights(self.modes)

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
        out = {
            **report.to_dict(),
            "message": report.message(),
            "stopped_by": self.chain.stopped_by,
            "wall_s": self.chain.wall_s,
        }
        if len(self.mode_chains) > 1:
            runs = [assess_convergence(c, tuple(self.space.names)) for c in self.mode_chains]
            out["modes"] = [
                {"weight": w, **r.to_dict(), "stopped_by": c.stopped_by, "wall_s": c.wall_s}
                for w, r, c in zip(self.mode_draw_weights, runs, self.mode_chains, strict=True)
            ]
            out["converged"] = all(r.converged for r in runs)
            out["message"] = (
                f"{sum(r.converged for r in runs)} of {len(runs)} mode runs converged; "
                f"most massive: {report.message()}"
            )
            out["rhat_max"] = max(r.rhat_max for r in runs)
            out["ess_bulk_min"] = min(r.ess_bulk_min for r in runs)
            out["wall_s"] = sum(c.wall_s for c in self.mode_chains)
        return out

    def modes_json(self) -> list[dict]:
        """Each mode: weight, Laplace log mass and log density, parameters (physical)."""
        theta = self.space.from_unconstrained(np.vstack([m.u for m in self.modes]))[0]
        names = self.space.names
        return [
            {
                "weight": float(w),
                "log_evidence": m.log_z,
                "log_post": m.log_post,
                "n_floored": m.evidence.n_floored,
                "parameters": {n: float(v) for n, v in zip(names, row, strict=True)},
            }
            for m, w, row in zip(self.modes, self.mode_weights, theta, strict=True)
        ]


def _value_and_gradient(f, u: np.ndarray, centre: np.ndarray) -> tuple[float, np.ndarray]:
    """f at u (n,) and its central-difference gradient at ``centre``, in one batched call.

    One call of ``1 + 2 n`` rows costs about what the ``2 n`` of the gradient alone do,
    where a separate call for the value costs a quarter of them more (L-BFGS-B asks
    for both at every point it tries).
    """
    n = u.size
    steps = _FD_STEP * np.eye(n)
    vals = f(np.vstack([u[None, :], centre + steps, centre - steps]))
    with np.errstate(invalid="ignore"):  # -inf - -inf near a bound: NaN, masked by callers
        return float(vals[0]), (vals[1 : 1 + n] - vals[1 + n :]) / (2 * _FD_STEP)


def weigh_mode(
    log_post: LogPosterior, space: ParameterSpace
) -> Callable[[np.ndarray], LaplaceEvidence]:
    """The Laplace evidence at a point (n_dim,), a point on a bound weighed 2 steps inside.

    The stencil of :func:`~bayescrash.diagnosis.modes.laplace_evidence` needs room on
    both sides; the point's own place is kept as the mode.
    """
    lo, hi = space.unconstrained_bounds()

    def weigh(u: np.ndarray) -> LaplaceEvidence:
        inside = np.clip(u, lo + 2 * LAPLACE_STEP, hi - 2 * LAPLACE_STEP)
        return laplace_evidence(log_post, inside)

    return weigh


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

    def neg_and_grad(u):
        val, g = _value_and_gradient(log_post, u, np.clip(u, lo_in + _FD_STEP, hi_in - _FD_STEP))
        return (-val if np.isfinite(val) else 1e300), np.where(np.isfinite(g), -g, 0.0)

    best, best_val = u0, neg(u0)
    for _ in range(rounds):
        b_lo, b_hi = np.maximum(lo_in, best - box), np.minimum(hi_in, best + box)
        sol = scipy.optimize.minimize(
            neg_and_grad,
            best,
            jac=True,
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


#: Prior quantiles a candidate of the linear model also starts its new parameters at
#: (after the median and near-neutral), docs/diagnosis.md#fitting-a-candidate.
START_QUANTILES = (0.1, 0.9)
#: Least weight of a parent's mode that its children also start from.
START_MIN_WEIGHT = 0.05


def _start_values(spec, prior, quantiles: bool = False) -> list[float]:
    """Starting values of a new extension parameter.

    Its prior median and near-neutral; with ``quantiles``, also the prior's 10% and 90%
    quantiles (:data:`START_QUANTILES`): a law that does nothing over part of its
    range (a gap wider than the closure the fit reaches) has no gradient there, and a
    start inside that range stays put.
    """
    median = float(np.median(prior.sample(np.random.default_rng(0), 501)))
    out = [median]
    if np.isfinite(spec.neutral):
        span = spec.upper - spec.lower
        out.append(float(np.clip(spec.neutral, spec.lower + 0.02 * span, spec.upper - 0.02 * span)))
    if quantiles:
        draws = prior.sample(np.random.default_rng(0), 2001)
        out.extend(float(q) for q in np.quantile(draws, START_QUANTILES))
    return out


def fit_from_parent(
    lik: CrashLikelihood,
    space: ParameterSpace,
    extensions: Sequence[str],
    parent_modes: Sequence[Mapping[str, float]],
    quantile_starts: bool = False,
) -> CandidateFit:
    """Posterior modes of a model that adds parameters to a fitted parent.

    ``parent_modes`` are the parent's modes by parameter name (:func:`parent_starts`).
    From each, the shared parameters start there and the new ones together at their
    prior medians, then near their neutral values (the parent's fit), and with
    ``quantile_starts`` also at their prior 10% and at their 90% quantiles
    (:func:`_start_values`). With the front-deceleration bound, each start is searched
    without it and the end polished with it, so that the bound cannot bend a path to a
    mode it does not touch (docs/reliability.md#mode-search-and-floating-point-round-off).
    The distinct modes among the searches' end points are kept
    (:func:`~bayescrash.diagnosis.modes.distinct_modes`).
    """
    log_post = LogPosterior(lik, space)
    free = lik.with_config(front_decel_bound=False)
    free_post = None if free is lik else LogPosterior(free, space)
    ends = []
    for known in parent_modes:
        new = [i for i, n in enumerate(space.names) if n not in known]
        options = [_start_values(space.specs[i], space.priors[i], quantile_starts) for i in new]
        for k in range(max((len(o) for o in options), default=1)):
            theta = np.array([known.get(n, np.nan) for n in space.names])
            for i, opts in zip(new, options, strict=True):
                theta[i] = opts[min(k, len(opts) - 1)]
            u0 = space.to_unconstrained(theta[None, :])[0]
            if free_post is not None:
                # searched without the bound, then polished with it: where the bound is
                # zero at the mode its term cannot bend the path to it
                u0 = find_mode(free_post, u0)
            ends.append(find_mode(log_post, u0))
    modes = distinct_modes(log_post, ends, weigh_mode(log_post, space))
    return CandidateFit.from_modes(extensions, lik, space, modes)


def merge_fits(a: CandidateFit, b: CandidateFit) -> CandidateFit:
    """One fit of a model from two fits of it: their modes pooled, unsampled."""
    log_post = LogPosterior(a.likelihood, a.space)
    modes = distinct_modes(log_post, [], weigh_mode(log_post, a.space), a.modes + b.modes)
    return CandidateFit.from_modes(
        a.extensions, a.likelihood, a.space, modes, list(dict.fromkeys(a.notes + b.notes))
    )


def mode_by_name(fit: CandidateFit, u: np.ndarray | None = None) -> dict[str, float]:
    """``fit``'s primary mode (or the point ``u``) in physical units, by parameter name."""
    theta = fit.theta_map if u is None else fit.space.from_unconstrained(u[None, :])[0][0]
    return {n: float(v) for n, v in zip(fit.space.names, theta, strict=True)}


def parent_starts(parent: CandidateFit) -> list[dict[str, float]]:
    """Where a child of ``parent`` starts: its modes of weight at least :data:`START_MIN_WEIGHT`."""
    return [
        mode_by_name(parent, m.u)
        for m, w in zip(parent.modes, parent.mode_weights, strict=True)
        if w >= START_MIN_WEIGHT
    ]


class ModeFitter:
    """Posterior modes of candidate models on one recording.

    ``fitter(extensions, parent)`` fits one: the baseline (``parent`` None) by the
    multi-start least squares of :func:`fit_map`, a candidate warm-started from its
    parent's modes (:func:`fit_from_parent`; a candidate of the linear model also
    starts its new parameters at their prior quantiles). ``fitter.many(requests)`` fits several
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
    latest_contact_s : float, optional
        Latest first contact the recording allows (s, its clock): the time by which a
        channel has left its pre-contact noise. A parameter that moves contact (an
        extension's ``contact_time_parameter``) is bounded there, since a car cannot
        decelerate before it touches the barrier (docs/diagnosis.md#fitting-a-candidate).
    """

    def __init__(
        self,
        vehicle,
        observations,
        config,
        static_crush_mm,
        rng,
        n_starts=3,
        jobs=1,
        latest_contact_s: float | None = None,
    ):
        self.vehicle, self.observations, self.config = vehicle, observations, config
        self.static_crush_mm, self.rng, self.n_starts = static_crush_mm, rng, n_starts
        if int(jobs) < 1:
            raise InvalidParameterError(f"jobs must be at least 1, got {jobs}")
        self.jobs = int(jobs)
        self.latest_contact_s = latest_contact_s

    def problem(self, extensions: Sequence[str]) -> tuple[CrashLikelihood, ParameterSpace]:
        """The likelihood and prior space of the paper's model plus ``extensions`` on
        this recording, as every fit of this fitter uses them (first contact bounded
        when ``latest_contact_s`` is set)."""
        from bayescrash.inference.assembly import likelihood_and_space

        lik, space = likelihood_and_space(
            self.vehicle, self.observations, extensions, self.config, self.static_crush_mm
        )
        if self.latest_contact_s is not None:
            for name in lik.model.contact_time_parameters():
                space = space.with_upper_bound(name, self.latest_contact_s)
        return lik, space

    def __call__(
        self, extensions: Sequence[str], parent: CandidateFit | None = None
    ) -> CandidateFit:
        lik, space = self.problem(extensions)
        if parent is None:
            return fit_map(lik, space, extensions, self.rng, self.n_starts)
        return fit_from_parent(
            lik, space, extensions, parent_starts(parent), quantile_starts=not parent.extensions
        )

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

        tasks = [(tuple(e), parent_starts(p), not p.extensions) for e, p in requests]
        with ProcessPoolExecutor(
            min(self.jobs, len(tasks)),
            mp_context=multiprocessing.get_context("fork"),  # inherits the compiled kernels
            initializer=_adopt_fitter,
            initargs=(self,),
        ) as pool:
            out = []
            for i, (modes, notes) in enumerate(pool.map(_fit_in_worker, tasks)):
                lik, space = self.problem(tasks[i][0])
                out.append(CandidateFit.from_modes(tasks[i][0], lik, space, modes, notes))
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


def _fit_in_worker(task: tuple[tuple[str, ...], list[dict[str, float]], bool]):
    extensions, starts, quantile_starts = task
    lik, space = _WORKER_FITTER.problem(extensions)
    fit = fit_from_parent(lik, space, extensions, starts, quantile_starts)
    return fit.modes, fit.notes


#: Least weight of a mode that the posterior run samples (lighter modes are left out
#: of the draws, their weight given to the others).
SAMPLED_MIN_WEIGHT = 0.05


def sample_and_score(
    fit: CandidateFit, rng: np.random.Generator, settings: SamplerSettings = SCORING_SETTINGS
) -> CandidateFit:
    """emcee from each mode, draws pooled by weight, then PSIS-LOO (fills ``fit`` in place).

    One run per mode of weight at least :data:`SAMPLED_MIN_WEIGHT`, each started at
    its mode (an ensemble does not cross a valley); their draws are pooled in
    proportion to the modes' weights (:func:`~bayescrash.diagnosis.modes.mixture_draws`).
    With one such mode the draws are its run's, walker by walker.
    """
    log_post = LogPosterior(fit.likelihood, fit.space)
    weights = fit.mode_weights
    sampled = [m for m, w in zip(fit.modes, weights, strict=True) if w >= SAMPLED_MIN_WEIGHT]
    chains = []
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        for mode in sampled:
            chains.append(run_ensemble(log_post, mode.u, rng, settings))
    kept = [c.kept()[0] for c in chains]
    n_dim = kept[0].shape[-1]
    if len(chains) == 1:
        n_chain, n_draw, _ = kept[0].shape
        pooled = kept[0].reshape(-1, n_dim)
        scored = kept[0][:, :: loo_stride(n_chain, n_draw)]
        fit.mode_draw_weights = (1.0,)
    else:
        w = np.array([wi for wi in weights if wi >= SAMPLED_MIN_WEIGHT])
        w = w / w.sum()
        pooled = mixture_draws([k.reshape(-1, n_dim) for k in kept], w)
        scored = pooled[:: loo_stride(1, pooled.shape[0])][None]
        fit.mode_draw_weights = tuple(float(x) for x in w)
    theta, _ = fit.space.from_unconstrained(pooled)
    theta_loo, _ = fit.space.from_unconstrained(scored.reshape(-1, n_dim))
    loglik = fit.likelihood.loo_matrix(theta_loo)
    fit.chain, fit.mode_chains, fit.theta_draws = chains[0], chains, theta
    fit.loo = loo_from_matrix(loglik.reshape(scored.shape[0], scored.shape[1], -1))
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
