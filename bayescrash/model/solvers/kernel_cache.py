"""Compiled RK4 kernels of the extended model, one generated module per extension combination.

A kernel is the template :mod:`bayescrash.model.solvers._rk4_template` with its two
element laws composed from the active extensions' force hooks. Each combination is
written as a small Python module into the kernel cache directory and compiled there with
numba's ``cache=True``, so a new process loads the compiled code instead of compiling it
again (several seconds per combination). See docs/solvers.md#compiled-kernels-and-their-cache.
"""

from __future__ import annotations

import getpass
import hashlib
import importlib.util
import inspect
import os
import sys
import tempfile
from pathlib import Path
from types import ModuleType

import numba

from bayescrash.model.physics.base import FORCE_HOOKS
from bayescrash.model.solvers import _rk4_template

#: Environment variable naming the kernel cache directory.
CACHE_ENV = "BAYESCRASH_CACHE_DIR"

#: Kernels by the model's extensions, and by the digest of their generated source.
_LOADED: dict[tuple, object] = {}
_COMPILED: dict[str, object] = {}


def cache_dir() -> Path:
    """Directory of the generated kernel modules (created when missing).

    ``$BAYESCRASH_CACHE_DIR/kernels`` when that variable is set, else
    ``$XDG_CACHE_HOME/bayescrash/kernels`` (``~/.cache/bayescrash/kernels``). When that
    directory cannot be created or written, a per-user directory under the system's
    temporary directory is used.
    """
    env = os.environ.get(CACHE_ENV)
    if env:
        root = Path(env)
    else:
        xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
        root = Path(xdg) / "bayescrash"
    for base in (root, Path(tempfile.gettempdir()) / f"bayescrash-{_user()}"):
        path = base / "kernels"
        try:
            path.mkdir(parents=True, exist_ok=True)
        except OSError:
            continue
        if os.access(path, os.W_OK):
            return path
    raise OSError(f"no writable kernel cache directory (tried {root} and the temp dir)")


def _user() -> str:
    """A per-user suffix for the temporary directory (``os.getuid`` is POSIX only)."""
    try:
        return str(os.getuid())
    except AttributeError:
        return getpass.getuser()


def _source_of(hook) -> str | None:
    """The whole source file of the module defining ``hook`` (None when unavailable)."""
    func = getattr(hook, "py_func", hook)
    try:
        return Path(inspect.getsourcefile(func)).read_text()
    except (TypeError, OSError):
        return None


def _constants_of(hook, seen: set | None = None) -> str | None:
    """Numbers the hook's code reads from its globals, and each jitted helper it calls.

    A constant or a helper imported from another module (``soft_front`` reads
    ``rail_load_path``'s ``DAMPER_ENGAGE_M`` and calls its ``damper_engagement``) is
    frozen into the compiled kernel, but it is not in the hook's own source: without
    the constant's value and the helper's module source in the digest, changing either
    would load a stale kernel. None when a helper's source cannot be read (one made by
    ``exec``): its changes could not be detected, so the kernel must not be cached.
    """
    func = getattr(hook, "py_func", hook)
    seen = set() if seen is None else seen
    if id(func) in seen or not hasattr(func, "__code__"):
        return ""
    seen.add(id(func))
    parts = []
    for name in func.__code__.co_names:
        value = func.__globals__.get(name)
        if isinstance(value, (bool, int, float)):
            parts.append(f"{name}={value!r}")
        elif hasattr(value, "py_func"):  # a jitted helper: its source and constants too
            source, constants = _source_of(value), _constants_of(value, seen)
            if source is None or constants is None:
                return None
            parts += [f"{name}:{source}", constants]
    return ";".join(p for p in parts if p)


def _element(hook_attribute: str) -> str:
    """``"front_hook"`` -> ``"front"``: the element's name in the generated source."""
    return hook_attribute.removesuffix("_hook")


def _law_source(name: str, hooks: list[tuple[str, int, int]]) -> str:
    """Source of one composed element law calling ``hooks`` [(global, h_off, p_off)]."""
    lines = [
        "@numba.njit(cache=True, inline='always')",
        f"def {name}(fs, fd, x, v, h, p, commit):  # pragma: no cover - jit",
    ]
    for glob, h_off, p_off in hooks:
        lines.append(f"    fs, fd = {glob}(fs, fd, x, v, h, {h_off}, p, {p_off}, commit)")
    lines.append("    return fs, fd")
    return "\n".join(lines)


