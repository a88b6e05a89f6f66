"""Finite rail on discretely supported sleepers: the two-layer track model and its variants.

The rail is a beam of ``bays * elements_per_bay`` two-node elements with free ends.  At every bay
boundary (``bays + 1`` sleepers) a rail pad (``pad_stiffness``, ``pad_damping``) joins the rail
node to a sleeper mass, and a support spring-damper (``support_stiffness``, ``support_damping``)
joins the sleeper to the ground.  Displacements are positive downward and measured from the
track's equilibrium under its own weight, so only the wheel forces load it.

Variants (:class:`TrackParameters` ``beam`` and ``layers``; the default is Euler-Bernoulli on two
layers, and all four combinations run through the same :class:`TrackModel`):

- ``beam="euler-bernoulli"``: cubic Hermite elements, node DOFs ``[w, theta]`` with the slope
  ``theta = dw/dx``;
- ``beam="timoshenko"``: the shear-deformable, rotary-inertia rail of
  :func:`railjoint_track.beam.timoshenko_stiffness` (Friedman & Kosmatka's interdependent
  interpolation element), node DOFs ``[w, psi]`` with psi the cross-section rotation; the wheel
  load is placed, and the rail displacement under it read, with that element's Phi-dependent
  deflection shape functions (:meth:`TrackMesh.locate`).  Those miss the deflection a point
  load causes inside a shear-flexible element (1.57e-10 m/N at mid-element at 4 elements per
  bay, 17 um under P0), which made the rail stiffer between nodes than over a sleeper and gave
  a false ripple at the element-passing frequency V / element length; the local deflection
  below removes it.  At a sleeper a point support still kinks the rail by R/(kappa G A), about
  2e-4 rad for the ~50 kN under a wheel: physics of the point support, which ``pad_width``
  spreads;
- ``pad_width`` > 0: each rail pad spread over that length of rail centred on its sleeper, a
  uniform elastic and viscous foundation of modulus ``pad_stiffness / covered length`` (and
  ``pad_damping / covered length``) between the rail deflection and the sleeper, integrated
  consistently over the (parts of) elements it covers (4-point Gauss, exact for the cubic
  shape functions' products).  Every seat keeps the total ``pad_stiffness``; at the two rail
  ends the pad covers only the half on the rail.  0 (default) gives exactly the point pads;
- ``layers=3``: Zhai's ballast model (Zhai, Wang & Lin 2004): under every sleeper a ballast mass,
  joined to the sleeper by ``ballast_stiffness``/``ballast_damping``, to the ground by
  ``subgrade_stiffness``/``subgrade_damping`` and to its neighbouring ballast masses by the shear
  coupling ``ballast_shear_stiffness``/``ballast_shear_damping``.  The two-layer support
  (``support_stiffness``, ``support_damping``) is then not used.

**Structural joint** (:func:`structural_joint`, any variant): with a finite
``joint_rotational_stiffness`` or ``joint_shear_stiffness`` the rail is split at
``joint_position``: the bay holding it gets a node there (its ``elements_per_bay`` elements
resized, at least one each side), which carries the left rail end's DOFs and the right end's
free components; a rotational spring joins the ends' slopes (Euler-Bernoulli) or cross-section
rotations psi (Timoshenko: the joint's moment is ``k_r (psi_R - psi_L)``, and with ``k_r = 0``
the moment ``EI psi'`` vanishes at both ends), a shear spring their deflections.  A rigid
(``inf``) component is one shared DOF; both rigid is the continuous rail, today's mesh exactly.
A wheel before the joint loads the left end's element, one at or after it the right end's, each
with its own element length in ``c(xi)`` below (:meth:`TrackMesh.element_at`).

**Sleepers that differ** (``sleepers``, :class:`SleeperOverride`): per-sleeper pad, sleeper and
support (or ballast) values in the assembly; a ``gap`` > 0 makes the spring-damper under that
sleeper unilateral with a void (:meth:`TrackModel._setup_gaps`): the step and the static
solution iterate on the set of closed gaps.  **Loads**: :func:`load_matrices` maps the state to
every sleeper's pad and support force; :meth:`TrackModel.record_loads` keeps their running
maxima (:attr:`TrackModel.load_peaks`).

**Local deflection** (both beams): the rail displacement under a wheel j at ``xi_j`` of its element is

    zr_j = N(x_j) u + c(xi_j) F_j

with ``c`` the loaded element's own clamped-clamped deflection per unit load
(:func:`railjoint_track.beam.local_compliance`; Blanco et al. 2019, Vehicle System Dynamics
57(10), 1421-1444): with the consistent load vector the nodal displacements are already exact in
statics, and this term makes the deflection under the load exact too (with point pads; under a
spread pad the loaded element also rests on the pad and the free element's ``c`` is an
approximation: with 0.15 m pads the Timoshenko point stiffness at 4 elements per bay is within
0.35 % of 16 elements per bay over the whole bay, ``bench/local_deflection.py``).  It is quasi-static (the
element's own mass is not in it) and belongs to the wheel's compliance: :meth:`TrackModel.step`
and :meth:`TrackModel.rail_response` add it under their forces, once; the state ``u`` (and so the
monitors, the sleepers and the rail velocity ``N(x) u'``) does not contain it: when a wheel is
in the monitor's element, the rail monitor ``N(x_mon) u`` leaves out that element's own
deflection under the wheel (up to ``c F``, 17 um under P0 at 4 elements per bay, Timoshenko).

Limits (``bench/local_term_limits.py``): the term is quasi-static, valid well below the loaded
element's clamped-clamped first frequency, on the Timoshenko rail 6.6 kHz for 0.15 m elements
(4 per bay), 3.2 kHz for 0.3 m, 1.5 kHz for 0.6 m (Euler-Bernoulli 52, 13, 3.3 kHz).  Where P1
matters, use 8 elements per bay on the Timoshenko rail: its first impact peak (default
scenario from ``vehicle.start_position = 26.5``) is 202.8, 204.3, 204.5, 204.6 kN at 4, 8, 16,
32 elements per bay; 1 or 2 elements per bay are not advised (222.5 and 194.8 kN, +8.7 % and
-4.8 %; the 0.6 m element's 1.5 kHz is not far above an impact that peaks 0.26 ms after the
joint centre, and at 1 per bay a lagged coupling through ``c`` is unstable,
:mod:`railjoint_track.feedback`).  With ``pad_width`` (0.15 m pads, level rail,
Timoshenko) 4 elements per bay are not converged: an element-passing artifact of 0.14 % P0 at
V/l_e (0.003 % at 16 and 32 per bay) and the sleeper-passing fundamental 11 % low (1.08 against
1.22 % P0 at 32 per bay); use 8 or more (8: 3 % low, artifact 0.06 % P0 at its V/l_e; 16: 0.7 %).

Global DOFs are ordered node by node, ``[w_i, theta_i]`` (or ``[w_i, psi_i]``) followed by the
sleeper displacement when node i carries a sleeper and, with three layers, the ballast
displacement right after it, which keeps the matrices banded: half-bandwidth 4 on two layers, 5
on three layers, and ``2 elements_per_bay + 2`` (10 at 4 elements per bay) when the ballast
shear coupling joins neighbouring ballast DOFs (with zero shear stiffness and damping the
coupling is dropped and the band stays at 5).  A pad width couples each sleeper to the rail DOFs
of every element its pad covers, which widens the band (it is found from the matrices).  Time
integration is Newmark average acceleration
(gamma = 1/2, beta = 1/4): with ``K_eff = K + 2/h C + 4/h^2 M``,

    K_eff u1 = f1 + M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)
    a1 = 4/h^2 (u1 - u0) - 4/h v0 - a0,      v1 = v0 + h/2 (a0 + a1)

``K_eff`` is Cholesky-factorized once per step size (LAPACK ``dpbtrf``, from both ends:
:func:`railjoint_track.kernels.factorize`).  The step is affine in
the wheel forces, which the model exploits: the force-free part costs one banded product and one
banded solve, the forced part a few cached rows of ``K_eff^-1`` (refreshed when a wheel enters
another element), and the update with given forces is ``u1 = u_free + sum_r w_r R_r`` (the rows
R_r weighted by the forces times the shape functions) and the Newmark v1, a1.  The arithmetic
over the DOFs is compiled (:mod:`railjoint_track.kernels`, numba); this model assembles and calls
it.  Without hanging sleepers a step is one compiled call (``track_step``): the wheels' geometry
(element, shape functions, ``c(xi)``, the rows' refresh), the step, the outputs and, for the FMU
(:meth:`TrackModel.fmu_step`), the load recording; with hanging sleepers the geometry and the
contact-set iteration stay in Python (:meth:`TrackModel._locate`, :meth:`TrackModel.step`).
"""
import itertools
import math
import tomllib
from dataclasses import dataclass, field, fields

