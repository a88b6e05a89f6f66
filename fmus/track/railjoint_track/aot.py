"""The kernels compiled ahead of time (numba.pycc) into extension modules that run without numba.

numba costs every process about 0.25 s to import and 0.3 s at the first call of any kernel, even
one loaded from its cache.  The kernels' entry points are therefore also compiled ahead of time,
from the same source (the njit functions of :mod:`railjoint_track.kernels` and
:mod:`railjoint.solvers.monolithic_loop`: one implementation), into one extension module per
kernel set: a process whose modules exist imports them in about a millisecond and never imports
numba.  numba stays the compiler (and the fallback).

Pieces:

- :func:`njit`: numba's ``njit``, deferred.  A decorated function is a :class:`Kernel` until the
  first call of any kernel (or :func:`materialize`): then numba is imported and every kernel in
  the modules that defined one becomes its numba dispatcher, in place, so kernels calling
  kernels compile as before (the JIT path, cached by :mod:`railjoint_track.kernel_cache`).
- :class:`KernelSet`: a module's entry points for a few variants (the track's factor
  half-bandwidths), their signatures (declared next to the entry points, in the small type
  language below), and where the built module lives: ``cache_root()/aot-<set>-<digest>/``,
  ``<digest>`` the sha256 of the kernel sources, this file, numba's and numpy's versions, the
  Python ABI and the CPU (the code is built for the host's instruction set, as the JIT's), so a
  changed source or another machine sharing the cache never loads a stale or foreign module.
- :meth:`KernelSet.build`: in a subprocess (``python -c`` with this process's ``sys.path``): the
  kernels with numba's cache off, one ``pycc.CC`` module exporting every entry point of every
  variant as a thin wrapper calling the njit dispatcher (so each kernel keeps its own njit
  options, ``fastmath={"contract"}`` included: pycc compiles the wrapper, the dispatcher
  compiles itself and is linked in), for the host CPU with the JIT's exact ISA features; written
  to a temporary name and renamed into place under a lock.  A failed build leaves a
  ``.failed`` note so that later runs do not retry it (``railjoint build-fmus`` does).
- :meth:`KernelSet.entries`: the module's functions behind a guard (:func:`guarded`): a
  pycc function unboxes arrays without checking their element type, dimensions or layout, so a
  call whose arrays are not the very objects of the last checked call is checked against the
  signature first (:func:`matches`); a mismatch warns once and runs the JIT instead.

When: ``railjoint build-fmus`` and every run's FMU check (``railjoint.tools.build``) build the
modules that are missing (about 30 s a set cold on the 2-core machine, the sets in parallel); a
main Python process that needs one and finds none builds it at first use (not after a failed
build, not in a pool or Dask worker, not in a host embedding Python).  Where the set's variants
do not include a band, or no module can be built, numba's JIT runs the same kernels as before.
The track FMUs do not bundle the module: it is machine code for this CPU, the FMUs are source
archives any machine runs; their copy of ``railjoint_track`` has the same files, so the same
digest and path, and finds the module in the cache in any host (libcosim, ecos, the C host).

The AOT code equals the JIT's bit for bit (``tests/physics/test_aot.py``): the same numba IR with
the same options, for the same CPU features.

Type language of the signatures (numba's own spelling, which pycc parses): ``"f8"``, ``"i8"``,
``"i4"``, ``"u4"``, ``"b1"`` scalars, ``"f8[::1]"``, ``"i8[:, ::1]"`` C-contiguous arrays (``"f8[:]"``
any layout), a Python tuple of types for a tuple argument, ``None`` for no return value.
``RAILJOINT_AOT=0`` turns the modules off (JIT only).
"""
import functools
import hashlib
import importlib.util
import os
import platform
import re
import subprocess
import sys
import sysconfig
import warnings
from pathlib import Path

import numpy as np

from . import kernel_cache

#: ``RAILJOINT_AOT=0``: no ahead-of-time modules are loaded or built (numba's JIT only).
SWITCH = "RAILJOINT_AOT"
#: Set in the build process: the kernels' dispatchers are made without numba's cache (pycc links
#: each dispatcher's LLVM module into the extension; a library loaded from the cache has none).
BUILDING = "RAILJOINT_AOT_BUILDING"
#: What :meth:`KernelSet.build` returns when another process holds the build lock.
BUSY = "another process is building it"


