"""Global mass, damping and stiffness matrices ``M, C, K`` [kg, N s/m, N/m] of a track mesh.

Rail elements (:mod:`railjoint_track.beam`), pads (points, or a foundation of modulus
``pad_stiffness / covered length`` [N/m^2] spread over ``pad_width``, integrated by 4-point Gauss,
exact for the cubic shape functions' products), the support (two layers) or the ballast masses
with their subgrade and shear coupling (three layers), and the joint's springs; per-sleeper
values from :func:`railjoint_track.parameters.sleeper_values`.  :func:`load_matrices` maps the
state ``[u, u']`` to every sleeper's pad and support force [N]; :func:`upper_band` gives LAPACK's
band storage.  Half-bandwidth: 4 on two layers, 5 on three, ``2 elements_per_bay + 2`` with the
ballast shear coupling; a pad width widens it.
"""
import math

import numpy as np
from scipy import sparse

from .beam import element_mass, element_stiffness, timoshenko_mass, timoshenko_stiffness
from .mesh import TrackMesh
from .parameters import TrackParameters, sleeper_values

def assemble(p: TrackParameters, mesh: TrackMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense global mass, damping and stiffness matrices ``(M, C, K)``."""
    return tuple(A.toarray() for A in assemble_sparse(p, mesh))


def _springs(pairs):
    """Rows, columns and a function of the stiffnesses for spring-dampers between DOF arrays.

    ``pairs`` is a list of ``(a, b)`` DOF arrays (``b`` None: to the ground); the returned
    ``values(k_1, ...)`` gives the entries ``+k`` at (a, a), (b, b) and ``-k`` at (a, b), (b, a);
    each ``k`` a number or an array of one value per pair.
    """
    rows, cols, blocks = [], [], []
    for a, b in pairs:
        if b is None:
            rows.append(a)
            cols.append(a)
            blocks.append((len(a), (1.0,)))
        else:
            rows += [a, b, a, b]
            cols += [a, b, b, a]
            blocks.append((len(a), (1.0, 1.0, -1.0, -1.0)))

    def values(*stiffnesses):
        return np.concatenate([np.multiply.outer(signs, np.broadcast_to(k, count)).ravel()
                               for (count, signs), k in zip(blocks, stiffnesses)])

    return np.concatenate(rows), np.concatenate(cols), values


#: Gauss-Legendre points and weights on [-1, 1] for the pad foundation (exact to degree 7).
_GAUSS = np.polynomial.legendre.leggauss(4)


def _pad_foundation(p: TrackParameters, mesh: TrackMesh):
    """Rows, columns and values, per unit pad stiffness, of the pads spread over ``pad_width``,
    and the sleeper (0..bays) of each entry.

    Pad energy ``1/2 int k_f (w(x) - z_s)^2 dx`` over the part ``[a, b]`` of ``[x_s - w/2,
    x_s + w/2]`` on the rail, ``k_f = 1/(b - a)`` per unit pad stiffness (so ``k_f (b - a)`` is
    the seat's stiffness), ``w = N u_e`` in each covered element: rail-rail ``k_f int N^T N``,
    rail-sleeper ``-k_f int N``, sleeper-sleeper 1.
    """
    half, le = 0.5 * p.pad_width, mesh.element_length
    points, weights = _GAUSS
    rows, cols, values, seats = [], [], [], []
    for index, (centre, sleeper) in enumerate(zip(mesh.sleeper_positions, mesh.sleeper_dofs)):
        a, b = max(centre - half, 0.0), min(centre + half, p.length)
        modulus = 1.0 / (b - a)
        if mesh.uniform:
            covered = range(max(int(a / le) - 1, 0), min(int(b / le) + 1, mesh.elements))
        else:
            covered = range(max(mesh.element_at(a)[0] - 1, 0),
                            min(mesh.element_at(b)[0] + 2, mesh.elements))
        count = 0
        for e in covered:
            start, length = mesh.positions[e], mesh.element_lengths[e]
            x0, x1 = max(a, start), min(b, (e + 1) * le if mesh.uniform else mesh.positions[e + 1])
            if x1 - x0 <= 1e-12 * length:
                continue
            if mesh.uniform:
                xi = (0.5 * (x0 + x1) + 0.5 * (x1 - x0) * points) / le - e
            else:
                xi = (0.5 * (x0 + x1) + 0.5 * (x1 - x0) * points - start) / length
            shape = mesh.shapes(xi, e)                      # (4, points)
            weight = modulus * 0.5 * (x1 - x0) * weights
            dofs = mesh.element_dofs[e]
            rows += [np.repeat(dofs, 4), dofs, np.full(4, sleeper)]
            cols += [np.tile(dofs, 4), np.full(4, sleeper), dofs]
            coupling = -(shape @ weight)
            values += [((shape * weight) @ shape.T).ravel(), coupling, coupling]
            count += 24
        rows.append([sleeper])
        cols.append([sleeper])
        values.append([1.0])
        seats.append(np.full(count + 1, index))
    return (np.concatenate(rows), np.concatenate(cols), np.concatenate(values),
            np.concatenate(seats))


def _element_values(p: TrackParameters, mesh: TrackMesh):
    """Entries of every element's mass and stiffness matrix, element by element (row-major)."""
    ei = mesh.bending_stiffness

    def matrices(length, phi):
        if phi is None:
            return element_mass(p.rail_mass, length), element_stiffness(ei, length)
        return (timoshenko_mass(p.rail_mass, p.rail_rotary_inertia, phi, length),
                timoshenko_stiffness(ei, p.rail_shear_stiffness, length))

    if mesh.uniform:
        me, ke = matrices(mesh.element_length, mesh.phi)
        return np.tile(me.ravel(), mesh.elements), np.tile(ke.ravel(), mesh.elements)
    phis = [None] * mesh.elements if mesh.phi is None else mesh.element_phis
    pairs = [matrices(float(length), phi) for length, phi in zip(mesh.element_lengths, phis)]
    return (np.concatenate([m.ravel() for m, _ in pairs]),
            np.concatenate([k.ravel() for _, k in pairs]))


def _joint_springs(mesh: TrackMesh):
    """Rows, columns and values of the structural joint's springs between the two rail ends:
    ``joint_shear_stiffness`` on the deflections, ``joint_rotational_stiffness`` on the slopes
    (Euler-Bernoulli) or the cross-section rotations psi (Timoshenko: the joint's moment is
    ``k_r (psi_right - psi_left)``).  Empty without a joint; a rigid component has no spring
    (the ends share that DOF)."""
    if mesh.joint is None:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0)
    _, rotational, shear = mesh.joint
    w, theta, right_w, right_theta = mesh.joint_dofs
    rows, cols, values = [], [], []
    for k, a, b in ((shear, w, right_w), (rotational, theta, right_theta)):
        if not math.isinf(k):
            rows += [a, b, a, b]
            cols += [a, b, b, a]
            values += [k, k, -k, -k]
    return np.array(rows, dtype=int), np.array(cols, dtype=int), np.array(values, dtype=float)


def assemble_sparse(p: TrackParameters, mesh: TrackMesh):
    """``(M, C, K)`` as CSR matrices (no explicit zeros).  The support of a hanging sleeper
    (``gap > 0``) is included as if closed; :meth:`TrackModel` switches it off while open."""
    n = mesh.size
    dofs = mesh.element_dofs
    element_rows = np.repeat(dofs, 4, axis=1).ravel()   # (e, i, j) -> dofs[e, i]
    element_cols = np.tile(dofs, (1, 4)).ravel()        # (e, i, j) -> dofs[e, j]
    rail = mesh.deflection_dofs[mesh.sleeper_nodes]
    sleeper = mesh.sleeper_dofs
    seat = sleeper_values(p)
    joint_rows, joint_cols, joint_values = _joint_springs(mesh)

    def matrix(rows, cols, values):
        A = sparse.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(n, n))
        A.eliminate_zeros()
        return A

    zero = np.zeros(0, dtype=int)
    element_mass_values, element_stiffness_values = _element_values(p, mesh)
    if p.pad_width > 0.0:
        return _assemble_with_pad_width(p, mesh, seat, matrix, element_rows, element_cols,
                                        element_mass_values, element_stiffness_values,
                                        (joint_rows, joint_cols, joint_values))
    if mesh.layers == 2:
        seat_rows = np.concatenate([rail, sleeper, rail, sleeper])
        seat_cols = np.concatenate([rail, sleeper, sleeper, rail])

        def seats(pad, support):  # rail pad between rail and sleeper, support under the sleeper
            return np.concatenate([pad, pad + support, -pad, -pad])

        M = matrix([element_rows, sleeper], [element_cols, sleeper],
                   [element_mass_values, seat["sleeper_mass"]])
        C = matrix([zero, seat_rows], [zero, seat_cols],
                   [np.zeros(0), seats(seat["pad_damping"], seat["support_damping"])])
        K = matrix([element_rows, seat_rows, joint_rows], [element_cols, seat_cols, joint_cols],
                   [element_stiffness_values, seats(seat["pad_stiffness"], seat["support_stiffness"]),
                    joint_values])
        return M, C, K
    # three layers: pad (rail-sleeper), ballast (sleeper-ballast mass), subgrade (ballast mass to
    # ground) at every sleeper, shear between neighbouring ballast masses
    ballast = mesh.ballast_dofs
    seat_rows, seat_cols, seats = _springs([(rail, sleeper), (sleeper, ballast), (ballast, None),
                                            (ballast[:-1], ballast[1:])])
    M = matrix([element_rows, sleeper, ballast], [element_cols, sleeper, ballast],
               [element_mass_values, seat["sleeper_mass"], seat["ballast_mass"]])
    C = matrix([zero, seat_rows], [zero, seat_cols],
               [np.zeros(0), seats(seat["pad_damping"], seat["ballast_damping"],
                                   seat["subgrade_damping"], p.ballast_shear_damping)])
    K = matrix([element_rows, seat_rows, joint_rows], [element_cols, seat_cols, joint_cols],
               [element_stiffness_values, seats(seat["pad_stiffness"], seat["ballast_stiffness"],
                                                seat["subgrade_stiffness"],
                                                p.ballast_shear_stiffness), joint_values])
    return M, C, K


