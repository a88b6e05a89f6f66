"""The kernels compiled ahead of time (railjoint_track.aot): the same results as numba's JIT,
bit for bit, from the same source; the signatures are what the callers pass; a process with the
modules built runs the default scenarios without importing numba; the fallbacks.

The comparisons with the JIT are exact (``==``): both paths compile the same numba IR with the
same options (``fastmath={"contract"}``) for the same CPU features, so any difference would be a
difference in the compiled code, not round-off to allow for.
"""
import json
import os
import subprocess
import sys
import textwrap
import warnings
from pathlib import Path

import numpy as np
import pytest

from railjoint import scenario
from railjoint.solvers import cosim, fast_path, monolithic, monolithic_loop
from railjoint.tools import build
from railjoint_contact.geometry import RailProfile
from railjoint_track import aot, kernels
from railjoint_track.track import SleeperOverride, TrackModel, TrackParameters

ROOT = Path(__file__).resolve().parents[2]
H = 2e-5


@pytest.fixture(scope="module")
def built():
    """The modules, built into the kernel cache (skips where they cannot be: no C compiler)."""
    reasons = build.ensure_kernels()
    if any(reasons.values()):
        pytest.skip(f"the kernels cannot be compiled ahead of time here: {reasons}")
    return reasons


def fresh_python(code: str, env=None, timeout=600) -> dict:
    """Run ``code`` in a fresh interpreter; its last stdout line as JSON."""
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=timeout, env=dict(os.environ, **(env or {})))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


# ---------------------------------------------------------------------------------------------
# Signatures: declared once, checked against what the callers pass

class Spy:
    """Records the arguments of every call of the JIT entry points it wraps."""

    def __init__(self, target, calls, name):
        self.target, self.calls, self.name = target, calls, name

    def __call__(self, *args):
        self.calls.setdefault(self.name, []).append(args)
        return self.target(*args)


def declared(signature):
    """The declared argument types as numba types (numba's own parser of the signature)."""
    from numba.core import sigutils
    return sigutils.normalize_signature(aot.numba_signature(signature))[0]


def typed(args):
    import numba
    return tuple(numba.typeof(a) for a in args)


TRACKS = [dict(), dict(beam="timoshenko"), dict(layers=3), dict(layers=3, beam="timoshenko"),
          dict(sleepers=(SleeperOverride(index=19, gap=2e-4), SleeperOverride(index=16, gap=1e-4)))]


def test_track_entry_points_get_the_declared_types(monkeypatch):
    """TrackModel's calls (steps, responses, the hanging-sleeper solve) pass exactly the types
    of kernels.SIGNATURES: numba's typeof of every argument equals the declared type."""
    calls = {}
    jit = kernels.jit_compiled

    def spied(kd):
        entries = jit(kd)
        return kernels.Kernels(kd, **{n: Spy(getattr(entries, n), calls, n) for n in kernels.SIGNATURES})
    monkeypatch.setattr(kernels, "compiled", spied)
    for options in TRACKS:
        model = TrackModel(TrackParameters(**options))
        model.set_static((11.7, 9.9), (1.1e5, 1.1e5))
        for n in range(3):
            x = 11.7 + 0.3 * n
            model.point_response(H, (x, x - 1.8))
            model.step(H, (x, x - 1.8), (1.1e5, 1.1e5))
            model.fmu_step(H, (x, x - 1.8), (1.1e5, 1.1e5))
    assert {"track_step", "fmu_step", "point_response", "inverse_rows", "solve", "free_response"} <= set(calls)
    for name, argument_lists in calls.items():
        for args in argument_lists:
            assert typed(args) == declared(kernels.SIGNATURES[name]), name


def test_monolithic_loop_gets_the_declared_types(monkeypatch):
    calls = {}
    monkeypatch.setattr(monolithic_loop, "compiled",
                        lambda kd: Spy(monolithic_loop.jit_compiled(kd), calls, "loop"))
    for layers in (2, 3):
        s = scenario.load(None, ["simulation.duration=0.001", f"track.layers={layers}"])
        monolithic.run(s)
    assert len(calls["loop"]) == 2
    for args in calls["loop"]:
        assert typed(args) == declared(monolithic_loop.LOOP_SIGNATURE)
    newton_args = (1e-4, 1e-4, 1e-9, 0.0, 0.0, 1e-9, 1e5, 1e5, 1e7, 1e-4, 50, 40)
    assert typed(newton_args) == declared(monolithic_loop.NEWTON_SIGNATURE)