# ---------------------------------------------------------------------------------------------
# numba's njit, deferred

class Kernel:
    """A function for numba's ``njit(*signatures, **options)`` (or, ``kind="intrinsic"``,
    ``numba.extending.intrinsic``), not compiled yet; calling it (or any kernel) imports numba
    and turns every kernel into its dispatcher (:func:`materialize`)."""

    def __init__(self, function, options, signatures=(), kind="njit"):
        self.py_func, self.options, self.signatures, self.kind = function, options, signatures, kind
        self._dispatcher = None
        functools.update_wrapper(self, function)

    def dispatcher(self):
        """The numba dispatcher of this function (made once)."""
        if self._dispatcher is None:
            import numba
            if self.kind == "intrinsic":
                from numba.extending import intrinsic as numba_intrinsic
                self._dispatcher = (numba_intrinsic(**self.options)(self.py_func) if self.options
                                    else numba_intrinsic(self.py_func))
                return self._dispatcher
            options = dict(self.options)
            if os.environ.get(BUILDING):
                options.pop("cache", None)
            self._dispatcher = numba.njit(*self.signatures, **options)(self.py_func)
        return self._dispatcher

    def __call__(self, *args, **kwargs):
        materialize()
        return self.dispatcher()(*args, **kwargs)

    def __getattr__(self, name):  # the dispatcher's attributes (signatures, stats, ...)
        if name.startswith("__"):
            raise AttributeError(name)
        materialize()
        return getattr(self.dispatcher(), name)


_NAMESPACES = []   # the globals of the modules that defined kernels
_MATERIALIZED = False


def njit(function=None, **options):
    """``numba.njit`` (with or without options, or with a signature or a list of them first),
    deferred until numba is needed: returns a :class:`Kernel`, or the dispatcher itself once
    :func:`materialize` ran."""
    if function is None or not callable(function):  # @njit(...), @njit("sig", ...)
        signatures = () if function is None else (function,)
        return lambda f: _deferred(f, options, sys._getframe(1).f_globals, signatures)
    return _deferred(function, options, sys._getframe(1).f_globals)


def intrinsic(function=None, **options):
    """``numba.extending.intrinsic``, deferred as :func:`njit` (the typing function may import
    ``numba.types`` in its body: it runs only when a kernel using it compiles)."""
    if function is None:
        return lambda f: _deferred(f, options, sys._getframe(1).f_globals, kind="intrinsic")
    return _deferred(function, options, sys._getframe(1).f_globals, kind="intrinsic")


def _deferred(function, options, namespace, signatures=(), kind="njit"):
    kernel = Kernel(function, options, signatures, kind)
    if _MATERIALIZED:
        return kernel.dispatcher()
    if not any(n is namespace for n in _NAMESPACES):
        _NAMESPACES.append(namespace)
    return kernel


def materialize() -> None:
    """Import numba (with the content-keyed cache locator) and replace every :class:`Kernel` in
    the modules that defined kernels by its dispatcher, so that compiled kernels calling each
    other see dispatchers (idempotent)."""
    global _MATERIALIZED
    if _MATERIALIZED:
        return
    kernel_cache.install()
    for namespace in _NAMESPACES:
        for name, value in list(namespace.items()):
            if isinstance(value, Kernel):
                namespace[name] = value.dispatcher()
    _MATERIALIZED = True


# ---------------------------------------------------------------------------------------------
# Signatures

_SCALARS = {"f8": np.dtype(np.float64), "i8": np.dtype(np.int64), "i4": np.dtype(np.int32),
            "u4": np.dtype(np.uint32), "b1": np.dtype(np.bool_)}
_ARRAY = re.compile(r"^(f8|i8|i4|u4|b1)\[([:, 1]*)\]$")


