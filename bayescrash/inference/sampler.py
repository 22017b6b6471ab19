"""Ensemble MCMC with automatic run length (emcee, vectorised over walkers).

Walkers start around the least-squares seed in the unconstrained space; the run stops by
the convergence rule or at its step or wall-clock cap, and one seed gives one chain.
See docs/calibration.md#sampling-and-convergence.
"""

from __future__ import annotations

import ctypes
import glob
import os
import sys
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass, replace
from pathlib import Path

import emcee
import numpy as np
from tqdm.auto import tqdm

from bayescrash.errors import InvalidParameterError, SamplerStartError
from bayescrash.inference.checkpoint import (
    Checkpoint,
    SamplerState,
    load_state,
    problem_key,
    save_state,
)
from bayescrash.inference.convergence import RULE, ConvergenceRule, chain_stats
from bayescrash.inference.parallel import SplitDensity

#: Named emcee move mixtures.
MOVES = {
    "stretch": lambda: None,
    "de": lambda: [(emcee.moves.DEMove(), 0.8), (emcee.moves.DESnookerMove(), 0.2)],
}


@dataclass(frozen=True)
class SamplerSettings:
    """How long and how wide to sample.

    Attributes
    ----------
    n_walkers : int or None
        Walkers (default ``max(32, 4 n_dim)``, even).
    chunk : int
        Steps between convergence checks.
    min_steps : int
        Steps before the first check.
    min_tau_multiple : float
        Required chain length in units of ``max(tau)`` (default: the rule's).
    tau_rtol : float
        Required relative change of ``tau`` between checks.
    max_steps : int
        Hard cap on steps.
    max_wall_s : float
        Cap on sampling wall time (s), read only at the checkpoints min_steps,
        2 min_steps, 4 min_steps, ... (rounded up to a chunk boundary).
    init_scale : float
        Radius of the initial ball in unconstrained units.
    progress : bool or None
        Progress bar; default: on when stderr is a terminal and ``CI`` is not set.
    moves : str
        ``"de"`` (differential evolution 80 % + snooker 20 %, the default: shorter
        autocorrelation times on these posteriors) or ``"stretch"`` (emcee's default).
    jobs : int
        Most processes that share each batch of walkers' densities, this one included
        (:class:`~bayescrash.inference.parallel.SplitDensity`, which keeps one process
        where its first calls found that faster). The densities agree to the last
        digits for any ``jobs``, so the chain is the same; only the wall time changes.
    """

    n_walkers: int | None = None
    chunk: int = 250
    min_steps: int = 500
    min_tau_multiple: float = RULE.tau_multiple
    tau_rtol: float = 0.02
    max_steps: int = 20000
    max_wall_s: float = 600.0
    init_scale: float = 1e-3
    progress: bool | None = None
    moves: str = "de"
    jobs: int = 1

    def __post_init__(self) -> None:
        if self.chunk < 1 or self.max_steps < 2 or self.min_steps < 1:
            raise InvalidParameterError("chunk, min_steps and max_steps must be positive")
        if self.jobs < 1:
            raise InvalidParameterError(f"jobs must be at least 1, got {self.jobs}")
        if self.moves not in MOVES:
            raise InvalidParameterError(f"moves must be one of {sorted(MOVES)}, got {self.moves!r}")
        if self.n_walkers is not None and self.n_walkers < 4:
            raise InvalidParameterError("n_walkers must be at least 4")

    def walkers(self, n_dim: int) -> int:
        """Number of walkers for ``n_dim`` parameters (even, at least 2 n_dim + 2)."""
        n = self.n_walkers or max(32, 4 * n_dim)
        n = max(n, 2 * n_dim + 2)
        return n + (n % 2)


@dataclass(frozen=True)
class ChainResult:
    """The raw output of an ensemble run (unconstrained coordinates).

    Attributes
    ----------
    chain : ndarray, shape (n_steps, n_walkers, n_dim)
    log_prob : ndarray, shape (n_steps, n_walkers)
    acceptance : ndarray, shape (n_walkers,)
    tau : ndarray, shape (n_dim,)
        Integrated autocorrelation time per parameter (steps).
    burn, thin : int
    wall_s : float
    stopped_by : str
        ``"converged"``, ``"max_steps"`` or ``"max_wall_s"``.
    processes : int
        Processes that shared the walkers once the split's probe had decided
        (:class:`~bayescrash.inference.parallel.SplitDensity`).
    """

    chain: np.ndarray
    log_prob: np.ndarray
    acceptance: np.ndarray
    tau: np.ndarray
    burn: int
    thin: int
    wall_s: float
    stopped_by: str
    processes: int = 1

    @property
    def n_steps(self) -> int:
        """Steps taken."""
        return self.chain.shape[0]

    def kept(self) -> tuple[np.ndarray, np.ndarray]:
        """Post-burn, thinned (chain (n_walkers, n_draws, n_dim), log_prob (n_walkers, n_draws))."""
        sl = slice(self.burn, None, self.thin)
        return np.swapaxes(self.chain[sl], 0, 1), self.log_prob[sl].T