def _assemble_with_pad_width(p, mesh, seat, matrix, element_rows, element_cols,
                             element_mass_values, element_stiffness_values, joint):
    """:func:`assemble_sparse` with the pads spread over ``pad_width`` (:func:`_pad_foundation`)."""
    pad_rows, pad_cols, pad, pad_seats = _pad_foundation(p, mesh)
    sleeper, ballast = mesh.sleeper_dofs, mesh.ballast_dofs
    if mesh.layers == 2:
        seat_rows = seat_cols = sleeper
        masses = [seat["sleeper_mass"]]
        mass_dofs = [sleeper]
        damping, stiffness = seat["support_damping"], seat["support_stiffness"]
    else:
        seat_rows, seat_cols, seats = _springs([(sleeper, ballast), (ballast, None),
                                                (ballast[:-1], ballast[1:])])
        masses = [seat["sleeper_mass"], seat["ballast_mass"]]
        mass_dofs = [sleeper, ballast]
        damping = seats(seat["ballast_damping"], seat["subgrade_damping"], p.ballast_shear_damping)
        stiffness = seats(seat["ballast_stiffness"], seat["subgrade_stiffness"],
                          p.ballast_shear_stiffness)
    joint_rows, joint_cols, joint_values = joint
    M = matrix([element_rows, *mass_dofs], [element_cols, *mass_dofs],
               [element_mass_values, *masses])
    C = matrix([pad_rows, seat_rows], [pad_cols, seat_cols],
               [seat["pad_damping"][pad_seats] * pad, damping])
    K = matrix([element_rows, pad_rows, seat_rows, joint_rows],
               [element_cols, pad_cols, seat_cols, joint_cols],
               [element_stiffness_values, seat["pad_stiffness"][pad_seats] * pad, stiffness,
                joint_values])
    return M, C, K