def parse(spec):
    """A type of the signature language as ``("scalar", dtype)``, ``("array", dtype, ndim,
    contiguous)`` or ``("tuple", parts)``."""
    if isinstance(spec, tuple):
        return ("tuple", tuple(parse(s) for s in spec))
    text = spec.replace(" ", "")
    if text in _SCALARS:
        return ("scalar", _SCALARS[text])
    match = _ARRAY.match(text)
    if not match:
        raise ValueError(f"not a kernel signature type: {spec!r}")
    dims = match.group(2).split(",")
    if any(d not in (":", "::1") for d in dims) or "::1" in dims[:-1]:
        raise ValueError(f"only C-contiguous or any-layout arrays: {spec!r}")
    return ("array", _SCALARS[match.group(1)], len(dims), dims[-1] == "::1")


def numba_type(spec) -> str:
    """The type in numba's signature syntax (tuples as ``Tuple((...,))``)."""
    if isinstance(spec, tuple):
        return f"Tuple(({', '.join(numba_type(s) for s in spec)},))"
    return spec


def numba_signature(signature) -> str:
    """``"returns(arg, ...)"`` for pycc from ``(args, returns)``."""
    args, returns = signature
    return f"{'none' if returns is None else numba_type(returns)}({', '.join(map(numba_type, args))})"


def matches(kind, value) -> bool:
    """Whether ``value`` is what the parsed type ``kind`` (:func:`parse`) unboxes exactly, as
    numba would type it: an aligned, writeable, native-order array of that element type,
    dimensions and (if C) contiguity; an integer for an integer; a real number for a float."""
    if kind[0] == "array":
        return (isinstance(value, np.ndarray) and value.dtype == kind[1] and value.ndim == kind[2]
                and value.flags.aligned and value.flags.writeable
                and (not kind[3] or value.flags.c_contiguous))
    if kind[0] == "tuple":
        return (type(value) is tuple and len(value) == len(kind[1])
                and all(matches(k, v) for k, v in zip(kind[1], value)))
    dtype = kind[1]
    if dtype.kind == "b":
        return isinstance(value, (bool, np.bool_))
    if dtype.kind in "iu":
        return isinstance(value, (int, np.integer)) and not isinstance(value, (bool, np.bool_))
    return isinstance(value, (float, int, np.floating, np.integer)) and not isinstance(value, (bool, np.bool_))


def _describe(value) -> str:
    if isinstance(value, np.ndarray):
        layout = "C" if value.flags.c_contiguous else "A"
        return f"a {value.dtype} array ({value.ndim}d, {layout})"
    return f"a {type(value).__name__}"


def guarded(name: str, function, signature, fallback, remember: bool = True):
    """``function`` (an AOT module's) called only with arguments that match ``signature``.

    Arguments that are the very objects of the last checked call (``remember``: the track's
    arrays, the same every step; kept in closure cells, about 0.3 us for 14 of them) go straight
    through; others are checked (:func:`matches`, a few microseconds): a mismatch warns once and
    calls ``fallback()`` (the JIT entry point) instead.  The guard keeps the last checked
    arguments alive.  ``.ahead_of_time`` is True.
    """
    kinds = [parse(s) for s in signature[0]]
    checked = [i for i, k in enumerate(kinds) if k[0] != "scalar"]
    warned = []

    def check(values) -> bool:
        for i in checked:
            if not matches(kinds[i], values[i]):
                if not warned:
                    warned.append(i)
                    warnings.warn(f"railjoint: kernel {name}: argument {i + 1} is {_describe(values[i])}, "
                                  f"not {signature[0][i]!r} as its ahead-of-time signature says; numba's "
                                  f"JIT runs it instead", RuntimeWarning, stacklevel=4)
                return False
        return True

    params = ", ".join(f"a{i}" for i in range(len(kinds)))
    if not checked:
        return _tagged(function, signature)
    if not remember:
        source = (f"def {name}({params}):\n"
                  f"    if check(({params},)):\n        return f({params})\n"
                  f"    return fallback()({params})\n")
        namespace = {"f": function, "check": check, "fallback": fallback}
        exec(source, namespace)
        return _tagged(namespace[name], signature)
    cells = ", ".join(f"m{i}" for i in checked)
    same = " and ".join(f"a{i} is m{i}" for i in checked)
    source = (f"def make(f, check, fallback, unset):\n"
              f"    {' = '.join(f'm{i}' for i in checked)} = unset\n"
              f"    def {name}({params}):\n"
              f"        if {same}:\n            return f({params})\n"
              f"        return slow({params})\n"
              f"    def slow({params}):\n"
              f"        nonlocal {cells}\n"
              f"        if check(({params},)):\n"
              f"            {cells} = {', '.join(f'a{i}' for i in checked)}\n"
              f"            return f({params})\n"
              f"        return fallback()({params})\n"
              f"    return {name}\n")
    namespace = {}
    exec(source, namespace)
    return _tagged(namespace["make"](function, check, fallback, object()), signature)