def _openblas_thread_functions():
    """(get, set) thread-count functions of numpy's bundled OpenBLAS, or None."""
    libdir = Path(np.__file__).resolve().parent.parent / "numpy.libs"
    for lib in sorted(glob.glob(str(libdir / "*openblas*.so*"))):
        try:
            handle = ctypes.CDLL(lib)
        except OSError:
            continue
        for suffix in ("scipy_openblas_{}_num_threads64_", "openblas_{}_num_threads"):
            try:
                return getattr(handle, suffix.format("get")), getattr(handle, suffix.format("set"))
            except AttributeError:
                continue
    return None


@contextmanager
def single_threaded_blas() -> Iterator[None]:
    """Run numpy's OpenBLAS on one thread inside the block (restored afterwards).

    The likelihood multiplies small matrices (walkers x samples) thousands of times;
    on a busy 2-core machine OpenBLAS threads cost ten times more than they save.
    A no-op when numpy's BLAS is not a bundled OpenBLAS.
    """
    funcs = _openblas_thread_functions()
    if funcs is None:
        yield
        return
    get, set_ = funcs
    before = int(get())
    set_(1)
    try:
        yield
    finally:
        set_(before)


def progress_enabled(flag: bool | None = None) -> bool:
    """Resolve the progress-bar setting (off when not a TTY or when ``CI`` is true)."""
    if flag is not None:
        return flag
    ci = os.environ.get("CI", "").strip().lower() in ("1", "true", "yes")
    return (not ci) and sys.stderr.isatty()


def project_inside(u0: np.ndarray, bounds, margin: float) -> np.ndarray:
    """``u0`` moved at least ``margin`` inside ``bounds`` (non-finite entries too).

    A least-squares seed often sits on a prior bound; a start ball around it would
    leave the support. Coordinates with no finite bound are left as they are, except
    that an infinite value (a logit seed on its bound) is replaced by +-20.
    """
    u = np.asarray(u0, dtype=float).copy()
    u = np.where(np.isposinf(u), 20.0, np.where(np.isneginf(u), -20.0, u))
    u = np.where(np.isnan(u), 0.0, u)
    if bounds is None:
        return u
    lo, hi = (np.broadcast_to(np.asarray(b, dtype=float), u.shape) for b in bounds)
    width = hi - lo
    m = np.where(np.isfinite(width), np.minimum(margin, 0.25 * width), margin)
    low = np.where(np.isfinite(lo), lo + m, -np.inf)
    high = np.where(np.isfinite(hi), hi - m, np.inf)
    return np.clip(u, low, high)


def _reflect(pos: np.ndarray, bounds) -> np.ndarray:
    if bounds is None:
        return pos
    lo, hi = (np.asarray(b, dtype=float) for b in bounds)
    pos = np.where(np.isfinite(lo) & (pos < lo), 2 * lo - pos, pos)
    pos = np.where(np.isfinite(hi) & (pos > hi), 2 * hi - pos, pos)
    return pos