def load_matrices(p: TrackParameters, mesh: TrackMesh):
    """``(P, S)``: sparse maps of the state to the pad and support forces of every sleeper [N],
    compression positive: ``pad = P @ [u, u']`` (the pad spring plus damper force between rail
    and sleeper, point or spread) and ``support = S @ [u, u'] - k_s gap`` (the layer right under
    the sleeper: the support on two layers, the ballast spring to the ballast mass on three; a
    hanging sleeper's while its gap is closed, else 0, see :meth:`TrackModel.track_loads`).

    Each row is minus the sleeper's row of that spring-damper's own stiffness and damping
    matrices (the force the sleeper receives from above, or gives to the layer below)."""
    n, count = mesh.size, len(mesh.sleeper_dofs)
    seat = sleeper_values(p)
    sleeper = mesh.sleeper_dofs
    index = np.arange(count)
    if p.pad_width > 0.0:
        rows, cols, unit, seats = _pad_foundation(p, mesh)
        on_sleeper = rows == sleeper[seats]  # the sleeper rows of the pads' matrices
        pad_rows, pad_cols = seats[on_sleeper], cols[on_sleeper]
        pad_unit = -unit[on_sleeper]
        stiffness = seat["pad_stiffness"][pad_rows] * pad_unit
        damping = seat["pad_damping"][pad_rows] * pad_unit
    else:
        rail = mesh.deflection_dofs[mesh.sleeper_nodes]
        pad_rows = np.concatenate([index, index])
        pad_cols = np.concatenate([rail, sleeper])
        stiffness = np.concatenate([seat["pad_stiffness"], -seat["pad_stiffness"]])
        damping = np.concatenate([seat["pad_damping"], -seat["pad_damping"]])
    P = sparse.csr_matrix((np.concatenate([stiffness, damping]),
                           (np.concatenate([pad_rows, pad_rows]),
                            np.concatenate([pad_cols, pad_cols + n]))), shape=(count, 2 * n))
    if mesh.layers == 2:
        rows, cols = index, sleeper
        k, c = seat["support_stiffness"], seat["support_damping"]
        values = np.concatenate([k, c])
        rows, cols = np.concatenate([rows, rows]), np.concatenate([cols, cols + n])
    else:
        ballast = mesh.ballast_dofs
        k, c = seat["ballast_stiffness"], seat["ballast_damping"]
        values = np.concatenate([k, -k, c, -c])
        rows = np.tile(index, 4)
        cols = np.concatenate([sleeper, ballast, sleeper + n, ballast + n])
    S = sparse.csr_matrix((values, (rows, cols)), shape=(count, 2 * n))
    return P, S


def upper_band(matrix) -> np.ndarray:
    """LAPACK upper band storage ``ab[u + i - j, j] = A[i, j]`` of a symmetric matrix (dense or
    sparse)."""
    if sparse.issparse(matrix):
        coo = matrix.tocoo()
        rows, cols = coo.row, coo.col
    else:
        rows, cols = np.nonzero(matrix)
    u = int(np.max(cols - rows, initial=0))
    n = matrix.shape[0]
    ab = np.zeros((u + 1, n))
    for d in range(u + 1):
        ab[u - d, d:] = matrix.diagonal(d)
    return ab