@pytest.mark.needs_fmus
def test_fast_path_gets_the_declared_types(fmus, monkeypatch):
    calls = {}
    monkeypatch.setattr(fast_path, "compiled", lambda: Spy(fast_path.first_iterates, calls, "first_iterates"))
    cosim.run(scenario.load(None, ["simulation.duration=0.002"]), fmus)
    assert calls["first_iterates"]
    for args in calls["first_iterates"]:
        assert typed(args) == declared(fast_path.SIGNATURE)


ARRAYS = {
    "C float": np.zeros((3, 4)), "F float": np.zeros((3, 4), order="F"),
    "strided": np.zeros((3, 8))[:, ::2], "row slice": np.zeros((6, 4))[2:4],
    "float32": np.zeros((3, 4), np.float32), "int64": np.zeros((3, 4), np.int64),
    "1d": np.zeros(4), "1d int": np.zeros(4, np.int64), "1d int32": np.zeros(4, np.int32),
    "read-only": np.zeros((3, 4)), "big-endian": np.zeros((3, 4), ">f8"),
}
ARRAYS["read-only"].flags.writeable = False
SPECS = ["f8[:, ::1]", "f8[:, :]", "f8[::1]", "i8[::1]", "i4[::1]", "i8[:, ::1]"]


@pytest.mark.parametrize("spec", SPECS)
def test_the_guard_accepts_exactly_what_numba_types_as_the_signature(spec):
    """aot.matches (the guard, without numba) against numba's typeof, for arrays of every kind:
    C, F, strided, other element types, read-only, other byte order; and in tuples."""
    import numba
    from numba.core import sigutils
    expected = sigutils.normalize_signature(f"none({spec})")[0][0]
    kind = aot.parse(spec)
    for label, value in ARRAYS.items():
        try:
            typed_as = numba.typeof(value)
        except Exception:  # a byte order numba does not type (NumbaValueError)
            typed_as = None
        # an any-layout array takes every layout (numba casts C and F to A)
        numba_says = typed_as is not None and (typed_as == expected or (
            expected.layout == "A" and isinstance(typed_as, numba.types.Array)
            and typed_as.copy(layout="A") == expected))
        assert aot.matches(kind, value) == numba_says, (spec, label)
    pair = aot.parse((spec, "f8[::1]"))
    assert aot.matches(pair, (ARRAYS["C float"], ARRAYS["1d"])) == aot.matches(kind, ARRAYS["C float"])
    assert not aot.matches(pair, (ARRAYS["C float"], ARRAYS["1d int"]))
    assert not aot.matches(pair, [ARRAYS["C float"], ARRAYS["1d"]])   # a list is not a tuple
    assert not aot.matches(pair, (ARRAYS["1d"],))                     # nor a shorter tuple


# ---------------------------------------------------------------------------------------------
# The same results as the JIT, bit for bit

@pytest.mark.parametrize("options", [dict(), dict(layers=3)], ids=["two-layer", "three-layer"])
def test_track_entry_points_equal_the_jit_bit_for_bit(built, options):
    model = TrackModel(TrackParameters(**options))
    ahead, jit = kernels.compiled(model.bandwidth), kernels.jit_compiled(model.bandwidth)
    assert ahead.ahead_of_time and not jit.ahead_of_time and ahead.bandwidth == model.bandwidth
    n = model.mesh.size
    rng = np.random.default_rng(7)
    mass, damping, stiffness = model.matrices()
    factor = kernels.factorize(stiffness + 2.0 / H * damping + 4.0 / H**2 * mass)
    diagonals, offsets, sources, k = kernels.history_operator(mass, damping)
    state = rng.standard_normal((3, n)) * [[1e-4], [1e-2], [1e1]]
    dofs = np.concatenate([model.mesh.locate(x)[0] for x in (11.7, 9.9)]).astype(np.int64)
    shapes = np.concatenate([model.mesh.locate(x)[1] for x in (11.7, 9.9)])
    influence = np.zeros((2, 8))
    influence[0, :4], influence[1, 4:] = shapes[:4], shapes[4:]
    point_weights = np.zeros((8, 2))
    point_weights[:4, 0], point_weights[4:, 1] = shapes[:4], shapes[4:]
    results, x0 = [], rng.standard_normal(n)
    for entries in (ahead, jit):
        x = x0.copy()
        entries.solve(*factor, x)
        rows = np.empty((8, n))
        entries.inverse_rows(*factor, dofs, rows)
        free, history = np.empty(n), np.zeros((2, n + 2 * k))
        entries.free_response(state, H, diagonals, offsets, sources, *factor, free, history)
        points = np.empty((6, 2))
        entries.point_response(state, free, rows, influence, dofs, point_weights, points)
        stepped, outputs = state.copy(), np.empty((3, 2))
        weights = np.array([1.2e5, 0.9e5]) @ influence
        entries.fmu_step(stepped, H, True, diagonals, offsets, sources, *factor, free.copy(), history,
                         rows, weights, dofs, point_weights, outputs)
        committed = state.copy()
        entries.commit(committed, H, free, rows, weights, np.empty(n))
        results.append((x, rows, free, points, stepped, outputs, committed))
    for a, b in zip(*results):
        assert (a == b).all()


