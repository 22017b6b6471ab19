"""Atomic, coherent output folders: staging, swap, manifest and lock.

Every command writes through :func:`output_folder`: a reader sees the old complete result
or the new one, never a half-written folder.
See docs/reliability.md#output-folders-nothing-half-written.
"""

from __future__ import annotations

import ctypes
import errno
import hashlib
import json
import os
import platform
import secrets
import shutil
import sys
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from importlib import metadata
from pathlib import Path

from bayescrash.errors import OutputFolderError

MANIFEST = "manifest.json"
#: Dependencies whose versions go into the manifest.
DEPENDENCIES = (
    "numpy", "scipy", "numba", "emcee", "arviz", "xarray", "pandas", "matplotlib",
    "h5netcdf", "netCDF4", "h5py",
)  # fmt: skip
PAUSE_ENV = "BAYESCRASH_PAUSE_BEFORE_SWAP"
_RENAME_EXCHANGE = 2
_AT_FDCWD = -100


def check_out_dir(out: Path) -> None:
    """Refuse at once an ``--out`` that is a file or whose parent cannot be written.

    Raises
    ------
    OutputFolderError
        With a message naming the folder and what is wrong.
    """
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise OutputFolderError(f"--out {out}: exists and is not a folder")
    parent = out.absolute().parent
    probe = parent
    while not probe.exists():
        probe = probe.parent
    if not probe.is_dir():
        raise OutputFolderError(f"--out {out}: {probe} is a file, not a folder")
    if not os.access(probe, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: folder {probe} is not writable")
    if out.is_dir() and not os.access(out, os.W_OK | os.X_OK):
        raise OutputFolderError(f"--out {out}: folder is not writable")


def check_replaceable(out: Path) -> None:
    """Refuse an ``--out`` whose replacement would delete files no command wrote there.

    A command puts its result in place of the whole folder (:func:`swap_into_place`),
    so it writes only into a new or empty folder, or over an earlier result of a
    bayescrash command: a folder whose every file its ``manifest.json`` lists. The
    current folder, or one that holds it, is refused too.

    Raises
    ------
    OutputFolderError
        With the folder, up to three of the files it would delete and what to do.
    """
    absolute = Path(os.path.abspath(out))
    cwd = Path.cwd()
    if absolute == cwd or absolute in cwd.parents:
        raise OutputFolderError(
            f"--out {out}: is the current folder or holds it, and every command replaces "
            "its --out folder whole: name a new or empty sub-folder (e.g. --out reports/run1)"
        )
    if not absolute.is_dir():
        return
    try:  # an earlier result: its manifest and the files it lists
        listed = {MANIFEST, *json.loads((absolute / MANIFEST).read_text())["files"]}
    except (OSError, ValueError, KeyError, TypeError):
        listed = set()
    foreign: list[str] = []
    for root, _dirs, names in os.walk(absolute):
        for name in names:
            rel = os.path.relpath(os.path.join(root, name), absolute)
            if rel not in listed:
                foreign.append(rel)
        if len(foreign) > 3:
            break
    if foreign:
        shown = ", ".join(sorted(foreign)[:3]) + (", ..." if len(foreign) > 3 else "")
        raise OutputFolderError(
            f"--out {out}: holds files no bayescrash command wrote there ({shown}). Every "
            "command replaces its --out folder whole, so it writes only into a new or empty "
            "folder or over an earlier result of its own (every file listed in its "
            "manifest.json): choose another --out or move those files"
        )


def _pid_alive(pid: int) -> bool:
    if pid <= 0:
        return False
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def _lock_path(out: Path) -> Path:
    return out.with_name(out.name + ".lock")


def acquire_lock(out: Path) -> Path:
    """Create ``OUT.lock`` holding this pid; take over a stale lock of a dead process.

    Raises
    ------
    OutputFolderError
        Another live process holds the lock.
    """
    lock = _lock_path(out)
    for _ in range(3):
        try:
            fd = os.open(lock, os.O_CREAT | os.O_EXCL | os.O_WRONLY, 0o644)
        except FileExistsError:
            try:
                pid = int(lock.read_text().strip() or "0")
            except (OSError, ValueError):
                pid = 0
            if pid and _pid_alive(pid):
                raise OutputFolderError(
                    f"--out {out}: another run (pid {pid}) is writing into this folder; "
                    f"wait for it or choose another --out (lock file {lock})"
                ) from None
            if not pid:  # being written right now, or garbage: give it a moment
                time.sleep(0.05)
                try:
                    if lock.read_text().strip():
                        continue
                except OSError:
                    continue
            lock.unlink(missing_ok=True)  # stale: its process is gone
            continue
        with os.fdopen(fd, "w") as handle:
            handle.write(f"{os.getpid()}\n")
        return lock
    raise OutputFolderError(f"--out {out}: could not take the lock {lock}")


def sha256_file(path: Path, chunk: int = 1 << 20) -> str:
    """Hex sha256 of a file, read in chunks."""
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        while block := handle.read(chunk):
            digest.update(block)
    return digest.hexdigest()


def input_hashes(paths: Sequence[str | Path | None]) -> dict[str, str]:
    """sha256 of every input file (folders: every file inside, sorted)."""
    hashes: dict[str, str] = {}
    for item in paths:
        if item is None:
            continue
        p = Path(item)
        if p.is_file():
            hashes[str(p)] = sha256_file(p)
            side = p.with_suffix(".json")
            if p.suffix.lower() == ".csv" and side.is_file():
                hashes[str(side)] = sha256_file(side)
        elif p.is_dir():
            for f in sorted(q for q in p.rglob("*") if q.is_file()):
                hashes[str(f)] = sha256_file(f)
    return hashes


def versions() -> dict[str, str]:
    """Versions of python, bayescrash and its main dependencies (installed ones)."""
    from bayescrash import __version__

    out = {"python": platform.python_version(), "bayescrash": __version__}
    for name in DEPENDENCIES:
        try:
            out[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def write_manifest(
    stage: Path, seed: int | None, argv: Sequence[str], inputs: Sequence[str | Path | None]
) -> Path:
    """Write ``manifest.json`` (last) listing every file of ``stage`` with its sha256."""
    files = {
        str(f.relative_to(stage)): {"bytes": f.stat().st_size, "sha256": sha256_file(f)}
        for f in sorted(stage.rglob("*"))
        if f.is_file() and f.name != MANIFEST
    }
    manifest = {
        "complete": True,
        "command": [Path(sys.argv[0]).name, *argv],
        "seed": seed,
        "created_utc": time.strftime("%Y-%m-%dT%H:%M:%SZ", time.gmtime()),
        "versions": versions(),
        "inputs": input_hashes(inputs),
        "files": files,
    }
    tmp = stage / (MANIFEST + ".tmp")
    with open(tmp, "w") as handle:
        handle.write(json.dumps(manifest, indent=2) + "\n")
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, stage / MANIFEST)
    return stage / MANIFEST


def verify(out: Path) -> bool:
    """True when ``out/manifest.json`` exists and every file it lists matches its hash."""
    try:
        manifest = json.loads((Path(out) / MANIFEST).read_text())
        files = manifest["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    listed = set(files)
    present = {
        str(f.relative_to(out)) for f in Path(out).rglob("*") if f.is_file() and f.name != MANIFEST
    }
    if listed != present:
        return False
    return all(sha256_file(Path(out) / name) == entry["sha256"] for name, entry in files.items())


def _exchange(a: Path, b: Path) -> bool:
    """Atomically exchange two paths with renameat2; False when unsupported."""
    try:
        libc = ctypes.CDLL(None, use_errno=True)
        fn = libc.renameat2
    except (OSError, AttributeError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False
    raise OSError(err, os.strerror(err), str(a))


def swap_into_place(stage: Path, out: Path) -> None:
    """Put ``stage`` at ``out`` whole; the previous ``out`` (if any) is deleted."""
    if not out.exists():
        os.rename(stage, out)
        return
    if _exchange(stage, out):  # stage now holds the old result
        shutil.rmtree(stage, ignore_errors=True)
        return
    old = out.with_name(f"{out.name}.old-{secrets.token_hex(4)}")
    os.rename(out, old)
    os.rename(stage, out)
    shutil.rmtree(old, ignore_errors=True)


def _remove_leftovers(out: Path) -> None:
    """Delete staging and old folders of killed runs (safe: the caller holds the lock)."""
    for pattern in (f"{out.name}.partial-*", f"{out.name}.old-*"):
        for left in out.absolute().parent.glob(pattern):
            shutil.rmtree(left, ignore_errors=True)


class OutputFolder:
    """A staging folder for one run; see :func:`open_output` and :func:`output_folder`.

    Attributes
    ----------
    out : Path
        The final folder.
    stage : Path
        Where the command writes (``OUT.partial-<random>``).
    """

    def __init__(
        self,
        out: Path,
        seed: int | None = None,
        argv: Sequence[str] = (),
        inputs: Sequence[str | Path | None] = (),
    ) -> None:
        self.out = Path(out)
        self.seed, self.argv, self.inputs = seed, list(argv), list(inputs)
        check_out_dir(self.out)
        check_replaceable(self.out)
        self.out.absolute().parent.mkdir(parents=True, exist_ok=True)
        self._lock: Path | None = acquire_lock(self.out)
        _remove_leftovers(self.out)
        self.stage = self.out.with_name(f"{self.out.name}.partial-{secrets.token_hex(4)}")
        self.stage.mkdir()
        self.committed = False

    def final(self, path: str | Path) -> Path:
        """Where a path written inside the staging folder ends up after the swap."""
        p = Path(path)
        try:
            return self.out / p.relative_to(self.stage)
        except ValueError:
            return p

    def finals(self, paths: dict) -> dict:
        """:meth:`final` applied to every value of a mapping of paths."""
        return {k: self.final(v) for k, v in paths.items()}

    def commit(self) -> Path:
        """Write the manifest last, swap the staging folder into place, release the lock."""
        try:
            write_manifest(self.stage, self.seed, self.argv, self.inputs)
            pause = os.environ.get(PAUSE_ENV)
            if pause:
                self.out.with_name(self.out.name + ".saving").write_text(str(os.getpid()))
                time.sleep(float(pause))
            swap_into_place(self.stage, self.out)
            self.committed = True
        finally:
            self.close()
        return self.out

    def close(self) -> None:
        """Drop the staging folder (if not swapped in) and release the lock; idempotent."""
        if self.stage.exists():
            shutil.rmtree(self.stage, ignore_errors=True)
        self.out.with_name(self.out.name + ".saving").unlink(missing_ok=True)
        if self._lock is not None:
            self._lock.unlink(missing_ok=True)
            self._lock = None


def open_output(
    out: str | Path,
    *,
    seed: int | None = None,
    argv: Sequence[str] = (),
    inputs: Sequence[str | Path | None] = (),
) -> OutputFolder:
    """Check ``out``, lock it and create its staging folder (commit with ``.commit()``).

    Parameters
    ----------
    out : str or Path
        The final output folder.
    seed : int, optional
        Recorded in the manifest.
    argv : sequence of str
        The command line (recorded in the manifest).
    inputs : sequence of paths
        Input files or folders whose sha256 go into the manifest.

    Raises
    ------
    OutputFolderError
        ``out`` is a file, not writable, locked by a live run, the current folder, or
        holds files no command wrote there (:func:`check_replaceable`).
    """
    return OutputFolder(Path(out), seed, argv, inputs)


@contextmanager
def output_folder(
    out: str | Path,
    *,
    seed: int | None = None,
    argv: Sequence[str] = (),
    inputs: Sequence[str | Path | None] = (),
) -> Iterator[OutputFolder]:
    """:func:`open_output` as a context: committed on success, dropped on an exception."""
    folder = open_output(out, seed=seed, argv=argv, inputs=inputs)
    try:
        yield folder
        folder.commit()
    finally:
        folder.close()
