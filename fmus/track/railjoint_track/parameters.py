"""Track parameters in SI units, the sleepers that differ, and their checks.

:class:`TrackParameters` holds the data of every variant: the rail (``beam``: Euler-Bernoulli or
Timoshenko, optionally a structural joint: :func:`structural_joint`), the pads (point pads or
spread over ``pad_width`` [m]) and the support (``layers``: 2, or 3 with Zhai's ballast masses
and their shear coupling); :class:`SleeperOverride` a sleeper with its own values or a void
``gap`` [m] under it.  :func:`check_track_parameters` refuses what the model cannot run.  The
variants' physics, limits and mesh advice: ``docs/track.md``.
"""
import math
import tomllib
from dataclasses import dataclass, field, fields

import numpy as np

#: Shortest spread pad [m] (``TrackParameters.pad_width``; 0 is the point pad).  Shorter pads are
#: refused: the pad foundation skips the parts of its elements shorter than 1e-12 of an element
#: (round-off slivers where a pad edge meets a node), so a pad of that order would leave its seat
#: without rail connection; and a 1 mm pad is a point pad in effect: it changes the static point
#: stiffness ``P / rail_displacement(x, P)`` over a sleeper and mid-bay by 0.002-0.004 % on the
#: Timoshenko rail and 1e-5 % on the Euler-Bernoulli rail (measured at 4 and 16 elements per bay;
#: the change is linear in the width on the Timoshenko rail).  Below it, use 0.
MIN_PAD_WIDTH = 1e-3


def _parameter(default, unit, minimum, maximum, description, **more):
    """A field with its default and, as metadata, SI unit (FMU notation), physical bounds and
    description: the one source of the scenario's [track] keys and the FMUs' parameters.
    (Each physics package has its own copy: an FMU carries only its own package.)"""
    return field(default=default, metadata={"unit": unit, "minimum": minimum, "maximum": maximum,
                                            "description": description, **more})


#: Rail beam theories (``TrackParameters.beam``) and support models (``TrackParameters.layers``).
BEAMS = ("euler-bernoulli", "timoshenko")
LAYERS = (2, 3)