import numpy as np
from scipy import sparse
from scipy.linalg import solveh_banded

try:  # scipy's CSR product kernel, called without ~2 us of Python dispatch per product
    from scipy.sparse._sparsetools import csr_matvec
except ImportError:  # pragma: no cover - a scipy that moved it: the public product
    csr_matvec = None

from . import kernels
from .beam import (element_mass, element_stiffness, hermite_shape, local_compliance, timoshenko_mass,
                   timoshenko_phi, timoshenko_shape, timoshenko_stiffness)

#: Every distinct track state gets a new id; a restored state brings its id back.
_state_ids = itertools.count()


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
    # joint.rotational_stiffness, joint.shear_stiffness and track.sleeper (railjoint.parameters)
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


class TrackMesh:
    """Node positions and the map from rail nodes, sleepers and ballast masses to global DOFs.

    ``deflection_dofs`` and ``slope_dofs`` (per rail node: w and theta, or w and the Timoshenko
    cross-section rotation psi), ``sleeper_dofs`` and, with three layers, ``ballast_dofs`` (per
    sleeper; empty on two layers).  ``phi`` is the Timoshenko element's
    ``12 EI/(kappa G A l^2)``, None for the Euler-Bernoulli rail.

    Without a structural joint (:func:`structural_joint` None) the elements are all
    ``element_length`` long, node i at ``i * element_length``.  With one, the bay holding
    ``joint_position`` is split there: its ``elements_per_bay`` elements (at least one each
    side) are resized to end at the joint, and the joint node carries two sets of rail DOFs,
    the left rail end's (``deflection_dofs``, ``slope_dofs`` of that node) and the right rail
    end's (``joint_dofs[2:]``), except for a rigid (``inf``) component, which the two ends share.
    Element e joins the right-hand DOFs of node e to the left-hand DOFs of node e + 1, so a
    load just before the joint loads the left rail end, one at or after it the right end.
    """

    def __init__(self, p: TrackParameters):
        epb, le = p.elements_per_bay, p.element_length
        self.element_length = le  # of every element outside a split bay
        self.joint = structural_joint(p)
        self.uniform = self.joint is None
        if self.uniform:
            positions = np.arange(p.bays * epb + 1) * le
            self.sleeper_nodes = np.arange(0, len(positions), epb)
            self.element_lengths = np.full(len(positions) - 1, le)
            joint_node = None
        else:
            positions, self.sleeper_nodes, self.element_lengths, joint_node = _split_mesh(p)
        self.positions = positions
        self.elements = len(positions) - 1
        self.nodes = len(positions)
        self.joint_node = joint_node
        self.length = p.length
        has_sleeper = np.zeros(self.nodes, dtype=int)
        has_sleeper[self.sleeper_nodes] = 1
        self.layers = int(p.layers)
        # [w, theta] per node, the right rail end's free components at a joint, then the sleeper
        # and (three layers) the ballast mass under it
        extra = np.zeros(self.nodes, dtype=int)
        if joint_node is not None:
            _, rotational, shear = self.joint
            extra[joint_node] = int(not math.isinf(shear)) + int(not math.isinf(rotational))
        dofs_per_node = 2 + extra + (has_sleeper if self.layers == 2 else 2 * has_sleeper)
        first = np.concatenate([[0], np.cumsum(dofs_per_node)[:-1]])
        self.deflection_dofs = first
        self.slope_dofs = first + 1
        self.sleeper_dofs = first[self.sleeper_nodes] + 2 + extra[self.sleeper_nodes]
        self.ballast_dofs = (self.sleeper_dofs + 1 if self.layers == 3
                             else np.zeros(0, dtype=first.dtype))
        self.size = int(dofs_per_node.sum())
        left = np.stack([self.deflection_dofs, self.slope_dofs], axis=1)
        right = left.copy()
        self.joint_dofs = None
        if joint_node is not None:
            w, theta = left[joint_node]
            extra_dofs = iter(range(first[joint_node] + 2, first[joint_node] + 2 + extra[joint_node]))
            right_w = next(extra_dofs) if not math.isinf(shear) else w
            right_theta = next(extra_dofs) if not math.isinf(rotational) else theta
            right[joint_node] = right_w, right_theta
            self.joint_dofs = np.array([w, theta, right_w, right_theta])
        self.element_dofs = np.concatenate([right[:-1], left[1:]], axis=1)
        self.bending_stiffness = p.rail_youngs_modulus * p.rail_second_moment
        if p.beam == "euler-bernoulli":
            self.phi, self.element_phis = None, None
        else:
            self.phi = timoshenko_phi(self.bending_stiffness, p.rail_shear_stiffness, le)
            self.element_phis = np.array([timoshenko_phi(self.bending_stiffness,
                                                         p.rail_shear_stiffness, length)
                                          for length in self.element_lengths])
        self.sleeper_positions = positions[self.sleeper_nodes]

    def element_at(self, x: float) -> tuple[int, float, float, float | None]:
        """``(e, xi, length, phi)``: the element holding position x [m] (at the joint the right
        rail end's), the element coordinate of x in it, its length and its Timoshenko phi."""
        if self.uniform:
            e = min(max(int(x / self.element_length), 0), self.elements - 1)
            return e, x / self.element_length - e, self.element_length, self.phi
        e = min(max(int(np.searchsorted(self.positions, x, side="right")) - 1, 0), self.elements - 1)
        length = float(self.element_lengths[e])
        phi = None if self.phi is None else float(self.element_phis[e])
        return e, (x - float(self.positions[e])) / length, length, phi

    def check_position(self, x: float) -> None:
        """``ValueError`` naming x [m] when it lies off the rail ``[0, length]`` (a reading there
        would extrapolate the end element: beyond it, ``xi > 1``, ``c(xi)`` turns negative)."""
        if not 0.0 <= x <= self.length:
            raise ValueError(f"position x = {x} m is off the rail [0, {self.length}] m")

    def locate(self, x: float) -> tuple[np.ndarray, np.ndarray]:
        """Global DOFs of the element holding position x [m] and its deflection shape functions
        there (Hermite, or the Timoshenko element's)."""
        e, xi, length, phi = self.element_at(x)
        if phi is None:
            return self.element_dofs[e], hermite_shape(xi, length)
        return self.element_dofs[e], timoshenko_shape(xi, length, phi)

    def shapes(self, xi, element: int | None = None) -> np.ndarray:
        """Deflection shape functions at the element coordinates ``xi`` (array) of ``element``
        (default: an element of ``element_length``): shape (4, len)."""
        length, phi = self.element_length, self.phi
        if element is not None and not self.uniform:
            length = float(self.element_lengths[element])
            phi = None if phi is None else float(self.element_phis[element])
        if phi is None:
            return hermite_shape(xi, length)
        return timoshenko_shape(xi, length, phi)

    def local_compliance(self, x: float) -> float:
        """``c(xi)`` [m/N] of a point load at x: the rail deflection under it beyond ``N(x) u``
        (:func:`railjoint_track.beam.local_compliance`); ``ValueError`` off the rail."""
        self.check_position(x)
        _, xi, length, phi = self.element_at(x)
        return local_compliance(xi, length, self.bending_stiffness, phi or 0.0)


