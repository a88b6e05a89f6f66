"""Compiled (numba) kernels of the track's Newmark step: band products, banded Cholesky solves,
the force-free response, the commit with cached response rows, and the fused FMU step.

:class:`railjoint_track.track.TrackModel` assembles the matrices; these kernels do the arithmetic
over the DOFs and, in the fused step (``track_step``), the wheels' geometry (which element each
wheel is on, its shape functions, its local compliance) and the load recording.
The step they compute is the track model's average-acceleration Newmark step (see
:mod:`railjoint_track.track`): with ``K_eff = K + 2/h C + 4/h^2 M = P^T V^T D^2 V P`` (V unit
upper triangular, banded, P the order of :func:`factorize`),

    u_free = K_eff^-1 [M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)]        (free response)
    u1 = u_free + sum_r w_r R_r,   R_r = K_eff^-1 e_{d_r}                   (commit)
    v1 = 2/h (u1 - u0) - v0,       a1 = 4/h^2 (u1 - u0) - 4/h v0 - a0

where the rows ``R_r`` of ``K_eff^-1`` at a few DOFs ``d_r`` (those of the elements under the
wheels, or of supports with a force law of their own) are cached while the DOFs stay the same,
and the weights ``w_r`` are the forces times their shape functions (``u1`` is affine in them).

Storage (formed in numpy: :func:`history_operator` once per model, :func:`factorize` once per
step size):

- M and C as their nonzero diagonals, ``diagonals[q, i] = A[i, i + offsets[q]]`` (the product
  runs one vectorizable pass per diagonal and skips the band's empty ones: 12 of 18 on the
  default two-layer track, 18 of 42 on the three-layer one);
- the factor of K_eff from both ends (:func:`factorize`: the top half downward, the bottom
  half upward, coupled through one kd x kd block), as ``forward`` (n + kd, kd), ``backward``
  (n, kd) and ``pivots = 1 / D^2`` (n,).

One implementation of each kernel serves every band.  The sweeps (the solve's two triangular
passes) are latency-bound: each row waits for the one before.  Factored from both ends, a sweep
runs the two halves as two independent chains in one loop, and each chain carries its four
nearest unknowns in registers, so that a row costs about half a fused multiply-add's latency.
The entry points that :func:`compiled` makes per factor half-bandwidth kd pass kd as a
compile-time constant, so that numba compiles the sweeps once for each kd with the rows' short
loops unrolled: 4 (two layers, either beam), ``2 elements_per_bay + 2`` (three layers with
ballast shear coupling: 10 at the default mesh), and whatever a pad width makes, up to
:data:`SPECIALISED_LIMIT`; wider bands get the same code with kd read from the arrays.
``python bench/solve.py`` times them.

Compiled two ways from this one source:

- ahead of time (:mod:`railjoint_track.aot`): the entry points of :func:`_entry_points` for the
  half-bandwidths :data:`BUILT_BANDS` (the built-in track models at their default meshes), with
  the argument types of :data:`SIGNATURES`, into one extension module in the kernel cache
  (``railjoint build-fmus`` and every run's FMU check build it, else the first use); a process
  that finds it never imports numba;
- by numba's JIT otherwise (another band, no module, a call whose arrays do not match the
  signatures), with ``cache=True`` through :mod:`railjoint_track.kernel_cache` (a cache keyed by
  this file's content, shared by every copy of it: the installed package and the FMUs'
  resources).  ``njit`` is :func:`railjoint_track.aot.njit`, which imports numba only then.
"""
import numpy as np
from scipy.linalg import lapack

from . import aot
from .aot import njit

#: This module's kernels call no compiled code of other modules (see kernel_cache).
KERNEL_SOURCES = ()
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
# Kernel bodies, inlined (numba IR) into the compiled entry points of :func:`compiled` (the
# sweeps: compiled once per kd and called, their rows inlined): the half-bandwidths ``kd``
# (factor) and ``k`` (mass and damping) are arguments, so that an entry point passing constants
# gets loops of constant length.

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