@pytest.mark.parametrize("options", TRACKS, ids=["two-layer", "timoshenko", "three-layer",
                                                  "three-layer-timoshenko", "hanging-sleepers"])
def test_track_fmu_steps_equal_the_jit_bit_for_bit(built, options, monkeypatch):
    """TrackModel.fmu_step over a wheel passage (element changes, loads, the FMU's outputs) on
    the module's entry points and on the JIT's: every state and every output equal."""
    runs = []
    for source in (kernels.compiled, kernels.jit_compiled):
        monkeypatch.setattr(kernels, "compiled", source)
        model = TrackModel(TrackParameters(**options))
        assert model._kernels.ahead_of_time == (source is not kernels.jit_compiled)
        model.set_static((11.7, 9.9), (1.1e5, 1.1e5))
        reports = []
        for n in range(1500):
            x = 11.7 + 27.78 * H * n
            force = 1.1e5 * (1.0 + 0.3 * np.sin(n / 50.0))
            reports.append(model.fmu_step(H, (x, x - 1.8), (force, 0.9 * force)).copy())
        runs.append((model.state.copy(), np.array(reports)))
        monkeypatch.undo()
    (state_ahead, reports_ahead), (state_jit, reports_jit) = runs
    assert (state_ahead == state_jit).all()
    assert (reports_ahead == reports_jit).all()


def test_monolithic_loop_equals_the_jit_bit_for_bit(built, monkeypatch):
    """The whole default monolithic run (all 35,000 steps) through the module and the JIT."""
    s = scenario.load(None, [])
    assert monolithic_loop.compiled(4).ahead_of_time
    ahead = monolithic.run(s)
    monkeypatch.setattr(monolithic_loop, "compiled", monolithic_loop.jit_compiled)
    jit = monolithic.run(s)
    for name, values in ahead.columns.items():
        assert (values == jit.columns[name]).all(), name
    assert (ahead.iterations == jit.iterations).all()


@pytest.mark.needs_fmus
def test_cosimulation_equals_the_jit_bit_for_bit(built, fmus, monkeypatch):
    """The default co-simulation through the modules (the compiled first iterates here, the
    track's step in the track FMU) and through the JIT (here)."""
    s = scenario.load(None, [])
    assert fast_path.compiled().ahead_of_time
    ahead = cosim.run(s, fmus)
    monkeypatch.setattr(fast_path, "compiled", lambda: fast_path.first_iterates)
    jit = cosim.run(s, fmus)
    for name, values in ahead.columns.items():
        assert (values == jit.columns[name]).all(), name
    assert (ahead.iterations == jit.iterations).all()


def test_contact_newton_is_the_compiled_newton(built):
    from railjoint.solvers.monolithic_loop import contact_newton, newton
    args = (1.2e-4, 0.9e-4, 2e-9, 1e-10, 1e-10, 2e-9, 1e5, 1e5, 2.9e7, 1e-4, 50, 40)
    assert getattr(contact_newton(), "ahead_of_time", False)
    assert contact_newton()(*args) == newton(*args)


# ---------------------------------------------------------------------------------------------
# Fallbacks

def test_a_band_without_a_module_and_a_mismatching_call_run_on_the_jit(built):
    """kd = 7 (a pad width) is not built: the JIT, silently.  A call whose arrays the signature
    does not describe (Fortran order, float32 where float64) warns once and runs on the JIT."""
    assert not kernels.compiled(7).ahead_of_time
    ab = np.zeros((5, 40))
    ab[4] = 9.0
    ab[3, 1:] = 1.0
    factor = kernels.factorize(ab)
    assert kernels.compiled(4).ahead_of_time
    b = np.arange(40.0)
    expected = b.copy()
    kernels.jit_compiled(4).solve(*factor, expected)
    strided = np.zeros((40, 2))[:, 0]
    strided[:] = b
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        fresh = kernels.Kernels(4, True, **kernels.AOT.entries(4, lambda n: getattr(kernels.jit_compiled(4), n)))
        fresh.solve(*factor, strided)
        single = b.astype(np.float32)
        fresh.solve(*factor, single)  # the JIT compiles a float32 version: no second warning
    assert (strided == expected).all()
    assert len(caught) == 1 and "solve: argument 4 is a float64 array (1d, A)" in str(caught[0].message)
    contiguous = b.copy()
    fresh.solve(*factor, contiguous)
    assert (contiguous == expected).all()