def _split_mesh(p: TrackParameters):
    """Node positions, sleeper nodes, element lengths and the joint node of a rail split at
    ``joint_position``: the bay holding it gets ``n_left`` elements before the joint and
    ``n_right`` after it, in proportion to the two parts (at least one each)."""
    epb, le, spacing = p.elements_per_bay, p.element_length, p.sleeper_spacing
    bay = math.floor(p.joint_position / spacing)
    start, end = bay * epb * le, (bay + 1) * epb * le
    n_left = min(max(round(epb * (p.joint_position - start) / spacing), 1), max(epb - 1, 1))
    n_right = max(epb - n_left, 1)
    shift = n_left + n_right - epb
    before = np.arange(bay * epb + 1) * le
    left = start + (p.joint_position - start) * np.arange(1, n_left) / n_left
    right = p.joint_position + (end - p.joint_position) * np.arange(1, n_right) / n_right
    after = np.arange((bay + 1) * epb, p.bays * epb + 1) * le
    positions = np.concatenate([before, left, [p.joint_position], right, after])
    lengths = np.full(len(positions) - 1, le)
    split = slice(bay * epb, bay * epb + n_left + n_right)
    lengths[split] = np.diff(positions[bay * epb:bay * epb + n_left + n_right + 1])
    sleepers = np.arange(p.bays + 1) * epb
    sleepers[bay + 1:] += shift
    return positions, sleepers, lengths, bay * epb + n_left


