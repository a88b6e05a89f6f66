"""Each built-in track model runs through the master: its FMU's iterative co-simulation agrees
with the monolithic solver on the same physics, from the same static start, across the joint."""
import numpy as np
import pytest

from railjoint import scenario
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint.results.peaks import wheel_peaks

#: The leading wheel starts 0.8 m before the joint centre; its P2 window and margin end at 53.8 ms.
SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]
MODELS = {name: scenario.track_model_overrides(name) for name in scenario.TRACK_MODELS}


@pytest.mark.parametrize("name", MODELS)
def test_cosim_of_each_track_fmu_matches_the_monolithic_solver(fmus, name):
    s = scenario.load(None, SHORT + MODELS[name])
    assert scenario.track_fmu(s) == name
    co, mono = cosim.run(s, fmus, progress=False), monolithic.run(s, progress=False)
    p0 = co.static_wheel_load
    # the same static start: both solve K u = f with the same matrices (round-off)
    assert co.columns["zr1"][0] == pytest.approx(mono.columns["zr1"][0], rel=1e-10)
    # the converged coupling solves the monolithic step equations to its tolerance, 1e-5 P0 a
    # step (the verification report measures 7.1e-6 P0 at most on the default run): 3e-5 admits
    # a few steps' accumulation, and an unconverged or wrongly coupled run is off by percents
    difference = np.max(np.abs(co.columns["F1"] - mono.columns["F1"])) / p0
    assert difference < 3e-5, difference
    joint = s["joint"]["position"]
    peaks = wheel_peaks(co.columns["time"], co.columns["F1"], co.columns["x1"], joint)
    assert peaks["P1"] > 1.5 * p0  # the dip strikes every track model hard


def test_timoshenko_rail_lowers_p1_and_the_ballast_layer_changes_p2(fmus):
    # physics sanity across models (numbers from the default scenario, monolithic): shear
    # flexibility softens the rail under the wheel, so P1, the first impact crest, falls
    # (244.7 -> 202.4 kN, `railjoint run --set track.model="timoshenko"`); the ballast mass layer
    # changes the track's P2 mode (Gaussian P2 234.3 -> 223.1 kN, `--set track.layers=3`)
    peaks = {}
    for name, choice in MODELS.items():
        run = monolithic.run(scenario.load(None, SHORT + choice), progress=False)
        joint = 27.3
        peaks[name] = wheel_peaks(run.columns["time"], run.columns["F1"], run.columns["x1"], joint)
    assert peaks["track_timoshenko"]["P1"] < 0.95 * peaks["track"]["P1"]
    assert abs(peaks["track_ballast"]["P2"] / peaks["track"]["P2"] - 1.0) > 0.02
