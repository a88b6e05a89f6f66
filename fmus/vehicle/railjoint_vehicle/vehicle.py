"""Half car body + one bogie + two wheels: the 5-DOF vertical vehicle model.

Degrees of freedom ``q = [zc, zt, beta_t, zw1, zw2]`` (docs/conventions.md): car body bounce,
bogie bounce, bogie pitch, leading and trailing wheel displacement, all positive downward [m, rad].
``beta_t > 0`` lowers the leading end: the bogie frame above wheel 1 moves ``zt + lt beta_t``,
above wheel 2 ``zt - lt beta_t``.  The spring energy is

    V = 1/2 Ks2 (zc - zt)^2 + 1/2 Ks1 (zt + lt beta_t - zw1)^2 + 1/2 Ks1 (zt - lt beta_t - zw2)^2

and ``K`` is its Hessian (``C`` the same with the dampers).  Displacements are measured from the
state with unstretched springs; gravity acts on every mass; the contact forces ``F1, F2`` [N]
(compression positive) push the wheels up::

    M q'' + C q' + K q = M_g g - B F,    B = [[0, 0, 0, 1, 0], [0, 0, 0, 0, 1]]^T
"""
import math
from dataclasses import dataclass, field, fields

import numpy as np

from .newmark import STEP_TOLERANCE, NewmarkAffine

GRAVITY = 9.81  # [m/s^2]
#: The degrees of freedom, in the order of ``q`` (and of each row of ``VehicleModel.state``).
DOFS = ("zc", "zt", "beta_t", "zw1", "zw2")
#: Indices of the two wheel displacements in ``q``.
WHEEL_DOFS = (DOFS.index("zw1"), DOFS.index("zw2"))


def _parameter(default, unit, minimum, maximum, description, **more):
    """A field with its default and, as metadata, SI unit (FMU notation), physical bounds and
    description: the one source of the scenario's [vehicle] keys and the FMU's parameters.
    (Each physics package has its own copy: an FMU carries only its own package.)"""
    return field(default=default, metadata={"unit": unit, "minimum": minimum, "maximum": maximum,
                                            "description": description, **more})


@dataclass(frozen=True)
class VehicleParameters:
    """Vehicle data in SI units (defaults: a 22.5 t axle load wagon, one bogie side)."""
    carbody_mass: float = _parameter(20000.0, "kg", 100.0, 1e5, "Car body mass on this bogie side")
    bogie_mass: float = _parameter(1300.0, "kg", 50.0, 2e4, "Bogie mass")
    bogie_pitch_inertia: float = _parameter(700.0, "kg.m2", 1.0, 1e5, "Bogie pitch moment of inertia")
    wheelset_mass: float = _parameter(600.0, "kg", 50.0, 5000.0, "Unsprung mass per wheel")
    primary_stiffness: float = _parameter(3.0e6, "N/m", 1e4, 1e9, "Primary suspension stiffness per wheel")
    primary_damping: float = _parameter(3.0e4, "N.s/m", 0.0, 1e7, "Primary suspension damping per wheel")
    secondary_stiffness: float = _parameter(2.5e6, "N/m", 1e4, 1e9, "Secondary suspension stiffness")
    secondary_damping: float = _parameter(4.0e4, "N.s/m", 0.0, 1e7, "Secondary suspension damping")
    half_wheelbase: float = _parameter(0.9, "m", 0.3, 3.0, "Half bogie wheelbase lt")
    speed: float = _parameter(27.7778, "m/s", 0.0, 150.0, "Constant running speed")
    start_position: float = _parameter(11.7, "m", -math.inf, math.inf, "Leading wheel position at t = 0",
                                       allowed="both wheels on the track")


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


def check_vehicle_parameters(p: VehicleParameters) -> None:
    """Raise ``ValueError`` naming the first parameter outside its allowed range."""
    for name in ("carbody_mass", "bogie_mass", "bogie_pitch_inertia", "wheelset_mass",
                 "primary_stiffness", "secondary_stiffness", "half_wheelbase"):
        if not getattr(p, name) > 0.0:
            raise ValueError(f"{name} must be > 0, got {getattr(p, name)}")
    for name in ("primary_damping", "secondary_damping", "speed"):
        if not getattr(p, name) >= 0.0:
            raise ValueError(f"{name} must be >= 0, got {getattr(p, name)}")
    for item in fields(p):  # the rest of each field's bounds (the scenario's ranges: one table)
        problem = bound_problem(getattr(p, item.name), item.metadata)
        if problem:
            raise ValueError(f"{item.name} {problem}")


def static_wheel_load(p: VehicleParameters) -> float:
    """Static load per wheel ``P0 = ((Mc + Mt)/2 + Mw) g`` [N]."""
    return ((p.carbody_mass + p.bogie_mass) / 2.0 + p.wheelset_mass) * GRAVITY


def mass_matrix(p: VehicleParameters) -> np.ndarray:
    """``diag(Mc, Mt, Jt, Mw, Mw)`` [kg, kg m^2]."""
    return np.diag([p.carbody_mass, p.bogie_mass, p.bogie_pitch_inertia,
                    p.wheelset_mass, p.wheelset_mass])


