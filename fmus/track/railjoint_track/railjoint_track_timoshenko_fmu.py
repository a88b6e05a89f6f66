"""FMI 2.0 co-simulation slave: a Timoshenko rail on the two-layer support.

The rail has shear deformation and rotary inertia (``rail_shear_modulus``,
``rail_shear_coefficient``, ``rail_area``); pads, sleepers and supports as in the default track.
A thin adapter over :class:`railjoint_track.model.TrackModel` (see :mod:`railjoint_track.adapter`).
"""
from railjoint_track.adapter import (COMMON_PARAMETERS, TIMOSHENKO_PARAMETERS, TWO_LAYER_PARAMETERS,
                                     TrackSlave, WHEEL_FEEDTHROUGH, hold_globals, units)

hold_globals(globals())  # pythonfmu 0.7.0 workaround, see railjoint_track.adapter

PARAMETERS = {**COMMON_PARAMETERS, **TIMOSHENKO_PARAMETERS, **TWO_LAYER_PARAMETERS}
UNITS = units(PARAMETERS)
FEEDTHROUGH = WHEEL_FEEDTHROUGH  # zr_j on x_j, F_j (local deflection); vr_j on x_j


class RailjointTrackTimoshenko(TrackSlave):
    """Rail (Timoshenko) on pads, sleeper masses and support springs."""

    description = "Two-layer discretely supported Timoshenko track with two moving wheel loads"
    beam = "timoshenko"
    layers = 2
    parameters = PARAMETERS
