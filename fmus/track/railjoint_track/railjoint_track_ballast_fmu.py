"""FMI 2.0 co-simulation slave: the three-layer track, with a ballast mass under each sleeper.

Euler-Bernoulli rail on pads and sleeper masses; under each sleeper a ballast mass on the
subgrade, with optional shear coupling between neighbouring ballast masses (Zhai's model).  A
thin adapter over :class:`railjoint_track.model.TrackModel` (see :mod:`railjoint_track.adapter`).
"""
from railjoint_track.adapter import (COMMON_PARAMETERS, THREE_LAYER_PARAMETERS, TrackSlave,
                                     WHEEL_FEEDTHROUGH, hold_globals, units)

hold_globals(globals())  # pythonfmu 0.7.0 workaround, see railjoint_track.adapter

PARAMETERS = {**COMMON_PARAMETERS, **THREE_LAYER_PARAMETERS}
UNITS = units(PARAMETERS)
FEEDTHROUGH = WHEEL_FEEDTHROUGH  # zr_j on x_j, F_j (local deflection); vr_j on x_j


class RailjointTrackBallast(TrackSlave):
    """Rail (Euler-Bernoulli) on pads, sleepers, ballast masses and subgrade springs."""

    description = "Three-layer (ballast mass) discretely supported track with two moving wheel loads"
    beam = "euler-bernoulli"
    layers = 3
    parameters = PARAMETERS