def generated_source(model) -> tuple[str, dict[str, object], bool]:
    """The generated module of ``model``'s extensions.

    Returns
    -------
    source : str
        The template followed by ``front_law``, ``link_law`` and ``rail_law``.
    hooks : dict
        Global name -> hook dispatcher, set in the module before it runs.
    cacheable : bool
        False when the source file of a hook, or of a jitted helper it calls, cannot be
        read (its changes could not be detected, so the kernel is compiled in memory
        only).
    """
    hooks: dict[str, object] = {}
    laws: dict[str, list] = {which: [] for which in FORCE_HOOKS}
    sources = []  # the hooks' module sources and constants: their digest goes in the header
    h_off, p_off = 0, 4
    for i, ext in enumerate(model.extensions):
        for which in FORCE_HOOKS:
            hook = getattr(ext, which)
            if hook is None:
                continue
            glob = f"_{_element(which)}_{i}_{ext.name}"
            hooks[glob] = hook
            laws[which].append((glob, h_off, p_off))
            source, constants = _source_of(hook), _constants_of(hook)
            known = source is not None and constants is not None
            sources.append(source + "\0" + constants if known else None)
        h_off += ext.n_history
        p_off += len(ext.parameters)
    digest = hashlib.sha256(
        "\0".join([numba.__version__] + [s or "" for s in sources]).encode()
    ).hexdigest()
    hooked = [e.name for e in model.extensions if e.has_force_law()]
    source = "\n\n".join(
        [
            inspect.getsource(_rk4_template).rstrip(),
            "# --- generated by bayescrash.model.solvers.kernel_cache: "
            # only the hooks' extensions: the text, and so the kernel, is the same for
            # models that differ in extensions acting outside the integrator
            f"extensions {', '.join(hooked) or 'none'} ---\n"
            f"# numba {numba.__version__}; hook module sources sha256 {digest}",
            *(_law_source(f"{_element(w)}_law", laws[w]) for w in FORCE_HOOKS),
        ]
    )
    return source + "\n", hooks, all(s is not None for s in sources)


def _write_atomic(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=path.name, suffix=".tmp")
    with os.fdopen(fd, "w") as f:
        f.write(text)
    os.replace(tmp, path)


def _load(path: Path, hooks: dict[str, object]) -> ModuleType:
    name = f"bayescrash_kernels.{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    vars(module).update(hooks)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def kernel_for(model):
    """The compiled kernel for ``model``'s combination of extensions (memoised).

    Models whose force hooks and offsets are the same share one kernel, whatever other
    extensions they have (a time offset or a sensor filter acts outside the integrator:
    ``plastic_unloading`` with or without ``time_offset`` is one kernel). Its compiled
    code is cached on disk (:func:`cache_dir`) keyed by a hash of the template, the
    hooks' module sources and numba's version.
    """
    key = tuple(
        (e.name, *(id(getattr(e, w)) for w in FORCE_HOOKS), e.n_history, len(e.parameters))
        for e in model.extensions
    )
    if key in _LOADED:
        return _LOADED[key]
    source, hooks, cacheable = generated_source(model)
    if not hooks:  # no force hook: the template's own kernel (identity laws)
        _LOADED[key] = _rk4_template.kernel
        return _rk4_template.kernel
    # the text names numba's version and the hooks' sources' digest, so its hash keys all three
    digest = hashlib.sha256(source.encode()).hexdigest()[:20]
    if digest not in _COMPILED:
        _COMPILED[digest] = _compile(source, hooks, cacheable, digest)
    _LOADED[key] = _COMPILED[digest]
    return _LOADED[key]


def _compile(source: str, hooks: dict[str, object], cacheable: bool, digest: str):
    """The kernel of a generated module: loaded from the disk cache, else compiled."""
    if cacheable:
        path = cache_dir() / f"rk4_{digest}.py"
        if not path.exists():  # written atomically: an existing file is complete
            _write_atomic(path, source)
    else:  # compiled in memory only: a private file numba does not cache
        source = source.replace("cache=True", "cache=False")
        path = Path(tempfile.mkdtemp(prefix="bayescrash-kernel-")) / f"rk4_{digest}.py"
        path.write_text(source)
    return _load(path, hooks).kernel
