"""The co-simulation's coupling schemes, one object each with ``step(n, t, h)`` and ``advance``.

Each scheme advances the :class:`~railjoint.solvers.cosim.CoupledFmus` over macro step ``n``
(``[t, t + h]``; ``n`` steps taken before it) and returns the end time, the contact forces there
and the number of coupling iterations it took; ``advance(start, stop, h, data, iterations,
shift)`` runs steps ``start .. stop - 1``, step ``n`` from ``t = (n + shift) h``, and records one
row per step (:meth:`Scheme.advance`).  ``shift`` is 0 for a run in one
step size; after a coarse approach (:mod:`railjoint.schedule`) it puts the fine steps' times on
their grid.

- :class:`Iterative`: save both states, predict the forces, step, evaluate the contact, restore
  and repeat (IQN-ILS or Aitken accelerated) until ``max |F~ - F| <= tolerance * P0``;
- :class:`Explicit`: one pass with the forces of the previous communication point;
- :class:`Jacobi`: all FMUs in parallel from the previous point's values (as generic FMI tools).
"""
import numpy as np

from ...errors import ContractError, CouplingError
from .acceleration import accelerator


def predict_force(oldest: float, previous: float, last: float, accepted: int) -> float:
    """The next contact force from the last accepted ones, clipped at zero (no tension):
    quadratic extrapolation ``3 c - 3 b + a`` with three accepted values, linear ``2 c - b``
    with two, the last value with one (``accepted`` steps so far).  The clip is written as
    Python's ``max(guess, 0.0)`` evaluates it (NaN and -0.0 pass), so that the compiled copies
    (numba: the monolithic loop, the co-simulation's fast path) round the same."""
    if accepted >= 2:
        guess = 3.0 * last - 3.0 * previous + oldest
    elif accepted == 1:
        guess = 2.0 * last - previous
    else:
        guess = last
    return 0.0 if 0.0 > guess else guess


class Scheme:
    """What the schemes share: the time loop over a range of steps."""

    def start_phase(self, n: int) -> None:
        """A new step size from macro step ``n`` on (:mod:`railjoint.schedule`): nothing to forget
        for a scheme with no memory of earlier steps."""

    def advance(self, start: int, stop: int, h: float, data, iterations, shift: int = 0) -> None:
        """Macro steps ``start .. stop - 1`` (step ``n`` from ``t = (n + shift) h``): step ``n``'s
        iterations into ``iterations[n]``, its :meth:`~railjoint.solvers.cosim.CoupledFmus.row`
        into ``data[n + 1]``."""
        for n in range(start, stop):
            time, forces, iterations[n] = self.step(n, (n + shift) * h, h)
            data[n + 1] = self.system.row(time, forces)


class Explicit(Scheme):
    """Step vehicle and track once with the forces of the last point: first order in h."""

    def __init__(self, system, first_forces, simulation: dict, p0: float):
        self.system, self.forces = system, tuple(first_forces)

    def step(self, n: int, t: float, h: float):
        self.forces = self.system.step(t, h, self.forces, may_roll_back=False)
        return t + h, self.forces, 1


class Jacobi(Scheme):
    """Vehicle and track step in parallel from the previous point: over ``[t_k, t_k + h]`` they
    take the contact force of the state at ``t_{k-1}`` (two steps of lag) and the track the wheel
    positions at ``t_k``."""

    def __init__(self, system, first_forces, simulation: dict, p0: float):
        self.system = system
        self.applied = self.current = tuple(first_forces)  # forces of the states at t_{k-1}, t_k

    def step(self, n: int, t: float, h: float):
        system = self.system
        x1, x2 = system.vehicle_outputs.values[:2]
        system.vehicle_forces.set(self.applied)
        system.vehicle.do_step(t, h, False)
        system.track_inputs.set((x1, x2, self.applied[0], self.applied[1]))
        system.track.do_step(t, h, False)
        system.vehicle_outputs.get()
        system.track_outputs.get()
        self.applied, self.current = self.current, tuple(system.evaluate_contact())
        return t + h, self.current, 1


