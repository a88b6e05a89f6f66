"""The monolithic solver: static start, its pieces (vehicle affine step, 2x2 Hertz Newton), and
agreement with the iterative co-simulation of the same scheme on a run across the joint."""
import numpy as np
import pytest

from railjoint.results.run import COLUMNS
from railjoint import scenario
from railjoint.results import summary as results
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint.results.peaks import wheel_peaks
from railjoint_vehicle import VehicleModel, VehicleParameters

#: Shortened default scenario that still crosses the joint: the leading wheel starts 0.8 m before
#: the joint centre (27.3 m), reaches it at 28.8 ms, and its P2 window ends at 48.8 ms.
SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]


@pytest.fixture(scope="module")
def short():
    return scenario.load(None, SHORT)


@pytest.fixture(scope="module")
def mono(short):
    return monolithic.run(short)


@pytest.fixture(scope="module")
def cosims(short, fmus):
    """``{coupling: RunResult}`` of the co-simulation of the short scenario, both couplings."""
    out = {}
    for coupling in ("iterative", "explicit"):
        s = scenario.load(None, SHORT + [f'simulation.coupling="{coupling}"'])
        out[coupling] = cosim.run(s, fmus, progress=False)
    return out


def leading_wheel_differences(result, reference, s):
    """Relative P1 and P2 differences of the leading wheel, and the force RMS difference / P0."""
    joint = s["joint"]["position"]
    a, b = (wheel_peaks(r.columns["time"], r.columns["F1"], r.columns["x1"], joint)
            for r in (result, reference))
    rms = np.sqrt(np.mean((result.columns["F1"] - reference.columns["F1"]) ** 2))
    return (abs(a["P1"] / b["P1"] - 1.0), abs(a["P2"] / b["P2"] - 1.0),
            rms / reference.static_wheel_load)


# --------------------------------------------------------------------------------------------
# The monolithic run
# --------------------------------------------------------------------------------------------

def test_static_start_carries_the_static_wheel_load(mono):
    p0 = mono.static_wheel_load
    c = mono.columns
    assert p0 == pytest.approx(((20000.0 + 1300.0) / 2 + 600.0) * 9.81)
    for j in (1, 2):
        assert c[f"F{j}"][0] == pytest.approx(p0, rel=1e-3)


def test_standing_vehicle_stays_in_static_equilibrium():
    # at zero speed nothing excites the system: the forces stay P0 and the wheels do not move
    r = monolithic.run(scenario.load(None, ["vehicle.speed=0", "simulation.duration=0.01"]))
    for j in (1, 2):
        assert np.abs(r.columns[f"F{j}"] / r.static_wheel_load - 1.0).max() < 1e-9
        assert np.ptp(r.columns[f"zw{j}"]) < 1e-12


def test_time_series_columns_and_iterations(mono, short):
    steps = int(round(short["simulation"]["duration"] / short["simulation"]["step"]))
    assert tuple(mono.columns) == COLUMNS
    assert all(len(v) == steps + 1 for v in mono.columns.values())
    np.testing.assert_allclose(mono.columns["time"], np.arange(steps + 1) * 2e-5, atol=1e-15)
    np.testing.assert_allclose(mono.columns["x1"] - mono.columns["x2"], 1.8, atol=1e-12)
    assert mono.iterations.shape == (steps,) and mono.iterations.min() >= 1
    assert mono.iterations.max() <= 5
    assert np.all(mono.columns["F1"] >= 0.0) and np.all(mono.columns["F2"] >= 0.0)


def test_loss_of_contact_after_the_joint(mono):
    # the default 2 mm / 0.5 m dip at 100 km/h unloads the leading wheel completely after P1
    assert mono.columns["F1"].min() == 0.0
    assert mono.columns["F1"].max() > 2.0 * mono.static_wheel_load


def test_results_summarize_and_write(mono, short, tmp_path):
    summary = results.summarize(mono, short)
    assert summary["wheels"][0]["P1"] is not None and summary["wheels"][1]["P1"] is None
    assert summary["iterations"]["mean"] >= 1.0
    out = results.write(tmp_path / "mono", mono, summary)
    assert {p.name for p in out.iterdir()} == {"timeseries.csv", "summary.json", "contact_force.png"}


# --------------------------------------------------------------------------------------------
# Against the co-simulation
# --------------------------------------------------------------------------------------------

