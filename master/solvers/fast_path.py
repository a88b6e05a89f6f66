"""The iterative coupling's first iterate, compiled: macro steps run on the FMUs' FMI C functions.

93 % of the default run's macro steps converge at their first coupling iterate.  For those,
:func:`first_iterates` does in compiled code (numba) exactly what
:meth:`railjoint.solvers.coupling.Iterative.step` and :meth:`railjoint.solvers.cosim.CoupledFmus.row`
do in Python: the same FMI calls in the same order with the same values, the same predictor
(:func:`railjoint.helpers.predict_force`, compiled from its source) and the same residual test,
so the results are bit-identical (``tests/solvers/test_fast_path.py``).  The Python master keeps
every other case: a step that needs a second iterate, any FMI status worse than fmi2Warning
(raised as today's :class:`~railjoint.solvers.slave.SlaveError`), every other scheme and FMUs
not built by pythonfmu.

The FMI functions are called through their addresses (``int64``, from the ``ctypes.PyDLL``
handle of :meth:`railjoint.solvers.slave.Slave.fmi_function_addresses`) by small numba
intrinsics that cast the address to the function's C pointer type and call it (LLVM ``inttoptr``
+ ``call``): no ctypes or first-class function objects in the compiled signature, so the loop
also compiles ahead of time (:data:`AOT`, :mod:`railjoint_track.aot`: :func:`compiled` is the
module's function when it is built, so a co-simulated run imports no numba; ``njit`` and
``intrinsic`` are railjoint_track.aot's, deferred until numba is needed). The loop holds the GIL
(numba's default), as the PyDLL path does: right for pythonfmu FMUs, which run Python; a native
FMU may call back from another thread, so it never comes here. The values go through the
master's own ctypes buffers of the contract batches
(:meth:`railjoint.solvers.slave.Batch.arrays`, numpy views sharing their memory), so after a
return the Python side reads the same last values it would have read itself.
"""
import ctypes

import numpy as np
from llvmlite import ir
from railjoint_track import aot, kernel_cache
from railjoint_track.aot import intrinsic, njit

from .. import helpers

#: Compiled code of these files is inlined into this module's cached loop (kernel_cache).
KERNEL_SOURCES = (kernel_cache.__file__, helpers.__file__)

#: The FMI functions the loop calls, in the column order of its ``functions`` table.
FUNCTIONS = ("fmi2GetFMUstate", "fmi2SetReal", "fmi2DoStep", "fmi2GetReal", "fmi2FreeFMUstate")
GET_STATE, SET_REAL, DO_STEP, GET_REAL, FREE_STATE = range(len(FUNCTIONS))
#: Rows of the ``functions`` table and ``components``: the slaves.
VEHICLE, TRACK, CONTACT = range(3)
#: How :func:`first_iterates` returned: all steps done, a step needs another iterate, an FMI call failed.
DONE, ITERATE, FAILED = range(3)
#: The contract batches, in the order of the ``refs`` and ``values`` tuples.
BATCHES = ("vehicle_forces", "vehicle_outputs", "track_inputs", "track_outputs", "contact_inputs",
           "contact_forces")
FMI2_WARNING = 1  # worse statuses fail (Slave.check)
FMI2_FALSE = 0    # noSetFMUStatePriorToCurrentPoint: the step may be rolled back

_I32 = ir.IntType(32)
_VOID_P = ir.IntType(8).as_pointer()
_predict = njit(helpers.predict_force)


def _integers(*arguments) -> bool:
    """Whether all numba types are integers (addresses, sizes, flags): the intrinsics refuse others."""
    from numba import types  # typing runs only while numba compiles (railjoint_track.aot)
    return all(isinstance(argument, types.Integer) for argument in arguments)


def _call_address(builder, address, return_type, argument_types, arguments):
    """LLVM: cast the integer ``address`` to a pointer to ``return_type(argument_types)``, call it."""
    function_type = ir.FunctionType(return_type, argument_types)
    return builder.call(builder.inttoptr(address, function_type.as_pointer()), arguments)


@intrinsic
def _state_call(typingctx, function, component, state):
    """``fmi2Status function(fmi2Component, fmi2FMUstate*)`` at address ``function``:
    fmi2GetFMUstate, fmi2FreeFMUstate (``state``: the address of the ``void*`` slot)."""
    from numba import types
    if not _integers(function, component, state):
        return None

    def codegen(context, builder, signature, args):
        address, c, s = args
        return _call_address(builder, address, _I32, [_VOID_P, _VOID_P],
                             [builder.inttoptr(c, _VOID_P), builder.inttoptr(s, _VOID_P)])
    return types.int32(function, component, state), codegen