def _tagged(call, signature):
    try:
        call.ahead_of_time, call.signature = True, signature
    except AttributeError:  # a builtin (the module's function itself)
        call = functools.partial(call)
        call.ahead_of_time, call.signature = True, signature
    return call


# ---------------------------------------------------------------------------------------------
# Kernel sets: build, locate, load

def _numba_version_file() -> bytes:
    spec = importlib.util.find_spec("numba")  # without importing it
    folder = Path(spec.origin).parent if spec and spec.origin else None
    version = folder / "_version.py" if folder else None
    return version.read_bytes() if version and version.is_file() else b"no numba"


@functools.cache
def host_identity() -> str:
    """The CPU the modules are built for: the machine and, on Linux, the model and ISA flags of
    /proc/cpuinfo (the JIT specialises to the host the same way)."""
    parts = [platform.machine(), platform.system()]
    try:
        with open("/proc/cpuinfo") as info:
            for line in info:
                key = line.split(":", 1)[0].strip()
                if key in ("model name", "flags", "Features", "cpu model"):
                    parts.append(line.strip())
                if key in ("flags", "Features"):
                    break
    except OSError:
        parts.append(platform.processor())
    return "\n".join(parts)


class KernelSet:
    """Entry points of one kernel module compiled ahead of time for a few variants.

    ``name``: short name of the set (``track``, ``loop``); ``module``: the importable name of the
    module that defines it (imported by the build process); ``sources``: the files whose
    content the compiled code depends on (the module's, the kernels it calls, this one's);
    ``variants``: the variants built (ints: the factor half-bandwidths); ``signatures``:
    ``{entry name: (args, returns)}`` (the same for every variant); ``exports(variant)``:
    ``{entry name: njit dispatcher}`` of one variant (called in the build process only);
    ``unremembered``: entries whose arguments the guard does not keep (large arrays, or new ones
    at every call: checked at every call).
    """

    def __init__(self, name: str, module: str, sources, variants, signatures: dict, exports,
                 unremembered=()):
        self.name, self.module = name, module
        self.sources = tuple(str(s) for s in sources) + (__file__, kernel_cache.__file__)
        self.variants = tuple(variants)
        self.signatures, self.exports = dict(signatures), exports
        self.unremembered = tuple(unremembered)
        self._busy = False  # set by load: the last build attempt found another process building

    @functools.cached_property
    def digest(self) -> str:
        """sha256 of the sources' contents, numba's and numpy's versions, the ABI and the CPU."""
        digest = hashlib.sha256()
        for path in sorted(set(self.sources)):
            data = Path(path).read_bytes()
            digest.update(len(data).to_bytes(8, "little") + data)
        for part in (_numba_version_file(), np.__version__.encode(), sys.version.encode(),
                     str(sysconfig.get_config_var("EXT_SUFFIX")).encode(), host_identity().encode(),
                     repr(self.variants).encode()):
            digest.update(len(part).to_bytes(8, "little") + part)
        return digest.hexdigest()

    @property
    def module_name(self) -> str:
        return f"railjoint_aot_{self.name}_{self.digest[:16]}"

    @property
    def path(self) -> Path:
        """The built extension: ``cache_root()/aot-<name>-<digest>/<module><EXT_SUFFIX>``."""
        folder = kernel_cache.cache_root() / f"aot-{self.name}-{self.digest[:20]}"
        return folder / f"{self.module_name}{sysconfig.get_config_var('EXT_SUFFIX')}"

    def load(self, build: bool = True):
        """The built module, or None: none built and (``build``) none could be built here now
        (:meth:`build` at first use, in a Python process, not after a failed build)."""
        if os.environ.get(SWITCH, "1") == "0" or os.environ.get(BUILDING):
            return None
        module = sys.modules.get(self.module_name)
        if module is None:
            path = self.path
            if not path.is_file() and build and _can_build_here() \
                    and not path.with_suffix(".failed").exists():
                self._busy = self.build(wait=False) == BUSY
            if path.is_file():
                module = _import_extension(self.module_name, path)
        return module

    def remembered(self, memo: dict, key, compute):
        """``memo``'s value for ``key``, ``compute()`` (the module's entry points, else the JIT's)
        the first time.  The module's stand for the process (it is loaded once, by its
        digest); the JIT's only while the kernel cache stays the same (``$RAILJOINT_CACHE`` may
        change within a process), and not at all when the module was missing because another
        process was building it (the module's at the next call)."""
        value, root = memo.get(key, (None, None))
        if value is not None and (root is None or root == kernel_cache.cache_root()):
            return value
        self._busy = False
        value = compute()
        if not self._busy:
            ahead_of_time = getattr(value, "ahead_of_time", False)
            memo[key] = (value, None if ahead_of_time else kernel_cache.cache_root())
        return value

    def entries(self, variant: int, fallback) -> dict | None:
        """``{name: guarded AOT function}`` of one variant, or None when the module or the variant
        is missing; ``fallback(name)`` gives the JIT entry point for a mismatching call."""
        if variant not in self.variants:
            return None
        module = self.load()
        if module is None:
            return None
        return {name: guarded(name, getattr(module, f"{name}_{variant}"), signature,
                              functools.partial(fallback, name), remember=name not in self.unremembered)
                for name, signature in self.signatures.items()}

    def build(self, wait: bool = True, force: bool = False) -> str | None:
        """Build the module (unless built) in a subprocess, under a lock; returns None when it
        exists afterwards, else the reason (also printed as one line on stderr, and noted next to
        it so that only ``force`` retries).  ``wait=False``: give up at once if another process
        is building it."""
        path = self.path
        if path.is_file():
            return None
        failed = path.with_suffix(".failed")
        if failed.exists() and not force:
            return failed.read_text().strip() or "failed before"
        path.parent.mkdir(parents=True, exist_ok=True)
        with _Lock(path.with_suffix(".lock"), wait) as locked:
            if not locked:
                return BUSY
            if path.is_file():
                return None
            reason = self._build_in_subprocess(path)
            if reason is None:
                failed.unlink(missing_ok=True)
                return None
            failed.write_text(reason + "\n")
        print(f"railjoint: could not compile the {self.name} kernels ahead of time ({reason}); "
              f"numba's JIT runs them", file=sys.stderr)
        return reason

    def _build_in_subprocess(self, path: Path) -> str | None:
        partial = path.with_name(f"{path.stem}.partial{os.getpid()}{path.suffix}")
        env = dict(os.environ, **{BUILDING: "1"})
        env["PYTHONPATH"] = os.pathsep.join([p for p in sys.path if p] + [env.get("PYTHONPATH", "")])
        code = "from railjoint_track import aot; aot._build_main()"
        try:
            done = subprocess.run([_python(), "-c", code, self.module, self.name, self.digest, str(partial)],
                                  env=env, capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.SubprocessError) as error:
            return f"{type(error).__name__}: {error}"
        if done.returncode != 0 or not partial.is_file():
            partial.unlink(missing_ok=True)
            lines = [line for line in (done.stderr + done.stdout).splitlines() if line.strip()]
            return lines[-1].strip() if lines else f"exit code {done.returncode}"
        os.replace(partial, path)
        return None


