"""The structural joint (issue 14 item 1), the track loads (item 5) and the defaults unchanged.

- With both joint stiffnesses inf, no sleeper table, no random irregularity and no wheel filter,
  every result is the one main's code gave before these features (tests/data/
  defaults_reference.json, written by tests/data/make_defaults_reference.py at 786bb4c): static
  deflections and monolithic time series of the four track models and a pad width, and the
  default co-simulation: the static deflections within 1e-12 (bit-identical), the time series
  within the bounds of :data:`SERIES_BOUND` since the compiled kernels (issue 13).
- A hinged or sprung joint: the static rail deflection under a wheel standing at the joint
  against the transfer-matrix solution of the same beam on discrete (series pad + support)
  springs, exact beam theory (Euler-Bernoulli, or Timoshenko with shear), an independent
  formulation.  The issue asks for 0.5 %; the FE is exact in statics for nodal loads and the
  local deflection makes it exact under the load too, so the agreement is round-off (1e-12 to
  1e-13 measured) and the bound here is 1e-9.
"""
import json
import math
from pathlib import Path

import numpy as np
import pytest

from railjoint import scenario
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters, check_track_parameters

REFERENCE = json.loads((Path(__file__).parents[1] / "data" / "defaults_reference.json").read_text())
SHORT = ["vehicle.start_position=26.5", "simulation.duration=0.06"]
MODELS = {name: scenario.track_model_overrides(name) for name in scenario.TRACK_MODELS}


#: The time series' bounds since the compiled kernels (issue 13): the co-simulation moves by
#: round-off (reordered sums, fused multiply-adds), the monolithic solver by the error of the
#: reference's direct-form vehicle step, which it no longer uses (up to 3.4e-9 of the largest
#: force; tests/solvers/test_reference.py); the static deflections stay within 1e-12.
SERIES_BOUND = {"cosim": 1e-10, "monolithic": 1e-8}


def _close(run, reference, what, solver):
    bound = SERIES_BOUND[solver]
    for column, values in reference["columns"].items():
        got, want = run.columns[column][::25], np.array(values)
        scale = max(np.max(np.abs(want)), 1e-300)
        assert np.max(np.abs(got - want)) <= bound * scale, (what, column)


@pytest.mark.parametrize("name", [n for n in REFERENCE if not n.startswith("cosim")])
def test_defaults_give_main_s_results(name):
    reference = REFERENCE[name]
    s = scenario.load(None, reference["overrides"])
    track = TrackModel(scenario.track_parameters(s))
    track.set_static((26.5, 24.7), (1.0e5, 1.0e5))
    want = np.array(reference["static_u"])
    assert track.state[0].shape == want.shape  # the same mesh: no node at the joint
    assert np.max(np.abs(track.state[0] - want)) <= 1e-12 * np.max(np.abs(want))
    _close(monolithic.run(s), reference, name, "monolithic")


def test_default_cosimulation_gives_main_s_results(fmus):
    reference = REFERENCE["cosim_track"]
    _close(cosim.run(scenario.load(None, reference["overrides"]), fmus, progress=False),
           reference, "cosim", "cosim")


# --- the independent static solution ----------------------------------------------------------