@intrinsic
def _reals_call(typingctx, function, component, refs, size, values):
    """``fmi2Status function(fmi2Component, const fmi2ValueReference*, size_t, fmi2Real*)`` at
    address ``function``: fmi2SetReal, fmi2GetReal (``refs``, ``values``: buffer addresses)."""
    from numba import types
    if not _integers(function, component, refs, size, values):
        return None

    def codegen(context, builder, signature, args):
        address, c, r, n, v = args
        i64 = ir.IntType(64)
        return _call_address(builder, address, _I32, [_VOID_P, _I32.as_pointer(), i64, ir.DoubleType().as_pointer()],
                             [builder.inttoptr(c, _VOID_P), builder.inttoptr(r, _I32.as_pointer()),
                              n, builder.inttoptr(v, ir.DoubleType().as_pointer())])
    return types.int32(function, component, refs, types.int64, values), codegen  # size_t: 64 bits


@intrinsic
def _do_step_call(typingctx, function, component, time, step, no_set_prior):
    """``fmi2Status fmi2DoStep(fmi2Component, fmi2Real, fmi2Real, fmi2Boolean)`` at address ``function``."""
    from numba import types
    if not (_integers(function, component, no_set_prior) and time == step == types.float64):
        return None

    def codegen(context, builder, signature, args):
        address, c, t, h, flag = args
        return _call_address(builder, address, _I32, [_VOID_P, ir.DoubleType(), ir.DoubleType(), _I32],
                             [builder.inttoptr(c, _VOID_P), t, h, builder.trunc(flag, _I32)])
    return types.int32(function, component, time, step, types.int64), codegen  # truncated: fmi2Boolean


@njit(cache=True)
def _reals(functions, components, slave, which, refs, values):
    """fmi2SetReal or fmi2GetReal (``which``) of the buffer ``values`` at value references ``refs``."""
    return _reals_call(functions[slave, which], components[slave], np.int64(refs.ctypes.data),
                       np.int64(refs.size), np.int64(values.ctypes.data))