@njit(inline="always", fastmath=FASTMATH)
def solve(forward, backward, pivots, x, kd):
    """``x <- A^-1 x`` in place with the factor of :func:`factorize`."""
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


@njit(inline="always", fastmath=FASTMATH)
def inverse_rows(forward, backward, pivots, dofs, out, kd):
    """``out[r] = A^-1 e_{dofs[r]}``: rows (= columns, A symmetric) of the inverse."""
    for r in range(dofs.shape[0]):
        row = out[r]
        for i in range(row.shape[0]):
            row[i] = 0.0
        row[dofs[r]] = 1.0
        solve(forward, backward, pivots, row, kd)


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


@njit(inline="always", fastmath=FASTMATH)
def free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                  history, kd):
    """``free = K_eff^-1 [M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)]``: the step without
    forces from ``state = [u0, v0, a0]`` (:func:`history_product`, then the solve)."""
    history_product(state, h, diagonals, offsets, sources, free, history)
    solve(forward, backward, pivots, free, kd)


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
# Compiled entry points

#: Factor half-bandwidths up to this get entry points compiled for them; wider bands use the
#: generic ones (the same code, the half-bandwidth read from the factor at run time).
SPECIALISED_LIMIT = 16
#: The half-bandwidths compiled ahead of time: two layers (either beam, any mesh) and the
#: three-layer track at its default 4 elements per bay (``TrackModel.bandwidth``).
BUILT_BANDS = (4, 10)

# The entry points' argument types for the ahead-of-time build (railjoint_track.aot's type
# language): exactly what TrackModel passes (C-contiguous float64 and int64 arrays).  A call that
# does not match runs on the JIT (with a warning); keep these in step with _entry_points.
_MATRIX, _VECTOR, _INDICES = "f8[:, ::1]", "f8[::1]", "i8[::1]"
_FACTOR = (_MATRIX, _MATRIX, _VECTOR)            # forward, backward, pivots
_OPERATOR = (_MATRIX, _INDICES, _INDICES)        # diagonals, offsets, sources
SIGNATURES = {
    # name: ((argument types), return type)
    "solve": ((*_FACTOR, _VECTOR), None),                                        # ..., x
    "inverse_rows": ((*_FACTOR, _INDICES, _MATRIX), None),                       # ..., dofs, out
    "free_response": ((_MATRIX, "f8", *_OPERATOR, *_FACTOR, _VECTOR, _MATRIX), None),
    "fmu_step": ((_MATRIX, "f8", "b1", *_OPERATOR, *_FACTOR, _VECTOR, _MATRIX,  # state .. history
                  _MATRIX, _VECTOR, _INDICES, _MATRIX, _MATRIX), None),          # rows .. out
    "commit": ((_MATRIX, "f8", _VECTOR, _MATRIX, _VECTOR, _VECTOR), None),
    "point_response": ((_MATRIX, _VECTOR, _MATRIX, _MATRIX, _INDICES, _MATRIX, _MATRIX), None),
    "track_step": ((_MATRIX, "f8", "b1", _MATRIX,                               # state, h, fresh, inputs
                    (*_OPERATOR, *_FACTOR, _VECTOR, _MATRIX, _MATRIX, _INDICES,  # arrays: .. elements
                     "i8[:, ::1]", _VECTOR, _VECTOR, _MATRIX,                   # element dofs .. table
                     _MATRIX, _VECTOR, _VECTOR, _INDICES, _MATRIX, _MATRIX,     # influence .. out
                     _INDICES, _INDICES, _VECTOR, _INDICES, _VECTOR, _VECTOR),  # load map, report
                    _VECTOR, "b1"), None),                                      # peaks, record
}