@dataclass(frozen=True)
class TrackParameters:
    """Track data in SI units (defaults: 60 kg/m rail on ballasted concrete sleepers).

    The fields up to ``monitor_position`` define the default two-layer Euler-Bernoulli track.
    The others select and parametrize the variants (see the module docstring):

    - ``beam``: ``"euler-bernoulli"`` (default) or ``"timoshenko"``.
    - Timoshenko rail (used only with ``beam="timoshenko"``): ``rail_shear_modulus`` G [Pa] =
      E/(2 (1 + nu)) with nu = 0.3 for rail steel (7.919e10 from the default E = 2.059e11);
      ``rail_shear_coefficient`` kappa [-] = 0.4, the value usually quoted for vertical bending
      of a flat-bottom rail in the track-dynamics literature (e.g. Knothe & Grassie 1993, Veh.
      Syst. Dyn. 22, 209-262; Thompson, *Railway Noise and Vibration*, 2009, ch. 3 -- not checked
      against those texts here; the stored railFE code, CyprienHoelzl/railFE ``UIC60properties``,
      uses 0.38 for UIC 60); ``rail_area`` A [m^2] = 7.686e-3 (UIC 60 / 60E1).  The rotary
      inertia per length is ``rail_mass * rail_second_moment / rail_area`` (rho I).
    - ``layers``: 2 (default: rail, pad, sleeper, support) or 3 (Zhai's ballast model).
    - Three-layer ballast, per rail seat (used only with ``layers=3``; ``support_stiffness`` and
      ``support_damping`` are then ignored), after Zhai, Wang & Lin (2004), "Modelling and
      experiment of railway ballast vibrations", J. Sound Vib. 270, 673-683, whose rail
      (E = 2.059e11 Pa, I = 3.217e-5 m^4, 60.64 kg/m), half-sleeper mass (125.5 kg) and 0.6 m
      spacing are the defaults above: ``ballast_mass`` 531.4 kg, ``ballast_stiffness``
      1.3775e8 N/m and ``ballast_damping`` 5.88e4 N s/m (sleeper to ballast mass),
      ``subgrade_stiffness`` 7.75e7 N/m and ``subgrade_damping`` 3.115e4 N s/m (ballast mass
      to ground).  These are the Zhai et al. (2004) values of the TTB-2D code's track-property
      files (DanielCanteroNTNU/TTB-2D, ``TrackProp_Zhai_et_al_*.m``; that 2-D model doubles the
      rail and sleeper for two rails but keeps the ballast values, so whether the paper's
      ballast values are per rail seat or per sleeper should be checked in the paper; they are
      used per rail seat here, like Zhai's one-rail model).  ``ballast_shear_stiffness``
      7.84e7 N/m and ``ballast_shear_damping`` 8.0e4 N s/m, the shear coupling of neighbouring
      ballast masses, are the values of Zhai's parameter tables as commonly quoted (e.g. Zhai,
      Wang & Cai 2009, Veh. Syst. Dyn. 47, 1349-1376); no source searchable here had them, so
      check them against the paper.  Zero shear stiffness and damping turn the coupling off.
    - ``pad_width`` [m]: the length of rail each pad supports, 0 or ``MIN_PAD_WIDTH`` (1 mm)
      ``<= pad_width < sleeper_spacing``; 0 (default) is a point support at the sleeper's node.
      Real pads are 0.15-0.2 m long.
    - Structural joint (:func:`structural_joint`): ``joint_rotational_stiffness`` [N m/rad] and
      ``joint_shear_stiffness`` [N/m] join the two rail ends at ``joint_position`` [m].  ``inf``
      (default) is rigid: with both ``inf`` the rail is continuous and the mesh is today's;
      ``0`` is free (a hinge, or no shear transfer).
    - ``sleepers``: :class:`SleeperOverride` items, per-sleeper values overriding the track's
      (and a hanging sleeper's ``gap``).
    """
    bays: int = _parameter(90, "", 4, 2000, "Number of sleeper bays")
    elements_per_bay: int = _parameter(4, "", 1, 32, "Beam elements per sleeper bay")
    sleeper_spacing: float = _parameter(0.6, "m", 0.3, 1.2, "Sleeper spacing")
    rail_youngs_modulus: float = _parameter(2.059e11, "Pa", 1e10, 1e12, "Rail Young's modulus")
    rail_second_moment: float = _parameter(3.217e-5, "m4", 1e-6, 1e-3, "Rail second moment of area")
    rail_mass: float = _parameter(60.64, "kg/m", 10.0, 200.0, "Rail mass per length")
    pad_stiffness: float = _parameter(1.2e8, "N/m", 1e5, 1e11, "Rail pad stiffness")
    pad_damping: float = _parameter(5.0e4, "N.s/m", 0.0, 1e7, "Rail pad damping")
    sleeper_mass: float = _parameter(125.5, "kg", 10.0, 2000.0, "Sleeper mass per rail seat")
    support_stiffness: float = _parameter(1.2e8, "N/m", 1e5, 1e11,
                                          "Sleeper support (ballast and subgrade) stiffness")
    support_damping: float = _parameter(8.0e4, "N.s/m", 0.0, 1e7,
                                        "Sleeper support (ballast and subgrade) damping")
    monitor_position: float = _parameter(27.0, "m", -math.inf, math.inf,
                                         "Position of the rail monitor point", allowed="on the track")
    beam: str = "euler-bernoulli"          # or "timoshenko"
    layers: int = 2                        # or 3
    rail_shear_modulus: float = _parameter(7.919e10, "Pa", 1e9, 1e12, "Rail shear modulus G")
    rail_shear_coefficient: float = _parameter(0.4, "", 0.0, 1.0, "Rail shear coefficient kappa",
                                               exclusive=True)
    rail_area: float = _parameter(7.686e-3, "m2", 1e-4, 0.1, "Rail cross-section area")
    ballast_mass: float = _parameter(531.4, "kg", 10.0, 1e4, "Vibrating ballast mass under each rail seat")
    ballast_stiffness: float = _parameter(1.3775e8, "N/m", 1e5, 1e11,
                                          "Ballast stiffness, sleeper to ballast mass")
    ballast_damping: float = _parameter(5.88e4, "N.s/m", 0.0, 1e7, "Ballast damping, sleeper to ballast mass")
    subgrade_stiffness: float = _parameter(7.75e7, "N/m", 1e5, 1e11,
                                           "Subgrade stiffness, ballast mass to ground")
    subgrade_damping: float = _parameter(3.115e4, "N.s/m", 0.0, 1e7, "Subgrade damping, ballast mass to ground")
    ballast_shear_stiffness: float = _parameter(7.84e7, "N/m", 0.0, 1e11,
                                                "Shear stiffness between neighbouring ballast masses")
    ballast_shear_damping: float = _parameter(8.0e4, "N.s/m", 0.0, 1e7,
                                              "Shear damping between neighbouring ballast masses")
    pad_width: float = _parameter(0.0, "m", 0.0, 1.2, "Length of rail each pad supports (0: point pads)",
                                  allowed="0, or [0.001, sleeper_spacing) m")
    # the structural joint and the sleepers that differ: scenario keys joint.position,
    # joint.rotational_stiffness, joint.shear_stiffness and track.sleeper (railjoint.scenario.parameters)
    joint_position: float = 27.3             # [m] of the structural joint (if any stiffness is finite)
    joint_rotational_stiffness: float = math.inf  # [N m/rad] inf: continuous rail (no joint)
    joint_shear_stiffness: float = math.inf       # [N/m] inf: continuous rail (no joint)
    sleepers: tuple = ()                     # SleeperOverride items: sleepers that differ

    @property
    def length(self) -> float:
        """Rail length ``bays * sleeper_spacing`` [m]."""
        return self.bays * self.sleeper_spacing

    @property
    def element_length(self) -> float:
        return self.sleeper_spacing / self.elements_per_bay

    @property
    def rail_shear_stiffness(self) -> float:
        """``kappa G A`` [N] of the Timoshenko rail."""
        return self.rail_shear_coefficient * self.rail_shear_modulus * self.rail_area

    @property
    def rail_rotary_inertia(self) -> float:
        """Rotary inertia per length ``rho I = rail_mass * rail_second_moment / rail_area`` [kg m]."""
        return self.rail_mass * self.rail_second_moment / self.rail_area