def test_a_first_use_while_another_process_builds_runs_the_jit_and_the_module_next(built, tmp_path,
                                                                                    monkeypatch):
    """At first use, another process building the module (its lock held) makes this call run the
    JIT without waiting; that miss is not remembered: the next call has the module's entry points.
    (A miss remembered for the process kept the JIT in CI's pytest process.)"""
    import fcntl
    monkeypatch.setenv("RAILJOINT_CACHE", str(tmp_path))  # no module here, none failed
    monkeypatch.setattr(kernels, "_COMPILED", {})
    loaded = sys.modules.pop(kernels.AOT.module_name)
    try:
        kernels.AOT.path.parent.mkdir(parents=True)
        with open(kernels.AOT.path.with_suffix(".lock"), "a") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)  # "another process" building it
            assert not kernels.compiled(4).ahead_of_time
    finally:
        sys.modules[kernels.AOT.module_name] = loaded  # as if that build had finished
    assert kernels.compiled(4).ahead_of_time and kernels.compiled(4) is kernels.compiled(4)
    assert not kernels.AOT.path.is_file()  # the lock was respected: nothing built here


TINY = '''
from railjoint_track import aot
from railjoint_track.aot import njit

KERNEL_SOURCES = ()


@njit(cache=True, fastmath={"contract"})
def axpy(a, x, y):
    for i in range(x.shape[0]):
        y[i] += a * x[i]


AOT = aot.KernelSet("tiny", __name__, [__file__], (1,), {"axpy": (("f8", "f8[::1]", "f8[::1]"), None)},
                    lambda variant: {"axpy": axpy})
'''

USE_TINY = """
    import json, sys, time
    sys.path.insert(0, sys.argv[1])
    import numpy as np
    import tiny_kernels
    started = time.perf_counter()
    entries = tiny_kernels.AOT.entries(1, lambda name: tiny_kernels.axpy)
    y = np.ones(3)
    (entries["axpy"] if entries else tiny_kernels.axpy)(2.0, np.arange(3.0), y)
    print(json.dumps({"ahead_of_time": entries is not None, "numba": "numba" in sys.modules,
                      "y": y.tolist(), "seconds": time.perf_counter() - started}))
"""


def use_tiny(folder, cache, **env):
    code = USE_TINY.replace("sys.argv[1]", repr(str(folder)))
    done = subprocess.run([sys.executable, "-c", textwrap.dedent(code)], capture_output=True, text=True,
                          timeout=600, env=dict(os.environ, RAILJOINT_CACHE=str(cache), **env))
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1]), done.stderr


def test_first_use_builds_once_and_later_processes_load_it_without_numba(tmp_path):
    """A kernel set in a fresh cache: the first process builds its module at first use (and
    does not import numba for the call itself: the module runs it); the second loads the
    first's module and never imports numba."""
    (tmp_path / "tiny_kernels.py").write_text(TINY)
    first, err = use_tiny(tmp_path, tmp_path / "cache")
    second, err2 = use_tiny(tmp_path, tmp_path / "cache")
    assert first["ahead_of_time"] and second["ahead_of_time"]
    assert first["y"] == second["y"] == [1.0, 3.0, 5.0]
    assert not second["numba"] and second["seconds"] < 0.5
    assert err2 == ""
    assert len(list((tmp_path / "cache" / "numba").glob("aot-tiny-*/*.so"))) == 1


def test_a_failed_build_says_so_once_and_the_jit_runs(tmp_path):
    """No working C compiler (``CC=false``): the first process says so in one line and runs the
    JIT; the next neither retries nor says it again."""
    (tmp_path / "tiny_kernels.py").write_text(TINY)
    first, err = use_tiny(tmp_path, tmp_path / "cache", CC="false")
    second, err2 = use_tiny(tmp_path, tmp_path / "cache", CC="false")
    assert not first["ahead_of_time"] and first["y"] == [1.0, 3.0, 5.0] and first["numba"]
    assert len(err.strip().splitlines()) == 1 and "could not compile the tiny kernels ahead of time" in err
    assert not second["ahead_of_time"] and second["y"] == [1.0, 3.0, 5.0] and err2 == ""
    assert list((tmp_path / "cache" / "numba").glob("aot-tiny-*/*.failed"))
    off, _ = use_tiny(tmp_path, tmp_path / "other", RAILJOINT_AOT="0")
    assert not off["ahead_of_time"] and not list((tmp_path / "other" / "numba").glob("aot-*"))


