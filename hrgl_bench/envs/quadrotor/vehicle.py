"""The quadrotor airframe: its parameters and the MJCF asset ``hrgl_bench/assets/quadrotor.xml``.

The XML is the single source of the vehicle's numbers. :meth:`VehicleParams.from_mjcf` reads them back from a
parsed model and :meth:`VehicleParams.apply_to` writes changed ones into it, moving the rotor sites, the
visual motor/prop geoms and the landing skids together so the drawing always matches the physics.

Conventions (see the XML header): body frame FLU (x forward, y left, z up), world frame x east, y north,
z up. Rotors in actuator order ``fr, rl, fl, rr``. Spin +1 means counter-clockwise seen from above; the
airframe feels the opposite reaction torque, so a rotor's yaw gear is ``-spin * yaw_torque_coef``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
from dm_control import mjcf

ROTOR_NAMES: tuple[str, str, str, str] = ("fr", "rl", "fl", "rr")
# Signs of each rotor's (x, y) body coordinates: front = +x, left = +y.
ROTOR_CORNERS: tuple[tuple[int, int], ...] = ((1, -1), (-1, 1), (1, 1), (-1, -1))
# Indices of the two diagonal pairs in ROTOR_NAMES order: (fr, rl) and (fl, rr).
DIAGONAL_PAIRS: tuple[tuple[int, int], tuple[int, int]] = ((0, 1), (2, 3))

AIRFRAME_BODY = "airframe"
FREE_JOINT = "root"
_SKID_GEOMS = ("skid_left", "skid_right", "skid_left_collision", "skid_right_collision")
_ARM_GEOMS = ("arm_fr_rl", "arm_fl_rr")


def vehicle_xml_path() -> Path:
    """Path of the shipped vehicle MJCF."""
    return Path(str(resources.files("hrgl_bench.assets").joinpath("quadrotor.xml")))


@dataclass(frozen=True)
class VehicleParams:
    """Physical parameters of the quadrotor; the defaults are the values in ``quadrotor.xml``.

    Attributes:
        mass: total mass in kg, battery included (about a 450 mm-class camera drone).
        inertia: principal moments of inertia (Ixx, Iyy, Izz) about the body axes at the CoM, kg m^2.
        arm_length: horizontal distance from the CoM to each rotor axis, m; the rotors sit at +-45 degrees
            from the nose (X configuration), so each is ``arm_length / sqrt(2)`` forward/back and left/right.
        rotor_height: height of the rotor thrust points above the CoM, m. Thrust is along body z, so this moves
            the point of application without changing the torques.
        max_thrust: the largest thrust one rotor can make, N (its actuator ctrlrange is ``[0, max_thrust]``).
        yaw_torque_coef: yaw reaction torque per newton of rotor thrust, m (torque = coef * thrust).
        rotor_spin: spin direction per rotor in ``ROTOR_NAMES`` order, +1 counter-clockwise seen from above,
            -1 clockwise. Diagonal rotors must share a direction and the two diagonals must differ.
        prop_radius: propeller radius, m; drawn only (rotor aerodynamics are not simulated).
        rest_height: CoM height when the vehicle stands on its skids on flat ground, m; also the height of the
            body in the XML's reference pose, so the vehicle starts standing on a ground plane at z = 0.
        timestep: physics timestep, s.
        gravity: gravitational acceleration, m/s^2 (acting along world -z).
        air_density: density of air for MuJoCo's fluid drag, kg/m^3 (sea level, 15 degrees C).
        air_viscosity: dynamic viscosity of air for MuJoCo's fluid drag, Pa s.
    """

    mass: float = 1.25
    inertia: tuple[float, float, float] = (0.007, 0.0075, 0.013)
    arm_length: float = 0.17
    rotor_height: float = 0.03
    max_thrust: float = 9.0
    yaw_torque_coef: float = 0.016
    rotor_spin: tuple[int, int, int, int] = (1, 1, -1, -1)
    prop_radius: float = 0.11
    rest_height: float = 0.1
    timestep: float = 0.005
    gravity: float = 9.81
    air_density: float = 1.225
    air_viscosity: float = 1.8e-5

    def __post_init__(self) -> None:
        _check_positive(self, ("mass", "arm_length", "max_thrust", "yaw_torque_coef", "prop_radius",
                               "rest_height", "timestep", "gravity"))
        _check_non_negative(self, ("air_density", "air_viscosity"))
        _check_inertia(self.inertia)
        check_rotor_spin(self.rotor_spin)
        if self.thrust_to_weight <= 1.0:
            raise ValueError(f"thrust-to-weight ratio {self.thrust_to_weight:.2f} cannot lift the vehicle")

    @property
    def weight(self) -> float:
        """Weight in newtons."""
        return self.mass * self.gravity

    @property
    def thrust_to_weight(self) -> float:
        """All four rotors at full thrust divided by the weight."""
        return 4.0 * self.max_thrust / self.weight

    @property
    def hover_thrust(self) -> float:
        """Thrust per rotor that holds the vehicle in a level hover, N."""
        return self.weight / 4.0

    @property
    def yaw_gears(self) -> np.ndarray:
        """The sixth gear entry of each rotor's motor: yaw torque per newton of thrust, signed."""
        return -np.asarray(self.rotor_spin, dtype=float) * self.yaw_torque_coef

    def rotor_positions(self) -> np.ndarray:
        """``(4, 3)`` rotor thrust points in the body frame, in ``ROTOR_NAMES`` order."""
        offset = self.arm_length / math.sqrt(2.0)
        return np.array([[sx * offset, sy * offset, self.rotor_height] for sx, sy in ROTOR_CORNERS])

    @classmethod
    def from_xml(cls, path: str | Path | None = None) -> VehicleParams:
        """Read the parameters of a vehicle MJCF file (the shipped one by default)."""
        return cls.from_mjcf(mjcf.from_path(str(path or vehicle_xml_path())))

    @classmethod
    def from_mjcf(cls, root: mjcf.RootElement) -> VehicleParams:
        """Read the parameters of a parsed vehicle model laid out like ``quadrotor.xml``."""
        inertial = _find(root, "body", AIRFRAME_BODY).inertial
        arm_length, rotor_height = _read_rotor_geometry(root)
        max_thrust, yaw_coef, spin = _read_motors(root)
        skid = _find(root, "geom", _SKID_GEOMS[0])
        option = root.option
        return cls(
            mass=float(inertial.mass),
            inertia=tuple(float(v) for v in inertial.diaginertia),
            arm_length=arm_length,
            rotor_height=rotor_height,
            max_thrust=max_thrust,
            yaw_torque_coef=yaw_coef,
            rotor_spin=spin,
            prop_radius=float(_find(root, "geom", "prop_fr").size[0]),
            rest_height=float(skid.size[0] - skid.fromto[2]),
            timestep=float(option.timestep),
            gravity=float(-option.gravity[2]),
            air_density=float(option.density),
            air_viscosity=float(option.viscosity),
        )

    def apply_to(self, root: mjcf.RootElement) -> mjcf.RootElement:
        """Write these parameters into a parsed vehicle model (in place) and return it."""
        body = _find(root, "body", AIRFRAME_BODY)
        body.inertial.mass = self.mass
        body.inertial.diaginertia = list(self.inertia)
        body.pos = [0.0, 0.0, self.rest_height]
        _write_rotor_geometry(root, self)
        _write_motors(root, self)
        _write_skids(root, self.rest_height)
        _write_physics_options(root, self)
        return root


