"""Compiled (numba) kernels of the track's Newmark step: band products, banded Cholesky solves,
the force-free response, the commit with cached response rows, and the fused FMU step.

:mod:`railjoint_track.model` assembles the matrices; these kernels do the arithmetic over the
DOFs and, in the fused step (:func:`track_step`), the wheels' geometry (element, shape
functions, local compliance) and the load recording.  With ``K_eff = K + 2/h C + 4/h^2 M =
P^T V^T D^2 V P`` (V unit upper triangular, banded, P the order of :func:`factorize`), the
average-acceleration Newmark step is

    u_free = K_eff^-1 [M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)]        (free response)
    u1 = u_free + sum_r w_r R_r,   R_r = K_eff^-1 e_{d_r}                   (commit)
    v1 = 2/h (u1 - u0) - v0,       a1 = 4/h^2 (u1 - u0) - 4/h v0 - a0

with the rows ``R_r`` of ``K_eff^-1`` at the DOFs ``d_r`` of the elements under the wheels
cached while they stay the same, and ``w_r`` the forces times their shape functions.  M and C
are kept as their nonzero diagonals (:func:`history_operator`), the factor as ``(forward,
backward, pivots)``, factored from both ends (:func:`factorize`): a solve's two sweeps are
latency-bound (each row waits for the one before), and from both ends each runs as two
independent chains carrying their four nearest unknowns in registers.  Every kernel takes the
half-bandwidth from its arrays; :func:`solve` runs the sweeps compiled for the constant
half-bandwidths of :data:`CONSTANT_BANDS`, any other one generically (issue 18 measured the
monolithic default run 2.2x slower on the one-sided factor's plainest sweeps).

numba compiles the kernels at their first call and keeps them in its cache (``cache=True``);
this module is imported from a content-keyed copy (:mod:`railjoint_track.jit_cache`), so that
the installed package and every track FMU's copy share that cache.
"""
import numba
import numpy as np
from scipy.linalg import lapack

njit = numba.njit
#: Fused multiply-adds allowed (one rounding instead of two: round-off level differences to the
#: unfused sums), no reassociation: every sum keeps its order.
FASTMATH = {"contract"}


# ---------------------------------------------------------------------------------------------
# Setup, once per step size (numpy)