def initial_ball(
    u0: np.ndarray,
    n_walkers: int,
    scale: float,
    rng: np.random.Generator,
    log_prob: Callable,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    fallback: Callable[[int], np.ndarray] | None = None,
) -> np.ndarray:
    """Walker positions with finite log density, (n_walkers, n_dim).

    1. ``u0`` is projected ``5 scale`` inside ``bounds`` (unconstrained lower and upper
       bounds) and the ball ``u0 + scale N(0, 1)`` is reflected into them;
    2. walkers with a non-finite density are redrawn in the ball (20 tries);
    3. the rest are replaced by finite points of ``fallback(n)`` (e.g. prior draws in
       unconstrained coordinates), up to 20 batches.

    Raises
    ------
    SamplerStartError
        No finite starting points: the message says how many proposals fell outside
        the bounds or had a non-finite density, and what to try.
    """
    u0 = project_inside(u0, bounds, 5.0 * scale)
    pos = _reflect(u0 + scale * rng.standard_normal((n_walkers, u0.size)), bounds)
    lp = np.asarray(log_prob(pos), dtype=float)
    for _ in range(20):
        bad = ~np.isfinite(lp)
        if not bad.any():
            return pos
        pos[bad] = _reflect(u0 + scale * rng.standard_normal((int(bad.sum()), u0.size)), bounds)
        lp[bad] = log_prob(pos[bad])
    tried = 0
    if fallback is not None:
        for _ in range(20):
            bad = ~np.isfinite(lp)
            if not bad.any():
                return pos
            draws = np.asarray(fallback(4 * int(bad.sum())), dtype=float)
            tried += draws.shape[0]
            lp_draws = np.asarray(log_prob(draws), dtype=float)
            good = draws[np.isfinite(lp_draws)][: int(bad.sum())]
            idx = np.flatnonzero(bad)[: good.shape[0]]
            pos[idx], lp[idx] = good, lp_draws[np.isfinite(lp_draws)][: good.shape[0]]
    bad = ~np.isfinite(lp)
    if not bad.any():
        return pos
    centre = np.asarray(log_prob(u0[None, :]), dtype=float)[0]
    raise SamplerStartError(
        f"could not find a finite starting point: {int(bad.sum())} of {n_walkers} walkers "
        f"have a non-finite log density near the least-squares seed (log density there: "
        f"{centre:g})"
        + (f" and in {tried} prior draws" if fallback is not None else "")
        + ". The model cannot reproduce this channel under these priors: check the channel "
        "(an X-axis accelerometer of the vehicle, units, sign), the test mass and the impact "
        "speed, or try a wider --prior, another --channel or a different --window."
    )


def _tau(sampler: emcee.EnsembleSampler) -> np.ndarray:
    tau = sampler.get_autocorr_time(tol=0, quiet=True)
    return np.where(np.isfinite(tau) & (tau > 0), tau, float(sampler.iteration))