def assemble(p: TrackParameters, mesh: TrackMesh) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Dense global mass, damping and stiffness matrices ``(M, C, K)``."""
    return tuple(A.toarray() for A in assemble_sparse(p, mesh))


def _springs(pairs):
    """Rows, columns and a function of the stiffnesses for spring-dampers between DOF arrays.

    ``pairs`` is a list of ``(a, b)`` DOF arrays (``b`` None: to the ground); the returned
    ``values(k_1, ...)`` gives the entries ``+k`` at (a, a), (b, b) and ``-k`` at (a, b), (b, a);
    each ``k`` a number or an array of one value per pair.
    """
    rows, cols, blocks = [], [], []
    for a, b in pairs:
        if b is None:
            rows.append(a)
            cols.append(a)
            blocks.append((len(a), (1.0,)))
        else:
            rows += [a, b, a, b]
            cols += [a, b, b, a]
            blocks.append((len(a), (1.0, 1.0, -1.0, -1.0)))

    def values(*stiffnesses):
        return np.concatenate([np.multiply.outer(signs, np.broadcast_to(k, count)).ravel()
                               for (count, signs), k in zip(blocks, stiffnesses)])

    return np.concatenate(rows), np.concatenate(cols), values


#: Gauss-Legendre points and weights on [-1, 1] for the pad foundation (exact to degree 7).
_GAUSS = np.polynomial.legendre.leggauss(4)


def _pad_foundation(p: TrackParameters, mesh: TrackMesh):
    """Rows, columns and values, per unit pad stiffness, of the pads spread over ``pad_width``,
    and the sleeper (0..bays) of each entry.

    Pad energy ``1/2 int k_f (w(x) - z_s)^2 dx`` over the part ``[a, b]`` of ``[x_s - w/2,
    x_s + w/2]`` on the rail, ``k_f = 1/(b - a)`` per unit pad stiffness (so ``k_f (b - a)`` is
    the seat's stiffness), ``w = N u_e`` in each covered element: rail-rail ``k_f int N^T N``,
    rail-sleeper ``-k_f int N``, sleeper-sleeper 1.
    """
    half, le = 0.5 * p.pad_width, mesh.element_length
    points, weights = _GAUSS
    rows, cols, values, seats = [], [], [], []
    for index, (centre, sleeper) in enumerate(zip(mesh.sleeper_positions, mesh.sleeper_dofs)):
        a, b = max(centre - half, 0.0), min(centre + half, p.length)
        modulus = 1.0 / (b - a)
        if mesh.uniform:
            covered = range(max(int(a / le) - 1, 0), min(int(b / le) + 1, mesh.elements))
        else:
            covered = range(max(mesh.element_at(a)[0] - 1, 0),
                            min(mesh.element_at(b)[0] + 2, mesh.elements))
        count = 0
        for e in covered:
            start, length = mesh.positions[e], mesh.element_lengths[e]
            x0, x1 = max(a, start), min(b, (e + 1) * le if mesh.uniform else mesh.positions[e + 1])
            if x1 - x0 <= 1e-12 * length:
                continue
            if mesh.uniform:
                xi = (0.5 * (x0 + x1) + 0.5 * (x1 - x0) * points) / le - e
            else:
                xi = (0.5 * (x0 + x1) + 0.5 * (x1 - x0) * points - start) / length
            shape = mesh.shapes(xi, e)                      # (4, points)
            weight = modulus * 0.5 * (x1 - x0) * weights
            dofs = mesh.element_dofs[e]
            rows += [np.repeat(dofs, 4), dofs, np.full(4, sleeper)]
            cols += [np.tile(dofs, 4), np.full(4, sleeper), dofs]
            coupling = -(shape @ weight)
            values += [((shape * weight) @ shape.T).ravel(), coupling, coupling]
            count += 24
        rows.append([sleeper])
        cols.append([sleeper])
        values.append([1.0])
        seats.append(np.full(count + 1, index))
    return (np.concatenate(rows), np.concatenate(cols), np.concatenate(values),
            np.concatenate(seats))


def _element_values(p: TrackParameters, mesh: TrackMesh):
    """Entries of every element's mass and stiffness matrix, element by element (row-major)."""
    ei = mesh.bending_stiffness

    def matrices(length, phi):
        if phi is None:
            return element_mass(p.rail_mass, length), element_stiffness(ei, length)
        return (timoshenko_mass(p.rail_mass, p.rail_rotary_inertia, phi, length),
                timoshenko_stiffness(ei, p.rail_shear_stiffness, length))

    if mesh.uniform:
        me, ke = matrices(mesh.element_length, mesh.phi)
        return np.tile(me.ravel(), mesh.elements), np.tile(ke.ravel(), mesh.elements)
    phis = [None] * mesh.elements if mesh.phi is None else mesh.element_phis
    pairs = [matrices(float(length), phi) for length, phi in zip(mesh.element_lengths, phis)]
    return (np.concatenate([m.ravel() for m, _ in pairs]),
            np.concatenate([k.ravel() for _, k in pairs]))


def _joint_springs(mesh: TrackMesh):
    """Rows, columns and values of the structural joint's springs between the two rail ends:
    ``joint_shear_stiffness`` on the deflections, ``joint_rotational_stiffness`` on the slopes
    (Euler-Bernoulli) or the cross-section rotations psi (Timoshenko: the joint's moment is
    ``k_r (psi_right - psi_left)``).  Empty without a joint; a rigid component has no spring
    (the ends share that DOF)."""
    if mesh.joint is None:
        return np.zeros(0, dtype=int), np.zeros(0, dtype=int), np.zeros(0)
    _, rotational, shear = mesh.joint
    w, theta, right_w, right_theta = mesh.joint_dofs
    rows, cols, values = [], [], []
    for k, a, b in ((shear, w, right_w), (rotational, theta, right_theta)):
        if not math.isinf(k):
            rows += [a, b, a, b]
            cols += [a, b, b, a]
            values += [k, k, -k, -k]
    return np.array(rows, dtype=int), np.array(cols, dtype=int), np.array(values, dtype=float)


def assemble_sparse(p: TrackParameters, mesh: TrackMesh):
    """``(M, C, K)`` as CSR matrices (no explicit zeros).  The support of a hanging sleeper
    (``gap > 0``) is included as if closed; :meth:`TrackModel` switches it off while open."""
    n = mesh.size
    dofs = mesh.element_dofs
    element_rows = np.repeat(dofs, 4, axis=1).ravel()   # (e, i, j) -> dofs[e, i]
    element_cols = np.tile(dofs, (1, 4)).ravel()        # (e, i, j) -> dofs[e, j]
    rail = mesh.deflection_dofs[mesh.sleeper_nodes]
    sleeper = mesh.sleeper_dofs
    seat = sleeper_values(p)
    joint_rows, joint_cols, joint_values = _joint_springs(mesh)

    def matrix(rows, cols, values):
        A = sparse.csr_matrix((np.concatenate(values), (np.concatenate(rows), np.concatenate(cols))),
                              shape=(n, n))
        A.eliminate_zeros()
        return A

    zero = np.zeros(0, dtype=int)
    element_mass_values, element_stiffness_values = _element_values(p, mesh)
    if p.pad_width > 0.0:
        return _assemble_with_pad_width(p, mesh, seat, matrix, element_rows, element_cols,
                                        element_mass_values, element_stiffness_values,
                                        (joint_rows, joint_cols, joint_values))
    if mesh.layers == 2:
        seat_rows = np.concatenate([rail, sleeper, rail, sleeper])
        seat_cols = np.concatenate([rail, sleeper, sleeper, rail])

        def seats(pad, support):  # rail pad between rail and sleeper, support under the sleeper
            return np.concatenate([pad, pad + support, -pad, -pad])

        M = matrix([element_rows, sleeper], [element_cols, sleeper],
                   [element_mass_values, seat["sleeper_mass"]])
        C = matrix([zero, seat_rows], [zero, seat_cols],
                   [np.zeros(0), seats(seat["pad_damping"], seat["support_damping"])])
        K = matrix([element_rows, seat_rows, joint_rows], [element_cols, seat_cols, joint_cols],
                   [element_stiffness_values, seats(seat["pad_stiffness"], seat["support_stiffness"]),
                    joint_values])
        return M, C, K
    # three layers: pad (rail-sleeper), ballast (sleeper-ballast mass), subgrade (ballast mass to
    # ground) at every sleeper, shear between neighbouring ballast masses
    ballast = mesh.ballast_dofs
    seat_rows, seat_cols, seats = _springs([(rail, sleeper), (sleeper, ballast), (ballast, None),
                                            (ballast[:-1], ballast[1:])])
    M = matrix([element_rows, sleeper, ballast], [element_cols, sleeper, ballast],
               [element_mass_values, seat["sleeper_mass"], seat["ballast_mass"]])
    C = matrix([zero, seat_rows], [zero, seat_cols],
               [np.zeros(0), seats(seat["pad_damping"], seat["ballast_damping"],
                                   seat["subgrade_damping"], p.ballast_shear_damping)])
    K = matrix([element_rows, seat_rows, joint_rows], [element_cols, seat_cols, joint_cols],
               [element_stiffness_values, seats(seat["pad_stiffness"], seat["ballast_stiffness"],
                                                seat["subgrade_stiffness"],
                                                p.ballast_shear_stiffness), joint_values])
    return M, C, K


def _assemble_with_pad_width(p, mesh, seat, matrix, element_rows, element_cols,
                             element_mass_values, element_stiffness_values, joint):
    """:func:`assemble_sparse` with the pads spread over ``pad_width`` (:func:`_pad_foundation`)."""
    pad_rows, pad_cols, pad, pad_seats = _pad_foundation(p, mesh)
    sleeper, ballast = mesh.sleeper_dofs, mesh.ballast_dofs
    if mesh.layers == 2:
        seat_rows = seat_cols = sleeper
        masses = [seat["sleeper_mass"]]
        mass_dofs = [sleeper]
        damping, stiffness = seat["support_damping"], seat["support_stiffness"]
    else:
        seat_rows, seat_cols, seats = _springs([(sleeper, ballast), (ballast, None),
                                                (ballast[:-1], ballast[1:])])
        masses = [seat["sleeper_mass"], seat["ballast_mass"]]
        mass_dofs = [sleeper, ballast]
        damping = seats(seat["ballast_damping"], seat["subgrade_damping"], p.ballast_shear_damping)
        stiffness = seats(seat["ballast_stiffness"], seat["subgrade_stiffness"],
                          p.ballast_shear_stiffness)
    joint_rows, joint_cols, joint_values = joint
    M = matrix([element_rows, *mass_dofs], [element_cols, *mass_dofs],
               [element_mass_values, *masses])
    C = matrix([pad_rows, seat_rows], [pad_cols, seat_cols],
               [seat["pad_damping"][pad_seats] * pad, damping])
    K = matrix([element_rows, pad_rows, seat_rows, joint_rows],
               [element_cols, pad_cols, seat_cols, joint_cols],
               [element_stiffness_values, seat["pad_stiffness"][pad_seats] * pad, stiffness,
                joint_values])
    return M, C, K


def load_matrices(p: TrackParameters, mesh: TrackMesh):
    """``(P, S)``: sparse maps of the state to the pad and support forces of every sleeper [N],
    compression positive: ``pad = P @ [u, u']`` (the pad spring plus damper force between rail
    and sleeper, point or spread) and ``support = S @ [u, u'] - k_s gap`` (the layer right under
    the sleeper: the support on two layers, the ballast spring to the ballast mass on three; a
    hanging sleeper's while its gap is closed, else 0, see :meth:`TrackModel.track_loads`).

    Each row is minus the sleeper's row of that spring-damper's own stiffness and damping
    matrices (the force the sleeper receives from above, or gives to the layer below)."""
    n, count = mesh.size, len(mesh.sleeper_dofs)
    seat = sleeper_values(p)
    sleeper = mesh.sleeper_dofs
    index = np.arange(count)
    if p.pad_width > 0.0:
        rows, cols, unit, seats = _pad_foundation(p, mesh)
        on_sleeper = rows == sleeper[seats]  # the sleeper rows of the pads' matrices
        pad_rows, pad_cols = seats[on_sleeper], cols[on_sleeper]
        pad_unit = -unit[on_sleeper]
        stiffness = seat["pad_stiffness"][pad_rows] * pad_unit
        damping = seat["pad_damping"][pad_rows] * pad_unit
    else:
        rail = mesh.deflection_dofs[mesh.sleeper_nodes]
        pad_rows = np.concatenate([index, index])
        pad_cols = np.concatenate([rail, sleeper])
        stiffness = np.concatenate([seat["pad_stiffness"], -seat["pad_stiffness"]])
        damping = np.concatenate([seat["pad_damping"], -seat["pad_damping"]])
    P = sparse.csr_matrix((np.concatenate([stiffness, damping]),
                           (np.concatenate([pad_rows, pad_rows]),
                            np.concatenate([pad_cols, pad_cols + n]))), shape=(count, 2 * n))
    if mesh.layers == 2:
        rows, cols = index, sleeper
        k, c = seat["support_stiffness"], seat["support_damping"]
        values = np.concatenate([k, c])
        rows, cols = np.concatenate([rows, rows]), np.concatenate([cols, cols + n])
    else:
        ballast = mesh.ballast_dofs
        k, c = seat["ballast_stiffness"], seat["ballast_damping"]
        values = np.concatenate([k, -k, c, -c])
        rows = np.tile(index, 4)
        cols = np.concatenate([sleeper, ballast, sleeper + n, ballast + n])
    S = sparse.csr_matrix((values, (rows, cols)), shape=(count, 2 * n))
    return P, S


def upper_band(matrix) -> np.ndarray:
    """LAPACK upper band storage ``ab[u + i - j, j] = A[i, j]`` of a symmetric matrix (dense or
    sparse)."""
    if sparse.issparse(matrix):
        coo = matrix.tocoo()
        rows, cols = coo.row, coo.col
    else:
        rows, cols = np.nonzero(matrix)
    u = int(np.max(cols - rows, initial=0))
    n = matrix.shape[0]
    ab = np.zeros((u + 1, n))
    for d in range(u + 1):
        ab[u - d, d:] = matrix.diagonal(d)
    return ab


def _compiled_entry(kernel, args):
    """The compiled function numba's dispatcher ``kernel`` runs for ``args``' types, called
    directly: the dispatcher's type resolution costs about 3 us a call for the fused step's
    tuple of 26 arrays (measured 8.3 against 5.2 us for the whole call).  The caller must pass
    arguments of the same types (:meth:`TrackModel._fused_step` checks the identity of the
    arrays it does not own); a kernel that is not a numba dispatcher is returned as it is."""
    try:
        return kernel.overloads[tuple(kernel.typeof_pyval(a) for a in args)].entry_point
    except (AttributeError, KeyError):
        return kernel


def _step_geometry(mesh: TrackMesh) -> tuple:
    """``(element_dofs, mesh, nodes, table)``: the mesh as the fused step's geometry takes it
    (:func:`railjoint_track.kernels.wheel_geometry`): the values ``TrackMesh.element_at`` gives,
    per element ``[length, phi or 0, length**3]`` (Python's power, as ``local_compliance``)."""
    lengths = ([mesh.element_length] * mesh.elements if mesh.uniform
               else [float(length) for length in mesh.element_lengths])
    if mesh.phi is None:
        phis = [0.0] * mesh.elements
    else:
        phis = [mesh.phi] * mesh.elements if mesh.uniform else [float(phi) for phi in mesh.element_phis]
    table = np.array([[length, phi, length**3] for length, phi in zip(lengths, phis)]).reshape(-1, 3)
    flags = [mesh.element_length, float(mesh.uniform), float(mesh.phi is not None), mesh.bending_stiffness]
    return (np.ascontiguousarray(mesh.element_dofs, dtype=np.int64), np.array(flags, dtype=float),
            np.ascontiguousarray(mesh.positions, dtype=float), table)


class TrackModel:
    """The track (any :class:`TrackParameters` variant), stepped in time under moving wheel loads.

    ``state`` is a (3, n) array ``[u, u', u'']`` over the global DOFs.  Writing into it is
    allowed; give ``state_id`` a fresh value then (cached step responses are keyed by it).
    """

    def __init__(self, params: TrackParameters):
        self.params = params
        self.mesh = TrackMesh(params)
        M, C, K = assemble_sparse(params, self.mesh)
        bands = [upper_band(A) for A in (M, C, K)]
        self.bandwidth = max(ab.shape[0] for ab in bands) - 1
        self._mass, self._damping, self._stiffness = (self._pad(ab) for ab in bands)
        self.state = np.zeros((3, self.mesh.size))
        self.state_id = next(_state_ids)
        # the compiled step (railjoint_track.kernels): M and C as their nonzero diagonals, the
        # entry points specialised to the band
        self._operator = kernels.history_operator(self._mass, self._damping)
        self._history = np.zeros((2, self.mesh.size + 2 * self._operator[3]))
        self._free = np.empty(self.mesh.size)
        self._kernels = kernels.compiled(self.bandwidth)
        self._step_size = None
        self._free_key = None
        self._wheels = None
        self._monitor = self.mesh.locate(params.monitor_position)
        nearest = int(np.argmin(np.abs(self.mesh.sleeper_positions - params.monitor_position)))
        self._monitor_sleeper = self.mesh.sleeper_dofs[nearest]
        self._phi = self.mesh.phi  # None: Euler-Bernoulli (Hermite shape functions)
        self._geometry = _step_geometry(self.mesh)
        self._step_arrays = None  # the fused step's arrays (kernels track_step), per h and wheels
        self._bound_step = None   # (state, load_peaks, arrays, the compiled entry for them)
        self._setup_loads(nearest)
        self._setup_gaps(M, C, K)

    def _pad(self, ab):
        pad = self.bandwidth + 1 - ab.shape[0]
        return np.vstack([np.zeros((pad, ab.shape[1])), ab]) if pad else ab

    def matrices(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Upper band storage of ``(M, C, K)`` (for checks and other solvers)."""
        return self._mass, self._damping, self._stiffness

    def load_vector(self, positions, forces) -> np.ndarray:
        """Consistent nodal load of point forces ``forces`` [N] at ``positions`` [m]."""
        f = np.zeros(self.mesh.size)
        for x, force in zip(positions, forces):
            dofs, shape = self.mesh.locate(x)
            f[dofs] += shape * force
        return f

    def set_static(self, positions, forces) -> None:
        """Static deflection ``K u = f`` under the wheel forces; zero velocity and acceleration.

        With hanging sleepers, ``K(S) u = f + g(S)`` for the set S of closed gaps, iterated from
        all open until S is the set the solution closes (:meth:`_static_contact`)."""
        self.state[:] = 0.0
        load = self.load_vector(positions, forces)
        if self._gaps is None:
            self.state[0] = solveh_banded(self._stiffness, load)
        else:
            self._static_contact(load)
        self.state_id = next(_state_ids)
        self.load_peaks[:] = (np.nan, -1.0, np.nan, -1.0)
        self.record_loads()

    # --- hanging sleepers: unilateral supports with a gap ------------------------------------------

    #: Contact-set iterations of a static solution or a step before giving up.
    MAX_CONTACT_ITERATIONS = 50

    def _setup_gaps(self, M, C, K) -> None:
        """For the sleepers with ``gap > 0``: the closed-gap matrices and each gap's spring.

        The gap spring-damper of sleeper i (the support on two layers, the ballast spring on
        three) acts on ``d_i = z_i - z_b,i`` (``z_b = 0`` on two layers) with the force
        ``k_i (d_i - gap_i) + c_i d_i'`` while closed (``d_i > gap_i``) and none while open.
        Closed, its ``-k_i gap_i`` is the constant load ``g = k_i gap_i (e_i - e_b,i)``."""
        values = sleeper_values(self.params)
        gapped = np.flatnonzero(values["gap"] > 0.0)
        self._gaps = None
        #: the hanging sleepers (indices, ascending) and whether each gap is closed in the
        #: matrices in use (() without hanging sleepers)
        self.gap_sleepers = tuple(int(i) for i in gapped)
        self.contact = ()
        #: whether the latest :meth:`step` ended with another contact set than it started with
        self.contact_switched = False
        if gapped.size == 0:
            return
        mesh, n = self.mesh, self.mesh.size
        if mesh.layers == 2:
            k, c = values["support_stiffness"][gapped], values["support_damping"][gapped]
            below = None
        else:
            k, c = values["ballast_stiffness"][gapped], values["ballast_damping"][gapped]
            below = mesh.ballast_dofs[gapped]
        top = mesh.sleeper_dofs[gapped]
        # the unit relative displacement d_i of each gap as sparse rows (gaps x n)
        rows = np.arange(len(gapped))
        if below is None:
            D = sparse.csr_matrix((np.ones(len(gapped)), (rows, top)), shape=(len(gapped), n))
        else:
            D = sparse.csr_matrix((np.r_[np.ones(len(gapped)), -np.ones(len(gapped))],
                                   (np.r_[rows, rows], np.r_[top, below])), shape=(len(gapped), n))
        self._gaps = {"index": gapped, "gap": values["gap"][gapped], "k": k, "c": c, "D": D,
                      "M": M, "C": C, "K": K, "load": D.T @ (k * values["gap"][gapped])}
        self.contact = None  # forces _use_contact to build the matrices
        self._forced_contact = None
        self._gap_load = None
        self._use_contact((False,) * len(gapped))

    def _gap_forces(self, state) -> np.ndarray:
        """``k_i (d_i - gap_i) + c_i d_i'``: what each gap spring-damper carries if closed [N]."""
        gaps = self._gaps
        return gaps["k"] * (gaps["D"] @ state[0] - gaps["gap"]) + gaps["c"] * (gaps["D"] @ state[1])

    def _contact_of(self, state) -> tuple:
        """The contact set a state implies: closed where the sleeper is below its gap,
        ``d > gap`` (the position alone, so that a set of forces has one consistent set, or
        none: see :meth:`step`)."""
        gaps = self._gaps
        return tuple((gaps["D"] @ state[0] > gaps["gap"]).tolist())

    def _use_contact(self, closed: tuple) -> None:
        """Matrices, gap load and caches for the set ``closed`` of closed gaps (if it changed)."""
        if closed == self.contact:
            return
        gaps = self._gaps
        is_open = ~np.array(closed, dtype=bool)
        D = gaps["D"]
        K = gaps["K"] - D.T @ sparse.diags(gaps["k"] * is_open) @ D
        C = gaps["C"] - D.T @ sparse.diags(gaps["c"] * is_open) @ D
        self._stiffness = self._pad(upper_band(K))[-(self.bandwidth + 1):]
        self._damping = self._pad(upper_band(C))[-(self.bandwidth + 1):]
        self._sparse = gaps["M"], C.tocsr()
        self._gap_load = D.T @ (gaps["k"] * gaps["gap"] * ~is_open)
        self.contact = closed
        self._step_size = None      # refactorize K_eff
        self._free_key = None

    def _static_contact(self, load) -> None:
        closed = (False,) * len(self._gaps["index"])
        for _ in range(self.MAX_CONTACT_ITERATIONS):
            self._use_contact(closed)
            self.state[0] = solveh_banded(self._stiffness, load + self._gap_load)
            implied = self._contact_of(self.state)
            if implied == closed:
                return
            closed = implied
        raise np.linalg.LinAlgError(f"hanging sleepers: no consistent contact set in "
                                    f"{self.MAX_CONTACT_ITERATIONS} static iterations")

    def _step_contact(self) -> None:
        """Before a step: the contact set forced by :meth:`force_contact`, else the current
        state's."""
        closed = self._forced_contact
        self._use_contact(closed if closed is not None else self._contact_of(self.state))

    def force_contact(self, closed) -> None:
        """Take the step from the current state with the closed set ``closed`` (the monolithic
        solver, after :meth:`step` found another set than its forces were solved with)."""
        self._forced_contact = tuple(closed)
        self._free_key = None

    def _prepare(self, h: float) -> None:
        """Per step size: factorize ``K_eff`` (:func:`railjoint_track.kernels.factorize`: LAPACK
        ``dpbtrf`` from both ends, kept as unit triangular factors for the compiled sweeps)."""
        k_eff = self._stiffness + 2.0 / h * self._damping + 4.0 / h**2 * self._mass
        try:
            self._factor = kernels.factorize(k_eff)
        except np.linalg.LinAlgError as error:
            raise np.linalg.LinAlgError(f"effective track stiffness not positive definite "
                                        f"({error})") from None
        # M and C (C changes with the closed gaps) as the free response's diagonals
        self._operator = kernels.history_operator(self._mass, self._damping)
        if self._history.shape[1] != self.mesh.size + 2 * self._operator[3]:
            self._history = np.zeros((2, self.mesh.size + 2 * self._operator[3]))
        if self._gaps is not None:  # K_eff^-1 g(S): the closed gaps' constant load
            self._gap_response = np.array(self._gap_load, dtype=float)
            self._kernels.solve(*self._factor, self._gap_response)
        self._wheels = None  # the cached rows of K_eff^-1 depend on h and the contact set
        self._free_key = None
        self._step_arrays = None
        self._step_size = h

    def _allocate(self, wheels: int) -> None:
        """Work arrays for ``wheels`` positions."""
        n, m = self.mesh.size, wheels
        self._elements = np.full(m, -1, dtype=np.int64)  # element under each wheel, of the cached rows
        self._rows = np.empty((4 * m, n))    # K_eff^-1 rows of those elements' DOFs
        self._influence_weights = np.zeros((m, 4 * m))  # shape functions, block diagonal
        self._weights = np.zeros(4 * m)      # forces times shape functions, for the commit
        self._local = np.zeros(m)            # the wheels' local compliances c(xi)
        # points: the m wheels, the monitor point, its sleeper
        dofs, shape = self._monitor
        self._point_dofs = np.concatenate([np.zeros(4 * m, dtype=np.int64), dofs,
                                           [self._monitor_sleeper]]).astype(np.int64)
        self._point_weights = np.zeros((4 * m + 5, m + 2))
        self._point_weights[4 * m:4 * m + 4, m] = shape
        self._point_weights[4 * m + 4, m + 1] = 1.0
        self._points = np.empty((4 + m, m + 2))
        self._outputs = np.empty((3, m + 2))
        self._inputs = np.empty((2, m))      # the fused step's positions and forces
        self._report = np.empty(2 * m + 10)  # its FMU outputs (fmu_step)
        self._positions = None
        self._points_key = None
        self._step_arrays = None
        self._wheels = m

    def _ready(self, h: float, positions) -> bool:
        """Contact set (hanging sleepers), factor, work arrays and the wheels' rows and shape
        functions for a step of size h to ``positions``; returns whether the free response of
        the current state is stale."""
        if self._gaps is not None:
            self._step_contact()
        if h != self._step_size:
            self._prepare(h)
        if len(positions) != self._wheels:
            self._allocate(len(positions))
        if tuple(positions) != self._positions:
            self._locate(positions)
        return (self.state_id, h, self.contact) != self._free_key

    def _locate(self, positions) -> None:
        """The wheels' elements (their rows of ``K_eff^-1``, refreshed when a wheel enters
        another element), shape functions and local compliances."""
        mesh = self.mesh
        ei, local, element_at = mesh.bending_stiffness, self._local, mesh.element_at
        for j, x in enumerate(positions):
            e, xi, length, phi = element_at(x)  # as mesh.locate
            if e != self._elements[j]:
                dofs = mesh.element_dofs[e]
                self._kernels.inverse_rows(*self._factor, dofs, self._rows[4 * j:4 * j + 4])
                self._point_dofs[4 * j:4 * j + 4] = dofs
                self._elements[j] = e
            xi2, xi3 = xi * xi, xi * xi * xi
            if phi is None:  # hermite_shape, as floats
                shape = (1.0 - 3.0 * xi2 + 2.0 * xi3, length * (xi - 2.0 * xi2 + xi3),
                         3.0 * xi2 - 2.0 * xi3, length * (xi3 - xi2))
            else:  # timoshenko_shape, as floats
                c, half = 1.0 / (1.0 + phi), 0.5 * phi
                shape = (c * (1.0 + phi - phi * xi - 3.0 * xi2 + 2.0 * xi3),
                         c * length * (xi - 2.0 * xi2 + xi3 + half * (xi - xi2)),
                         c * (3.0 * xi2 - 2.0 * xi3 + phi * xi),
                         c * length * (xi3 - xi2 + half * (xi2 - xi)))
            self._influence_weights[j, 4 * j:4 * j + 4] = shape
            local[j] = local_compliance(xi, length, ei, phi or 0.0)
            self._point_weights[4 * j:4 * j + 4, j] = shape
        self._positions = tuple(positions)

    def _free_response(self, h: float) -> None:
        """``u_free`` of the current state (compiled), plus ``K_eff^-1 g(S)`` of the closed gaps'
        load with hanging sleepers."""
        diagonals, offsets, sources, _ = self._operator
        self._kernels.free_response(self.state, h, diagonals, offsets, sources, *self._factor,
                                    self._free, self._history)
        if self._gaps is not None:
            self._free += self._gap_response
        self._free_key = (self.state_id, h, self.contact)

    def _respond(self, h: float, positions) -> None:
        """The free response and the affine response at the points, unless cached."""
        if self._ready(h, positions):
            self._free_response(h)
        key = (self.state_id, h, self.contact, self._positions)
        if key != self._points_key:
            self._kernels.point_response(self.state, self._free, self._rows,
                                         self._influence_weights, self._point_dofs,
                                         self._point_weights, self._points)
            self._points_key = key

    def step_response(self, h: float, positions) -> tuple[np.ndarray, np.ndarray]:
        """The end-of-step displacement as an affine function of the wheel forces.

        Returns ``(u_free, influence)`` with ``u1 = u_free + forces @ influence``: ``u_free``
        solves ``K_eff u = M (4/h^2 u0 + 4/h v0 + a0) + C (2/h u0 + v0)`` and row j of
        ``influence`` is ``K_eff^-1 N_j``, the response to a unit force at ``positions[j]``.
        The free response is cached per (state, h), so coupling iterations from a restored
        state only pay for the force-dependent part.  ``u_free`` is a view, valid until the next
        uncached call; ``influence`` a new array.  The rail under wheel j also deflects by
        ``local_compliance[j] F_j`` (not in ``u``).
        """
        self._respond(h, positions)
        return self._free, self._influence_weights @ self._rows

    def point_response(self, h: float, positions) -> np.ndarray:
        """:meth:`step_response` and the start state at a few points: rows ``[u0, v0, a0,
        u_free, influence_1..m]``, columns the m positions, the monitor point and its sleeper.

        ``u1 = u_free + forces @ influence`` at each point: the FE rail ``N u``; the rail under
        wheel j adds ``local_compliance[j] F_j``.  A view, valid until the next uncached response.
        """
        self._respond(h, positions)
        return self._points

    @property
    def local_compliance(self) -> list:
        """``c(xi_j)`` [m/N] of the positions of the latest step or response: the rail under wheel
        j deflects ``N(x_j) u + c(xi_j) F_j`` (:func:`railjoint_track.beam.local_compliance`)."""
        return self._local.tolist()

    def kernel_arrays(self, h: float) -> dict:
        """The arrays the compiled step works on, for a solver that runs its own compiled loop
        on :mod:`railjoint_track.kernels` (the monolithic solver; no hanging sleepers): the
        factor of ``K_eff`` for step size h, the history operator and its work space, the
        geometry :func:`railjoint_track.kernels.wheel_geometry` takes (after the element DOF
        table), the load map :func:`railjoint_track.kernels.record_loads` takes (CSR
        ``indptr``, ``indices``, ``values``, ``[sleepers, monitor sleeper]``, the monitor's
        loads), the monitor point and sleeper."""
        if h != self._step_size:
            self._prepare(h)
        diagonals, offsets, sources, _ = self._operator
        forward, backward, pivots = self._factor
        dofs, shape = self._monitor
        return {"forward": forward, "backward": backward, "pivots": pivots,
                "diagonals": diagonals, "offsets": offsets, "sources": sources,
                "history": self._history, "geometry": self._geometry, "loads": self._load_map,
                "monitor_dofs": np.asarray(dofs, dtype=np.int64), "monitor_shape": shape,
                "sleeper": int(self._monitor_sleeper)}

    def step(self, h: float, positions, forces) -> np.ndarray:
        """Advance by h [s] with wheel ``forces`` [N] at ``positions`` [m] at the step's end.

        Returns the new ``[u, u', u'']`` (rows) at the positions, the monitor point and its
        sleeper (columns), as a new (3, m + 2) array.  Its displacements under the wheels are
        ``zr_j = N(x_j) u + c(xi_j) F_j`` (the local deflection, once); its velocities and
        accelerations are the FE rail's, ``N(x_j) u'`` and ``N(x_j) u''`` (the quasi-static local
        term's rate is left out: the force rate is not part of the step).

        With hanging sleepers the step is repeated from the same start with the contact set its
        end state implies (:meth:`_contact_of`) until that set is the one it was taken with
        (:attr:`contact`).  When the sets cycle (a gap that, closed, stops the sleeper short of
        it within the step: the damper of the closing contact), those gaps are taken closed.
        ``contact_switched`` says whether the set differs from the one the step started with.
        """
        if self._gaps is None:
            return self._step(h, positions, forces)
        start, start_id = self.state.copy(), self.state_id
        self._step_contact()
        first, tried = self.contact, []
        while True:
            out = self._step(h, positions, forces)
            implied = self._contact_of(self.state)
            if implied == self.contact:
                break
            tried.append(self.contact)
            if implied in tried:  # the sets cycle (a gap closing within the step): close them
                implied = tuple(any(t[i] for t in tried) or implied[i] for i in range(len(implied)))
                if implied in tried:
                    break
            self.state[:] = start
            self.state_id = start_id
            self._forced_contact = implied
        self.contact_switched = self.contact != first
        self._forced_contact = None
        return out

    def _step(self, h: float, positions, forces) -> np.ndarray:
        """One step with the current contact set (:meth:`step`).  Without hanging sleepers one
        compiled call (:meth:`_fused_step`); with them the geometry here and the fused
        ``fmu_step`` kernel: the free response unless cached for this start state, h and contact
        set, the commit, the outputs."""
        if self._gaps is None:
            self._fused_step(h, positions, forces, False)
            return self._outputs.copy()
        fresh = self._ready(h, positions)
        if fresh:
            self._free_response(h)  # with the closed gaps' load: not in the fused step
        np.dot(forces, self._influence_weights, out=self._weights)
        diagonals, offsets, sources, _ = self._operator
        self._kernels.fmu_step(self.state, h, False, diagonals, offsets, sources, *self._factor,
                               self._free, self._history, self._rows, self._weights,
                               self._point_dofs, self._point_weights, self._outputs)
        self.state_id = next(_state_ids)
        out = self._outputs.copy()
        for j, force in enumerate(forces):
            out[0, j] += self._local[j] * force
        return out

    def _fused_step(self, h: float, positions, forces, record: bool) -> None:
        """The step without hanging sleepers as one compiled call (:func:`railjoint_track.kernels`
        ``track_step``): the wheels' geometry (and their rows of ``K_eff^-1`` when a wheel
        entered another element), the free response unless cached for this start state and h,
        the commit, the outputs with the local deflection into ``_outputs`` and, if ``record``,
        the load recording (:meth:`record_loads`) and the FMU outputs into ``_report``."""
        h = float(h)  # the bound compiled entry takes a float64 (an int h would truncate there)
        if h != self._step_size:
            self._prepare(h)
        if len(positions) != self._wheels:
            self._allocate(len(positions))
        arrays = self._step_arrays or self._build_step_arrays()
        key = (self.state_id, h, self.contact)
        fresh = key != self._free_key
        self._free_key = key  # of the start state, restorable
        inputs = self._inputs
        inputs[0], inputs[1] = positions, forces
        bound = self._bound_step
        if bound is not None and bound[0] is self.state and bound[1] is self.load_peaks and bound[2] is arrays:
            bound[3](self.state, h, fresh, inputs, arrays, self.load_peaks, record)
        else:
            args = (self.state, h, fresh, inputs, arrays, self.load_peaks, record)
            self._kernels.track_step(*args)  # through numba's dispatcher: compiles, checks types
            self._bound_step = (self.state, self.load_peaks, arrays,
                                _compiled_entry(self._kernels.track_step, args))
        self._positions = tuple(positions)  # the geometry arrays are of these positions now
        self.state_id = next(_state_ids)

    def _build_step_arrays(self) -> tuple:
        """The arrays of the fused step, in the order ``kernels`` ``track_step`` takes them."""
        diagonals, offsets, sources, _ = self._operator
        element_dofs, mesh, nodes, table = self._geometry
        self._step_arrays = (diagonals, offsets, sources, *self._factor, self._free, self._history,
                             self._rows, self._elements, element_dofs, mesh, nodes, table,
                             self._influence_weights, self._weights, self._local, self._point_dofs,
                             self._point_weights, self._outputs, *self._load_map, self._report)
        return self._step_arrays

    def fmu_step(self, h: float, positions, forces) -> np.ndarray:
        """:meth:`step`, then :meth:`record_loads`, for the track FMU: returns its outputs
        ``[zr_1..m, vr_1..m, z_rail_mon, a_rail_mon, z_sleeper_mon, a_sleeper_mon,
        pad_force_mon, support_force_mon, max_pad_force, max_pad_force_sleeper,
        max_support_force, max_support_force_sleeper]`` (a view, valid until the next step).
        Without hanging sleepers this is one compiled call."""
        if self._gaps is None:
            self._fused_step(h, positions, forces, True)
            return self._report
        out = self.step(h, positions, forces)
        pad, support = self.record_loads()
        report = self._report
        m = out.shape[1] - 2
        report[:m], report[m:2 * m] = out[0, :m], out[1, :m]
        report[2 * m:2 * m + 4] = out[0, m], out[2, m], out[0, m + 1], out[2, m + 1]
        report[2 * m + 4:2 * m + 6] = pad, support
        report[2 * m + 6:] = self.load_peaks
        return report

    def rail_displacement(self, x: float, force: float = 0.0) -> float:
        """Rail deflection at position x [m], interpolated with the element's deflection shape
        functions (:meth:`TrackMesh.locate`), plus the local deflection ``c(xi) force`` under a
        point force [N] acting there (the wheel's own).  ``ValueError`` for x off
        ``[0, length]``."""
        self.mesh.check_position(x)
        dofs, shape = self.mesh.locate(x)
        z = float(shape @ self.state[0, dofs])
        return z + self.mesh.local_compliance(x) * force if force else z

    def rail_response(self, x: float, force: float = 0.0) -> tuple[float, float]:
        """Rail deflection [m] and its rate [m/s] at the material point x [m]; the deflection
        includes the local ``c(xi) force`` of a point force there, the rate is ``N(x) u'``.
        ``ValueError`` for x off ``[0, length]``."""
        self.mesh.check_position(x)
        dofs, shape = self.mesh.locate(x)
        z, v = self.state[:2, dofs] @ shape
        z = float(z)
        return (z + self.mesh.local_compliance(x) * force if force else z), float(v)

    # --- loads on the track: pad and support forces -------------------------------------------

    def _setup_loads(self, monitor: int) -> None:
        """The maps of the state to the sleepers' pad and support forces (:func:`load_matrices`),
        the monitor sleeper's rows, and the running maxima :attr:`load_peaks`."""
        pad, support = load_matrices(self.params, self.mesh)
        self._loads = sparse.vstack([pad, support], format="csr")
        self._sleepers = pad.shape[0]
        self._monitor_loads = self._loads[[monitor, self._sleepers + monitor]]
        self._monitor_index = monitor
        self._load_buffer = np.empty(self._loads.shape[0])
        loads = self._loads
        self._load_map = (loads.indptr.astype(np.int64), loads.indices.astype(np.int64),
                          np.ascontiguousarray(loads.data, dtype=float),
                          np.array([self._sleepers, monitor], dtype=np.int64), np.zeros(2))
        #: running maxima over the run: [max pad force [N], its sleeper index, max support
        #: force [N], its sleeper index], from :meth:`set_static` (which restarts them) and every
        #: :meth:`record_loads`; NaN before.  Part of the model's state: save and restore it
        #: with ``state`` (the FMU does).
        self.load_peaks = np.array([np.nan, -1.0, np.nan, -1.0])

    def track_loads(self) -> tuple[np.ndarray, np.ndarray]:
        """Pad and support force of every sleeper [N] (compression positive) in the current
        state: spring plus damper force of the rail pad and of the layer right under the sleeper
        (:func:`load_matrices`)."""
        forces = self._loads @ self.state[:2].reshape(-1)
        pad, support = forces[:self._sleepers], forces[self._sleepers:]
        if self._gaps is not None:  # the closed gaps of the latest step or static solution
            closed = np.array(self.contact, dtype=bool)
            support[self._gaps["index"]] = np.where(closed, self._gap_forces(self.state), 0.0)
        return pad, support

    def monitor_loads(self) -> tuple[float, float]:
        """Pad and support force [N] at the sleeper nearest ``monitor_position``."""
        if self._gaps is not None and self._monitor_index in self._gaps["index"]:
            pad, support = self.track_loads()
            return float(pad[self._monitor_index]), float(support[self._monitor_index])
        pad, support = self._monitor_loads @ self.state[:2].reshape(-1)
        return float(pad), float(support)

    def record_loads(self) -> tuple[float, float]:
        """Update the running maxima :attr:`load_peaks` from the current state; returns the
        monitor sleeper's pad and support forces [N] (as :meth:`monitor_loads`)."""
        if self._gaps is None and csr_matvec is not None:  # one product into a kept buffer
            loads, forces = self._loads, self._load_buffer
            forces[:] = 0.0
            csr_matvec(loads.shape[0], loads.shape[1], loads.indptr, loads.indices, loads.data,
                       self.state[:2].reshape(-1), forces)
            pad, support = forces[:self._sleepers], forces[self._sleepers:]
        else:
            pad, support = self.track_loads()
        peaks = self.load_peaks
        i, j = int(pad.argmax()), int(support.argmax())
        if not pad[i] <= peaks[0]:  # also when the peak is still NaN
            peaks[0], peaks[1] = pad[i], i
        if not support[j] <= peaks[2]:
            peaks[2], peaks[3] = support[j], j
        monitor = self._monitor_index
        return float(pad[monitor]), float(support[monitor])

    def monitors(self) -> tuple[float, float, float, float]:
        """Rail displacement and acceleration at ``monitor_position`` and the nearest sleeper's."""
        dofs, shape = self._monitor
        s = self._monitor_sleeper
        return (float(shape @ self.state[0, dofs]), float(shape @ self.state[2, dofs]),
                float(self.state[0, s]), float(self.state[2, s]))