def band_diagonals(upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The nonzero diagonals of a symmetric matrix given in LAPACK upper band storage
    ``upper[k + i - j, j] = A[i, j]`` (k + 1, n): ``(diagonals, offsets)`` with
    ``diagonals[q, i] = A[i, i + offsets[q]]`` (zero outside the matrix)."""
    k = upper.shape[0] - 1
    n = upper.shape[1]
    diagonals, offsets = [], []
    for d in range(-k, k + 1):  # A[i, i + d] = A[i + d, i] = upper[k - |d|, i + max(d, 0)]
        values = upper[k - abs(d), abs(d):]
        if not values.any():
            continue
        row = np.zeros(n)
        if d >= 0:
            row[:n - d] = values
        else:
            row[-d:] = values
        diagonals.append(row)
        offsets.append(d)
    return np.array(diagonals).reshape(-1, n), np.array(offsets, dtype=np.int64)


def history_operator(mass: np.ndarray, damping: np.ndarray):
    """``(diagonals, offsets, sources, k)``: M and C (LAPACK upper band storage) as the nonzero
    diagonals of the product ``M x_0 + C x_1`` (``sources[q]`` says which x row diagonal q
    reads) for :func:`free_response`; k is the largest offset (the padding of its work space)."""
    mass_diagonals, mass_offsets = band_diagonals(mass)
    damping_diagonals, damping_offsets = band_diagonals(damping)
    diagonals = np.ascontiguousarray(np.vstack([mass_diagonals, damping_diagonals]))
    offsets = np.concatenate([mass_offsets, damping_offsets])
    sources = np.concatenate([np.zeros(len(mass_offsets), dtype=np.int64),
                              np.ones(len(damping_offsets), dtype=np.int64)])
    return diagonals, offsets, sources, int(np.abs(offsets).max(initial=0))


def factorize(upper: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(forward, backward, pivots)`` of a symmetric positive definite band matrix given in
    LAPACK upper band storage, factored from both ends (a twisted factorization).

    The top block, rows ``0..m-1`` (``m = split(n, kd)``), is factored downward and the bottom
    block, rows ``m..n-1``, upward from row n - 1: the Cholesky factor ``R = D V`` (LAPACK
    ``dpbtrf`` on each block) of ``P A P^T``, P the order ``0, ..., m-1, n-1, ..., m``, so that a
    solve runs two independent sweeps side by side.  The blocks couple only through the kd x kd
    block ``W = R11^-T B^T`` between the top block's last kd rows and the bottom block's rows
    ``m..m+kd-1`` (by original number: the last ones it factors, going upward; B: A's entries
    between them); the bottom block is factored with ``W^T W`` taken from that corner (the
    Schur complement).  Cholesky under a symmetric permutation: as stable as the one-sided
    factor (its backward error bound does not depend on the order).

    Storage, by original row: ``forward[i, r - 1]`` multiplies ``x[i - r]`` in the top block and
    ``x[i + r]`` in the bottom one (V's entries above the diagonal of row i's column),
    ``backward[i, r - 1]`` multiplies ``x[i + r]`` in the top block and ``x[i - r]`` in the
    bottom one (V's row i), zero outside the block; ``pivots = 1 / D^2``; ``forward[n + s, c]``
    (kd rows more) the coupling between rows ``m - kd + s`` and ``m + c``, ``(D1^-1 W)[s, kd -
    1 - c]`` (W's columns are in the reversed order).  Below 3 kd rows (or kd = 0), m = n: one
    block, one sweep each way.

    Raises ``numpy.linalg.LinAlgError`` if the matrix is not positive definite, naming the row
    where its factorization failed.
    """
    kd, n = upper.shape[0] - 1, upper.shape[1]
    m = split.py_func(n, kd)  # plain Python: no numba here
    forward, backward, pivots = np.zeros((n + kd, kd)), np.zeros((n, kd)), np.zeros(n)
    top = _cholesky(upper[:, :m], lambda info: info - 1)
    forward[:m], backward[:m], pivots[:m], diagonal = _unit_factor(top)
    if m == n:
        return forward, backward, pivots
    rows = n - m
    # the bottom block in reverse order (row p = original row n - 1 - p), upper band storage:
    # reversed[kd - d, q] = A[n - 1 - q, n - 1 - q + d]
    reversed_block = np.zeros((kd + 1, rows))
    for d in range(kd + 1):
        q = np.arange(d, rows)
        reversed_block[kd - d, d:] = upper[kd - d, n - 1 - q + d]
    # W = R11^-T B^T on the top block's last kd rows (R11^-T keeps B^T's zero rows zero), its
    # columns the reversed block's last kd rows (original rows m + kd - 1 - c)
    coupling = np.zeros((kd, kd))
    for s in range(kd):
        for c in range(kd):
            i, j = m - kd + s, m + kd - 1 - c
            if j - i <= kd:
                coupling[s, c] = upper[kd + i - j, j]
    tail = np.zeros((kd, kd))  # R11[m - kd:, m - kd:]
    for a in range(kd):
        tail[a, a:] = top[kd - np.arange(kd - a), m - kd + np.arange(a, kd)]
    w, info = lapack.dtrtrs(tail, coupling, lower=0, trans=1)
    if info != 0:  # R11's diagonal is positive: cannot happen with a factor dpbtrf accepted
        raise np.linalg.LinAlgError(f"band matrix: singular coupling block (dtrtrs info {info})")
    schur = w.T @ w
    for a in range(kd):
        for b in range(a, kd):
            reversed_block[kd + a - b, rows - kd + b] -= schur[a, b]
    f2, b2, p2, _ = _unit_factor(_cholesky(reversed_block, lambda info: n - info))
    forward[m:n], backward[m:n], pivots[m:n] = f2[::-1], b2[::-1], p2[::-1]
    forward[n:] = (w / diagonal[m - kd:m, None])[:, ::-1]
    return forward, backward, pivots


def _cholesky(upper: np.ndarray, row_of) -> np.ndarray:
    """LAPACK ``dpbtrf`` of one block; ``row_of(info)``: the matrix row where it failed."""
    factor, info = lapack.dpbtrf(upper)
    if info != 0:
        raise np.linalg.LinAlgError(f"band matrix not positive definite (at row {row_of(info)})")
    return factor


def _unit_factor(factor: np.ndarray):
    """``(forward, backward, pivots, diagonal)`` of a ``dpbtrf`` factor ``U = D V``:
    ``forward[i, r - 1] = V[i - r, i]``, ``backward[i, r - 1] = V[i, i + r]``, ``1 / D^2``, D."""
    kd, n = factor.shape[0] - 1, factor.shape[1]
    diagonal = factor[kd]
    forward, backward = np.zeros((n, kd)), np.zeros((n, kd))
    for r in range(1, kd + 1):  # U[i, i + r] = factor[kd - r, i + r]
        above = factor[kd - r, r:] / diagonal[:n - r]  # V[i, i + r], i = 0..n-r-1
        backward[:n - r, r - 1] = above
        forward[r:, r - 1] = above
    return forward, backward, 1.0 / diagonal**2, diagonal


# ---------------------------------------------------------------------------------------------
# The step's kernels (fused multiply-adds allowed: FASTMATH)

@njit(inline="always")
def split(n, kd):
    """The rows of the factor's top block (:func:`factorize`): ``(n - kd) // 2``, or n (one
    block) below 3 kd rows and for kd = 0."""
    m = (n - kd) // 2
    return m if m >= kd and kd > 0 else n


@njit(inline="always", fastmath=FASTMATH)
def _row(coef, x, i, total, near, kd, guard, step, low, limit):
    """``total - sum_r coef[i, r - 1] x[i + step r]``, r = 1..kd, a sweep's row going down
    (``step = -1``) or up (``+1``): the four nearest from registers, ``near = (x[i + step],
    ..., x[i + 4 step])`` (zeros outside ``low..limit-1``: the caller starts a chain with
    zeros), so that the row-to-row dependency is one fused multiply-add, not a store-to-load
    round trip; the farther ones (kd > 4) from x, only those inside ``low..limit-1`` when
    ``guard``.  Returns the total and the next row's ``near``."""
    for r in range(kd, 4, -1):
        if not guard or low <= i + step * r < limit:
            total -= coef[i, r - 1] * x[i + step * r]
    if kd >= 4:
        total -= coef[i, 3] * near[3]
    if kd >= 3:
        total -= coef[i, 2] * near[2]
    if kd >= 2:
        total -= coef[i, 1] * near[1]
    if kd >= 1:
        total -= coef[i, 0] * near[0]
    return total, (total, near[0], near[1], near[2])


@njit(cache=True, fastmath=FASTMATH)
def forward_sweep(forward, x, kd):
    """``x <- V^-T x`` in place (the factor of :func:`factorize`): the top block downward and
    the bottom block upward in one loop, two independent dependency chains; then the bottom
    block's last rows (n - 1 - m down to m, kd or kd + 1 of them), the last kd of which (rows
    m + kd - 1 down to m) take the coupling to the top block's last kd unknowns."""
    n = forward.shape[0] - forward.shape[1]  # the coupling's kd rows follow the n rows
    m = split(n, kd)
    top = bottom = (0.0, 0.0, 0.0, 0.0)
    if m == n:
        for i in range(n):
            x[i], top = _row(forward, x, i, x[i], top, kd, i < kd, -1, 0, n)
        return
    for t in range(kd):  # the blocks' first rows: their bands reach out of the block
        j = n - 1 - t
        x[t], top = _row(forward, x, t, x[t], top, kd, True, -1, 0, n)
        x[j], bottom = _row(forward, x, j, x[j], bottom, kd, True, 1, 0, n)
    for t in range(kd, m):
        j = n - 1 - t
        x[t], top = _row(forward, x, t, x[t], top, kd, False, -1, 0, n)
        x[j], bottom = _row(forward, x, j, x[j], bottom, kd, False, 1, 0, n)
    for j in range(n - 1 - m, m - 1, -1):
        total = x[j]
        if j < m + kd:  # coupled to the top block's last kd rows
            for s in range(kd):
                total -= forward[n + s, j - m] * x[m - kd + s]
        x[j], bottom = _row(forward, x, j, total, bottom, kd, False, 1, 0, n)


@njit(cache=True, fastmath=FASTMATH)
def backward_sweep(forward, backward, pivots, x, kd):
    """``x <- V^-1 (pivots * x)`` in place: the bottom block's rows m..m+kd-1 first, then the
    top block upward (its last kd rows take the coupling to those) and the bottom block's
    other rows downward in one loop."""
    n = backward.shape[0]
    m = split(n, kd)
    top = bottom = (0.0, 0.0, 0.0, 0.0)
    if m == n:
        for i in range(n - 1, -1, -1):
            x[i], top = _row(backward, x, i, x[i] * pivots[i], top, kd, i + kd >= n, 1, 0, n)
        return
    for j in range(m, m + kd):
        x[j], bottom = _row(backward, x, j, x[j] * pivots[j], bottom, kd, True, -1, m, n)
    for t in range(kd):
        i, j = m - 1 - t, m + kd + t
        total = x[i] * pivots[i]
        for c in range(kd):
            total -= forward[n + kd - 1 - t, c] * x[m + c]
        x[i], top = _row(backward, x, i, total, top, kd, True, 1, 0, m)
        x[j], bottom = _row(backward, x, j, x[j] * pivots[j], bottom, kd, False, -1, m, n)
    for t in range(kd, m):
        i, j = m - 1 - t, m + kd + t
        x[i], top = _row(backward, x, i, x[i] * pivots[i], top, kd, False, 1, 0, m)
        x[j], bottom = _row(backward, x, j, x[j] * pivots[j], bottom, kd, False, -1, m, n)
    for j in range(2 * m + kd, n):
        x[j], bottom = _row(backward, x, j, x[j] * pivots[j], bottom, kd, False, -1, m, n)


#: Half-bandwidths whose sweeps are compiled with kd a constant (the rows' short loops
#: unrolled): two layers (either beam, any mesh) and three layers at 4 elements per bay.  Other
#: bands run the same sweeps with kd read from the factor (about 4x slower per solve).
CONSTANT_BANDS = (4, 10)


@njit(cache=True, fastmath=FASTMATH)
def solve(forward, backward, pivots, x):
    """``x <- A^-1 x`` in place with the factor of :func:`factorize`: the sweeps for the
    constant kd of :data:`CONSTANT_BANDS` (one compile of each, with this function), else for
    any kd."""
    kd = forward.shape[1]
    if kd == 4:
        forward_sweep(forward, x, 4)
        backward_sweep(forward, backward, pivots, x, 4)
    elif kd == 10:
        forward_sweep(forward, x, 10)
        backward_sweep(forward, backward, pivots, x, 10)
    else:
        forward_sweep(forward, x, kd)
        backward_sweep(forward, backward, pivots, x, kd)


@njit(cache=True, fastmath=FASTMATH)
def band_product(diagonals, offsets, x, out):
    """``out = A x`` for a matrix given by its nonzero diagonals (:func:`band_diagonals`); one
    pass per diagonal, so that the passes vectorize and no sum waits on the one before."""
    n = diagonals.shape[1]
    for i in range(n):  # explicit loops: numba compiles slice assignment slowly
        out[i] = 0.0
    for q in range(offsets.shape[0]):
        shift = offsets[q]
        first, last = max(0, -shift), min(n, n - shift)
        diagonal, source, target = diagonals[q, first:last], x[first + shift:last + shift], out[first:last]
        for i in range(last - first):
            target[i] += diagonal[i] * source[i]


@njit(cache=True, fastmath=FASTMATH)
def inverse_rows(forward, backward, pivots, dofs, out):
    """``out[r] = A^-1 e_{dofs[r]}``: rows (= columns, A symmetric) of the inverse."""
    for r in range(dofs.shape[0]):
        row = out[r]
        for i in range(row.shape[0]):
            row[i] = 0.0
        row[dofs[r]] = 1.0
        solve(forward, backward, pivots, row)


@njit(cache=True, fastmath=FASTMATH)
def history_product(state, h, diagonals, offsets, sources, out, history):
    """``out = M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)`` for ``state = [u0, v0, a0]``.

    M and C as the nonzero diagonals of :func:`history_operator`; ``history`` is (2, n + 2k)
    work space whose first and last k columns are zero (so the passes need no bounds).
    """
    n = state.shape[1]
    k = (history.shape[1] - n) // 2
    c_u, c_v, d_u = 4.0 / (h * h), 4.0 / h, 2.0 / h
    for j in range(n):
        u, v = state[0, j], state[1, j]
        history[0, k + j] = c_u * u + c_v * v + state[2, j]
        history[1, k + j] = d_u * u + v
    for i in range(n):
        out[i] = 0.0
    for q in range(offsets.shape[0]):
        diagonal = diagonals[q]
        source = history[sources[q], k + offsets[q]:k + offsets[q] + n]  # x[i + offset]
        for i in range(n):
            out[i] += diagonal[i] * source[i]


@njit(cache=True, fastmath=FASTMATH)
def free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                  history):
    """``free = K_eff^-1 [M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)]``: the step without
    forces from ``state = [u0, v0, a0]`` (:func:`history_product`, then the solve)."""
    history_product(state, h, diagonals, offsets, sources, free, history)
    solve(forward, backward, pivots, free)


