"""Newmark average-acceleration integration (gamma = 1/2, beta = 1/4) for small dense systems.

For ``M u'' + C u' + K u = f(t)`` one step of size h solves

    (K + 2/h C + 4/h^2 M) u1 = f1 + M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)
    a1 = 4/h^2 (u1 - u0) - 4/h v0 - a0,      v1 = v0 + h/2 (a0 + a1)

Unconditionally stable, second-order accurate, no numerical damping.  It is computed for the
increment ``d = u1 - u0``, ``K_eff d = f1 - K u0 + (4/h M + C) v0 + M a0`` (the same equations
without the large ``4/h^2 M u0`` term that cancels), then ``a1`` and ``v1`` as above: three small
matrix products per step, formed once per step size.  :class:`NewmarkAffine` is the same step
composed into one affine product, the form the vehicle model steps with.
"""
import numpy as np

#: Relative difference below which a step size is taken as the one the affine map was formed for
#: (hosts that pass ``t(n+1) - t(n)`` give steps that differ by round-off; see the track's
#: ``STEP_TOLERANCE``).
STEP_TOLERANCE = 1e-9


class AverageAcceleration:
    """Dense average-acceleration stepper; ``state`` is a (3, n) array ``[u, v, a]``.

    The load is ``offset + load_matrix @ inputs``: by default (zero offset, identity matrix)
    ``inputs`` is the load vector itself.
    """

    def __init__(self, mass, damping, stiffness, offset=None, load_matrix=None):
        self.mass, self.damping, self.stiffness = mass, damping, stiffness
        n = mass.shape[0]
        self.offset = np.zeros(n) if offset is None else np.asarray(offset, dtype=float)
        self.load_matrix = np.eye(n) if load_matrix is None else np.asarray(load_matrix, dtype=float)
        self._step_size = None

    def _prepare(self, h):
        """The three products on ``work = [u0, v0, a0, 1, inputs, d, a1]``, each reading only
        what the ones before it wrote (unused columns are zero)."""
        M, C, K = self.mass, self.damping, self.stiffness
        n, m = M.shape[0], self.load_matrix.shape[1]
        eye, zero = np.eye(n), np.zeros((n, n))
        inverse = np.linalg.inv(K + 2.0 / h * C + 4.0 / h**2 * M)
        known = 3 * n + 1 + m
        # d = K_eff^-1 (offset + B inputs - K u0 + (4/h M + C) v0 + M a0)
        self._increment = inverse @ np.hstack([-K, 4.0 / h * M + C, M, self.offset[:, None],
                                               self.load_matrix])
        # a1 = 4/h^2 d - 4/h v0 - a0
        self._acceleration = np.hstack([zero, -4.0 / h * eye, -eye, np.zeros((n, 1 + m)),
                                        4.0 / h**2 * eye])
        # u1 = u0 + d, v1 = v0 + h/2 a0 + h/2 a1, a1
        self._update = np.block([[eye, zero, zero, np.zeros((n, 1 + m)), eye, zero],
                                 [zero, eye, 0.5 * h * eye, np.zeros((n, 1 + m)), zero, 0.5 * h * eye],
                                 [zero, zero, zero, np.zeros((n, 1 + m)), zero, eye]])
        self._work = np.zeros(known + 2 * n)
        self._work[3 * n] = 1.0
        self._slices = (slice(3 * n + 1, known), slice(0, known), slice(known, known + n),
                        slice(0, known + n), slice(known + n, None))
        self._step_size = h

    def step(self, state, h, inputs):
        """Advance ``state`` in place by one step h [s] under ``inputs`` at the step's end."""
        if h != self._step_size:
            self._prepare(h)
        work = self._work
        forced, known, d, up_to_d, a1 = self._slices
        work[:state.size] = state.reshape(-1)
        work[forced] = inputs
        np.dot(self._increment, work[known], out=work[d])
        np.dot(self._acceleration, work[up_to_d], out=work[a1])
        if state.flags.c_contiguous:
            np.dot(self._update, work, out=state.reshape(-1))
        else:
            state[...] = (self._update @ work).reshape(state.shape)


class NewmarkAffine:
    """One average-acceleration step as one affine product: ``s1 = matrix @ [s0, 1, inputs]``.

    The state ``s = [u, v, a]`` is the row-major (3, n) state flattened; the load is ``offset +
    load_matrix @ inputs``, as for :class:`AverageAcceleration`, whose step this is (up to
    round-off), in the same increment form::

        d = K_eff^-1 (offset + B inputs - K u0 + (4/h M + C) v0 + M a0)
        u1 = u0 + d,      v1 = 2/h d - v0,      a1 = 4/h^2 d - 4/h v0 - a0

    (``v1 = v0 + h/2 (a0 + a1)`` written out).  ``matrix`` is ``[A, b, W]`` (3n, 3n + 1 + m)
    with ``s1 = A s0 + b + W inputs``; ``A``, ``b``, ``W`` are views of it.  The vehicle FMU and
    the monolithic solver both step the vehicle with this one product (about 1 us).
    """

    def __init__(self, mass, damping, stiffness, h: float, offset=None, load_matrix=None):
        M, C, K = (np.asarray(a, dtype=float) for a in (mass, damping, stiffness))
        n = M.shape[0]
        offset = np.zeros(n) if offset is None else np.asarray(offset, dtype=float)
        load = np.eye(n) if load_matrix is None else np.asarray(load_matrix, dtype=float)
        m = load.shape[1]
        inverse = np.linalg.inv(K + 2.0 / h * C + 4.0 / h**2 * M)
        increment = inverse @ np.hstack([-K, 4.0 / h * M + C, M, offset[:, None], load])
        eye, zero = np.eye(n), np.zeros((n, n))
        pad = np.zeros((n, 1 + m))
        self.matrix = np.ascontiguousarray(np.vstack([
            np.hstack([eye, zero, zero, pad]) + increment,
            np.hstack([zero, -eye, zero, pad]) + 2.0 / h * increment,
            np.hstack([zero, -4.0 / h * eye, -eye, pad]) + 4.0 / h**2 * increment]))
        self.A = self.matrix[:, :3 * n]
        self.b = self.matrix[:, 3 * n]
        self.W = self.matrix[:, 3 * n + 1:]
        self.step_size = h
        self._work = np.ones(3 * n + 1 + m)  # [s0, 1, inputs]

    def step(self, state, inputs) -> None:
        """Advance the (3, n) C-contiguous ``state`` in place by one step under ``inputs``."""
        work, size = self._work, state.size
        work[:size] = state.reshape(-1)
        work[size + 1:] = inputs
        np.dot(self.matrix, work, out=state.reshape(-1))