@njit(cache=True)
def first_iterates(functions, components, refs, values, states, accepted, data, iterations, start, stop,
                   h, tolerance, shift, phase_start):
    """Macro steps ``start .. stop - 1`` of the iterative scheme for as long as each converges at
    its first iterate; returns ``(n, how, slave, function, status)``.

    Per step ``n`` (``t = (n + shift) h``; ``shift`` and ``phase_start``, the macro step this step
    size started at, are 0 but after a coarse approach), as
    :meth:`~railjoint.solvers.coupling.Iterative.step` with
    :meth:`~railjoint.solvers.cosim.CoupledFmus.step`:

    1. ``fmi2GetFMUstate`` of the vehicle, then the track, into ``states[0]``, ``states[1]``;
    2. ``F = predict_force`` of each wheel from ``accepted`` (3 x 2, the last three accepted
       forces, newest last) with ``n - phase_start`` steps accepted;
    3. vehicle ``F1, F2 = F``, ``fmi2DoStep(t, h)``, read ``x1, x2, zw1, zw2``; track
       ``x1, x2, F1, F2``, ``fmi2DoStep(t, h)``, read its outputs; contact
       ``x1, x2, zw1, zw2, zr1, zr2``, read ``F~1, F~2, irr1, irr2``;
    4. if ``max |F~ - F| <= tolerance`` [N]: free both states, shift ``F~`` into ``accepted``,
       write ``data[n + 1]`` (the :data:`~railjoint.results.run.COLUMNS` row at ``t + h``, NaN
       load columns when the track has none), ``iterations[n] = 1``, next step.

    Returns ``(stop, DONE, ...)`` when all are done; ``(n, ITERATE, ...)`` at a step that did not
    converge, with its saved states in ``states`` (not freed), ``F`` in the vehicle-forces buffer
    and ``F~`` in the contact-forces one: the caller goes on from its second iterate;
    ``(n, FAILED, slave, function, status)`` at the first call with a status worse than
    fmi2Warning (the step's states, as in the Python path, are left as they are).
    ``values`` are the buffers of :data:`BATCHES`, ``refs`` their value references.
    """
    forces, vehicle_out, track_in, track_out, contact_in, contact_out = values
    r_forces, r_vehicle_out, r_track_in, r_track_out, r_contact_in, r_contact_out = refs
    state_slots = np.int64(states.ctypes.data)  # the two void* slots, 8 bytes each
    columns = data.shape[1]
    for n in range(start, stop):
        t = (n + shift) * h
        for slave in range(VEHICLE, TRACK + 1):  # a range, not a tuple: compiles in a third of the time
            status = _state_call(functions[slave, GET_STATE], components[slave], state_slots + 8 * slave)
            if status > FMI2_WARNING:
                return n, FAILED, slave, GET_STATE, status
        forces[0] = _predict(accepted[0, 0], accepted[1, 0], accepted[2, 0], n - phase_start)
        forces[1] = _predict(accepted[0, 1], accepted[1, 1], accepted[2, 1], n - phase_start)
        status = _reals(functions, components, VEHICLE, SET_REAL, r_forces, forces)
        if status > FMI2_WARNING:
            return n, FAILED, VEHICLE, SET_REAL, status
        status = _do_step_call(functions[VEHICLE, DO_STEP], components[VEHICLE], t, h, FMI2_FALSE)
        if status > FMI2_WARNING:
            return n, FAILED, VEHICLE, DO_STEP, status
        status = _reals(functions, components, VEHICLE, GET_REAL, r_vehicle_out, vehicle_out)
        if status > FMI2_WARNING:
            return n, FAILED, VEHICLE, GET_REAL, status
        track_in[0], track_in[1], track_in[2], track_in[3] = vehicle_out[0], vehicle_out[1], forces[0], forces[1]
        status = _reals(functions, components, TRACK, SET_REAL, r_track_in, track_in)
        if status > FMI2_WARNING:
            return n, FAILED, TRACK, SET_REAL, status
        status = _do_step_call(functions[TRACK, DO_STEP], components[TRACK], t, h, FMI2_FALSE)
        if status > FMI2_WARNING:
            return n, FAILED, TRACK, DO_STEP, status
        status = _reals(functions, components, TRACK, GET_REAL, r_track_out, track_out)
        if status > FMI2_WARNING:
            return n, FAILED, TRACK, GET_REAL, status
        for i in range(4):  # element loops, not slices: slices cost seconds of compilation
            contact_in[i] = vehicle_out[i]
        contact_in[4], contact_in[5] = track_out[0], track_out[1]
        status = _reals(functions, components, CONTACT, SET_REAL, r_contact_in, contact_in)
        if status > FMI2_WARNING:
            return n, FAILED, CONTACT, SET_REAL, status
        status = _reals(functions, components, CONTACT, GET_REAL, r_contact_out, contact_out)
        if status > FMI2_WARNING:
            return n, FAILED, CONTACT, GET_REAL, status
        f1, f2 = contact_out[0], contact_out[1]
        a, b = abs(f1 - forces[0]), abs(f2 - forces[1])
        residual = b if b > a else a  # Python's max(a, b), NaN included
        if not residual <= tolerance:
            return n, ITERATE, 0, 0, 0
        for slave in range(VEHICLE, TRACK + 1):  # a range, not a tuple: compiles in a third of the time
            status = _state_call(functions[slave, FREE_STATE], components[slave], state_slots + 8 * slave)
            if status > FMI2_WARNING:
                return n, FAILED, slave, FREE_STATE, status
        accepted[0, 0], accepted[0, 1] = accepted[1, 0], accepted[1, 1]
        accepted[1, 0], accepted[1, 1] = accepted[2, 0], accepted[2, 1]
        accepted[2, 0], accepted[2, 1] = f1, f2
        row = data[n + 1]
        row[0] = t + h
        row[1], row[2], row[3], row[4] = vehicle_out[0], vehicle_out[1], f1, f2
        row[5], row[6], row[7], row[8] = vehicle_out[2], vehicle_out[3], track_out[0], track_out[1]
        for i in range(2, track_out.size):  # the monitors, then the loads if the track has them
            row[7 + i] = track_out[i]
        for i in range(7 + track_out.size, columns - 2):
            row[i] = np.nan
        row[columns - 2], row[columns - 1] = contact_out[2], contact_out[3]
        iterations[n] = 1
    return stop, DONE, 0, 0, 0


