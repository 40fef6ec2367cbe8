"""Where numba keeps catsim's compiled kernels: one per-user cache, whatever folder the sources sit in.

numba caches compiled code next to the source (``__pycache__``) by default. An FMU is extracted into a new
temporary folder at every instantiation, so it would compile every kernel again each time (5-8 s on the
project's machine, most of it the active-set solver). :func:`use_user_cache` points numba at a per-user
folder instead. It is an explicit call, made by the command line (before a run builds its stepper), the FMU
(before it builds its model) and the sweep workers, never an import side effect: it must come before
:mod:`catsim_core.solver._compiled` is first imported (numba picks a kernel's cache folder when the kernel is
defined), and a library user who does not call it gets numba's default caching.
"""

from __future__ import annotations

import hashlib
import os
from pathlib import Path

__all__ = ["source_stamp", "use_user_cache"]


def source_stamp(py_file: str | Path) -> str:
    """Freshness stamp of a compiled kernel's source: a hash of its file and of the files it compiles from.

    A kernel that calls another compiled function (the step solve calls the active-set law solver, compiled
    from ``solver/active_set.py``; the contact search calls ``contact.crossing``) holds that function's code
    in its cache entry, and numba checks only the kernel's own file. So the stamp covers every source of
    the kernel's folder, ``catsim_core/contact.py`` and ``catsim_core/wire_shape.py`` (the wire points' Hermite
    offsets): editing the law solver recompiles the step solve.
    """
    path = Path(py_file)
    files = sorted(path.parent.glob("*.py")) + [path.parent.parent / name for name in ("contact.py", "wire_shape.py")]
    digest = hashlib.sha256()
    for f in [path, *files]:
        if f.is_file():
            digest.update(f.name.encode())
            digest.update(f.read_bytes())
    return digest.hexdigest()


def use_user_cache() -> bool:
    """Cache catsim's compiled kernels in a per-user folder, whatever folder the sources sit in.

    numba caches next to the source (``__pycache__``) by default. An FMU is extracted into a new temporary
    folder at every instantiation, so it would compile every kernel again each time (5-8 s on the
    project's machine, most of it the active-set solver). Here the cache of a catsim_core source file is
    ``~/.cache/catsim/numba/<its folder>-<stamp>`` (the platform's user cache folder), and its freshness stamp
    is a hash of its text and of the sources it compiles from (:func:`source_stamp`), not its modification
    time (which extraction changes; numba itself hashes only from 0.68): every copy of the same sources
    shares one cache, and each version of the sources has its own (two versions sharing one folder
    overwrote each other's entries, and a step solve compiled against another version's law solver failed
    with "SystemError: CPUDispatcher(solve_laws) returned a result with an exception set"). A
    ``NUMBA_CACHE_DIR`` the user sets still wins. This uses numba's private locator interface: if that is
    missing or behaves otherwise, or no absolute user cache folder exists, numba's default caching stays.
    Idempotent.

    Returns
    -------
    bool
        Whether catsim's locator is installed (False without numba, or when numba's layout is another).
    """
    try:
        from numba.core import caching, config
        from numba.misc.appdirs import AppDirs

        base = caching._SourceFileBackedLocatorMixin
        locator = caching._CacheLocator
        impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl  # type: ignore[attr-defined]
        classes = impl._locator_classes
        root = AppDirs(appname="catsim", appauthor=False).user_cache_dir
    except (ImportError, AttributeError, OSError):  # pragma: no cover - another numba layout: its default
        return False
    if not isinstance(classes, list) or not os.path.isabs(root):
        return False  # pragma: no cover

    class CatsimCacheLocator(base, locator):  # type: ignore[misc, valid-type]
        def __init__(self, py_func, py_file):
            self._py_file = py_file
            self._lineno = py_func.__code__.co_firstlineno
            # one folder per version of the sources: two versions in use on one machine (an FMU built last
            # month, the command line of today) keep their own entries instead of overwriting each other's
            self._stamp = source_stamp(py_file)
            folder = f"{os.path.basename(os.path.dirname(py_file))}-{self._stamp[:16]}"
            self._cache_path = os.path.join(root, "numba", folder)

        def get_cache_path(self):
            return self._cache_path

        def get_source_stamp(self):
            return self._stamp

        @classmethod
        def from_function(cls, py_func, py_file):
            try:
                if config.CACHE_DIR or "catsim_core" not in Path(py_file).parts:
                    return None
                return super().from_function(py_func, py_file)
            except (AttributeError, TypeError, OSError):  # pragma: no cover - numba's own locators take it
                return None

    if not any(c.__name__ == "CatsimCacheLocator" for c in classes):
        classes.insert(0, CatsimCacheLocator)
    return True


