"""The co-simulation master: three FMUs coupled through the contact forces at each macro step.

Iterative scheme (``simulation.coupling = "iterative"``), per macro step ``[t, t + h]``:

1. save the vehicle and track states (``fmi2GetFMUstate``);
2. predict the end-of-step contact forces ``F`` (quadratic extrapolation of accepted steps);
3. step vehicle and track with ``F``, read the wheel and rail displacements, evaluate the
   (stateless, direct-feedthrough) contact FMU: ``F~ = H(F)``;
4. if ``max |F~ - F| <= tolerance * P0`` accept the step, else restore both states, update
   ``F`` with the accelerator (IQN-ILS or Aitken) and repeat, at most ``max_iterations`` times.

Both FMUs integrate with the average-acceleration Newmark scheme, implicit in the end-of-step
forces, so the converged co-simulation is the monolithic solution up to the tolerance.

Explicit scheme (``"explicit"``): step vehicle and track once with the forces of the previous
communication point, then evaluate the contact: one evaluation per step, first-order in h.

Jacobi scheme (``"jacobi"``): what generic fixed-step FMI tools (libcosim, ecos) do with these
FMUs: all step in parallel from the values exchanged at the previous communication point, so
over ``[t_k, t_k + h]`` vehicle and track take the contact force of the state at ``t_{k-1}`` and
the track the wheel positions at ``t_k``.  The force arrives ``2h`` after its state, one step
later than in the explicit scheme, which makes P1 come out high (README, "Other FMI tools",
gives the measured numbers).  For comparing with such tools, not for results.

The schemes are objects with ``step(n, h)`` and ``advance`` in :mod:`railjoint.solvers.coupling`.

Initialization puts the coupled system in static equilibrium under gravity at t = 0: the track
deflects under the static wheel loads ``P0`` (from the vehicle FMU), the wheels sit
``G P0^(2/3)`` (the Hertz compression, contract law) below the rail surface, and the vehicle
starts in equilibrium above them.
"""
import time as clock
from contextlib import contextmanager

import numpy as np

from .contract import REQUIRED, TRACK_LOAD_OUTPUTS, parameters
from .coupling import SCHEMES
from ..errors import ContractError, SlaveError
from ..results.run import COLUMNS, FORCES, RunResult
from ..scenario import track_fmu
from .progress import PROGRESS_EVERY, progress_bar
from .slave import Slave

KINDS = ("vehicle", "track", "contact")
TRACK_OUTPUTS = ("zr1", "zr2", "z_rail_mon", "a_rail_mon", "z_sleeper_mon", "a_sleeper_mon")
#: The track FMU's running maxima of the loads (:data:`railjoint.solvers.contract.TRACK_LOAD_OUTPUTS`).
TRACK_PEAKS = ("max_pad_force", "max_pad_force_sleeper", "max_support_force",
               "max_support_force_sleeper")


class CoupledFmus:
    """The three slaves with the batched transfers of one coupling evaluation."""

    def __init__(self, slaves: dict):
        self.vehicle, self.track, self.contact = (slaves[k] for k in KINDS)
        self.vehicle_forces = self.vehicle.batch(("F1", "F2"))
        self.vehicle_outputs = self.vehicle.batch(("x1", "x2", "zw1", "zw2"))
        self.track_inputs = self.track.batch(("x1", "x2", "F1", "F2"))
        #: the optional load outputs this track FMU has (a user's may lack them: NaN columns)
        self.has_loads = all(name in self.track.variables for name in TRACK_LOAD_OUTPUTS)
        loads = ("pad_force_mon", "support_force_mon") if self.has_loads else ()
        self.track_outputs = self.track.batch(TRACK_OUTPUTS + loads)
        self.track_peaks = self.track.batch(TRACK_PEAKS) if self.has_loads else None
        self.contact_inputs = self.contact.batch(("x1", "x2", "zw1", "zw2", "zr1", "zr2"))
        self.contact_forces = self.contact.batch(("F1", "F2", "irr1", "irr2"))

    def initialize(self, scenario: dict, start: float, stop: float) -> tuple[float, np.ndarray]:
        """Static equilibrium under gravity; returns ``P0`` and the first time-series row."""
        for kind, slave in zip(KINDS, (self.vehicle, self.track, self.contact)):
            slave.set_parameters(parameters(kind, scenario, slave.variables))
            slave.setup(start, stop)
        p0 = self.vehicle.batch(("static_wheel_load",)).get()[0]
        x1, x2 = self.vehicle.batch(("x1", "x2")).get()
        self.track.set_parameters({"initial_F1": p0, "initial_F2": p0})
        self.track_inputs.set((x1, x2, p0, p0))
        self.track.exit_initialization()
        zr1, zr2 = self.track_outputs.get()[:2]
        self.contact_inputs.set((x1, x2, 0.0, 0.0, zr1, zr2))
        irr1, irr2 = self.contact.batch(("irr1", "irr2")).get()
        compression = scenario["contact"]["hertz_constant"] * p0 ** (2.0 / 3.0)
        wheels = (zr1 + irr1 + compression, zr2 + irr2 + compression)
        self.vehicle.set_parameters({"initial_zw1": wheels[0], "initial_zw2": wheels[1]})
        self.vehicle_forces.set((p0, p0))
        self.vehicle.exit_initialization()
        self.contact.exit_initialization()
        self.vehicle_outputs.get()
        forces = self.evaluate_contact()
        return p0, self.row(start, forces)

    def evaluate_contact(self):
        """Feed the wheel and rail displacements last read to the contact FMU; its forces."""
        x1, x2, zw1, zw2 = self.vehicle_outputs.values
        zr1, zr2 = self.track_outputs.values[:2]
        self.contact_inputs.set((x1, x2, zw1, zw2, zr1, zr2))
        return self.contact_forces.get()[:2]

    def step(self, time: float, step: float, forces, may_roll_back: bool):
        """Step vehicle and track with end-of-step ``forces``; the contact forces that result."""
        self.vehicle_forces.set(forces)
        self.vehicle.do_step(time, step, may_roll_back)
        x1, x2 = self.vehicle_outputs.get()[:2]
        self.track_inputs.set((x1, x2, forces[0], forces[1]))
        self.track.do_step(time, step, may_roll_back)
        self.track_outputs.get()
        return self.evaluate_contact()

    def row(self, time: float, forces) -> tuple:
        """One time-series row in ``COLUMNS`` order from the latest outputs."""
        x1, x2, zw1, zw2 = self.vehicle_outputs.values
        zr1, zr2, *monitors = self.track_outputs.values
        loads = () if self.has_loads else (np.nan, np.nan)
        irr1, irr2 = self.contact_forces.values[2:]
        return (time, x1, x2, forces[0], forces[1], zw1, zw2, zr1, zr2, *monitors, *loads, irr1, irr2)

    def peaks(self) -> dict | None:
        """The track's running maxima (:data:`TRACK_PEAKS`) now, None without them."""
        if self.track_peaks is None:
            return None
        values = dict(zip(TRACK_PEAKS, self.track_peaks.get()))
        for name in ("max_pad_force_sleeper", "max_support_force_sleeper"):
            values[name] = int(values[name])
        return values


