"""FMI 2.0 co-simulation slave: the two-layer Euler-Bernoulli track (the default track FMU).

Rail of Hermite beam elements on rail pads, sleeper masses and support spring-dampers; a thin
adapter over :class:`railjoint_track.model.TrackModel` (see :mod:`railjoint_track.adapter`).
"""
from railjoint_track.adapter import (COMMON_PARAMETERS, TWO_LAYER_PARAMETERS, TrackSlave,
                                     WHEEL_FEEDTHROUGH, hold_globals, units)

hold_globals(globals())  # pythonfmu 0.7.0 workaround, see railjoint_track.adapter

PARAMETERS = {**COMMON_PARAMETERS, **TWO_LAYER_PARAMETERS}
UNITS = units(PARAMETERS)
FEEDTHROUGH = WHEEL_FEEDTHROUGH  # zr_j on x_j, F_j (local deflection); vr_j on x_j


class RailjointTrack(TrackSlave):
    """Rail (Euler-Bernoulli) on pads, sleeper masses and support springs."""

    description = "Two-layer discretely supported Euler-Bernoulli track with two moving wheel loads"
    beam = "euler-bernoulli"
    layers = 2
    parameters = PARAMETERS