def load_vehicle_mjcf(params: VehicleParams | None = None) -> mjcf.RootElement:
    """The shipped vehicle as a PyMJCF model, with ``params`` written in when given."""
    root = mjcf.from_path(str(vehicle_xml_path()))
    if params is not None:
        params.apply_to(root)
    return root


def check_rotor_spin(spin: tuple[int, ...]) -> None:
    """Raise ValueError unless diagonal rotors share a spin and the two diagonals spin opposite ways.

    Equal spins on a diagonal are what lets the mixer make a yaw torque with no roll or pitch torque; a model
    with one rotor's sign flipped can still hover but rolls whenever it is asked to yaw.
    """
    if len(spin) != 4 or any(s not in (1, -1) for s in spin):
        raise ValueError(f"rotor_spin must be four values of +1/-1, got {spin}")
    (a, b), (c, d) = DIAGONAL_PAIRS
    if spin[a] != spin[b] or spin[c] != spin[d] or spin[a] == spin[c]:
        raise ValueError(f"diagonal rotors must spin alike and the diagonals oppositely, got {spin} "
                         f"for rotors {ROTOR_NAMES}")


def _check_positive(params: VehicleParams, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(params, name)
        if not (math.isfinite(value) and value > 0):
            raise ValueError(f"VehicleParams.{name} must be positive, got {value}")


def _check_non_negative(params: VehicleParams, names: tuple[str, ...]) -> None:
    for name in names:
        value = getattr(params, name)
        if not (math.isfinite(value) and value >= 0):
            raise ValueError(f"VehicleParams.{name} must be >= 0, got {value}")


def _check_inertia(inertia: tuple[float, float, float]) -> None:
    if len(inertia) != 3 or min(inertia) <= 0:
        raise ValueError(f"inertia must be three positive principal moments, got {inertia}")
    a, b, c = inertia
    # MuJoCo rejects moments that no physical mass distribution can have.
    if a + b < c or a + c < b or b + c < a:
        raise ValueError(f"inertia {inertia} violates the triangle inequality")


def _find(root: mjcf.RootElement, namespace: str, name: str) -> mjcf.Element:
    element = root.find(namespace, name)
    if element is None:
        raise ValueError(f"vehicle model '{root.model}' has no {namespace} named '{name}'")
    return element


def _read_rotor_geometry(root: mjcf.RootElement) -> tuple[float, float]:
    positions = np.array([_find(root, "site", f"rotor_{n}").pos for n in ROTOR_NAMES], dtype=float)
    offsets = np.abs(positions[:, :2])
    signs = np.sign(positions[:, :2]).astype(int)
    if not np.allclose(offsets, offsets[0, 0], rtol=1e-4) or any(
            tuple(s) != corner for s, corner in zip(signs, ROTOR_CORNERS, strict=True)):
        raise ValueError(f"rotor sites {positions.tolist()} are not a symmetric X in order {ROTOR_NAMES}")
    if not np.allclose(positions[:, 2], positions[0, 2]):
        raise ValueError("rotor sites must all be at the same height")
    # The XML stores the rotor offsets, not the arm length; micrometre rounding undoes their decimal cut.
    return round(float(offsets[0, 0] * math.sqrt(2.0)), 6), float(positions[0, 2])


def _read_motors(root: mjcf.RootElement) -> tuple[float, float, tuple[int, int, int, int]]:
    gears, tops = [], []
    for name in ROTOR_NAMES:
        motor = _find(root, "actuator", f"thrust_{name}")
        gear = np.asarray(motor.gear, dtype=float)
        if not np.allclose(gear[:5], (0, 0, 1, 0, 0)):
            raise ValueError(f"motor thrust_{name} must push along its site's z: gear {gear.tolist()}")
        low, high = motor.ctrlrange
        if low != 0:
            raise ValueError(f"motor thrust_{name} must have ctrlrange starting at 0, got {low}")
        gears.append(gear[5])
        tops.append(float(high))
    if not np.allclose(tops, tops[0]) or not np.allclose(np.abs(gears), abs(gears[0])):
        raise ValueError("all rotors must share max thrust and yaw coefficient")
    spin = tuple(-int(np.sign(g)) for g in gears)
    return tops[0], abs(float(gears[0])), spin


def _write_rotor_geometry(root: mjcf.RootElement, params: VehicleParams) -> None:
    positions = params.rotor_positions()
    for name, pos in zip(ROTOR_NAMES, positions, strict=True):
        _find(root, "site", f"rotor_{name}").pos = pos.tolist()
        _find(root, "geom", f"motor_{name}").pos = pos.tolist()
        prop = _find(root, "geom", f"prop_{name}")
        prop.pos = [pos[0], pos[1], pos[2] + 0.015]
        prop.size = [params.prop_radius, prop.size[1]]
    for name in _ARM_GEOMS:
        arm = _find(root, "geom", name)
        arm.size = [params.arm_length, arm.size[1], arm.size[2]]


def _write_motors(root: mjcf.RootElement, params: VehicleParams) -> None:
    for name, yaw_gear in zip(ROTOR_NAMES, params.yaw_gears, strict=True):
        motor = _find(root, "actuator", f"thrust_{name}")
        motor.gear = [0.0, 0.0, 1.0, 0.0, 0.0, float(yaw_gear)]
        motor.ctrlrange = [0.0, params.max_thrust]


def _write_skids(root: mjcf.RootElement, rest_height: float) -> None:
    for name in _SKID_GEOMS:
        skid = _find(root, "geom", name)
        z = float(skid.size[0]) - rest_height
        fromto = np.asarray(skid.fromto, dtype=float)
        fromto[[2, 5]] = z
        skid.fromto = fromto.tolist()


def _write_physics_options(root: mjcf.RootElement, params: VehicleParams) -> None:
    root.option.timestep = params.timestep
    root.option.gravity = [0.0, 0.0, -params.gravity]
    root.option.density = params.air_density
    root.option.viscosity = params.air_viscosity