def _suspension_matrix(primary: float, secondary: float, lt: float) -> np.ndarray:
    """Hessian of the suspension energy for per-wheel primary and secondary coefficients."""
    k1, k2 = primary, secondary
    return np.array([
        [k2, -k2, 0.0, 0.0, 0.0],
        [-k2, k2 + 2 * k1, 0.0, -k1, -k1],
        [0.0, 0.0, 2 * k1 * lt**2, -k1 * lt, k1 * lt],
        [0.0, -k1, -k1 * lt, k1, 0.0],
        [0.0, -k1, k1 * lt, 0.0, k1],
    ])


def stiffness_matrix(p: VehicleParameters) -> np.ndarray:
    """Suspension stiffness ``K`` [N/m, N/rad, N m/rad]; pitch term ``2 Ks1 lt^2``."""
    return _suspension_matrix(p.primary_stiffness, p.secondary_stiffness, p.half_wheelbase)


def damping_matrix(p: VehicleParameters) -> np.ndarray:
    """Suspension damping ``C``, same pattern as ``K``; pitch term ``2 Cs1 lt^2``."""
    return _suspension_matrix(p.primary_damping, p.secondary_damping, p.half_wheelbase)


def gravity_load(p: VehicleParameters) -> np.ndarray:
    """Weight on each DOF ``[Mc g, Mt g, 0, Mw g, Mw g]`` [N]."""
    return np.array([p.carbody_mass, p.bogie_mass, 0.0, p.wheelset_mass, p.wheelset_mass]) * GRAVITY


def wheel_positions(p: VehicleParameters, time: float) -> tuple[float, float]:
    """Constant speed: ``x1 = start_position + V t``, ``x2 = x1 - 2 lt`` [m]."""
    x1 = p.start_position + p.speed * time
    return x1, x1 - 2.0 * p.half_wheelbase


def static_state(p: VehicleParameters, wheel_displacements) -> np.ndarray:
    """Body DOFs in equilibrium above wheels held at ``wheel_displacements`` [m].

    Solves the first three rows of ``K q = M_g g`` for ``(zc, zt, beta_t)``; the wheels then
    carry exactly ``P0`` each (the vehicle is statically determinate on two wheels).
    """
    K = stiffness_matrix(p)
    zw = np.asarray(wheel_displacements, dtype=float)
    body = np.linalg.solve(K[:3, :3], gravity_load(p)[:3] - K[:3, 3:] @ zw)
    return np.concatenate([body, zw])


class VehicleModel:
    """The vehicle integrated in time by the average-acceleration Newmark scheme.

    ``state`` is a (3, 5) array ``[q, q', q'']``; ``step`` takes the contact forces at the end
    of the step (the scheme is implicit in them, so an iterative master converges to the
    monolithic solution).
    """

    def __init__(self, params: VehicleParameters):
        self.params = params
        self.mass = mass_matrix(params)
        self.damping = damping_matrix(params)
        self.stiffness = stiffness_matrix(params)
        self.gravity = gravity_load(params)
        self.state = np.zeros((3, 5))
        self.time = 0.0
        self._step = None

    def set_static(self, wheel_displacements, contact_forces) -> None:
        """Start from static equilibrium with the wheels at ``wheel_displacements``.

        The acceleration is what the given contact forces leave unbalanced (zero when they
        equal the static wheel load).
        """
        q = static_state(self.params, wheel_displacements)
        self.state[0] = q
        self.state[1] = 0.0
        self.state[2] = np.linalg.solve(self.mass, self.load(contact_forces) - self.stiffness @ q)

    def load(self, contact_forces) -> np.ndarray:
        """External load ``M_g g - B F`` [N]."""
        f = self.gravity.copy()
        f[3:] -= contact_forces
        return f

    def newmark(self, step_size: float) -> NewmarkAffine:
        """The Newmark step of size h as one affine map ``s1 = A s0 + b + W F`` of the state
        ``s = [q, q', q'']`` (flattened) and the contact forces ``F = (F1, F2)``; the wheels'
        rows of W are minus their block of ``K_eff^-1`` (their compliance in the step).  A step
        within :data:`~railjoint_vehicle.newmark.STEP_TOLERANCE` of the last one reuses its map."""
        if self._step is None or not abs(step_size - self._step.step_size) <= STEP_TOLERANCE * self._step.step_size:
            wheels = np.zeros((5, 2))  # -B: the contact forces push the wheels up
            wheels[WHEEL_DOFS[0], 0] = wheels[WHEEL_DOFS[1], 1] = -1.0
            self._step = NewmarkAffine(self.mass, self.damping, self.stiffness, step_size,
                                       offset=self.gravity, load_matrix=wheels)
        return self._step

    def step(self, step_size: float, contact_forces) -> None:
        """Advance by ``step_size`` [s] with the contact forces ``(F1, F2)`` at the step's end."""
        self.newmark(step_size).step(self.state, contact_forces)
        self.time += step_size

    def wheel_positions(self) -> tuple[float, float]:
        return wheel_positions(self.params, self.time)
