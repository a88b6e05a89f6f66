"""Stability of a lagged contact force through the rail's local deflection.

The rail under wheel j is ``zr_j = N(x_j) u + c(xi_j) F_j`` (:mod:`railjoint_track.model`), a
direct feedthrough of the force.  A scheme that feeds the contact force back with a lag (the
master's ``"explicit"`` and ``"jacobi"`` couplings, and the fixed-step SSP hosts libcosim and
ecos) closes the loop ``F_{n+1} = H(zw - N u - c F_n - irr)``: a force error ``e_n`` comes back
as ``e_{n+1} = -c k_H e_n`` with the Hertz contact stiffness at the force,

    k_H(F) = dF/d delta = 3/2 F^(1/3) / G          [N/m],  F = (delta/G)^(3/2),

so the loop gain is ``g = c(xi) k_H(F)`` and the lagged force alternates with growing amplitude
when ``g >= 1``.  ``c`` is largest at mid-element (``c`` grows with ``s = xi (1 - xi)``, see
:func:`railjoint_track.beam.local_compliance`).  Default track, G = 5.2e-8 m/N^(2/3), F = 113-245
kN: Timoshenko rail 1.10-1.42 at 1 element per bay, 0.46-0.59 at 2, 0.22-0.28 at 4; Euler-
Bernoulli rail 0.24-0.31 at 1, <= 0.005 at 4 (:func:`max_feedback_gain`, tests/test_local_
deflection.py).  The FE rail's own step compliance ``N K_eff^-1 N^T`` (4e-12 to 9e-12 m/N at
h = 2e-5 s, against c = 1.57e-10 m/N mid-element on the default Timoshenko mesh) lags in the
same loop and adds to ``c``; it matters only where ``c`` is itself small.
"""
from .beam import local_compliance
from .mesh import TrackMesh
from .parameters import TrackParameters


def hertz_stiffness(force: float, hertz_constant: float) -> float:
    """Contact stiffness ``k_H = dF/d delta = 3/2 F^(1/3) / G`` [N/m] of the Hertz law at a force
    F >= 0 [N] (G [m/N^(2/3)])."""
    return 1.5 * force ** (1.0 / 3.0) / hertz_constant


def max_feedback_gain(track_params: TrackParameters, hertz_constant: float, force: float) -> float:
    """``max over xi of c(xi) k_H(F)`` [-]: the gain of a lagged contact force's loop through the
    local deflection at the force F [N] (module docstring); a lagged scheme is unstable at >= 1.

    ``c`` at mid-element (its maximum) of the track's mesh, ``k_H`` of :func:`hertz_stiffness`.
    """
    mesh = TrackMesh(track_params)
    largest = local_compliance(0.5, mesh.element_length, mesh.bending_stiffness, mesh.phi or 0.0)
    return largest * hertz_stiffness(force, hertz_constant)