class FirstIterates:
    """:func:`first_iterates` bound to the slaves and contract batches of a
    :class:`~railjoint.solvers.cosim.CoupledFmus` (only when all three FMUs are pythonfmu's)."""

    def __init__(self, system, addresses):
        self.slaves = (system.vehicle, system.track, system.contact)
        self.functions = np.array(addresses, dtype=np.int64)
        self.components = np.array([slave.component for slave in self.slaves], dtype=np.int64)
        arrays = [getattr(system, name).arrays() for name in BATCHES]
        self.refs = tuple(refs for refs, _ in arrays)
        self.values = tuple(values for _, values in arrays)
        self.states = np.zeros(2, dtype=np.int64)

    @classmethod
    def bind(cls, system):
        """The fast path for ``system``, or None when one of its FMUs is not built by pythonfmu."""
        addresses = [slave.fmi_function_addresses(FUNCTIONS)
                     for slave in (system.vehicle, system.track, system.contact)]
        return None if None in addresses else cls(system, addresses)

    def run(self, start: int, stop: int, h: float, tolerance: float, accepted, data, iterations,
            shift: int = 0, phase_start: int = 0):
        """:func:`first_iterates` over steps ``start .. stop - 1`` (step n from ``(n + shift) h``,
        this step size since step ``phase_start``);
        returns ``(n, pending)``:
        ``n`` the first step not done and ``pending`` None when all are, else the step's saved
        states (vehicle, track), its forces ``F`` and the contact's answer ``F~`` at its first
        iterate.  A failed FMI call raises the slave's :class:`~railjoint.solvers.slave.SlaveError`."""
        n, how, slave, function, status = compiled()(
            self.functions, self.components, self.refs, self.values, self.states, accepted, data,
            iterations, start, stop, h, tolerance, shift, phase_start)
        if how == FAILED:
            self.slaves[slave].check(status, FUNCTIONS[function])
            raise AssertionError(f"status {status} of {FUNCTIONS[function]} is not a failure")
        if how == DONE:
            return n, None
        forces, result = self.values[0], self.values[-1]
        states = tuple(ctypes.c_void_p(int(address)) for address in self.states)
        return n, (states, (float(forces[0]), float(forces[1])), (float(result[0]), float(result[1])))


def warm() -> None:
    """Compile :func:`first_iterates` (or load it from the kernel cache) for the argument types
    :class:`FirstIterates` passes, without an FMU (zero steps): for a sweep, before its workers
    start (cold, about 1.5 s)."""
    refs = tuple(np.zeros(1, dtype=np.uint32) for _ in BATCHES)
    values = tuple(np.zeros(1) for _ in BATCHES)
    compiled()(np.zeros((3, len(FUNCTIONS)), dtype=np.int64), np.zeros(3, dtype=np.int64), refs, values,
                   np.zeros(2, dtype=np.int64), np.zeros((3, 2)), np.zeros((1, 1)), np.ones(0, dtype=np.int32),
                   0, 0, 1.0, 1.0, 0, 0)


# The loop's argument types for the ahead-of-time build (railjoint_track.aot's type language): what
# FirstIterates.run passes.  A call that does not match runs on the JIT (with a warning).
_BUFFERS = ("u4[::1]",) * len(BATCHES), ("f8[::1]",) * len(BATCHES)   # refs, values
SIGNATURE = (("i8[:, ::1]", "i8[::1]", *_BUFFERS, "i8[::1]", "f8[:, ::1]", "f8[:, ::1]", "i4[::1]",
              "i8", "i8", "f8", "f8", "i8", "i8"), ("i8", "i8", "i8", "i8", "i8"))
#: :func:`first_iterates` compiled ahead of time (one variant: 0).
AOT = aot.KernelSet("fastpath", __name__, [__file__, *KERNEL_SOURCES], (0,), {"first_iterates": SIGNATURE},
                    lambda variant: {"first_iterates": first_iterates}, unremembered=("first_iterates",))
_COMPILED = {}


def compiled():
    """:func:`first_iterates` from the ahead-of-time module when it is built (or can be built
    now), else numba's JIT (``.ahead_of_time`` says which)."""
    def aot_or_jit():
        entries = AOT.entries(0, lambda name: first_iterates)
        if not entries:
            aot.materialize()  # first_iterates the dispatcher, not the deferred kernel
        return entries["first_iterates"] if entries else first_iterates
    return AOT.remembered(_COMPILED, "first_iterates", aot_or_jit)
