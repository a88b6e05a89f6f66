"""Coupling accelerators on fixed-point problems with known solutions."""
import numpy as np
import pytest

from railjoint.solvers.cosim.acceleration import IQNILS, Aitken, least_squares

# An affine contraction F -> A F + b like the coupling map of one step (the forces barely
# change the displacements within a step): fixed point (I - A)^-1 b.
A = np.array([[0.3, -0.1], [0.05, -0.2]])
B = np.array([110e3, 95e3])
SOLUTION = np.linalg.solve(np.eye(2) - A, B)


def _iterate(accelerator, x, evaluations):
    accelerator.start_step()
    for _ in range(evaluations):
        x = accelerator.next(x, tuple(A @ np.array(x) + B))
    return np.array(x)


def test_iqn_ils_solves_an_affine_map_in_three_evaluations():
    # two secant columns span the 2-D residual space: after them the update is exact
    x = _iterate(IQNILS(), (0.0, 0.0), 3)
    assert np.max(np.abs(x - SOLUTION)) < 1e-9 * SOLUTION.max()


def test_iqn_ils_reuses_previous_steps():
    iqn = IQNILS(reuse_steps=2)
    _iterate(iqn, (0.0, 0.0), 3)
    # the next step starts with the old columns: one evaluation lands on the solution
    x = _iterate(iqn, (1e5, 1e5), 1)
    assert np.max(np.abs(x - SOLUTION)) < 1e-9 * SOLUTION.max()


def test_aitken_converges_faster_than_plain_iteration():
    aitken = _iterate(Aitken(), (0.0, 0.0), 8)
    plain = np.zeros(2)
    for _ in range(8):
        plain = A @ plain + B
    assert np.max(np.abs(aitken - SOLUTION)) < np.max(np.abs(plain - SOLUTION))


@pytest.mark.parametrize("columns", [
    [(1.0, 2.0)],                                   # one column: overdetermined
    [(1.0, 2.0), (3.0, -1.0)],                      # square
    [(1.0, 2.0), (3.0, -1.0), (0.5, 0.7)],          # underdetermined: minimum norm
    [(1.0, 2.0), (2.0, 4.0 + 1e-15)],               # nearly dependent: falls back to lstsq
])
def test_least_squares_matches_numpy(columns):
    b = (0.3, -1.7)
    expected = np.linalg.lstsq(np.array(columns).T, np.array(b), rcond=1e-12)[0]
    assert np.allclose(least_squares(columns, b), expected, rtol=1e-10, atol=1e-12)
