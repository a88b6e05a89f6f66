"""Fixed-point acceleration for the coupling iteration on the contact forces.

Each macro step solves ``F = H(F)``: ``H`` steps vehicle and track with the forces ``F`` and
evaluates the contact.  Iterate ``k`` supplies ``x_k`` and gets ``xt_k = H(x_k)`` with the
residual ``r_k = xt_k - x_k``; an accelerator returns the next ``x_{k+1}``.

The interface holds two forces, so vectors are tuples of floats and the algebra is written out
with ``map`` over them: numpy's per-call overhead would cost more than the arithmetic (this runs
in the macro-step loop).
"""
from operator import mul, neg, sub

import numpy as np


def _dot(a, b) -> float:
    return sum(map(mul, a, b))


def _sub(a, b) -> tuple:
    return tuple(map(sub, a, b))


class Aitken:
    """Aitken dynamic relaxation (Kuettler & Wall 2008).

    ``omega_k = -omega_{k-1} (r_{k-1} . (r_k - r_{k-1})) / |r_k - r_{k-1}|^2``,
    ``x_{k+1} = x_k + omega_k r_k``; omega restarts from ``initial_relaxation`` each step.
    """

    def __init__(self, initial_relaxation: float = 1.0):
        self.initial_relaxation = initial_relaxation
        self.start_step()

    def start_step(self) -> None:
        self._omega = self.initial_relaxation
        self._residual = None

    def next(self, x, xt) -> tuple:
        r = _sub(xt, x)
        if self._residual is not None:
            dr = _sub(r, self._residual)
            denominator = _dot(dr, dr)
            if denominator > 0.0:
                self._omega = -self._omega * _dot(self._residual, dr) / denominator
        self._residual = r
        return tuple(p + self._omega * q for p, q in zip(x, r))


class IQNILS:
    """Interface quasi-Newton with an inverse Jacobian from least squares (Degroote et al. 2009).

    Columns ``V = [r_k - r_{k-1}, ...]`` and ``W = [xt_k - xt_{k-1}, ...]`` of the current step
    and of the last ``reuse_steps`` accepted steps give ``x_{k+1} = xt_k + W c`` with
    ``c = argmin |V c + r_k|`` (the minimum-norm solution when V has more columns than rows).
    The first iterate of a step with no columns yet is relaxed by ``initial_relaxation``.
    Reusing old steps matters here: the track, vehicle and contact Jacobians change little from
    step to step, so most steps converge in one or two evaluations.
    """

    def __init__(self, reuse_steps: int = 2, initial_relaxation: float = 1.0):
        self.reuse_steps = reuse_steps
        self.initial_relaxation = initial_relaxation
        self._old = []          # (V, W) column lists of earlier steps, newest first
        self._v, self._w = [], []
        self._residual = self._output = None

    def start_step(self) -> None:
        if self._v:
            self._old.insert(0, (self._v, self._w))
            del self._old[self.reuse_steps:]
        self._v, self._w = [], []
        self._residual = self._output = None

    def next(self, x, xt) -> tuple:
        r = _sub(xt, x)
        if self._residual is not None:
            self._v.insert(0, _sub(r, self._residual))
            self._w.insert(0, _sub(xt, self._output))
        self._residual, self._output = r, xt
        v_columns = self._v + [c for v, _ in self._old for c in v]
        if not v_columns:
            return tuple(p + self.initial_relaxation * q for p, q in zip(x, r))
        w_columns = self._w + [c for _, w in self._old for c in w]
        c = least_squares(v_columns, tuple(map(neg, r)))
        return tuple(p + _dot(c, row) for p, row in zip(xt, zip(*w_columns)))  # xt + W c


def least_squares(columns, b, rcond: float = 1e-12) -> list:
    """``c = argmin |V c - b|`` of minimum norm, V given by its columns.

    With at least as many columns as rows and a well-conditioned Gram matrix ``V V^T`` this is
    ``c = V^T (V V^T)^-1 b``, written out for two rows; otherwise (one column, or nearly
    dependent columns) it falls back to :func:`numpy.linalg.lstsq`.
    """
    if len(b) == 2 and len(columns) >= 2:
        first, second = zip(*columns)  # the rows of V
        g11, g12, g22 = _dot(first, first), _dot(first, second), _dot(second, second)
        det = g11 * g22 - g12 * g12
        if det > rcond * max(g11 * g22, 1e-300):
            y1 = (g22 * b[0] - g12 * b[1]) / det
            y2 = (g11 * b[1] - g12 * b[0]) / det
            return [v[0] * y1 + v[1] * y2 for v in columns]
    V = np.array(columns, dtype=float).T
    return list(np.linalg.lstsq(V, np.asarray(b, dtype=float), rcond=rcond)[0])


def accelerator(name: str):
    """The accelerator called ``name`` in ``simulation.acceleration``."""
    return {"aitken": Aitken, "iqn-ils": IQNILS}[name]()