def transfer_deflection(p: TrackParameters, x_load: float, force: float) -> float:
    """Static rail deflection under a point force at ``x_load`` by the transfer-matrix method.

    State ``[w, psi, M, Q]`` along the rail (w down), from the energy ``int 1/2 EI psi'^2 +
    1/2 kGA (w' - psi)^2 - F w``: ``Q' = -q``, ``M' = -Q``, ``psi' = M/EI``, ``w' = psi +
    Q/kGA`` (Euler-Bernoulli: kGA = inf).  A sleeper adds ``k w`` to Q (pad and support in
    series, ``k = k_p k_s/(k_p + k_s)``), the force subtracts F; the joint makes ``psi`` jump by
    ``M/k_r`` and ``w`` by ``Q/k_s`` (a free component: an unknown jump, and M = 0 or Q = 0
    there).  Free ends: M = Q = 0.  A load at the joint acts on the right rail end.
    """
    ei = p.rail_youngs_modulus * p.rail_second_moment
    kga = math.inf if p.beam == "euler-bernoulli" else p.rail_shear_stiffness
    spring = p.pad_stiffness * p.support_stiffness / (p.pad_stiffness + p.support_stiffness)
    events = [(i * p.sleeper_spacing, 1, None) for i in range(p.bays + 1)]
    events += [(x_load, 4, None), (x_load, 3, "point"), (p.joint_position, 2, None)]
    events.sort(key=lambda e: (e[0], e[1]))
    rotational, shear = p.joint_rotational_stiffness, p.joint_shear_stiffness
    free = [c for c, k in (("psi", rotational), ("w", shear)) if k == 0.0]
    state = np.zeros((4, 3 + len(free)))  # affine in the unknowns w0, psi0 and the free jumps
    state[0, 0] = state[1, 1] = 1.0
    conditions, x, under = [], 0.0, None
    for position, kind, _ in events:
        length = position - x
        if length > 0.0:
            w, psi, m, q = state
            state = np.array([w + psi * length + (m * length**2 / 2 - q * length**3 / 6) / ei
                              + (0.0 if math.isinf(kga) else q * length / kga),
                              psi + (m * length - q * length**2 / 2) / ei, m - q * length, q])
            x = position
        if kind == 1:
            state[3] += spring * state[0]
        elif kind == 4:
            state[3, -1] -= force
        elif kind == 2:
            for component, row, k, force_row in (("psi", 1, rotational, 2), ("w", 0, shear, 3)):
                if k == 0.0:
                    conditions.append(state[force_row].copy())
                    state[row, 2 + free.index(component)] += 1.0
                elif not math.isinf(k):
                    state[row] += state[force_row] / k
        else:
            under = state[0].copy()
    matrix = np.array(conditions + [state[2], state[3]])
    unknowns = np.linalg.solve(matrix[:, :-1], -matrix[:, -1])
    return float(under[:-1] @ unknowns + under[-1])


JOINTS = [{"joint_rotational_stiffness": 0.0}, {"joint_rotational_stiffness": 1e6},
          {"joint_rotational_stiffness": 1e6, "joint_shear_stiffness": 1e8}]


@pytest.mark.parametrize("beam", ["euler-bernoulli", "timoshenko"])
@pytest.mark.parametrize("joint", JOINTS)
@pytest.mark.parametrize("offset", [0.5, 0.37])  # joint at mid-bay (a node) or off the nodes
def test_static_deflection_at_a_hinged_joint_matches_the_transfer_matrix_solution(beam, joint,
                                                                                   offset):
    # 20 bays keep the transfer matrices well conditioned (growth ~e^(beta L) ~ 1e7)
    p = TrackParameters(bays=20, beam=beam, joint_position=(10 + offset) * 0.6, **joint)
    model = TrackModel(p)
    force = 1.0e5
    for x in (p.joint_position, p.joint_position + 0.2):
        model.set_static((x,), (force,))
        fe = model.rail_displacement(x, force)
        assert fe == pytest.approx(transfer_deflection(p, x, force), rel=1e-9)
    # the joint softens the rail: under a wheel at the joint it deflects more than a continuous one
    continuous = TrackModel(TrackParameters(bays=20, beam=beam))
    continuous.set_static((p.joint_position,), (force,))
    model.set_static((p.joint_position,), (force,))
    assert (model.rail_displacement(p.joint_position, force)
            > 1.2 * continuous.rail_displacement(p.joint_position, force))


def test_the_wheel_crosses_from_one_rail_end_to_the_other():
    # a shear-free joint (k_s = 0, k_r = 0): the two rails are apart; a wheel just before the
    # joint loads the left end, at it the right end, and the other end barely moves
    p = TrackParameters(bays=20, joint_position=6.3, joint_rotational_stiffness=0.0,
                        joint_shear_stiffness=1e3)
    model = TrackModel(p)
    w, _, right_w, _ = model.mesh.joint_dofs
    model.set_static((6.3 - 1e-9,), (1e5,))
    assert model.state[0, w] > 100 * abs(model.state[0, right_w])
    model.set_static((6.3,), (1e5,))
    assert model.state[0, right_w] > 100 * abs(model.state[0, w])


def test_only_a_finite_stiffness_puts_a_node_at_the_joint():
    base = TrackModel(TrackParameters()).mesh
    assert base.joint_node is None and base.size == 361 * 2 + 91 and base.uniform
    for layers in (2, 3):
        for position in (27.3, 27.0 + 0.37 * 0.6):
            p = TrackParameters(layers=layers, joint_position=position,
                                joint_rotational_stiffness=1e6)
            mesh = TrackModel(p).mesh
            assert mesh.positions[mesh.joint_node] == position
            np.testing.assert_allclose(mesh.sleeper_positions, np.arange(91) * 0.6, atol=1e-12)
            assert mesh.element_lengths.sum() == pytest.approx(54.0, rel=1e-14)
            assert mesh.elements == 360  # the bay keeps its elements_per_bay, resized
            # one more DOF: the right rail end's rotation (the deflection is shared, rigid)
            assert mesh.size == TrackModel(TrackParameters(layers=layers)).mesh.size + 1