def _python() -> str:
    return sys.executable


def _can_build_here() -> bool:
    """Whether a first-use build runs here: in a main Python process, not in a host that embeds
    Python (ecos, a C host: ``sys.executable`` is not an interpreter to run the build with) nor in
    a pool or Dask worker (the parent builds before the workers start, ``warm_kernels``; workers
    that find none run the JIT rather than all building at once)."""
    if not os.path.basename(sys.executable or "").lower().startswith("python"):
        return False
    import multiprocessing
    return multiprocessing.parent_process() is None


def _import_extension(name: str, path: Path):
    try:
        spec = importlib.util.spec_from_file_location(name, path)
        module = importlib.util.module_from_spec(spec)
        spec.loader.exec_module(module)
    except Exception as error:  # a damaged file: the JIT, and a rebuild by build-fmus
        print(f"railjoint: cannot load {path} ({error}); numba's JIT runs the kernels", file=sys.stderr)
        return None
    sys.modules[name] = module
    return module


class _Lock:
    """An exclusive lock on a file (POSIX ``flock``; elsewhere none)."""

    def __init__(self, path: Path, wait: bool):
        self.path, self.wait, self.file = path, wait, None

    def __enter__(self) -> bool:
        try:
            import fcntl
        except ImportError:
            return True
        self.file = open(self.path, "a")
        try:
            fcntl.flock(self.file, fcntl.LOCK_EX | (0 if self.wait else fcntl.LOCK_NB))
        except OSError:
            return False
        return True

    def __exit__(self, *exc):
        if self.file is not None:
            self.file.close()