#: Per-sleeper keys a :class:`SleeperOverride` may set, by the support model they apply to.
SLEEPER_KEYS = {"pad_stiffness": "all", "pad_damping": "all", "sleeper_mass": "all",
                "support_stiffness": 2, "support_damping": 2, "ballast_mass": 3,
                "ballast_stiffness": 3, "ballast_damping": 3, "subgrade_stiffness": 3,
                "subgrade_damping": 3}
#: Of those, the ones that must be > 0 (the others >= 0).
_POSITIVE_SLEEPER_KEYS = ("pad_stiffness", "sleeper_mass", "support_stiffness", "ballast_mass",
                          "ballast_stiffness", "subgrade_stiffness")


@dataclass(frozen=True)
class SleeperOverride:
    """One sleeper (``index`` 0..bays from the track start) that differs from the others.

    Each field left None takes the track's value (:data:`SLEEPER_KEYS`).  ``gap`` [m] >= 0 is a
    void between the sleeper and the layer under it (the support on two layers, the ballast mass
    on three), measured from the unloaded track: that spring-damper carries nothing until the
    sleeper has moved down by ``gap``, and never pulls (unilateral).  ``gap = 0`` (default) is
    the ordinary, bilateral support (the model has no self-weight; in the field the sleeper's
    weight keeps it seated).
    """
    index: int
    pad_stiffness: float | None = None
    pad_damping: float | None = None
    sleeper_mass: float | None = None
    support_stiffness: float | None = None
    support_damping: float | None = None
    ballast_mass: float | None = None
    ballast_stiffness: float | None = None
    ballast_damping: float | None = None
    subgrade_stiffness: float | None = None
    subgrade_damping: float | None = None
    gap: float = 0.0


def sleeper_overrides(items) -> tuple:
    """:class:`SleeperOverride` items from dicts (``[[track.sleeper]]`` tables); a ValueError
    names the entry and the key that is not allowed."""
    names = {f.name for f in fields(SleeperOverride)}
    out = []
    for number, item in enumerate(items, start=1):
        if isinstance(item, SleeperOverride):
            out.append(item)
            continue
        if not isinstance(item, dict) or "index" not in item:
            raise ValueError(f"sleeper entry {number} must be a table with an index, got {item!r}")
        unknown = sorted(set(item) - names)
        if unknown:
            raise ValueError(f"sleeper entry {number}: unknown key {unknown[0]}; valid keys: "
                             f"{', '.join(sorted(names))}")
        for key, value in item.items():
            if isinstance(value, bool) or not isinstance(value, (int, float)):
                raise ValueError(f"sleeper entry {number}: {key} must be a number, got {value!r}")
        index = item["index"]
        if float(index) != int(index):
            raise ValueError(f"sleeper entry {number}: index must be an integer, got {index!r}")
        values = {k: float(v) for k, v in item.items() if k != "index"}
        out.append(SleeperOverride(index=int(index), **values))
    return tuple(out)