def test_a_joint_at_a_sleeper_is_refused():
    p = TrackParameters(joint_position=27.0, joint_rotational_stiffness=1e6)
    with pytest.raises(ValueError, match="joint_position"):
        check_track_parameters(p)
    with pytest.raises(scenario.ScenarioError, match="joint.position"):
        scenario.load(None, ["joint.position=27.0", "joint.rotational_stiffness=1e6"])


# --- co-simulation against the monolithic solver with a joint ---------------------------------

@pytest.mark.parametrize("stiffness", ["1e6", "0"])
@pytest.mark.parametrize("name", MODELS)
def test_cosim_of_each_track_fmu_with_a_hinged_joint_matches_the_monolithic_solver(fmus, name,
                                                                                    stiffness):
    s = scenario.load(None, SHORT + MODELS[name] + [f"joint.rotational_stiffness={stiffness}"])
    co, mono = cosim.run(s, fmus, progress=False), monolithic.run(s, progress=False)
    p0 = co.static_wheel_load
    assert co.columns["zr1"][0] == pytest.approx(mono.columns["zr1"][0], rel=1e-10)
    # the bound of tests/test_track_models.py: the coupling tolerance 1e-5 P0 a step, accumulated
    assert np.max(np.abs(co.columns["F1"] - mono.columns["F1"])) / p0 < 3e-5
    for column in ("pad_force_mon", "support_force_mon"):
        assert np.max(np.abs(co.columns[column] - mono.columns[column])) / p0 < 3e-5
    for key in ("max_pad_force", "max_support_force"):
        assert co.track_peaks[key] == pytest.approx(mono.track_peaks[key], rel=3e-5)
        assert co.track_peaks[key + "_sleeper"] == mono.track_peaks[key + "_sleeper"]
    np.testing.assert_array_equal(co.columns["irr1"], mono.columns["irr1"])


# --- track loads -------------------------------------------------------------------------------

@pytest.mark.parametrize("layers", [2, 3])
@pytest.mark.parametrize("pad_width", [0.0, 0.15])
def test_static_pad_and_support_forces_carry_the_wheel_loads(layers, pad_width):
    p = TrackParameters(layers=layers, pad_width=pad_width, joint_rotational_stiffness=1e6)
    model = TrackModel(p)
    model.set_static((27.35, 25.55), (1.1e5, 0.9e5))
    pad, support = model.track_loads()
    assert pad.sum() == pytest.approx(2.0e5, rel=1e-9)
    if layers == 2:  # two layers: pad and support in series carry the same force
        np.testing.assert_allclose(support, pad, atol=1e-9 * 2e5)
    else:  # the ballast springs carry the pad forces plus what the shear coupling moves
        assert support.sum() == pytest.approx(2.0e5, rel=1e-9)
    peaks = model.load_peaks
    assert peaks[0] == pad.max() and int(peaks[1]) == int(np.argmax(pad))
    assert model.monitor_loads()[0] == pytest.approx(pad[45], rel=1e-12)  # 27.0 m: sleeper 45


def test_running_maxima_are_the_maxima_over_the_run_and_all_sleepers():
    s = scenario.load(None, SHORT)
    track = TrackModel(scenario.track_parameters(s))
    track.set_static((26.5, 24.7), (1.1e5, 1.1e5))
    largest = [track.track_loads()[0].max(), track.track_loads()[1].max()]
    result = monolithic.run(s)
    # replay the run's forces through a second model: the maxima of every step's loads
    replay = TrackModel(scenario.track_parameters(s))
    c = result.columns
    replay.set_static((c["x1"][0], c["x2"][0]), (c["F1"][0], c["F2"][0]))
    best = [-np.inf, -np.inf]
    for n in range(1, len(c["time"])):
        replay.step(2e-5, (c["x1"][n], c["x2"][n]), (c["F1"][n], c["F2"][n]))
        pad, support = replay.track_loads()
        best = [max(best[0], pad.max()), max(best[1], support.max())]
    assert result.track_peaks["max_pad_force"] == pytest.approx(best[0], rel=1e-12)
    assert result.track_peaks["max_support_force"] == pytest.approx(best[1], rel=1e-12)
    assert result.track_peaks["max_pad_force"] > 2.0 * largest[0] / 1.1  # the joint's impact
    assert result.track_peaks["max_pad_force"] >= np.max(c["pad_force_mon"])
