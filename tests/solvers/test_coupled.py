"""Coupled co-simulation runs of the three FMUs through the iterative master."""
import gc

import numpy as np
import pytest

from railjoint.errors import CouplingError
from railjoint import scenario
from railjoint.solvers.cosim import master as cosim
from railjoint.results.peaks import wheel_peaks
from railjoint.solvers.cosim.slave import SlaveError

# The leading wheel starts 0.8 m before the joint and crosses it at t = 28.8 ms.
SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]


def _run(fmus, *overrides):
    s = scenario.load(None, list(SHORT) + list(overrides))
    return s, cosim.run(s, fmus, progress=False)


@pytest.fixture(scope="module")
def joint_run(fmus):
    return _run(fmus)


def test_initial_forces_equal_static_wheel_load(fmus):
    s = scenario.load(None, ["simulation.duration=0.001"])
    result = cosim.run(s, fmus, progress=False)
    p0 = ((20000 + 1300) / 2 + 600) * 9.81        # hand value for the default vehicle
    assert result.static_wheel_load == pytest.approx(p0, rel=1e-12)
    for j in (1, 2):   # the 0.1 % bound; the static solution gives round-off only
        assert result.columns[f"F{j}"][0] == pytest.approx(p0, rel=1e-3)


def test_without_joint_force_stays_near_static(fmus):
    s, result = _run(fmus, "joint.depth=0")
    p0 = result.static_wheel_load
    for j in (1, 2):
        ripple = np.max(np.abs(result.columns[f"F{j}"] - p0)) / p0
        # sleeper-passing ripple and the small transient of starting from the static bowl:
        # measured 0.9 %; "a few percent" per the issue, so 3 %
        assert ripple < 0.03, (j, ripple)


def test_default_joint_gives_p1_after_centre_above_twice_static(joint_run):
    s, result = joint_run
    c = result.columns
    peaks = wheel_peaks(c["time"], c["F1"], c["x1"], s["joint"]["position"])
    assert 0.2e-3 <= peaks["t_P1"] <= 0.5e-3
    assert peaks["P1"] > 2.0 * result.static_wheel_load
    assert peaks["P2"] > 1.5 * result.static_wheel_load


def test_iterative_coupling_converges_every_step(joint_run):
    s, result = joint_run
    assert result.iterations.min() >= 1
    assert result.iterations.max() < s["simulation"]["max_iterations"]
    # a converged step leaves input and contact forces within tolerance; the run raises otherwise


def test_aitken_and_iqn_ils_agree(fmus, joint_run):
    _, iqn = joint_run
    _, aitken = _run(fmus, 'simulation.acceleration="aitken"')
    p0 = iqn.static_wheel_load
    # both converge to 1e-6 P0 per step; the accumulated difference stays orders below P1
    assert np.max(np.abs(iqn.columns["F1"] - aitken.columns["F1"])) < 1e-3 * p0


def test_explicit_coupling_runs_with_one_evaluation_per_step(fmus, joint_run):
    _, iterative = joint_run
    _, explicit = _run(fmus, 'simulation.coupling="explicit"')
    assert np.all(explicit.iterations == 1)
    difference = np.max(np.abs(explicit.columns["F1"] - iterative.columns["F1"]))
    assert difference > 1e-3 * iterative.static_wheel_load   # the lag is visible at the impact


def test_slave_exception_stops_the_run_with_its_message(fmus):
    s = scenario.load(None, SHORT)
    data = scenario.to_dict(s)
    data["track"]["pad_stiffness"] = -1.0   # bypass scenario validation: the track FMU refuses it
    s = scenario.Scenario(data, s.profile, s.track, (), s.phases)
    with pytest.raises(SlaveError) as error:
        cosim.run(s, fmus, progress=False)
    assert error.value.label == "track" and error.value.fatal
    assert "track FMU failed" in str(error.value)
    assert "pad_stiffness must be > 0" in str(error.value)
    # the process stays healthy: the fatal instance is not freed a second time (see Slave.close)
    gc.collect()
    _, result = _run(fmus, "simulation.duration=0.002")
    assert result.columns["F1"][0] == pytest.approx(result.static_wheel_load, rel=1e-9)


def test_non_convergence_names_time_and_residual(fmus):
    with pytest.raises(CouplingError, match=r"t = .* s: contact force residual .* N after 1 iterations"):
        _run(fmus, "simulation.max_iterations=1")
