"""Sampler checkpoints: save an ensemble run at every chunk boundary, resume it exactly.

A checkpoint is one ``.npz`` file, replaced atomically (written to a temporary name,
flushed, then ``os.replace``), so a run killed at any moment leaves the previous complete
checkpoint. It holds the chain and log density so far, the acceptance counts, emcee's
``RandomState`` state, the ``np.random.Generator``'s ``bit_generator.state``, the
convergence bookkeeping and a key: a hash of the problem (recording content, channels,
settings, seed, options). A resumed run continues sample for sample where the saved one
stopped, so its chain equals an uninterrupted run's with the same seed.
See docs/reliability.md#checkpoint-and-resume.
"""

from __future__ import annotations

import hashlib
import json
import os
import secrets
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from bayescrash.errors import CheckpointError, CheckpointMismatchError

#: Format version of the checkpoint file (a different one is refused).
FORMAT = 1


def problem_key(*parts: Any) -> str:
    """sha256 of a JSON rendering of ``parts`` (the identity of a problem)."""
    text = json.dumps(parts, sort_keys=True, default=_jsonable)
    return hashlib.sha256(text.encode()).hexdigest()


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.ndarray):
        return {"dtype": str(value.dtype), "shape": value.shape, "sha256": _array_hash(value)}
    if isinstance(value, (np.integer, np.floating)):
        return value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, (set, frozenset)):
        return sorted(value)
    if hasattr(value, "__dict__"):
        return {k: v for k, v in vars(value).items() if not k.startswith("_")}
    return repr(value)


def _encode_state(value: Any) -> Any:
    """A bit generator's state as JSON-able values (arrays tagged with their dtype)."""
    if isinstance(value, dict):
        return {k: _encode_state(v) for k, v in value.items()}
    if isinstance(value, np.ndarray):
        return {"__ndarray__": value.tolist(), "dtype": str(value.dtype)}
    if isinstance(value, np.generic):
        return value.item()
    return value


def _decode_state(value: Any) -> Any:
    if isinstance(value, dict):
        if "__ndarray__" in value:
            return np.asarray(value["__ndarray__"], dtype=value["dtype"])
        return {k: _decode_state(v) for k, v in value.items()}
    return value


def _array_hash(a: np.ndarray) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


@dataclass(frozen=True)
class Checkpoint:
    """Where a run saves its checkpoint, under which key, and whether to resume.

    Attributes
    ----------
    path : Path
        The checkpoint file (``.npz``); its folder is created when first saved.
    key : str
        Hash of the problem (:func:`problem_key`); the sampler adds its own settings,
        the seed point and the generator state to it.
    resume : bool
        Continue from ``path`` when it exists (refused when its key differs); False:
        an existing file is ignored and overwritten.
    """

    path: Path
    key: str = ""
    resume: bool = False

    def sub(self, name: str) -> Checkpoint:
        """The checkpoint of one part of a run (e.g. one design of a study)."""
        safe = "".join(c if c.isalnum() or c in "-_." else "_" for c in name)
        return Checkpoint(self.path / f"{safe}.npz", problem_key(self.key, name), self.resume)


@dataclass
class SamplerState:
    """Everything :func:`bayescrash.inference.sampler.run_ensemble` needs to continue.

    Attributes
    ----------
    chain : ndarray, (n_steps, n_walkers, n_dim)
    log_prob : ndarray, (n_steps, n_walkers)
    accepted : ndarray, (n_walkers,)
        Accepted proposals per walker (emcee's backend counts).
    emcee_state : tuple
        ``EnsembleSampler.random_state`` (the legacy ``RandomState.get_state()`` tuple).
    generator_state : dict
        ``rng.bit_generator.state`` when the sampler's random numbers were drawn.
    tau_old : ndarray or None
        Autocorrelation times at the previous convergence check.
    wall_checkpoint : int
        The next step count at which the wall-clock cap is read.
    wall_s : float
        Sampling wall time so far (s).
    stopped_by : str
        ``""`` while running; ``"converged"``, ``"max_steps"`` or ``"max_wall_s"`` once
        the run finished (a finished checkpoint is returned as it is on resume).
    """

    chain: np.ndarray
    log_prob: np.ndarray
    accepted: np.ndarray
    emcee_state: tuple
    generator_state: dict
    tau_old: np.ndarray | None
    wall_checkpoint: int
    wall_s: float
    stopped_by: str = ""

    @property
    def iteration(self) -> int:
        """Steps taken."""
        return int(self.chain.shape[0])