@njit(cache=True, fastmath=FASTMATH)
def commit(state, h, free, rows, weights, work):
    """The step with forces: ``u1 = free + weights @ rows``, then ``v1``, ``a1`` (Newmark), in
    place of ``state = [u0, v0, a0]``; ``work`` is (n,) scratch space."""
    n = state.shape[1]
    for i in range(n):
        work[i] = free[i]
    for r in range(weights.shape[0]):
        weight, row = weights[r], rows[r]
        for i in range(n):
            work[i] += weight * row[i]
    c_v, c_a, c_av = 2.0 / h, 4.0 / (h * h), 4.0 / h
    for i in range(n):
        u1 = work[i]
        increment = u1 - state[0, i]
        v0 = state[1, i]
        state[2, i] = c_a * increment - c_av * v0 - state[2, i]
        state[1, i] = c_v * increment - v0
        state[0, i] = u1


@njit(cache=True, fastmath=FASTMATH)
def point_response(state, free, rows, influence_weights, point_dofs, point_weights, out):
    """The step's affine response at a few points: ``out`` rows ``[u0, v0, a0, u_free,
    influence_1..m]``, one column per point.

    Point p reads ``sum_k point_weights[k, p] x[point_dofs[k]]`` of each vector x; influence j
    is ``influence_weights[j] @ rows`` (the response to a unit force j), so that at every point
    ``u1 = u_free + F @ influence`` for forces F committed with the weights ``F @
    influence_weights`` (:func:`commit`).
    """
    m, count = influence_weights.shape
    for q in range(out.shape[0]):
        for p in range(out.shape[1]):
            out[q, p] = 0.0
    for p in range(out.shape[1]):
        for q in range(point_dofs.shape[0]):
            w = point_weights[q, p]
            if w == 0.0:
                continue
            d = point_dofs[q]
            out[0, p] += w * state[0, d]
            out[1, p] += w * state[1, d]
            out[2, p] += w * state[2, d]
            out[3, p] += w * free[d]
            for j in range(m):
                total = 0.0
                for r in range(count):
                    total += influence_weights[j, r] * rows[r, d]
                out[4 + j, p] += w * total


