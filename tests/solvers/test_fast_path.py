"""The iterative scheme's compiled first-iterate fast path against its Python path: the whole
time series, the iteration counts and the track's peaks bit-identical; FMI errors raised as the
Python path raises them; FMUs not built by pythonfmu kept on the Python path."""
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from numba import njit

import railjoint_vehicle.vehicle
from railjoint import helpers, scenario
from railjoint.solvers import cosim, fast_path
from railjoint.solvers.slave import SlaveError

MODELS = {name: scenario.track_model_overrides(name) for name in scenario.TRACK_MODELS}
# The leading wheel starts 0.8 m before the joint and crosses it at t = 28.8 ms.
OVER_THE_JOINT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]
# A 5 mm dip at 50 m/s: the wheel leaves the rail (a fifth of the steps with F1 = 0) and most
# steps need two to four iterates.
DEEP_JOINT = OVER_THE_JOINT + ["joint.depth=0.005", "vehicle.speed=50"]


@pytest.fixture
def fast_steps(monkeypatch):
    """The steps the compiled loop completed per call (it stays in use); ``str(error)`` for a
    call that raised."""
    done = []
    run = fast_path.FirstIterates.run

    def counting_run(self, start, *args):
        try:
            n, pending = run(self, start, *args)
        except SlaveError as error:
            done.append(str(error))
            raise
        done.append(n - start)
        return n, pending

    monkeypatch.setattr(fast_path.FirstIterates, "run", counting_run)
    return done


def python_path(monkeypatch):
    """Switch the fast path off: every step through ``Iterative.step`` as before it existed."""
    monkeypatch.setattr(fast_path.FirstIterates, "bind", classmethod(lambda cls, system: None))


def both_paths(fmus, monkeypatch, overrides):
    s = scenario.load(None, overrides)
    fast = cosim.run(s, fmus, progress=False)
    with monkeypatch.context() as patch:
        python_path(patch)
        python = cosim.run(s, fmus, progress=False)
    return fast, python


def assert_identical(fast, python):
    assert list(fast.columns) == list(python.columns)
    for name, values in fast.columns.items():
        assert values.tobytes() == python.columns[name].tobytes(), name
    assert fast.iterations.tobytes() == python.iterations.tobytes()
    assert fast.track_peaks == python.track_peaks


def test_default_scenario_is_bit_identical(fmus, monkeypatch, fast_steps):
    fast, python = both_paths(fmus, monkeypatch, [])
    assert_identical(fast, python)
    steps = len(fast.iterations)
    assert sum(fast_steps) == np.count_nonzero(fast.iterations == 1) > 0.9 * steps  # 93 % compiled


@pytest.mark.parametrize("name", MODELS)
@pytest.mark.parametrize("overrides", (OVER_THE_JOINT, DEEP_JOINT), ids=("joint", "deep-joint"))
def test_every_track_model_is_bit_identical_over_the_joint(fmus, monkeypatch, fast_steps, name, overrides):
    fast, python = both_paths(fmus, monkeypatch, overrides + MODELS[name])
    assert_identical(fast, python)
    assert sum(fast_steps) == np.count_nonzero(fast.iterations == 1) > 0
    if overrides is DEEP_JOINT:  # the case it is for: many handovers, loss of contact
        assert np.count_nonzero(fast.iterations > 1) > 0.5 * len(fast.iterations)
        assert np.count_nonzero(fast.columns["F1"] == 0.0) > 100


def test_a_coarse_approach_is_bit_identical(fmus, monkeypatch, fast_steps):
    """simulation.approach_step: both phases (coarse, then fine with its time shift)."""
    fast, python = both_paths(fmus, monkeypatch, ["vehicle.start_position=25.0",
                                                  "simulation.duration=0.1", "simulation.approach_step=1e-4"])
    assert_identical(fast, python)
    assert len(np.unique(np.round(np.diff(fast.columns["time"]), 12))) == 2 and sum(fast_steps) > 0


def test_user_track_fmu_without_load_outputs_is_bit_identical(lumped, fmus, monkeypatch, fast_steps):
    fast, python = both_paths(fmus, monkeypatch, OVER_THE_JOINT + [f"track.fmu={lumped}", "simulation.step=5e-5"])
    assert_identical(fast, python)
    assert np.isnan(fast.columns["pad_force_mon"]).all() and sum(fast_steps) > 0