def save_state(path: str | Path, key: str, state: SamplerState) -> Path:
    """Write ``state`` under ``key`` to ``path`` atomically (temporary name, then replace)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    name, keys, pos, has_gauss, cached = state.emcee_state
    arrays = {
        "format": np.array(FORMAT),
        "key": np.array(key),
        "chain": state.chain,
        "log_prob": state.log_prob,
        "accepted": state.accepted,
        "emcee_name": np.array(str(name)),
        "emcee_keys": np.asarray(keys, dtype=np.uint32),
        "emcee_pos": np.array(int(pos)),
        "emcee_has_gauss": np.array(int(has_gauss)),
        "emcee_cached_gaussian": np.array(float(cached)),
        "generator_state": np.array(json.dumps(_encode_state(state.generator_state))),
        "tau_old": np.asarray([] if state.tau_old is None else state.tau_old, dtype=float),
        "has_tau_old": np.array(state.tau_old is not None),
        "wall_checkpoint": np.array(int(state.wall_checkpoint)),
        "wall_s": np.array(float(state.wall_s)),
        "stopped_by": np.array(state.stopped_by),
    }
    tmp = path.with_name(f"{path.name}.tmp-{secrets.token_hex(4)}")
    try:
        with open(tmp, "wb") as handle:
            np.savez(handle, **arrays)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)
    return path


def checkpoint_key(path: str | Path) -> str | None:
    """The key stored in a checkpoint file, or None when it cannot be read."""
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as data:
            return str(data["key"])
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile):
        return None


def load_state(path: str | Path, key: str) -> SamplerState:
    """Read a checkpoint written by :func:`save_state`; refuse one of another problem.

    Raises
    ------
    CheckpointMismatchError
        The file belongs to a different problem (recording, channels, settings, seed or
        options differ).
    CheckpointError
        The file cannot be read as a checkpoint.
    """
    path = Path(path)
    try:
        with open(path, "rb") as handle, np.load(handle, allow_pickle=False) as data:
            fmt = int(data["format"])
            saved_key = str(data["key"])
            if fmt != FORMAT:
                raise CheckpointError(
                    f"checkpoint {path}: format {fmt}, expected {FORMAT}; delete it or run "
                    "without --resume"
                )
            if saved_key != key:
                raise CheckpointMismatchError(
                    f"checkpoint {path} belongs to a different problem (recording, channels, "
                    "settings, seed or options differ): resume with the options of the run "
                    "that wrote it, or run without --resume to start afresh (key "
                    f"{saved_key[:12]}, this run {key[:12]})"
                )
            emcee_state = (
                str(data["emcee_name"]),
                np.array(data["emcee_keys"], dtype=np.uint32),
                int(data["emcee_pos"]),
                int(data["emcee_has_gauss"]),
                float(data["emcee_cached_gaussian"]),
            )
            return SamplerState(
                chain=np.array(data["chain"]),
                log_prob=np.array(data["log_prob"]),
                accepted=np.array(data["accepted"]),
                emcee_state=emcee_state,
                generator_state=_decode_state(json.loads(str(data["generator_state"]))),
                tau_old=np.array(data["tau_old"]) if bool(data["has_tau_old"]) else None,
                wall_checkpoint=int(data["wall_checkpoint"]),
                wall_s=float(data["wall_s"]),
                stopped_by=str(data["stopped_by"]),
            )
    except (CheckpointError, CheckpointMismatchError):
        raise
    except (OSError, ValueError, KeyError, TypeError, EOFError, zipfile.BadZipFile) as exc:
        raise CheckpointError(
            f"checkpoint {path} cannot be read ({type(exc).__name__}: {str(exc)[:200]}); "
            "delete it or run without --resume"
        ) from None
