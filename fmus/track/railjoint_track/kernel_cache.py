"""A numba cache keyed by the kernels' source content, so that every copy of it shares one cache.

numba's ``cache=True`` stores compiled kernels next to their source file (``__pycache__``) or in
a user cache folder named after the source's folder.  A track FMU's resources are unpacked into
a fresh temporary folder in every process, so a host that loads the FMU (libcosim, ecos, a C
host, a Dask worker) would compile the kernels again at every start (1.4-2.5 s).  The locator
here puts a kernel's cache in ``<root>/numba/<module>-<sha256 of the source files>``, with
``<root>`` the ``RAILJOINT_CACHE`` folder (default ``$XDG_CACHE_HOME/railjoint`` or
``~/.cache/railjoint``, as the FMU cache), so the installed package, every FMU's copy of it and
every process share one cache per source version; numba's own freshness stamp is the same
content hash, so a changed source never loads a stale kernel.

A module opts in by importing this module and defining ``KERNEL_SOURCES`` (the other source
files whose compiled kernels its own kernels call, which numba inlines into the cached code; an
empty tuple when none) before its first ``@numba.njit(cache=True)``.  Functions of modules that
do not define it keep numba's locators, and so does a kernel whose cache folder cannot be
written (numba then falls back to its own).  The hook is numba's ``CacheImpl._locator_classes``
(the list of locator classes numba tries in order): this is why pyproject pins numba's version
range, and ``tests/physics/test_kernels.py`` tests the locator in fresh processes.

Importing this module does not import numba: :func:`install` does (when the first kernel is
compiled, :func:`railjoint_track.aot.materialize`), so that a process running the kernels
compiled ahead of time (:mod:`railjoint_track.aot`, in ``cache_root()`` as well) never does.
"""
import functools
import hashlib
import os
from pathlib import Path

#: The module attribute that opts a module's kernels into this cache.
MARKER = "KERNEL_SOURCES"


def cache_root() -> Path:
    """``<RAILJOINT_CACHE or ~/.cache/railjoint>/numba``: where the compiled kernels live."""
    root = os.environ.get("RAILJOINT_CACHE") or os.path.join(
        os.environ.get("XDG_CACHE_HOME") or os.path.expanduser("~/.cache"), "railjoint")
    return Path(root) / "numba"


def source_digest(paths) -> str:
    """sha256 over the contents (not the names or folders) of the given source files."""
    digest = hashlib.sha256()
    for path in paths:
        data = Path(path).read_bytes()
        digest.update(len(data).to_bytes(8, "little") + data)
    return digest.hexdigest()


@functools.cache
def _locator_class():
    """:class:`ContentKeyedLocator`, made at first use (it subclasses a numba class)."""
    from numba.core import caching

    class ContentKeyedLocator(_ContentKeyedLocator, caching._CacheLocator):
        __doc__ = _ContentKeyedLocator.__doc__
        __module__ = __name__

    return ContentKeyedLocator


def __getattr__(name):
    if name == "ContentKeyedLocator":  # imports numba
        return _locator_class()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


class _ContentKeyedLocator:
    """numba cache locator: ``cache_root()/<module>-<digest>``, stamped with the digest."""

    def __init__(self, py_func, py_file, sources):
        self._lineno = py_func.__code__.co_firstlineno
        self._stamp = source_digest([py_file, *sources])
        self._cache_path = str(cache_root() / f"{Path(py_file).stem}-{self._stamp[:20]}")

    def get_cache_path(self):
        return self._cache_path

    def get_source_stamp(self):
        return self._stamp

    def get_disambiguator(self):
        return str(self._lineno)

    @classmethod
    def from_function(cls, py_func, py_file):
        sources = py_func.__globals__.get(MARKER)
        if sources is None or not os.path.isfile(py_file):
            return None  # not a railjoint kernel: numba's own locators
        locator = cls(py_func, py_file, tuple(sources))
        try:
            locator.ensure_cache_path()
        except OSError:
            return None  # not writable: numba's own locators
        return locator


def install() -> None:
    """Import numba and put :class:`ContentKeyedLocator` first in its locator list
    (idempotent)."""
    from numba.core import caching
    locator = _locator_class()
    impl = getattr(caching, "CacheImpl", None) or caching._CacheImpl
    classes = impl._locator_classes
    if not any(c.__name__ == locator.__name__ and c.__module__ == __name__ for c in classes):
        classes.insert(0, locator)
