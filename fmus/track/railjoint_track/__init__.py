"""Discretely supported track: Euler-Bernoulli or Timoshenko rail on two or three support layers
(plain numpy/scipy, no FMI; the FMU adapter is :mod:`railjoint_track.adapter`)."""
from pathlib import Path


def __getattr__(name):
    """``railjoint_track.kernels``: imported from its content-keyed copy
    (:func:`railjoint_track.jit_cache.load`), so that every copy of this package shares numba's
    cache of it (PEP 562: ``from railjoint_track import kernels`` comes here)."""
    if name == "kernels":
        from .jit_cache import load
        return load(f"{__name__}.kernels", Path(__file__).with_name("kernels.py"),
                    what="the track kernels", seconds=20)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


from .track import (TrackMesh, TrackModel, TrackParameters, assemble, check_track_parameters,  # noqa: E402
                    upper_band)

__all__ = ["TrackMesh", "TrackModel", "TrackParameters", "assemble", "check_track_parameters",
           "upper_band"]