@njit(cache=True, fastmath=FASTMATH)
def gather(state, point_dofs, point_weights, out):
    """``out[q, p] = sum_k point_weights[k, p] state[q, point_dofs[k]]``: the state at points."""
    for q in range(out.shape[0]):
        for p in range(out.shape[1]):
            out[q, p] = 0.0
    for p in range(out.shape[1]):
        for k in range(point_dofs.shape[0]):
            w = point_weights[k, p]
            if w != 0.0:
                d = point_dofs[k]
                for q in range(out.shape[0]):
                    out[q, p] += w * state[q, d]



# ---------------------------------------------------------------------------------------------
# The fused step's geometry and load recording.  Compiled without fastmath (no contraction):
# their floats are those of the Python expressions they replace (``TrackModel._locate``,
# ``TrackModel.record_loads``: scipy's CSR product, numpy's argmax), and they are called, not
# inlined, and compiled eagerly (explicit signatures): a callee that numba compiles while
# compiling its caller takes the caller's fastmath flags (measured: the fused step's c(xi) then
# differed by an ulp in about half the steps).

@njit("Tuple((int64, float64, float64, float64, float64, float64))(float64, float64[::1], "
      "float64[::1], float64[:, ::1])", cache=True)
def wheel_geometry(x, mesh, nodes, table):
    """``(e, N_1..N_4, c)``: the element holding position x [m], its deflection shape functions
    at x and its local compliance ``c(xi)`` [m/N], as ``TrackMesh.element_at``, the
    Hermite/Timoshenko shape functions and :func:`railjoint_track.beam.local_compliance`.

    ``mesh`` (4,) float64: ``[element_length, uniform (1.0/0.0), timoshenko (1.0/0.0), EI]``;
    ``nodes`` (E + 1,) float64: node positions; ``table`` (E, 3) float64 per element:
    ``[length, phi (0 for Euler-Bernoulli), length**3]`` (the cube from Python's ``pow``, as
    ``local_compliance`` takes it: numba's integer power rounds differently).
    """
    count = table.shape[0]
    if mesh[1] > 0.0:
        e = min(max(int(x / mesh[0]), 0), count - 1)
        xi = x / mesh[0] - e
    else:
        e = min(max(np.searchsorted(nodes, x, side="right") - 1, 0), count - 1)
        xi = (x - nodes[e]) / table[e, 0]
    length, phi, cube = table[e, 0], table[e, 1], table[e, 2]
    xi2, xi3 = xi * xi, xi * xi * xi
    if mesh[2] > 0.0:  # timoshenko_shape
        c, half = 1.0 / (1.0 + phi), 0.5 * phi
        n1 = c * (1.0 + phi - phi * xi - 3.0 * xi2 + 2.0 * xi3)
        n2 = c * length * (xi - 2.0 * xi2 + xi3 + half * (xi - xi2))
        n3 = c * (3.0 * xi2 - 2.0 * xi3 + phi * xi)
        n4 = c * length * (xi3 - xi2 + half * (xi2 - xi))
    else:  # hermite_shape
        n1 = 1.0 - 3.0 * xi2 + 2.0 * xi3
        n2 = length * (xi - 2.0 * xi2 + xi3)
        n3 = 3.0 * xi2 - 2.0 * xi3
        n4 = length * (xi3 - xi2)
    s = xi * (1.0 - xi)  # local_compliance(xi, length, EI, phi)
    local = cube * s * (4.0 * s * s + phi * (1.0 + s) + phi * phi) / (12.0 * mesh[3] * (1.0 + phi))
    return e, n1, n2, n3, n4, local


