"""Evaluate a vectorised log density on its rows split across forked processes.

emcee proposes a batch of walkers at a time; the batch's rows are independent, so
``jobs`` processes can each take a share of them. The workers are forked, so they
inherit the density with its compiled kernels and prepared operators and nothing is
pickled but the rows and their values. Whether the split pays depends on the
density's cost against the pipes' round trip, so the first calls are timed both ways
and the faster kept. See docs/calibration.md#parallel-walkers.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Callable

import numpy as np

from bayescrash.errors import InvalidParameterError

#: Timed calls of each kind (split, in this process) before :class:`SplitDensity` keeps
#: the faster; one untimed call of each kind comes first (a worker's first call may
#: load compiled kernels).
PROBE_CALLS = 8

#: The split is kept only if its median time per row is under this fraction of one
#: process's: it occupies cores another run could use, and 8 timed calls on a shared
#: machine are noisy (a density where the split pays gains 1.3-1.5 x).
SPLIT_KEPT_BELOW = 0.9


def fork_available() -> bool:
    """Whether this process can fork worker processes.

    Not on Windows (no fork), and not in a daemonic process (a dask or multiprocessing
    pool worker), which may not have children.
    """
    forks = "fork" in multiprocessing.get_all_start_methods()
    return forks and not multiprocessing.current_process().daemon


def _serve(conn, log_prob: Callable[[np.ndarray], np.ndarray]) -> None:
    """Worker loop: evaluate every block of rows received until told to stop (None)."""
    while True:
        rows = conn.recv()
        if rows is None:
            conn.close()
            return
        try:
            conn.send((True, np.asarray(log_prob(rows), dtype=float)))
        except Exception as exc:  # re-raised in the parent
            conn.send((False, exc))


class SplitDensity:
    """``log_prob`` evaluated with its rows shared by ``jobs`` processes.

    Use as a context manager: entering forks ``jobs - 1`` workers, leaving stops them.
    A call splits its ``(n_rows, n_dim)`` argument into ``jobs`` consecutive blocks
    (``np.array_split``), evaluates the first in this process and the others in the
    workers, and returns the ``(n_rows,)`` values in the rows' order. A row's value
    does not depend on which rows share its block but for the last digits (BLAS kernels
    that differ with a batch's size: within 1e-12 of the value on the crash
    likelihoods), so a chain built on them is that of ``log_prob`` called on the whole
    batch (tested).

    Where processes cannot be forked (:func:`fork_available`), or ``jobs`` is 1, it
    calls ``log_prob`` directly.

    A split saves the rows' share of a call and costs the pipes' round trip (about
    0.3 ms here), so on a cheap density it is slower than one process. Unless
    ``probe_calls`` is 0, the calls with at least two rows alternate between the split
    and one process, the first of each untimed, until ``probe_calls`` of each have been
    timed; then the split is kept if its median time per row is under
    :data:`SPLIT_KEPT_BELOW` of one process's, else the workers are stopped. The values
    do not depend on the kind but for the last digits (above), so the chain does not
    either.

    Parameters
    ----------
    log_prob : callable
        Vectorised log density, (n_rows, n_dim) -> (n_rows,).
    jobs : int
        Most processes sharing each batch, this one included (at least 1).
    probe_calls : int
        Timed calls of each kind before the faster is kept; 0: always split.

    Attributes
    ----------
    jobs : int
        Processes sharing each batch now (1 once the probe has found one faster).
    probe : dict
        ``{"split": [s per row, ...], "single": [...]}``, the timed calls.
    """

    def __init__(
        self,
        log_prob: Callable[[np.ndarray], np.ndarray],
        jobs: int,
        probe_calls: int = PROBE_CALLS,
    ) -> None:
        if int(jobs) < 1:
            raise InvalidParameterError(f"jobs must be at least 1, got {jobs}")
        if int(probe_calls) < 0:
            raise InvalidParameterError(f"probe_calls must be at least 0, got {probe_calls}")
        self.log_prob = log_prob
        self.jobs = int(jobs) if fork_available() else 1
        self.probe_calls = int(probe_calls)
        self.probe: dict[str, list[float]] = {"split": [], "single": []}
        self._probed_calls = 0
        self._workers: list = []

    def __enter__(self) -> SplitDensity:
        ctx = multiprocessing.get_context("fork") if self.jobs > 1 else None
        for _ in range(self.jobs - 1):
            parent, child = ctx.Pipe()
            proc = ctx.Process(target=_serve, args=(child, self.log_prob), daemon=True)
            proc.start()
            child.close()
            self._workers.append((proc, parent))
        return self

    def __exit__(self, *exc) -> None:
        self._stop_workers()

    def _stop_workers(self) -> None:
        for _, conn in self._workers:
            try:
                conn.send(None)
                conn.close()
            except (BrokenPipeError, OSError):
                pass
        for proc, _ in self._workers:
            proc.join(timeout=5)
            if proc.is_alive():
                proc.kill()
        self._workers = []

    def __call__(self, x: np.ndarray) -> np.ndarray:
        x = np.asarray(x, dtype=float)
        if not self._workers or x.shape[0] < 2:
            return np.asarray(self.log_prob(x), dtype=float)
        if self.probe_calls == 0:
            return self._split(x)
        kind = "split" if self._probed_calls % 2 == 0 else "single"
        start = time.perf_counter()
        values = self._split(x) if kind == "split" else np.asarray(self.log_prob(x), dtype=float)
        if self._probed_calls >= 2:  # the first call of each kind is not timed
            self.probe[kind].append((time.perf_counter() - start) / x.shape[0])
        self._probed_calls += 1
        if len(self.probe["single"]) >= self.probe_calls:
            self._keep_the_faster()
        return values

    def _keep_the_faster(self) -> None:
        """End the probe: stop the workers unless the split was clearly faster per row."""
        self.probe_calls = 0
        split, single = np.median(self.probe["split"]), np.median(self.probe["single"])
        if not split < SPLIT_KEPT_BELOW * single:
            self._stop_workers()
            self.jobs = 1

    def _split(self, x: np.ndarray) -> np.ndarray:
        """``log_prob(x)`` with the rows shared by this process and the workers."""
        blocks = np.array_split(x, min(len(self._workers) + 1, x.shape[0]))
        busy = self._workers[: len(blocks) - 1]
        for (_, conn), block in zip(busy, blocks[1:], strict=True):
            conn.send(block)
        parts = [np.asarray(self.log_prob(blocks[0]), dtype=float)]
        failure = None
        for _, conn in busy:
            ok, value = conn.recv()
            if ok:
                parts.append(value)
            else:
                failure = failure or value
        if failure is not None:
            raise failure
        return np.concatenate(parts)