def burn_and_thin(tau: np.ndarray, n_steps: int) -> tuple[int, int]:
    """Burn-in ``2 max(tau)`` (at most half the run) and thinning ``min(tau) / 2``."""
    burn = int(min(np.ceil(2.0 * np.max(tau)), n_steps // 2))
    thin = max(1, int(0.5 * np.min(tau)))
    return burn, thin


def _settled(sampler, tau, tau_old, settings: SamplerSettings) -> bool:
    n = sampler.iteration
    rule = ConvergenceRule(RULE.rhat_max, RULE.ess_min, settings.min_tau_multiple)
    if not rule.long_enough(n, np.max(tau)) or tau_old is None:
        return False
    if np.max(np.abs(tau - tau_old) / tau) >= settings.tau_rtol:
        return False
    burn, thin = burn_and_thin(tau, n)
    return rule.mixed(chain_stats(np.swapaxes(sampler.get_chain()[burn::thin], 0, 1)))


def _run_key(checkpoint: Checkpoint, settings: SamplerSettings, n_walkers: int, u0, rng) -> str:
    """The caller's problem key plus everything the sampler itself depends on.

    The wall-clock cap, the progress bar and the number of processes do not change the
    chain, so they are left out (a resumed run may take another ``--max-wall``).
    """
    ignored = ("progress", "max_wall_s", "jobs")
    fields = {k: v for k, v in vars(settings).items() if k not in ignored}
    return problem_key(
        checkpoint.key, fields, n_walkers, np.asarray(u0, dtype=float), rng.bit_generator.state
    )


def _restore(sampler: emcee.EnsembleSampler, saved: SamplerState) -> emcee.State:
    """Put a saved chain into ``sampler``'s backend; the state to continue from."""
    backend = sampler.backend
    backend.chain = np.array(saved.chain, dtype=backend.dtype)
    backend.log_prob = np.array(saved.log_prob, dtype=backend.dtype)
    backend.accepted = np.array(saved.accepted, dtype=backend.dtype)
    backend.iteration = saved.iteration
    backend.random_state = saved.emcee_state
    sampler.random_state = saved.emcee_state
    return emcee.State(
        saved.chain[-1].copy(), log_prob=saved.log_prob[-1].copy(), random_state=saved.emcee_state
    )


def run_ensemble(
    log_prob: Callable[[np.ndarray], np.ndarray],
    u0: np.ndarray,
    rng: np.random.Generator,
    settings: SamplerSettings | None = None,
    bounds: tuple[np.ndarray, np.ndarray] | None = None,
    fallback: Callable[[int], np.ndarray] | None = None,
    checkpoint: Checkpoint | None = None,
) -> ChainResult:
    """Sample ``log_prob`` with emcee until converged or capped.

    Parameters
    ----------
    log_prob : callable
        Vectorised log density, (n_walkers, n_dim) -> (n_walkers,).
    u0 : ndarray, shape (n_dim,)
        Seed (unconstrained coordinates), e.g. the least-squares fit.
    rng : np.random.Generator
        Source of every random number (initial ball and emcee's proposals).
    settings : SamplerSettings
    bounds : (ndarray, ndarray), optional
        Unconstrained lower and upper bounds: the seed is projected inside them.
    fallback : callable, optional
        ``fallback(n)`` -> (n, n_dim) starting candidates (prior draws) used when the
        ball around the seed has no finite density.
    checkpoint : Checkpoint, optional
        Save the run to ``checkpoint.path`` at every chunk boundary and when it stops;
        with ``checkpoint.resume`` continue from that file when it exists (its key must
        match: same problem, settings, seed point and generator state). ``rng`` is left
        in the state an uninterrupted run leaves it in, so the result is the same.

    Returns
    -------
    ChainResult

    Raises
    ------
    CheckpointMismatchError, CheckpointError
        ``checkpoint.resume`` and the file belongs to another problem or is unreadable.
    """
    settings = settings or SamplerSettings()
    with SplitDensity(log_prob, settings.jobs) as density:
        result = _run_ensemble(density, u0, rng, settings, bounds, fallback, checkpoint)
        return replace(result, processes=density.jobs)


def _run_ensemble(log_prob, u0, rng, settings, bounds, fallback, checkpoint) -> ChainResult:
    n_dim = int(np.size(u0))
    n_walkers = settings.walkers(n_dim)
    key, saved = "", None
    if checkpoint is not None:
        key = _run_key(checkpoint, settings, n_walkers, u0, rng)
        if checkpoint.resume and Path(checkpoint.path).exists():
            saved = load_state(checkpoint.path, key)
    sampler = emcee.EnsembleSampler(
        n_walkers, n_dim, log_prob, moves=MOVES[settings.moves](), vectorize=True
    )
    if saved is None:
        state = initial_ball(u0, n_walkers, settings.init_scale, rng, log_prob, bounds, fallback)
        sampler.random_state = np.random.RandomState(int(rng.integers(2**32))).get_state()
        tau_old, wall_checkpoint, wall_before, stopped_by = None, settings.min_steps, 0.0, ""
    else:  # continue where the saved run stopped, sample for sample
        rng.bit_generator.state = saved.generator_state
        state = _restore(sampler, saved)
        tau_old, wall_checkpoint = saved.tau_old, saved.wall_checkpoint
        wall_before, stopped_by = saved.wall_s, saved.stopped_by
    generator_state = rng.bit_generator.state  # rng is not drawn from below

    def save(stopped: str) -> None:
        if checkpoint is not None:
            wall_s = wall_before + time.perf_counter() - t_start
            state_ = SamplerState(
                sampler.get_chain(),
                sampler.get_log_prob(),
                np.asarray(sampler.backend.accepted),
                sampler.random_state,
                generator_state,
                tau_old,
                wall_checkpoint,
                wall_s,
                stopped,
            )
            save_state(checkpoint.path, key, state_)

    t_start = time.perf_counter()
    bar = tqdm(
        total=settings.max_steps,
        initial=sampler.iteration,
        disable=not progress_enabled(settings.progress),
        desc="sampling",
        unit="step",
        leave=False,
    )
    try:
        while not stopped_by and sampler.iteration < settings.max_steps:
            first = sampler.iteration == 0
            n = settings.min_steps if first else settings.chunk
            n = min(n, settings.max_steps - sampler.iteration)
            last = state
            for last in sampler.sample(state, iterations=n):  # noqa: B007
                bar.update(1)
            state = last
            tau = _tau(sampler)
            if _settled(sampler, tau, tau_old, settings):
                stopped_by = "converged"
                break
            tau_old = tau
            if sampler.iteration >= wall_checkpoint:
                wall_checkpoint *= 2
                if wall_before + time.perf_counter() - t_start > settings.max_wall_s:
                    stopped_by = "max_wall_s"
                    break
            if sampler.iteration < settings.max_steps:
                save("")  # a chunk boundary: a killed run resumes from here
        if saved is None or not saved.stopped_by:
            stopped_by = stopped_by or "max_steps"
            save(stopped_by)
    finally:
        bar.close()
    wall = wall_before + time.perf_counter() - t_start
    tau = _tau(sampler)
    burn, thin = burn_and_thin(tau, sampler.iteration)
    return ChainResult(
        sampler.get_chain(),
        sampler.get_log_prob(),
        np.asarray(sampler.acceptance_fraction),
        tau,
        burn,
        thin,
        wall,
        stopped_by,
    )