@njit("void(float64[::1], float64[:, ::1], float64[::1])", cache=True)
def force_weights(forces, influence_weights, weights):
    """``weights = forces @ influence_weights`` (the commit's weights), summed in wheel order."""
    for r in range(weights.shape[0]):
        total = 0.0
        for j in range(forces.shape[0]):
            total += forces[j] * influence_weights[j, r]
        weights[r] = total


@njit("void(float64[::1], float64[::1], float64[:, ::1])", cache=True)
def add_local_deflection(forces, local, out):
    """``out[0, j] += c(xi_j) F_j``: the local deflection under each wheel (once)."""
    for j in range(forces.shape[0]):
        out[0, j] += local[j] * forces[j]


@njit("void(float64[:, ::1], int64[::1], int64[::1], float64[::1], int64, int64, float64[::1], "
      "float64[::1])", cache=True)
def record_loads(state, indptr, indices, values, sleepers, monitor, peaks, monitor_loads):
    """``TrackModel.record_loads`` without hanging sleepers: every sleeper's pad and support
    force ``loads @ [u, u']`` [N] (CSR rows ``indptr``, ``indices`` int64, ``values`` float64;
    2 sleepers rows, pad then support), summed as scipy's CSR product; the running maxima
    ``peaks`` ``[max pad, its sleeper, max support, its sleeper]`` updated in place as
    ``record_loads`` (the first largest, or the first NaN, as ``argmax``); the monitor sleeper's
    pad and support forces into ``monitor_loads`` (2,)."""
    n = state.shape[1]
    best = np.empty(2)
    where = np.zeros(2, dtype=np.int64)
    for row in range(2 * sleepers):
        total = 0.0
        for k in range(indptr[row], indptr[row + 1]):
            column = indices[k]
            total += values[k] * (state[0, column] if column < n else state[1, column - n])
        side = 0 if row < sleepers else 1
        sleeper = row - side * sleepers
        if sleeper == 0 or (not np.isnan(best[side]) and (total > best[side] or np.isnan(total))):
            best[side], where[side] = total, sleeper
        if sleeper == monitor:
            monitor_loads[side] = total
    for side in range(2):
        if not best[side] <= peaks[2 * side]:  # also when the peak is still NaN
            peaks[2 * side], peaks[2 * side + 1] = best[side], where[side]