class Iterative(Scheme):
    """Fixed-point iteration on the end-of-step contact forces with state rollback."""

    def __init__(self, system, first_forces, simulation: dict, p0: float):
        for slave in (system.vehicle, system.track):
            if not slave.can_roll_back:
                raise ContractError(f"{slave.label} FMU cannot get and set its state, which iterative "
                                    f'coupling needs; use simulation.coupling = "explicit"')
        self.system = system
        self.tolerance = simulation["tolerance"] * p0
        self.max_iterations = simulation["max_iterations"]
        self.acceleration = accelerator(simulation["acceleration"])
        #: the last three accepted forces (rows, newest last; columns: wheels)
        self.accepted = np.array([tuple(first_forces)] * 3, dtype=float)
        self.simulation = simulation
        self.phase_start = 0  # the macro step the current step size started at

    def start_phase(self, n: int) -> None:
        """A new step size from macro step ``n`` on: the predictor counts the accepted steps from
        there (the last accepted force is the new phase's start value, so its extrapolation
        uses only points one new step apart), and the accelerator forgets the secant columns of
        the old step size (IQN-ILS reuses those of the last accepted steps: a Jacobian of a step
        of H is a poor one for h, measured up to non-convergence at H = 5e-3 s)."""
        self.phase_start = n
        if n:
            self.acceleration = accelerator(self.simulation["acceleration"])

    def step(self, n: int, t: float, h: float):
        """Macro step ``n`` over ``[t, t + h]``: save both states, predict, the first iterate,
        then :meth:`finish`."""
        saved = self.system.vehicle.save(), self.system.track.save()
        forces = self.predict(n)
        return self.finish(n, t, h, saved, forces, self.system.step(t, h, forces, may_roll_back=True))

    def finish(self, n: int, t: float, h: float, saved, forces, result):
        """Macro step ``n`` over ``[t, t + h]`` from its first iterate (``result = H(forces)``,
        states ``saved``): restore, accelerate and repeat until ``max |F~ - F| <= tolerance``,
        then free the saved states and accept; returns the end time, the forces and the
        iterations."""
        vehicle, track = self.system.vehicle, self.system.track
        self.acceleration.start_step()
        f1, f2 = result
        residual = max(abs(f1 - forces[0]), abs(f2 - forces[1]))
        k = 1
        while not residual <= self.tolerance:
            forces = self.acceleration.next(forces, (f1, f2))
            if k == self.max_iterations:
                raise CouplingError(
                    f"coupling did not converge at t = {t + h:.6g} s: contact force residual "
                    f"{residual:.4g} N after {self.max_iterations} iterations (tolerance "
                    f"{self.tolerance:.4g} N = simulation.tolerance x static wheel load); raise "
                    f"simulation.max_iterations or reduce simulation.step")
            vehicle.restore(saved[0])
            track.restore(saved[1])
            f1, f2 = self.system.step(t, h, forces, may_roll_back=True)
            residual = max(abs(f1 - forces[0]), abs(f2 - forces[1]))
            k += 1
        vehicle.discard(saved[0])
        track.discard(saved[1])
        self.accepted[:2] = self.accepted[1:]
        self.accepted[2] = f1, f2
        return t + h, (f1, f2), k

    def predict(self, n: int) -> tuple:
        """Both wheels' forces at the end of macro step ``n`` extrapolated from the last three
        accepted ones (:func:`railjoint.helpers.predict_force`; ``n - phase_start`` steps
        accepted at this step size so far)."""
        (a1, a2), (b1, b2), (c1, c2) = self.accepted.tolist()
        accepted = n - self.phase_start
        return (predict_force(a1, b1, c1, accepted), predict_force(a2, b2, c2, accepted))


#: The schemes by ``simulation.coupling``.
SCHEMES = {"iterative": Iterative, "explicit": Explicit, "jacobi": Jacobi}
