"""Statics and energy: the rail deflection under a point load against the Winkler beam, the
three-layer statics against a hand solution, the contact compression of the coupled static state
against ``G P0^(2/3)``, and the energy drift of the undamped track under a constant load.

Plain functions returning numbers; the bounds are in :data:`railjoint.verify.checks.CHECKS`.
"""
import dataclasses

import numpy as np

from railjoint_track.assembly import assemble
from railjoint_track.model import TrackModel
from railjoint_track.parameters import TrackParameters

from .. import scenario as scenarios
from ..solvers import monolithic


def three_layer_pair_error(track_params: TrackParameters, load: float = 1e5) -> float:
    """Largest relative error of the three-layer static deflections of a two-sleeper track (one
    free-free rail element, load above sleeper 0) against the hand solution.

    The lone free-free element carries nothing to sleeper 1, so all of P goes through pad 0 and
    ballast spring 0 into ballast mass 0, which the shear spring k_w ties to ballast mass 1:
    ``z_b0 = P (k_f + k_w) / (k_f (k_f + 2 k_w))``, ``z_b1 = P k_w / (k_f (k_f + 2 k_w))``,
    ``z_s0 = z_b0 + P/k_b``, ``z_r0 = z_s0 + P/k_p``, and rail and sleeper 1 sit at ``z_b1``.
    """
    p = dataclasses.replace(track_params, layers=3, bays=1, elements_per_bay=1, monitor_position=0.0)
    model = TrackModel(p)
    model.set_static([0.0], [load])
    kp, kb, kf, kw = p.pad_stiffness, p.ballast_stiffness, p.subgrade_stiffness, p.ballast_shear_stiffness
    zb0 = load * (kf + kw) / (kf * (kf + 2.0 * kw))
    zb1 = load * kw / (kf * (kf + 2.0 * kw))
    mesh, u = model.mesh, model.state[0]
    got = np.concatenate([u[mesh.deflection_dofs[mesh.sleeper_nodes]], u[mesh.sleeper_dofs],
                          u[mesh.ballast_dofs]])
    expected = np.array([zb0 + load / kb + load / kp, zb1, zb0 + load / kb, zb1, zb0, zb1])
    return float(np.max(np.abs(got - expected)) / expected[0])


def winkler_deflection(track_params: TrackParameters, load: float) -> float:
    """``w0 = P beta / (2k)``, ``beta = (k/(4EI))^(1/4)``, k the series pad+support stiffness per m."""
    p = track_params
    k = 1.0 / (1.0 / p.pad_stiffness + 1.0 / p.support_stiffness) / p.sleeper_spacing
    beta = (k / (4.0 * p.rail_youngs_modulus * p.rail_second_moment)) ** 0.25
    return load * beta / (2.0 * k)


def winkler_error(track_params: TrackParameters, position: float, load: float = 1e5) -> float:
    """Relative difference of the FE static deflection under ``load`` at ``position`` to Winkler."""
    model = TrackModel(track_params)
    model.set_static([position], [load])
    return model.rail_displacement(position) / winkler_deflection(track_params, load) - 1.0


def static_compression_error(overrides=()) -> float:
    """Leading-wheel compression ``zw - zr - irr`` at t = 0 of a coupled run against ``G P0^(2/3)``."""
    s = scenarios.load(None, list(overrides) + ["simulation.duration=2e-5"])
    c = monolithic.run(s).columns
    p0 = c["F1"][0]
    expected = s["contact"]["hertz_constant"] * p0 ** (2.0 / 3.0)
    return (c["zw1"][0] - c["zr1"][0]) / expected - 1.0


def undamped_energy_drift(steps: int = 10_000, step: float = 1e-4) -> float:
    """Max ``|E_n - E_0|`` of the undamped track under a constant point load, over max strain energy.

    ``E = 1/2 v^T M v + 1/2 u^T K u - f^T u``; average-acceleration Newmark conserves it exactly
    for linear undamped systems, so only round-off remains.  Starts from rest (``E_0 = 0``) with
    the consistent acceleration ``M a0 = f``; 10 bays, 2 elements per bay.
    """
    p = TrackParameters(bays=10, elements_per_bay=2, pad_damping=0.0, support_damping=0.0,
                        monitor_position=3.0)
    model = TrackModel(p)
    M, _, K = assemble(p, model.mesh)
    f = model.load_vector([3.1], [1e5])
    model.state[2] = np.linalg.solve(M, f)
    drift = strain = 0.0
    for _ in range(steps):
        model.step(step, [3.1], [1e5])
        u, v = model.state[0], model.state[1]
        potential = 0.5 * u @ K @ u
        drift = max(drift, abs(0.5 * v @ M @ v + potential - f @ u))
        strain = max(strain, potential)
    return drift / strain