@njit("void(float64[:, ::1], float64[::1], float64[::1], float64[::1])", cache=True)
def fmu_report(out, monitor_loads, peaks, report):
    """The track FMU's outputs in their order: ``[zr_1..m, vr_1..m, z_rail_mon, a_rail_mon,
    z_sleeper_mon, a_sleeper_mon, pad_force_mon, support_force_mon, peaks(4)]`` from the step's
    ``out`` (3, m + 2) (wheels, monitor point, its sleeper)."""
    m = out.shape[1] - 2
    for j in range(m):
        report[j], report[m + j] = out[0, j], out[1, j]
    report[2 * m], report[2 * m + 1] = out[0, m], out[2, m]
    report[2 * m + 2], report[2 * m + 3] = out[0, m + 1], out[2, m + 1]
    report[2 * m + 4], report[2 * m + 5] = monitor_loads[0], monitor_loads[1]
    for k in range(4):
        report[2 * m + 6 + k] = peaks[k]


# ---------------------------------------------------------------------------------------------
# The steps as one call each (FASTMATH; their geometry and load recording called as above)

@njit(cache=True, fastmath=FASTMATH)
def fmu_step(state, h, fresh, diagonals, offsets, sources, forward, backward, pivots, free,
             history, rows, weights, point_dofs, point_weights, out):
    """One track step with given commit ``weights``: the free response only when ``fresh``
    (else ``free`` holds it for this start state and h), the commit, and the new ``[u, u',
    u'']`` at the points into ``out`` (3, points)."""
    if fresh:
        free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                      history)
    n = state.shape[1]  # the interior of history is free once the free response is formed
    commit(state, h, free, rows, weights, history[0, (history.shape[1] - n) // 2:(history.shape[1] + n) // 2])
    gather(state, point_dofs, point_weights, out)


@njit(cache=True, fastmath=FASTMATH)
def track_step(state, h, fresh, inputs, arrays, peaks, record):
    """The whole step of ``TrackModel.step`` (and the FMU's doStep) in one call: per wheel the
    element, shape functions and local compliance (:func:`wheel_geometry`; the element's rows
    of ``K_eff^-1`` refreshed when the wheel entered another one), the commit weights, the free
    response only when ``fresh``, the commit, ``[u, u', u'']`` at the points with the local
    deflection ``c(xi_j) F_j`` added under the wheels, and, when ``record``, the load recording
    (:func:`record_loads`) and the FMU outputs (:func:`fmu_report`).

    ``state`` f8 (3, n), ``h`` [s], ``fresh``/``record`` bool, ``inputs`` f8 (2, m) (positions
    [m], forces [N]), ``peaks`` f8 (4,); ``arrays`` the tuple ``TrackModel._step_arrays`` keeps:
    ``diagonals, offsets, sources`` (:func:`history_operator`), ``forward, backward, pivots``
    (:func:`factorize`), ``free`` (n,), ``history`` (2, n + 2k), ``rows`` (4m, n), ``elements``
    i8 (m,) (the cached rows' elements, -1: none), ``element_dofs, mesh, nodes, table``
    (:func:`wheel_geometry`), ``influence_weights`` (m, 4m), ``weights`` (4m,), ``local`` (m,),
    ``point_dofs`` i8 (4m + 5,), ``point_weights`` (4m + 5, m + 2), ``out`` (3, m + 2),
    ``indptr, indices, values`` (the load map, CSR), ``load_index`` i8 (sleepers, monitor
    sleeper), ``monitor_loads`` (2,), ``report`` (2m + 10,); all C-contiguous.
    """
    (diagonals, offsets, sources, forward, backward, pivots, free, history, rows, elements,
     element_dofs, mesh, nodes, table, influence_weights, weights, local, point_dofs,
     point_weights, out, indptr, indices, values, load_index, monitor_loads, report) = arrays
    positions, forces = inputs[0], inputs[1]
    for j in range(positions.shape[0]):
        e, n1, n2, n3, n4, c = wheel_geometry(positions[j], mesh, nodes, table)
        if e != elements[j]:  # the wheel entered another element: its rows of K_eff^-1
            dofs = element_dofs[e]
            for k in range(4):
                point_dofs[4 * j + k] = dofs[k]
            inverse_rows(forward, backward, pivots, dofs, rows[4 * j:4 * j + 4])
            elements[j] = e
        influence_weights[j, 4 * j], influence_weights[j, 4 * j + 1] = n1, n2
        influence_weights[j, 4 * j + 2], influence_weights[j, 4 * j + 3] = n3, n4
        point_weights[4 * j, j], point_weights[4 * j + 1, j] = n1, n2
        point_weights[4 * j + 2, j], point_weights[4 * j + 3, j] = n3, n4
        local[j] = c
    force_weights(forces, influence_weights, weights)
    if fresh:
        free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                      history)
    n = state.shape[1]  # the interior of history is free once the free response is formed
    commit(state, h, free, rows, weights, history[0, (history.shape[1] - n) // 2:(history.shape[1] + n) // 2])
    gather(state, point_dofs, point_weights, out)
    add_local_deflection(forces, local, out)
    if record:
        record_loads(state, indptr, indices, values, load_index[0], load_index[1], peaks,
                     monitor_loads)
        fmu_report(out, monitor_loads, peaks, report)