def test_agrees_with_iterative_cosimulation(mono, cosims, short):
    dp1, dp2, rms = leading_wheel_differences(mono, cosims["iterative"], short)
    assert dp1 < 5e-3 and dp2 < 5e-3
    assert rms < 1e-2
    # the same scheme: the co-simulation only differs by its coupling tolerance (1e-6 P0)
    assert rms < 1e-5
    for name in ("zw1", "zr1", "z_rail_mon"):
        np.testing.assert_allclose(mono.columns[name], cosims["iterative"].columns[name],
                                   rtol=0, atol=1e-9)


def test_explicit_coupling_differs_more(mono, cosims, short):
    iterative = leading_wheel_differences(mono, cosims["iterative"], short)
    explicit = leading_wheel_differences(mono, cosims["explicit"], short)
    assert explicit[0] > iterative[0]  # P1
    assert explicit[2] > iterative[2]  # force RMS


# --------------------------------------------------------------------------------------------
# Pieces
# --------------------------------------------------------------------------------------------

@pytest.mark.parametrize("h", [2e-5, 1e-3])
def test_affine_newmark_is_the_vehicle_step(h):
    rng = np.random.default_rng(3)
    reference, affine = VehicleModel(VehicleParameters()), VehicleModel(VehicleParameters())
    reference.set_static((1.0e-3, 1.2e-3), (1.0e5, 1.1e5))
    affine.state[:] = reference.state
    step = affine.newmark(h)  # the vehicle FMU's own step, which the monolithic solver runs
    state = affine.state.reshape(-1)
    for _ in range(50):
        forces = rng.uniform(0.5e5, 2.0e5, 2)
        reference.step(h, forces)
        state[:] = step.A @ state + step.b + step.W @ forces
    # round-off only (the acceleration is a difference of terms ~4/h^2 larger): per row of
    # [q, q', q''], relative to the row's largest entry
    scale = np.abs(reference.state).max(axis=1, keepdims=True)
    assert np.all(np.abs(affine.state - reference.state) / scale < 1e-8)
    # W is minus the wheels' columns of K_eff^-1: the wheel compliance is symmetric positive
    compliance = -step.W[3:5]
    assert np.allclose(compliance, compliance.T, rtol=1e-12) and np.all(np.linalg.eigvalsh(compliance) > 0)


G, P0 = 5.2e-8, 1.1e5


def hertz(d):
    return np.where(d > 0.0, np.maximum(d, 0.0) / G, 0.0) ** 1.5


def test_newton_solves_the_contact_equations_from_anywhere():
    rng = np.random.default_rng(7)
    for _ in range(500):
        b = rng.normal(size=(2, 2))
        a = (b @ b.T + 0.1 * np.eye(2)) * 10.0 ** rng.uniform(-14, -6)
        c = rng.normal(size=2) * 3e-4 + rng.uniform(-1.0, 2.0) * 1e-4
        start = rng.uniform(0.0, 5.0 * P0, 2) * (rng.random(2) > 0.2)
        f1, f2, k = monolithic.hertz_newton(*c, *a.ravel(), *start, 1.0 / G, 1e-9 * P0)
        force = np.array([f1, f2])
        assert np.all(force >= 0.0)
        assert np.abs(force - hertz(c - a @ force)).max() < 1e-8 * max(P0, force.max())


def test_newton_loss_of_contact_and_static_load():
    compliance = 1e-12
    # both wheels lifted clear: F = 0 whatever the start
    f1, f2, _ = monolithic.hertz_newton(-1e-4, -2e-6, compliance, 0.0, 0.0, compliance,
                                        P0, 2 * P0, 1.0 / G, 1e-9 * P0)
    assert (f1, f2) == (0.0, 0.0)
    # compressions that carry P0 exactly through the compliance: F = P0
    c = G * P0 ** (2.0 / 3.0) + compliance * P0
    f1, f2, k = monolithic.hertz_newton(c, c, compliance, 0.0, 0.0, compliance, 0.0, 0.0,
                                        1.0 / G, 1e-9 * P0)
    assert f1 == pytest.approx(P0, rel=1e-12) and f2 == pytest.approx(P0, rel=1e-12)
    # from the static load as predictor: one update
    assert monolithic.hertz_newton(c, c, compliance, 0.0, 0.0, compliance, P0, P0,
                                   1.0 / G, 1e-9 * P0)[2] == 1
