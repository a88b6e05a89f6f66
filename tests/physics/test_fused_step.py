"""The fused track step (:mod:`railjoint_track.kernels` ``track_step``) against the path it
replaces, bit for bit: the wheels' geometry in Python (``TrackModel._locate``: ``element_at``,
the shape functions as floats, ``beam.local_compliance``), the ``fmu_step`` kernel, the local
deflection added in numpy, and ``record_loads`` through scipy's CSR product and numpy's argmax.

The geometry and the load recording are compiled without contraction, so every float must be
the same, not only close (a fused multiply-add there once moved c(xi) by an ulp).
"""
import math

import numpy as np
import pytest

from railjoint_track import kernels
from railjoint_track.beam import hermite_shape, local_compliance, timoshenko_shape
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters

H = 2e-5
#: default, Timoshenko, three layers, a structural joint (a mesh that is not uniform: the
#: element search by bisection), a spread pad
VARIANTS = {
    "default": TrackParameters(),
    "timoshenko": TrackParameters(beam="timoshenko"),
    "ballast": TrackParameters(layers=3),
    "joint": TrackParameters(beam="timoshenko", joint_rotational_stiffness=1e5, joint_shear_stiffness=1e8),
    "pad": TrackParameters(pad_width=0.15),
}


def python_step(model, positions, forces):
    """One step the way ``TrackModel._step`` took it before the fusion (geometry in Python)."""
    fresh = model._ready(H, positions)
    np.dot(forces, model._influence_weights, out=model._weights)
    diagonals, offsets, sources, _ = model._operator
    if fresh:
        model._free_key = (model.state_id, H, model.contact)
    kernels.fmu_step(model.state, H, fresh, diagonals, offsets, sources, *model._factor,
                     model._free, model._history, model._rows, model._weights,
                     model._point_dofs, model._point_weights, model._outputs)
    model.state_id += 10**9  # a fresh id (not one the fused model may hand out)
    out = model._outputs.copy()
    for j, force in enumerate(forces):
        out[0, j] += model._local[j] * force
    return out


def python_loads(model):
    """``record_loads`` through scipy (``track_loads``) and numpy's argmax."""
    pad, support = model.track_loads()
    peaks = model.load_peaks
    i, j = int(pad.argmax()), int(support.argmax())
    if not pad[i] <= peaks[0]:
        peaks[0], peaks[1] = pad[i], i
    if not support[j] <= peaks[2]:
        peaks[2], peaks[3] = support[j], j
    return pad[model._monitor_index], support[model._monitor_index]


@pytest.mark.parametrize("name", VARIANTS)
def test_fused_step_is_bit_identical_to_the_python_geometry(name):
    fused, reference = TrackModel(VARIANTS[name]), TrackModel(VARIANTS[name])
    x = np.array([27.1, 25.3])  # the leading wheel crosses the monitor sleeper and the joint
    for model in (fused, reference):
        model.set_static(tuple(x.tolist()), (60e3, 60e3))
    for k in range(400):  # 0.24 m: each wheel passes a few elements (row refreshes)
        x = x + 30.0 * H
        positions = tuple(x.tolist())
        forces = (60e3 + 5e3 * math.sin(0.05 * k), 60e3 + 4e3 * math.cos(0.07 * k))
        if k % 2:
            report = fused.fmu_step(H, positions, forces).copy()
        else:
            out = fused.step(H, positions, forces)
            pad, support = fused.record_loads()
        expected = python_step(reference, positions, forces)
        expected_loads = python_loads(reference)
        if k % 2:
            m = len(positions)
            np.testing.assert_array_equal(report[:m], expected[0, :m])
            np.testing.assert_array_equal(report[m:2 * m], expected[1, :m])
            np.testing.assert_array_equal(report[2 * m:2 * m + 4], expected[[0, 2, 0, 2], [m, m, m + 1, m + 1]])
            np.testing.assert_array_equal(report[2 * m + 4:2 * m + 6], expected_loads)
            np.testing.assert_array_equal(report[2 * m + 6:], reference.load_peaks)
        else:
            np.testing.assert_array_equal(out, expected)
            assert (pad, support) == expected_loads
        np.testing.assert_array_equal(fused.state, reference.state)
        np.testing.assert_array_equal(fused.load_peaks, reference.load_peaks)
        assert fused.local_compliance == reference._local.tolist()


def test_fused_step_and_the_cached_responses_share_the_geometry():
    # step_response / point_response after a fused step: the rows and shape functions the fused
    # step left are those of its positions; another position set is located anew
    model, twin = TrackModel(TrackParameters()), TrackModel(TrackParameters())
    for m in (model, twin):
        m.set_static((26.1, 24.3), (60e3, 60e3))
    model.step(H, (26.2, 24.4), (6e4, 6e4))
    twin.state[:] = model.state
    for positions in ((26.2, 24.4), (26.35, 24.55)):
        np.testing.assert_array_equal(model.point_response(H, positions), twin.point_response(H, positions))
        np.testing.assert_array_equal(model.step_response(H, positions)[1], twin.step_response(H, positions)[1])


@pytest.mark.parametrize("name", ("default", "timoshenko", "joint"))
def test_wheel_geometry_is_the_mesh_s(name):
    model = TrackModel(VARIANTS[name])
    mesh = model.mesh
    _, flags, nodes, table = model._geometry
    for x in np.random.default_rng(3).uniform(0.0, mesh.length, 2000).tolist() + [0.0, mesh.length, 27.3]:
        e, xi, length, phi = mesh.element_at(x)
        shape = hermite_shape(xi, length) if phi is None else timoshenko_shape(xi, length, phi)
        got = kernels.wheel_geometry(x, flags, nodes, table)
        assert got[0] == e
        np.testing.assert_allclose(got[1:5], shape, rtol=1e-15, atol=1e-17)  # numpy's own order
        assert got[5] == local_compliance(xi, length, mesh.bending_stiffness, phi or 0.0)


def test_record_loads_takes_the_first_maximum_and_nan_as_argmax():
    model = TrackModel(TrackParameters(bays=8))
    loads = model._load_map
    rng = np.random.default_rng(5)
    for case in range(4):
        model.state[:] = rng.standard_normal(model.state.shape) * 1e-4
        if case == 1:
            model.state[:2] = 0.0  # all equal: the first sleeper
        if case >= 2:
            model.state[0, model.mesh.sleeper_dofs[3 + case]] = np.nan
        peaks = np.array([np.nan, -1.0, np.nan, -1.0])
        model.load_peaks[:] = peaks
        expected = python_loads(model)
        monitor = np.empty(2)
        kernels.record_loads(model.state, *loads[:2], loads[2], int(loads[3][0]), int(loads[3][1]), peaks, monitor)
        np.testing.assert_array_equal(peaks, model.load_peaks)
        np.testing.assert_array_equal(monitor, expected)