class Kernels:
    """The compiled entry points for one factor half-bandwidth (see :func:`compiled`).

    - ``solve(forward, backward, pivots, x)``: ``x <- K_eff^-1 x``;
    - ``inverse_rows(forward, backward, pivots, dofs, out)``: rows of ``K_eff^-1``;
    - ``free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
      history)`` (:func:`free_response`);
    - ``commit(state, h, free, rows, weights, work)`` and ``point_response(state, free, rows,
      influence_weights, point_dofs, point_weights, out)`` (no band: the same for all);
    - ``fmu_step(state, h, fresh, diagonals, offsets, sources, forward, backward, pivots, free,
      history, rows, weights, point_dofs, point_weights, out)``: one track FMU step: the free
      response only when ``fresh`` (else ``free`` holds it for this start state and h), the
      commit with ``weights``, and the new ``[u, u', u'']`` at the points in ``out`` (3,
      points).
    - ``track_step(state, h, fresh, inputs, arrays, peaks, record)``: the whole step of
      ``TrackModel.step`` and the FMU's doStep in one call: per wheel the element, shape
      functions and local compliance (:func:`wheel_geometry`; the element's rows of
      ``K_eff^-1`` refreshed when the wheel entered another one), the commit weights, the free
      response only when ``fresh``, the commit, ``[u, u', u'']`` at the points with the local
      deflection ``c(xi_j) F_j`` added under the wheels, and, when ``record``, the load
      recording (:func:`record_loads`) and the FMU outputs (:func:`fmu_report`).  Types:
      ``state`` float64 (3, n), ``h`` float64, ``fresh`` and ``record`` bool, ``inputs``
      float64 (2, m) (positions [m], forces [N]), ``peaks`` float64 (4,), and ``arrays`` the
      tuple (kept by ``TrackModel._step_arrays``) of ``diagonals`` f8 (q, n), ``offsets`` i8
      (q,), ``sources`` i8 (q,), ``forward`` f8 (n + kd, kd), ``backward`` f8 (n, kd), ``pivots``
      f8 (n,), ``free`` f8 (n,), ``history`` f8 (2, n + 2k), ``rows`` f8 (4m, n),
      ``elements`` i8 (m,) (the cached rows' elements, -1: none), ``element_dofs`` i8 (E, 4),
      ``mesh`` f8 (4,), ``nodes`` f8 (E + 1,), ``table`` f8 (E, 3) (:func:`wheel_geometry`),
      ``influence_weights`` f8 (m, 4m), ``weights`` f8 (4m,), ``local`` f8 (m,),
      ``point_dofs`` i8 (4m + 5,), ``point_weights`` f8 (4m + 5, m + 2), ``out`` f8
      (3, m + 2), ``indptr`` i8 (2 sleepers + 1,), ``indices`` i8, ``values`` f8 (the load
      map, CSR), ``load_index`` i8 (2,) (sleepers, monitor sleeper), ``monitor_loads`` f8 (2,),
      ``report`` f8 (2m + 10,).  All C-contiguous.

    ``ahead_of_time`` is True for the entry points of the extension module
    (:mod:`railjoint_track.aot`), False for numba's JIT ones.
    """

    def __init__(self, bandwidth, ahead_of_time=False, **entry_points):
        self.bandwidth = bandwidth  # 0: generic
        self.ahead_of_time = ahead_of_time
        self.__dict__.update(entry_points)


def compiled(kd: int) -> Kernels:
    """The entry points for the factor half-bandwidth ``kd``: specialised to it up to
    :data:`SPECIALISED_LIMIT`, else the generic ones; the ahead-of-time module's for
    :data:`BUILT_BANDS` when it is built (or can be built now), else numba's JIT; memoized per
    process (and compiled once per machine: the caches)."""
    key = kd if 0 < kd <= SPECIALISED_LIMIT else 0

    def aot_or_jit():
        entries = AOT.entries(key, lambda name: getattr(jit_compiled(key), name))
        return Kernels(key, True, **entries) if entries else jit_compiled(key)
    return AOT.remembered(_COMPILED, key, aot_or_jit)