def parse_sleepers(text: str) -> tuple:
    """The ``sleeper`` String parameter (a TOML inline array of tables, as ``--set
    track.sleeper=...``) as :class:`SleeperOverride` items."""
    if not text.strip():
        return ()
    try:
        items = tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError as error:
        raise ValueError(f"sleeper: not a TOML array of tables ({error}): {text!r}") from None
    if not isinstance(items, list):
        raise ValueError(f"sleeper: not an array of tables: {text!r}")
    return sleeper_overrides(items)


def sleeper_text(items) -> str:
    """The ``sleeper`` parameter's text of ``[[track.sleeper]]`` dicts (inverse of
    :func:`parse_sleepers`; one line, so that it travels in an SSV file unchanged)."""
    return "[" + ", ".join("{" + ", ".join(f"{k} = {float(v)!r}" if k != "index" else f"index = {int(v)}"
                                           for k, v in item.items()) + "}" for item in items) + "]"


def sleeper_values(p: TrackParameters) -> dict[str, np.ndarray]:
    """Per-sleeper arrays (length ``bays + 1``) of every :data:`SLEEPER_KEYS` value and ``gap``:
    the track's values, overridden by ``p.sleepers``."""
    count = p.bays + 1
    values = {key: np.full(count, float(getattr(p, key))) for key in SLEEPER_KEYS}
    values["gap"] = np.zeros(count)
    for item in p.sleepers:
        for key in (*SLEEPER_KEYS, "gap"):
            value = getattr(item, key)
            if value is not None:
                values[key][item.index] = value
    return values


def structural_joint(p: TrackParameters):
    """``(position, rotational, shear)`` of the structural joint, or None when both stiffnesses
    are ``inf`` (the continuous rail)."""
    if math.isinf(p.joint_rotational_stiffness) and math.isinf(p.joint_shear_stiffness):
        return None
    return p.joint_position, p.joint_rotational_stiffness, p.joint_shear_stiffness


#: A finite-stiffness joint keeps at least this fraction of the sleeper spacing from a sleeper.
JOINT_CLEARANCE = 0.02


class TrackParameterError(ValueError):
    """A track parameter outside its range: ``field`` (a :class:`TrackParameters` field, or
    ``sleeper`` for an override) and the ``problem``; the message is ``"<field> <problem>"``."""

    def __init__(self, field: str, problem: str):
        super().__init__(f"{field} {problem}")
        self.field, self.problem = field, problem


def _check_joint_and_sleepers(p: TrackParameters) -> None:
    for name in ("joint_rotational_stiffness", "joint_shear_stiffness"):
        if not getattr(p, name) >= 0.0:  # also NaN; inf is rigid
            raise TrackParameterError(name, f"must be >= 0 (inf: rigid), got {getattr(p, name)}")
    if structural_joint(p) is not None:
        bay = math.floor(p.joint_position / p.sleeper_spacing)
        offset = p.joint_position / p.sleeper_spacing - bay
        if not (0 <= bay < p.bays and JOINT_CLEARANCE <= offset <= 1.0 - JOINT_CLEARANCE):
            raise TrackParameterError(
                "joint_position", f"= {p.joint_position} m: a structural joint (finite stiffness) "
                f"must lie inside a bay, at least {JOINT_CLEARANCE:g} sleeper spacings from a "
                f"sleeper (the model splits the rail between two sleepers)")
    seen = set()
    for item in p.sleepers:
        label = f"{item.index}"
        if not 0 <= item.index <= p.bays:
            raise TrackParameterError("sleeper", f"index must lie in [0, {p.bays}] (bays), got {item.index}")
        if item.index in seen:
            raise TrackParameterError("sleeper", f"index {item.index} is given twice")
        seen.add(item.index)
        for key, applies in SLEEPER_KEYS.items():
            value = getattr(item, key)
            if value is None:
                continue
            if applies != "all" and applies != p.layers:
                raise TrackParameterError("sleeper", f"{label}: {key} does not apply to a track of {p.layers} layers")
            if key in _POSITIVE_SLEEPER_KEYS and not value > 0.0:
                raise TrackParameterError("sleeper", f"{label}: {key} must be > 0, got {value}")
            if not value >= 0.0 or not math.isfinite(value):
                raise TrackParameterError("sleeper", f"{label}: {key} must be finite and >= 0, got {value}")
        if not (item.gap >= 0.0 and math.isfinite(item.gap)):
            raise TrackParameterError("sleeper", f"{label}: gap must be finite and >= 0 m, got {item.gap}")
    hanging = sum(item.gap > 0.0 for item in p.sleepers)
    if p.bays + 1 - hanging < 2:  # the rail's two rigid-body modes need two supports
        raise TrackParameterError("sleeper", f"at most {p.bays - 1} of the {p.bays + 1} sleepers may "
                                  f"hang (gap > 0): the rail needs two sleepers that carry it from "
                                  f"the start, got {hanging} with a gap")


