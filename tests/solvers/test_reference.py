"""Results equal those of the code before the compiled kernels (issue 13), for all four track
models and both solvers: P1, P2 and the largest force per wheel, and F1, F2 every 100 steps,
against ``tests/data/reference.json`` (made by the command it records, from the commit it names:
main 2737184, before the kernels were integrated; bit-identical to 4f2ba95 and 481ec90).

Tolerance 1e-9 relative (of each value; forces below P0 are compared at 1e-9 P0): the kernels
reorder sums and fuse multiply-adds, which moves results by round-off, and a coupling iteration
count that changed would move a force by up to the coupling tolerance, 1e-5 P0.  Measured
(largest difference over the values compared, relative to max(|value|, P0)): co-simulation
6.3e-13 (default run) to 2.4e-12 (three-layer Timoshenko passage), the same iteration totals.

One deliberate exception, the monolithic solver's vehicle step: it is now the vehicle FMU's own
step (:class:`railjoint_vehicle.newmark.NewmarkAffine`, increment form, equal to
AverageAcceleration to 3e-14), where the reference commit composed ``u1 = K_eff^-1 (...)``
directly, whose acceleration and velocity rows lose digits to cancellation (8e-10 of the
velocities against AverageAcceleration after 200 steps).  That error of the reference moves its
monolithic forces by up to 3.4e-9 over the default run (4.3e-10 on the passages).  So the
monolithic cases are compared at 1e-8 with the new step, and at 1e-9 with the reference's own
vehicle step rebuilt here (:func:`direct_vehicle_step`, the formula of the reference commit),
which isolates what the compiled loop changes: measured 7.1e-13 (default run) to 2.4e-12.
"""
import json
from pathlib import Path

import numpy as np
import pytest

from railjoint import scenario
from railjoint.results import summary as summaries
from railjoint.solvers import monolithic
from railjoint.solvers.cosim import master as cosim
from railjoint_vehicle.vehicle import VehicleModel

REFERENCE = json.loads((Path(__file__).parents[1] / "data" / "reference.json").read_text())
CASES = sorted(REFERENCE["cases"])


def direct_vehicle_step(mass, damping, stiffness, load, h):
    """The reference commit's vehicle step matrix ``[A, b, W]``: ``u1 = K_eff^-1 (g - B F + M (4/h^2
    u0 + 4/h v0 + a0) + C (2/h u0 + v0))``, then a1 and v1 from it (composed directly)."""
    n = mass.shape[0]
    inverse = np.linalg.inv(stiffness + 2.0 / h * damping + 4.0 / h**2 * mass)
    eye, zero = np.eye(n), np.zeros((n, n))
    a_u = inverse @ np.hstack([4.0 / h**2 * mass + 2.0 / h * damping, 4.0 / h * mass + damping, mass])
    b_u, w_u = inverse @ load, -inverse[:, [3, 4]]
    a_a = 4.0 / h**2 * (a_u - np.hstack([eye, zero, zero])) - np.hstack([zero, 4.0 / h * eye, eye])
    b_a, w_a = 4.0 / h**2 * b_u, 4.0 / h**2 * w_u
    a_v = np.hstack([zero, eye, 0.5 * h * eye]) + 0.5 * h * a_a
    b_v, w_v = 0.5 * h * b_a, 0.5 * h * w_a
    return np.ascontiguousarray(np.hstack([np.vstack([a_u, a_v, a_a]),
                                           np.concatenate([b_u, b_v, b_a])[:, None],
                                           np.vstack([w_u, w_v, w_a])]))


def run(name, fmus):
    case = REFERENCE["cases"][name]
    solver = name.split("/")[1]
    s = scenario.load(None, case["overrides"] + [f'simulation.solver="{solver}"'])
    result = (monolithic.run(s, progress=False) if solver == "monolithic"
              else cosim.run(s, fmus, progress=False))
    return case, result, summaries.summarize(result, s)


def compare(case, result, summary, rel):
    p0 = result.static_wheel_load
    assert len(result.iterations) == case["steps"]
    for wheel, expected in zip(summary["wheels"], case["wheels"]):
        for key, value in expected.items():
            if value is None:
                assert wheel.get(key) is None, key
            else:
                assert wheel[key] == pytest.approx(value, rel=rel, abs=rel * p0), key
    stride = REFERENCE["stride"]
    for column in ("F1", "F2"):
        got, expected = result.columns[column][::stride], np.array(case[column])
        np.testing.assert_allclose(got, expected, rtol=rel, atol=rel * p0, err_msg=column)


@pytest.mark.parametrize("name", CASES)
def test_results_equal_the_reference(name, fmus):
    case, result, summary = run(name, fmus)
    compare(case, result, summary, 1e-9 if name.endswith("/cosim") else 1e-8)


@pytest.mark.parametrize("name", [c for c in CASES if c.endswith("/monolithic")])
def test_monolithic_with_the_reference_vehicle_step_equals_it_to_round_off(name, fmus,
                                                                           monkeypatch):
    original = VehicleModel.newmark

    def direct(self, h):
        step = original(self, h)
        loads = self.gravity
        step.matrix = direct_vehicle_step(self.mass, self.damping, self.stiffness, loads, h)
        return step
    monkeypatch.setattr(VehicleModel, "newmark", direct)
    case, result, summary = run(name, fmus)
    compare(case, result, summary, 1e-9)
