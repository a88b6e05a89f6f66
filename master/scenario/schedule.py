"""The macro steps of a run: ``simulation.step`` throughout, or a coarse approach step first.

With ``simulation.approach_step = H > 0`` (off by default: 0) the run takes macro steps of H
from t = 0 until :data:`FINE_LEAD` (10 ms) before the leading wheel reaches the first change
of the rail (:func:`first_feature`), and the fine step h from there to the end.  H must be a
whole multiple ``k >= 2`` of h, so every macro-step boundary lies on the fine grid ``t_N = N
h``: the approach takes the boundaries ``N = 0, k, 2k, ..., n_a k`` and the rest of the run
every ``N`` up to the last, ``round(duration / h)``.  Both solvers take the step of each phase
(the FMUs get the phase's ``communicationStepSize``: the track refactors its effective
stiffness once at the switch); the results hold one row per macro step, so their time column
is ``N h`` of the steps taken: coarse rows first, uniform rows of h from the switch on, and
the P1/P2 windows (which start after the switch) are on the uniform part.

What the approach leaves out: the level rail before the dip carries no excitation but the
sleeper passing (V / sleeper spacing, 46 Hz at 100 km/h) and the static start's settling, both
far below the Nyquist frequency of a 1e-4 s step; a random irregularity excites the approach,
so the two are refused together.  The coarse step must still meet the lagged coupling's
stability limits (:mod:`railjoint.scenario.limits`); the P1 resolution limit concerns the fine step.
"""
import math

from ..errors import ScenarioError

#: The fine step starts this long [s] before the leading wheel reaches the dip.
FINE_LEAD = 0.010
#: How far H / h may be from a whole number (relative), for decimal step sizes.
MULTIPLE_TOLERANCE = 1e-9


def first_feature(s, points=None) -> float:
    """Position [m] of the first change of the rail a wheel meets: the joint centre (a step, a
    structural joint) or, if earlier, the dip's start (a quadratic or cosine dip of length L
    centred on ``joint.position``, a measured profile's first point), a wheel radius earlier
    with the rigid-wheel filter (the wheel meets a raised point that far ahead, at most), and
    one sleeper spacing before a sleeper that differs (a hanging sleeper's void closes under the
    wheel's deflection bowl).  ``points``: the measured profile's (s, irr)."""
    joint, track, contact = s["joint"], s["track"], s["contact"]
    start = joint["position"]
    if joint["shape"] == "measured" and points is not None:
        start = min(start, joint["position"] + float(points[0][0]))
    elif joint["depth"] > 0.0:
        start = joint["position"] - 0.5 * joint["length"]
    if contact["wheel_filter"]:
        start -= contact["wheel_radius"]
    for sleeper in track.get("sleeper", []):
        start = min(start, sleeper["index"] * track["sleeper_spacing"] - track["sleeper_spacing"])
    return start


def ratio(s: dict) -> int:
    """``k = H / h``, the fine steps in one approach step (1: no approach step)."""
    sim = s["simulation"]
    if not sim["approach_step"]:
        return 1
    return int(round(sim["approach_step"] / sim["step"]))


def check(s: dict) -> None:
    """Raise :class:`ScenarioError` for an approach step the run cannot take."""
    sim = s["simulation"]
    approach, h = sim["approach_step"], sim["step"]
    if not approach:
        return
    k = approach / h
    if round(k) < 2 or abs(k - round(k)) > MULTIPLE_TOLERANCE * k:
        raise ScenarioError(
            f"simulation.approach_step must be 0 (off) or a whole multiple >= 2 of simulation.step "
            f"({h!r} s), e.g. {2 * h:g} or {5 * h:g} s; got {approach!r}")
    if s["irregularity"]["spectrum"] != "none":
        raise ScenarioError(
            "simulation.approach_step must be 0 with a random track irregularity "
            f'(irregularity.spectrum = "{s["irregularity"]["spectrum"]}"): the irregularity '
            "excites the approach, which the coarse step would not resolve")


def boundaries(s, points=None) -> list[tuple[int, int, int]]:
    """The run's phases as ``(first, last, stride)`` on the fine grid ``t_N = N h``: macro steps
    from ``t_first`` to ``t_last`` in ``stride`` fine steps each (``stride * h`` seconds).  One
    phase ``(0, steps, 1)`` without an approach step.  ``points``: the measured profile's."""
    sim, v = s["simulation"], s["vehicle"]
    h = sim["step"]
    steps = int(round(sim["duration"] / h))
    k = ratio(s)
    if k == 1 or not v["speed"] > 0.0:
        return [(0, steps, 1)]
    switch_time = (first_feature(s, points) - v["start_position"]) / v["speed"] - FINE_LEAD
    coarse = max(0, min(int(math.floor(switch_time / (k * h))), steps // k))
    phases = [(0, coarse * k, k)] if coarse else []
    if coarse * k < steps:
        phases.append((coarse * k, steps, 1))
    return phases


def macro_steps(phases) -> int:
    """The number of macro steps of the ``phases`` (:func:`boundaries`): rows of the results but
    the first."""
    return sum((last - first) // stride for first, last, stride in phases)