def _build_main() -> None:
    """The build process: ``-c ... MODULE SET DIGEST OUTPUT``; exits non-zero on failure."""
    module_name, set_name, digest, output = sys.argv[1:5]
    os.environ[BUILDING] = "1"
    module = importlib.import_module(module_name)
    kernel_set = next(v for v in vars(module).values() if isinstance(v, KernelSet) and v.name == set_name)
    if kernel_set.digest != digest:
        raise SystemExit(f"the build process imports other sources than its parent ({module.__file__})")
    materialize()
    from numba.core import codegen
    from numba.pycc import CC
    # the host CPU with the JIT's exact features (pycc takes the CPU model's defaults)
    codegen.AOTCPUCodegen._customize_tm_features = lambda self: self._get_host_cpu_features()
    output = Path(output)
    cc = CC(kernel_set.module_name, source_module=module)
    cc.output_dir, cc.output_file, cc.target_cpu = str(output.parent), output.name, "host"
    for variant in kernel_set.variants:
        dispatchers = kernel_set.exports(variant)
        for name, signature in kernel_set.signatures.items():
            count = dispatchers[name].py_func.__code__.co_argcount
            if count != len(signature[0]):
                raise SystemExit(f"{kernel_set.module}: the signature of {name} has {len(signature[0])} "
                                 f"argument types, the function takes {count} arguments")
            cc.export(f"{name}_{variant}", numba_signature(signature))(_wrapper(name, dispatchers[name]))
    cc.compile()


def _wrapper(name: str, dispatcher):
    """``def name(a0, ...): return dispatcher(a0, ...)`` with the dispatcher's arity: what pycc
    compiles (the dispatcher compiles itself, with its own options, and is linked in)."""
    count = dispatcher.py_func.__code__.co_argcount
    params = ", ".join(f"a{i}" for i in range(count))
    namespace = {"target": dispatcher}
    exec(f"def {name}({params}):\n    return target({params})\n", namespace)
    return namespace[name]


def ensure(kernel_sets, force: bool = False) -> dict:
    """Build the sets' modules that are missing, in parallel (waiting for another process
    building one); ``{set name: None or the reason it is not built}``.  ``force`` retries a
    failed build."""
    if os.environ.get(SWITCH, "1") == "0":
        return {s.name: "RAILJOINT_AOT=0" for s in kernel_sets}
    missing = [s for s in kernel_sets if not s.path.is_file()]
    if len(missing) < 2:
        return {s.name: s.build(wait=True, force=force) for s in kernel_sets}
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(len(missing)) as pool:
        reasons = dict(zip([s.name for s in missing],
                           pool.map(lambda s: s.build(wait=True, force=force), missing)))
    return {s.name: reasons.get(s.name) for s in kernel_sets}