def bound_problem(value, metadata) -> str | None:
    """Why ``value`` lies outside a field's bounds (``metadata``: ``minimum``, ``maximum``,
    ``unit``; ``exclusive``: the minimum excluded; ``infinite``: inf allowed), or None; a value
    without numeric bounds (a string, a boolean, a list) is not checked here."""
    if "minimum" not in metadata or isinstance(value, (bool, str, list, tuple)):
        return None
    low, high, exclusive = metadata["minimum"], metadata["maximum"], metadata.get("exclusive", False)
    text = f"{'(' if exclusive else '['}{low:g}, {high:g}] {metadata['unit']}".rstrip()
    if math.isnan(value) or (math.isinf(value) and not metadata.get("infinite", False)):
        return f"must be finite, in {text}, got {value}"
    if not ((value > low if exclusive else value >= low) and value <= high):
        return f"must lie in {text}, got {value}"
    return None


def check_track_parameters(p: TrackParameters) -> None:
    """Raise ``ValueError`` naming the first parameter outside its allowed range.

    All fields are checked whatever the variant, except ``support_stiffness`` and
    ``support_damping``, which the three-layer model does not use.
    """
    if p.bays < 1 or p.elements_per_bay < 1:
        raise TrackParameterError("bays", f"and elements_per_bay must be >= 1, got {p.bays}, {p.elements_per_bay}")
    if p.beam not in BEAMS:
        raise TrackParameterError("beam", f"must be one of {', '.join(BEAMS)}, got {p.beam!r}")
    if isinstance(p.layers, bool) or p.layers not in LAYERS:
        raise TrackParameterError("layers", f"must be one of {', '.join(map(str, LAYERS))}, got {p.layers!r}")
    two_layer = ("support_stiffness",) if p.layers == 2 else ()
    for name in ("sleeper_spacing", "rail_youngs_modulus", "rail_second_moment", "rail_mass",
                 "pad_stiffness", "sleeper_mass", *two_layer, "rail_shear_modulus", "rail_area",
                 "ballast_mass", "ballast_stiffness", "subgrade_stiffness"):
        if not getattr(p, name) > 0.0:
            raise TrackParameterError(name, f"must be > 0, got {getattr(p, name)}")
    if not 0.0 < p.rail_shear_coefficient <= 1.0:
        raise TrackParameterError("rail_shear_coefficient", f"must lie in (0, 1], got {p.rail_shear_coefficient}")
    two_layer = ("support_damping",) if p.layers == 2 else ()
    for name in ("pad_damping", *two_layer, "ballast_damping", "subgrade_damping",
                 "ballast_shear_stiffness", "ballast_shear_damping"):
        if not getattr(p, name) >= 0.0:
            raise TrackParameterError(name, f"must be >= 0, got {getattr(p, name)}")
    if not (p.pad_width == 0.0 or MIN_PAD_WIDTH <= p.pad_width < p.sleeper_spacing):
        raise TrackParameterError("pad_width", f"must be 0 (point pads) or lie in [{MIN_PAD_WIDTH}, "
                         f"{p.sleeper_spacing}) m (below the sleeper spacing), got {p.pad_width}")
    if not 0.0 <= p.monitor_position <= p.length:
        raise TrackParameterError("monitor_position", f"must lie in [0, {p.length}] m, got {p.monitor_position}")
    _check_joint_and_sleepers(p)
    unused = ("support_stiffness", "support_damping") if p.layers == 3 else ()
    for item in fields(p):  # the rest of each field's bounds (the scenario's ranges: one table)
        problem = None if item.name in unused else bound_problem(getattr(p, item.name), item.metadata)
        if problem:
            raise TrackParameterError(item.name, problem)
