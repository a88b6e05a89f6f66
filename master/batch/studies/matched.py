"""Fair comparisons of track variants: a three-layer track at a two-layer track's static point
stiffness (issue 10).

The three-layer track (pad, sleeper, ballast mass, subgrade) is statically softer than the
two-layer one (103.8 against 144.2 MN/m over the central sleeper with the defaults), so comparing
them as given mixes a stiffness change with the ballast mass.  :func:`matched_three_layer` scales
``track.ballast_stiffness`` and ``track.subgrade_stiffness`` by one common factor (the pad, the
masses, the shear coupling and all dampers stay) until the static point stiffness over the
central sleeper equals a target, found by bisection on the factor (the stiffness grows
monotonically with it) to 1e-6 relative.
"""
import math

from railjoint_track.model import TrackModel

from ... import scenario

#: The three-layer track's keys scaled together.
SCALED = ("ballast_stiffness", "subgrade_stiffness")


def static_point_stiffness(s: dict, position: float | None = None) -> float:
    """Static rail stiffness [N/m] under a point load at ``position`` [m] (default the
    scenario's ``track.monitor_position``, the central sleeper): ``1 / w(x)`` for a unit load."""
    x = s["track"]["monitor_position"] if position is None else position
    model = TrackModel(scenario.track_parameters(s))
    model.set_static([x], [1.0])
    return 1.0 / model.rail_displacement(x)


def scaled(s: dict, factor: float) -> dict:
    """``s`` with :data:`SCALED` times ``factor``."""
    out = scenario.to_dict(s)
    for key in SCALED:
        out["track"][key] = s["track"][key] * factor
    return out


def matched_three_layer(s: dict, target: float, tolerance: float = 1e-6) -> tuple[dict, float]:
    """The three-layer scenario ``s`` with its ballast and subgrade stiffness scaled so that its
    static point stiffness is ``target`` [N/m]; returns ``(scenario, factor)``."""
    if s["track"]["layers"] != 3:
        raise ValueError("matched_three_layer needs a three-layer scenario")
    low, high = 1e-3, 1e3
    if not static_point_stiffness(scaled(s, low)) < target < static_point_stiffness(scaled(s, high)):
        raise ValueError(f"no ballast/subgrade scaling in {low:g}-{high:g} reaches {target:.4g} N/m")
    while high / low > 1.0 + tolerance:
        mid = math.sqrt(low * high)
        if static_point_stiffness(scaled(s, mid)) < target:
            low = mid
        else:
            high = mid
    factor = math.sqrt(low * high)
    return scaled(s, factor), factor