def failing_vehicle_step(monkeypatch, at_call: int):
    """The vehicle FMU's physics (the module this process imported) raises at its ``at_call``-th
    step: its ``fmi2DoStep`` fails inside the compiled loop."""
    calls = []
    step = railjoint_vehicle.vehicle.VehicleModel.step

    def step_that_fails(self, *args, **kwargs):
        calls.append(1)
        if len(calls) == at_call:
            raise FloatingPointError("vehicle blew up at this step")
        return step(self, *args, **kwargs)

    monkeypatch.setattr(railjoint_vehicle.vehicle.VehicleModel, "step", step_that_fails)
    return calls


def test_an_fmi_error_in_the_compiled_loop_is_raised_as_by_the_python_path(fmus, monkeypatch, fast_steps):
    s = scenario.load(None, OVER_THE_JOINT)
    errors = []
    for path in ("fast", "python"):
        with monkeypatch.context() as patch:
            if path == "python":
                python_path(patch)
            calls = failing_vehicle_step(patch, 40)
            with pytest.raises(SlaveError) as error:
                cosim.run(s, fmus, progress=False)
            assert len(calls) == 40
            errors.append((str(error.value), error.value.label, error.value.fatal))
    assert fast_steps[-1] == errors[0][0]  # raised from the compiled loop
    assert errors[0] == errors[1]
    assert errors[0][1] == "vehicle" and "fmi2DoStep returned status" in errors[0][0]
    assert "vehicle blew up at this step" in errors[0][0]
    # the failed instance was left unfreed as before: the process runs on
    assert_identical(*both_paths(fmus, monkeypatch, OVER_THE_JOINT + ["simulation.duration=0.002"]))


def test_fmus_not_built_by_pythonfmu_keep_the_python_path(fmus):
    s = scenario.load(None, OVER_THE_JOINT)
    with cosim.coupled(cosim.fmu_files(s, fmus)) as system:
        assert fast_path.FirstIterates.bind(system) is not None
        system.track._python_library = None  # as for an FMU without generationTool="PythonFMU ..."
        assert system.track.fmi_function_addresses(fast_path.FUNCTIONS) is None
        assert fast_path.FirstIterates.bind(system) is None


def test_warm_compiles_the_signature_a_run_calls(fmus, monkeypatch):
    monkeypatch.setattr(fast_path, "compiled", lambda: fast_path.first_iterates)  # the JIT's (not AOT)
    fast_path.warm()  # what a sweep does before its workers start
    signatures = list(fast_path.first_iterates.signatures)
    cosim.run(scenario.load(None, ["simulation.duration=0.002"]), fmus, progress=False)
    assert fast_path.first_iterates.signatures == signatures and len(signatures) == 1


def test_a_sweep_warms_it_before_its_workers_start():
    code = """if True:
        from railjoint.batch import sweep
        from railjoint.solvers import fast_path
        assert not fast_path.first_iterates.signatures
        sweep.warm_kernels([sweep.complete({})])
        assert fast_path.first_iterates.signatures
    """
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=600,
                          env=dict(os.environ, RAILJOINT_AOT="0"))  # the JIT's (AOT: tests/physics/test_aot.py)
    assert done.returncode == 0, done.stderr


@pytest.mark.parametrize("scheme", ("explicit", "jacobi"))
def test_other_schemes_do_not_use_it(fmus, fast_steps, scheme):
    s = scenario.load(None, OVER_THE_JOINT + [f'simulation.coupling="{scheme}"'])
    assert cosim.run(s, fmus, progress=False).iterations.max() == 1 and fast_steps == []


def test_compiled_predictor_rounds_as_python_max():
    compiled = njit(helpers.predict_force)
    rng = np.random.default_rng(13)
    values = [*rng.normal(1e5, 3e4, (200, 3)), (0.0, 0.0, 0.0), (0.0, 0.0, -0.0), (-0.0, -0.0, -0.0),
              (math.nan, 1.0, 2.0), (1.0, 2.0, math.inf), (5.0, 1.0, 0.0)]
    for oldest, previous, last in values:
        for accepted in (0, 1, 2, 7):
            guess = (3.0 * last - 3.0 * previous + oldest if accepted >= 2
                     else 2.0 * last - previous if accepted == 1 else last)
            expected = max(guess, 0.0)  # what it was before, in Python
            for got in (helpers.predict_force(oldest, previous, last, accepted),
                        compiled(oldest, previous, last, accepted)):
                assert np.float64(got).tobytes() == np.float64(expected).tobytes()
