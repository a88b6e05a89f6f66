"""FMI 2.0 co-simulation slave: a Timoshenko rail on the three-layer (ballast mass) support.

The rail has shear deformation and rotary inertia; under each sleeper a ballast mass on the
subgrade, with optional shear coupling between neighbouring ballast masses (Zhai's model).  A
thin adapter over :class:`railjoint_track.model.TrackModel` (see :mod:`railjoint_track.adapter`).
"""
from railjoint_track.adapter import (COMMON_PARAMETERS, THREE_LAYER_PARAMETERS, TIMOSHENKO_PARAMETERS,
                                     TrackSlave, WHEEL_FEEDTHROUGH, hold_globals, units)

hold_globals(globals())  # pythonfmu 0.7.0 workaround, see railjoint_track.adapter

PARAMETERS = {**COMMON_PARAMETERS, **TIMOSHENKO_PARAMETERS, **THREE_LAYER_PARAMETERS}
UNITS = units(PARAMETERS)
FEEDTHROUGH = WHEEL_FEEDTHROUGH  # zr_j on x_j, F_j (local deflection); vr_j on x_j


class RailjointTrackTimoshenkoBallast(TrackSlave):
    """Rail (Timoshenko) on pads, sleepers, ballast masses and subgrade springs."""

    description = "Three-layer (ballast mass) discretely supported Timoshenko track, two moving wheels"
    beam = "timoshenko"
    layers = 3
    parameters = PARAMETERS
