"""Evaluate a vectorised log density on its rows split across forked processes.

emcee proposes a batch of walkers at a time; the batch's rows are independent, so
``jobs`` processes can each take a share of them. The workers are forked, so they
inherit the density with its compiled kernels and prepared operators and nothing is
pickled but the rows and their values. See docs/calibration.md#parallel-walkers.
"""

from __future__ import annotations

import multiprocessing
from collections.abc import Callable

import numpy as np

from bayescrash.errors import InvalidParameterError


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

    Parameters
    ----------
    log_prob : callable
        Vectorised log density, (n_rows, n_dim) -> (n_rows,).
    jobs : int
        Processes sharing each batch, this one included (at least 1).
    """

    def __init__(self, log_prob: Callable[[np.ndarray], np.ndarray], jobs: int) -> None:
        if int(jobs) < 1:
            raise InvalidParameterError(f"jobs must be at least 1, got {jobs}")
        self.log_prob = log_prob
        self.jobs = int(jobs) if fork_available() else 1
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