def jit_compiled(kd: int) -> Kernels:
    """:func:`compiled` on numba's JIT only (imports numba)."""
    key = kd if 0 < kd <= SPECIALISED_LIMIT else 0
    if key not in _JIT:
        _JIT[key] = _entry_points(key)
    return _JIT[key]


_COMPILED, _JIT = {}, {}


def _entry_points(KD):
    """The entry points with the half-bandwidth KD as a constant (0: read from the factor), on
    numba's JIT (what :data:`AOT` compiles ahead of time, with :data:`SIGNATURES`).

    Closures: numba keys their cache entries by the closure's values as well as the code.
    """
    aot.materialize()  # the kernels below call dispatchers, not deferred kernels

    @njit(cache=True, fastmath=FASTMATH)
    def solve_(forward, backward, pivots, x):
        solve(forward, backward, pivots, x, KD if KD else forward.shape[1])

    @njit(cache=True, fastmath=FASTMATH)
    def inverse_rows_(forward, backward, pivots, dofs, out):
        inverse_rows(forward, backward, pivots, dofs, out, KD if KD else forward.shape[1])

    @njit(cache=True, fastmath=FASTMATH)
    def free_response_(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                       history):
        free_response(state, h, diagonals, offsets, sources, forward, backward, pivots, free,
                      history, KD if KD else forward.shape[1])

    @njit(cache=True, fastmath=FASTMATH)
    def fmu_step_(state, h, fresh, diagonals, offsets, sources, forward, backward, pivots,
                  free, history, rows, weights, point_dofs, point_weights, out):
        if fresh:
            free_response(state, h, diagonals, offsets, sources, forward, backward, pivots,
                          free, history, KD if KD else forward.shape[1])
        n = state.shape[1]  # the interior of history is free once the free response is formed
        commit(state, h, free, rows, weights, history[0, (history.shape[1] - n) // 2:(history.shape[1] + n) // 2])
        gather(state, point_dofs, point_weights, out)

    @njit(cache=True, fastmath=FASTMATH)
    def track_step_(state, h, fresh, inputs, arrays, peaks, record):
        kd = KD if KD else arrays[3].shape[1]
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
                inverse_rows(forward, backward, pivots, dofs, rows[4 * j:4 * j + 4], kd)
                elements[j] = e
            influence_weights[j, 4 * j], influence_weights[j, 4 * j + 1] = n1, n2
            influence_weights[j, 4 * j + 2], influence_weights[j, 4 * j + 3] = n3, n4
            point_weights[4 * j, j], point_weights[4 * j + 1, j] = n1, n2
            point_weights[4 * j + 2, j], point_weights[4 * j + 3, j] = n3, n4
            local[j] = c
        force_weights(forces, influence_weights, weights)
        if fresh:
            free_response(state, h, diagonals, offsets, sources, forward, backward, pivots,
                          free, history, kd)
        n = state.shape[1]  # the interior of history is free once the free response is formed
        commit(state, h, free, rows, weights, history[0, (history.shape[1] - n) // 2:(history.shape[1] + n) // 2])
        gather(state, point_dofs, point_weights, out)
        add_local_deflection(forces, local, out)
        if record:
            record_loads(state, indptr, indices, values, load_index[0], load_index[1], peaks,
                         monitor_loads)
            fmu_report(out, monitor_loads, peaks, report)

    return Kernels(KD, solve=solve_, inverse_rows=inverse_rows_, free_response=free_response_,
                   fmu_step=fmu_step_, track_step=track_step_, commit=commit, point_response=point_response)


#: This module's entry points compiled ahead of time (:mod:`railjoint_track.aot`).
AOT = aot.KernelSet("track", __name__, [__file__], BUILT_BANDS, SIGNATURES,
                    lambda kd: {name: getattr(_entry_points(kd), name) for name in SIGNATURES},
                    unremembered=("inverse_rows",))
