"""Steps that differ by round-off (a host passing ``t(n+1) - t(n)``) are one step size.

The track (``STEP_TOLERANCE`` in :mod:`railjoint_track.model`) and the vehicle
(:mod:`railjoint_vehicle.newmark`) take a step within 1e-9 relative of the last one as that one,
with its factor: the run is the same, bit for bit, as with the exact step.  A step that really
differs (1e-6 relative, far above round-off) is factored anew and moves the result.
"""
import numpy as np
import pytest

from railjoint_track.model import TrackModel
from railjoint_track.parameters import SleeperOverride, TrackParameters
from railjoint_vehicle.vehicle import VehicleModel, VehicleParameters

H = 2e-5
STEPS = 300
START = 26.5  # [m] the leading wheel, 0.5 m before the default joint


def host_steps(h: float, steps: int) -> list[float]:
    """The steps a host gives from a time grid ``t_n = t_0 + n h``: ``t(n+1) - t(n)``."""
    times = 0.37 + h * np.arange(steps + 1)
    return [float(b - a) for a, b in zip(times[:-1], times[1:])]


def track_run(params: TrackParameters, steps) -> np.ndarray:
    model = TrackModel(params)
    positions = (START, START - 1.8)
    model.set_static(positions, (1e5, 1e5))
    out = []
    for n, h in enumerate(steps):
        x = START + 27.8 * H * (n + 1)
        out.append(model.fmu_step(h, (x, x - 1.8), (1.1e5 + 30 * n, 1.1e5)).copy())
    return np.array(out)


def test_host_steps_jitter():
    """The premise: a time grid's differences are not all one float."""
    assert len(set(host_steps(H, STEPS))) > 1


@pytest.mark.parametrize("params", [TrackParameters(), TrackParameters(
    sleepers=(SleeperOverride(index=45, gap=2e-4),))], ids=["plain", "hanging-sleeper"])
def test_the_track_takes_round_off_steps_as_one(params):
    exact = track_run(params, [H] * STEPS)
    jittered = track_run(params, [H] + host_steps(H, STEPS - 1))
    assert np.array_equal(jittered, exact)
    other = track_run(params, [H] + [H * (1 + 1e-6)] * (STEPS - 1))
    assert not np.array_equal(other, exact)


def test_the_vehicle_takes_round_off_steps_as_one():
    def run(steps):
        model = VehicleModel(VehicleParameters())
        model.set_static((0.0, 0.0), (1.1e5, 1.1e5))
        for n, h in enumerate(steps):
            model.step(h, (1.1e5 + 50 * n, 1.1e5))
        return model.state.copy()

    exact = run([H] * STEPS)
    assert np.array_equal(run([H] + host_steps(H, STEPS - 1)), exact)
    assert not np.array_equal(run([H] + [H * (1 + 1e-6)] * (STEPS - 1)), exact)


@pytest.mark.parametrize("params", [TrackParameters(), TrackParameters(
    sleepers=(SleeperOverride(index=45, gap=2e-4),))], ids=["plain", "hanging-sleeper"])
def test_a_host_alternating_two_steps_reuses_both_factors(params, monkeypatch):
    """Two step sizes in turn factor K_eff twice (per contact set), not at every switch, and
    give, bit for bit, what factoring afresh at every step gives."""
    from railjoint_track import model as model_module
    calls = []
    factorize = model_module.kernels.factorize
    monkeypatch.setattr(model_module.kernels, "factorize", lambda *a: calls.append(1) or factorize(*a))
    steps = [H, 1.5 * H] * 40

    def run(afresh):
        model = TrackModel(params)
        model.set_static((START, START - 1.8), (1e5, 1e5))
        x, out = START, []
        for n, h in enumerate(steps):
            if afresh:
                model._kept.clear()
            x += 27.8 * h
            out.append(model.fmu_step(h, (x, x - 1.8), (1.1e5 + 30 * n, 1.1e5)).copy())
        return np.array(out)

    kept = run(False)
    factored = len(calls)
    assert np.array_equal(kept, run(True))
    assert factored <= 2 * (1 if params.sleepers == () else 4) < len(steps)