# ---------------------------------------------------------------------------------------------
# No numba in a process whose modules are built

def test_importing_railjoint_does_not_import_numba():
    assert not fresh_python("""
        import json, sys
        import railjoint, railjoint.scenario, railjoint.solvers.monolithic, railjoint_track.track
        print(json.dumps("numba" in sys.modules))
    """)


def test_default_runs_do_not_import_numba(built, fmus):
    """Fresh processes, warm caches: the monolithic and the co-simulated default runs take the
    compiled path (the modules' kernels, not the JIT) and never import numba."""
    result = fresh_python(f"""
        import json, sys
        from pathlib import Path
        from railjoint import scenario
        from railjoint.solvers import cosim, monolithic, monolithic_loop
        from railjoint_track import kernels
        s = scenario.load(None, [])
        mono = monolithic.run(s)
        fmus = {{k: Path(v) for k, v in {json.dumps({k: str(v) for k, v in fmus.items()})}.items()}}
        co = cosim.run(s, fmus)
        from railjoint.solvers import fast_path
        print(json.dumps({{"numba": "numba" in sys.modules,
                          "fast_path": fast_path.compiled().ahead_of_time,
                          "loop": monolithic_loop.compiled(4).ahead_of_time,
                          "track": kernels.compiled(4).ahead_of_time,
                          "forces": [float(mono.columns["F1"].max()), float(co.columns["F1"].max())]}}))
    """)
    assert result["loop"] and result["track"] and result["fast_path"] and not result["numba"]
    assert abs(result["forces"][0] - result["forces"][1]) < 1e-6 * result["forces"][0]


@pytest.mark.external
def test_track_fmu_in_libcosim_runs_without_numba(built, fmus):
    """A foreign host: the track FMU alone in libcosim (its resources unpacked into a fresh
    folder) finds the module by content and never imports numba."""
    pytest.importorskip("libcosimpy")
    result = fresh_python(f"""
        import json, sys, time
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        from libcosimpy.CosimSlave import CosimLocalSlave
        log_output_level(CosimLogLevel.ERROR)
        execution = CosimExecution.from_step_size(step_size=20000)
        index = execution.add_local_slave(CosimLocalSlave(fmu_path={str(fmus["track"])!r}, instance_name="track"))
        refs = {{v.name.decode(): v.reference for v in execution.slave_variables(index)}}
        for name in ("initial_F1", "initial_F2", "F1", "F2"):
            execution.real_initial_value(index, refs[name], 1.1e5)
        started = time.perf_counter()
        assert execution.step(1)
        first = time.perf_counter() - started
        assert execution.step(100)
        print(json.dumps({{"numba": "numba" in sys.modules, "first": first,
                          "aot": sorted(m for m in sys.modules if m.startswith("railjoint_aot_track"))}}))
    """)
    assert not result["numba"] and len(result["aot"]) == 1


# ---------------------------------------------------------------------------------------------
# The irregularity on arrays

PROFILES = [dict(), dict(shape="cosine"), dict(shape="measured", points=([-0.2, 0.0, 0.3], [0.0, 1e-3, 0.0])),
            dict(wheel_filter=True), dict(wheel_filter=True, step_height=5e-4),
            dict(spectrum="fra"), dict(spectrum="fra", wheel_filter=True),
            dict(shape="cosine", spectrum="fra")]


@pytest.mark.parametrize("options", PROFILES, ids=lambda o: ",".join(f"{k}={v}" for k, v in o.items()
                                                                     if k != "points") or "default")
def test_profile_on_arrays_is_at_bit_for_bit(options):
    try:
        profile = RailProfile(**options)
    except ValueError as error:
        pytest.skip(str(error))
    x = np.concatenate([np.linspace(-1.0, 60.0, 20001), [27.05, 27.3, 27.55, 0.0, 54.0]])
    pairs = np.stack([x, x - 1.8], axis=1)
    expected = np.array([[profile.at(float(a)), profile.at(float(b))] for a, b in pairs])
    values = profile.evaluate(pairs)
    assert values.shape == pairs.shape and (values == expected).all()