def fmu_files(scenario: dict, fmus: dict) -> dict:
    """``{kind: path}`` of the three FMUs the scenario runs, from the built FMUs ``fmus``
    (``railjoint.tools.build.FMUS`` names): the track chosen by [track] model/layers, or its ``fmu``."""
    name = track_fmu(scenario)
    if not scenario["track"]["fmu"] and name not in fmus:
        raise ContractError(f"no {name} FMU among the FMUs given ({', '.join(fmus)})")
    track = scenario["track"]["fmu"] or fmus[name]
    return {"vehicle": fmus["vehicle"], "track": track, "contact": fmus["contact"]}


@contextmanager
def coupled(files: dict):
    """The three slaves of ``files`` (``{kind: path}``) as :class:`CoupledFmus`; on leaving,
    each is terminated and freed, except one that failed fatally (see :meth:`Slave.close`)."""
    slaves, failed = {}, None
    try:
        for kind in KINDS:
            slaves[kind] = Slave(files[kind], kind, REQUIRED[kind])
        yield CoupledFmus(slaves)
    except SlaveError as error:
        failed = error.label
        raise
    finally:
        for kind, slave in slaves.items():
            slave.close(failed=(kind == failed))


def run(scenario: dict, fmus: dict, progress: bool = True) -> RunResult:
    """Run the scenario's co-simulation with the built FMUs ``fmus`` (``{name: path}``)."""
    with coupled(fmu_files(scenario, fmus)) as system:
        return _simulate(system, scenario, progress)


def _simulate(system: CoupledFmus, scenario: dict, progress: bool) -> RunResult:
    sim = scenario["simulation"]
    h = sim["step"]
    phases, steps = scenario.phases, scenario.steps  # [(first, last, stride)] on the grid N h
    if len(phases) > 1:
        _check_variable_step(system)
    started = clock.perf_counter()
    p0, first = system.initialize(scenario, 0.0, phases[-1][1] * h)
    data = np.empty((steps + 1, len(COLUMNS)))
    data[0] = first
    iterations = np.ones(steps, dtype=np.int32)
    scheme = SCHEMES[sim["coupling"]](system, data[0, FORCES], sim, p0)
    bar = progress_bar(steps, progress)
    try:
        _loop(scheme, data, iterations, phases, h, bar)
    finally:
        bar.close()
    columns = {name: data[:, i] for i, name in enumerate(COLUMNS)}
    return RunResult(columns, iterations, p0, clock.perf_counter() - started, system.peaks())


def _check_variable_step(system: CoupledFmus) -> None:
    """:class:`ContractError` unless every FMU declares ``canHandleVariableCommunicationStepSize``
    (a coarse approach changes the communication step once)."""
    for slave in (system.vehicle, system.track, system.contact):
        if not slave.model_description.coSimulation.canHandleVariableCommunicationStepSize:
            raise ContractError(f"{slave.label} FMU does not declare canHandleVariableCommunicationStepSize, "
                                f"which simulation.approach_step needs (it changes the step once); set "
                                f"simulation.approach_step = 0")


def _loop(scheme, data, iterations, phases, h: float, bar) -> None:
    """The time loop over the ``phases`` of :func:`railjoint.scenario.schedule.boundaries` (``(first,
    last, stride)``: macro steps of ``stride h`` from ``first h`` to ``last h``), in chunks of
    :data:`~railjoint.solvers.progress.PROGRESS_EVERY` macro steps of the coupling ``scheme``
    (:meth:`~railjoint.solvers.coupling.Scheme.advance`: one output row per step); the bar moves,
    and a compiled stretch returns to Python (Ctrl-C), after each chunk."""
    done = 0
    for first, last, stride in phases:
        end = done + (last - first) // stride
        shift = first // stride - done  # macro step n starts at (n + shift) stride h = N h
        scheme.start_phase(done)
        for start in range(done, end, PROGRESS_EVERY):
            stop = min(start + PROGRESS_EVERY, end)
            scheme.advance(start, stop, stride * h, data, iterations, shift)
            bar.update(stop - start)
        done = end
