"""Cascaded flight controller for the quadrotor: position -> velocity -> attitude -> torque -> rotor thrusts.

Structure (all loops run every physics step):

1. Position loop (P): the position error becomes a velocity command, clipped to the horizontal speed limit
   (by norm, so diagonal moves are not faster) and to separate climb/descent limits.
2. Velocity loop (PI with a clamped integrator): the velocity error becomes an acceleration command, clipped
   by norm in the horizontal plane. The integrator absorbs a wrong mass or a steady wind.
3. Thrust vector: ``F = m (a + g e3)``, with F_z kept above a floor and the tilt of F limited to
   ``max_tilt``, so a large horizontal command never trades away altitude.
4. Attitude (geometric control on SO(3), Lee, Leok & McClamroch 2010): the desired body z axis is F / |F|,
   the desired heading fixes the body x axis; the attitude error ``e_R = vee(Rd^T R - R^T Rd) / 2`` and
   the body-rate error give the torque ``J (-k_R e_R - k_w e_w) + w x J w``. Gains are set as natural
   frequency and damping per axis, scaled by the inertia, so they do not depend on the airframe.
5. Mixer: the allocation matrix of the compiled model's rotor sites and gears is inverted. Under
   saturation roll/pitch come first (scaled down only if they alone exceed the thrust range), the collective
   thrust is shifted as little as needed to keep them, and yaw gets what headroom is left.

State is read from the MuJoCo free joint (``qpos``: position and quaternion, ``qvel``: world linear and body
angular velocity), not from ``xpos``/``xmat``: after ``mj_step`` those still hold the previous state, one
step stale.

Speed: the per-step path reads ``qpos``/``qvel`` once with ``tolist()`` and then works on Python floats. For
3-vectors and a 4-rotor mix that is several times faster than numpy, whose fixed cost per call (about 1 us,
and tens of us for ``np.cross``) dominates at this size; numpy is used for the one-off setup.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np

from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY


@dataclass(frozen=True)
class ControllerParams:
    """Gains and limits of :class:`CascadedController` and :class:`WaypointFollower`.

    Attributes:
        pos_gain_xy, pos_gain_z: position loop gains, (m/s) per m of error.
        max_speed_xy: horizontal speed limit, m/s (norm of the horizontal velocity command).
        max_climb, max_descent: vertical speed limits, m/s, both positive.
        vel_gain_xy, vel_gain_z: velocity loop proportional gains, (m/s^2) per (m/s).
        vel_int_gain_xy, vel_int_gain_z: velocity loop integral gains, (m/s^2) per m. The horizontal one is
            0 by default: the simulation has no wind to reject, and an integrator that winds up while a long
            move accelerates adds overshoot at the end that it then bleeds off over many seconds.
        max_int_accel: clamp on each axis of the integral term, m/s^2 (anti-windup).
        max_accel_xy: horizontal acceleration command limit, m/s^2.
        min_accel_z: the most downward acceleration asked for, m/s^2 (negative); keeps F_z > 0.
        max_tilt: largest tilt of the thrust vector from vertical, rad.
        att_freq, att_damping: roll/pitch closed-loop natural frequency (rad/s) and damping ratio.
        yaw_freq, yaw_damping: the same for yaw, slower because rotor drag makes little yaw torque.
        max_yaw_rate: rate at which the waypoint follower turns its heading command, rad/s.
        max_collective: largest collective thrust asked for, as a fraction of all rotors at full thrust;
            the rest is headroom for attitude control.
    """

    pos_gain_xy: float = 1.2
    pos_gain_z: float = 1.5
    max_speed_xy: float = 5.0
    max_climb: float = 3.0
    max_descent: float = 2.0
    vel_gain_xy: float = 4.0
    vel_gain_z: float = 5.0
    vel_int_gain_xy: float = 0.0
    vel_int_gain_z: float = 1.0
    max_int_accel: float = 2.0
    max_accel_xy: float = 6.0
    min_accel_z: float = -6.0
    max_tilt: float = math.radians(35.0)
    att_freq: float = 20.0
    att_damping: float = 0.8
    yaw_freq: float = 6.0
    yaw_damping: float = 0.9
    max_yaw_rate: float = 1.5
    max_collective: float = 0.9

    def __post_init__(self) -> None:
        for name in ("pos_gain_xy", "pos_gain_z", "max_speed_xy", "max_climb", "max_descent", "vel_gain_xy",
                     "vel_gain_z", "max_accel_xy", "att_freq", "att_damping", "yaw_freq", "yaw_damping",
                     "max_yaw_rate"):
            if not getattr(self, name) > 0:
                raise ValueError(f"ControllerParams.{name} must be positive, got {getattr(self, name)}")
        if self.vel_int_gain_xy < 0 or self.vel_int_gain_z < 0 or self.max_int_accel < 0:
            raise ValueError("integral gains and max_int_accel must be >= 0")
        if not -9.0 < self.min_accel_z < 0:
            raise ValueError(f"min_accel_z must lie in (-9, 0) m/s^2, got {self.min_accel_z}")
        if not 0 < self.max_tilt < math.pi / 2:
            raise ValueError(f"max_tilt must lie in (0, pi/2), got {self.max_tilt}")
        if not 0 < self.max_collective <= 1:
            raise ValueError(f"max_collective must lie in (0, 1], got {self.max_collective}")


@dataclass(frozen=True, eq=False)
class VehicleBinding:
    """Where one vehicle lives in a compiled MjModel, and the physical numbers the controller needs.

    Everything is read from the compiled model, so the mixer always matches the XML that was actually loaded
    (rotor positions, yaw gear signs, thrust limits), whatever VehicleParams produced it.
    """

    body_id: int
    qpos_adr: int
    qvel_adr: int
    actuator_ids: np.ndarray
    mass: float
    inertia: np.ndarray
    gravity: float
    timestep: float
    rotor_xy: np.ndarray
    yaw_gears: np.ndarray
    max_thrust: float

    @classmethod
    def from_model(cls, model: mujoco.MjModel, body: str = AIRFRAME_BODY) -> VehicleBinding:
        """Bind to the body named ``body``, or to the only body named ``<namespace>/<body>``."""
        body_id = _find_body(model, body)
        free_body = _free_body_of(model, body_id)
        _check_rigidly_aligned(model, body_id, free_body)
        actuators = _rotor_actuators(model, body_id)
        sites = model.actuator_trnid[actuators, 0]
        rotor_xy = model.site_pos[sites, :2] - model.body_ipos[body_id, :2]
        top = model.actuator_ctrlrange[actuators, 1]
        if not np.allclose(top, top[0]) or np.any(model.actuator_ctrlrange[actuators, 0] != 0):
            raise ValueError("rotor actuators must share a ctrlrange of [0, max_thrust]")
        return cls(
            body_id=body_id,
            qpos_adr=int(model.jnt_qposadr[model.body_jntadr[free_body]]),
            qvel_adr=int(model.jnt_dofadr[model.body_jntadr[free_body]]),
            actuator_ids=actuators,
            mass=float(model.body_subtreemass[free_body]),
            inertia=model.body_inertia[body_id].copy(),
            gravity=float(-model.opt.gravity[2]),
            timestep=float(model.opt.timestep),
            rotor_xy=rotor_xy.copy(),
            yaw_gears=model.actuator_gear[actuators, 5].copy(),
            max_thrust=float(top[0]),
        )


def _find_body(model: mujoco.MjModel, name: str) -> int:
    body_id = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, name)
    if body_id >= 0:
        return body_id
    # Attached models carry a namespace prefix such as "quadrotor/".
    matches = [i for i in range(model.nbody)
               if (mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_BODY, i) or "").endswith("/" + name)]
    if len(matches) != 1:
        raise ValueError(f"expected one body named '{name}' or '*/{name}', found {len(matches)}")
    return matches[0]


def _free_body_of(model: mujoco.MjModel, body_id: int) -> int:
    body = body_id
    while body > 0:
        adr, num = model.body_jntadr[body], model.body_jntnum[body]
        if num == 1 and model.jnt_type[adr] == mujoco.mjtJoint.mjJNT_FREE:
            return body
        if num:
            raise ValueError("the airframe must hang from a single free joint")
        body = model.body_parentid[body]
    raise ValueError("the airframe has no free joint")


def _check_rigidly_aligned(model: mujoco.MjModel, body_id: int, free_body: int) -> None:
    # The free joint's state is used as the airframe's, so every body between them must be an identity offset
    # and the airframe's principal axes must be its own axes.
    body = body_id
    while body != free_body:
        if np.any(model.body_pos[body] != 0) or np.any(model.body_quat[body] != (1, 0, 0, 0)):
            raise ValueError("the airframe must sit at its free body's origin with the same orientation")
        body = model.body_parentid[body]
    if np.any(np.abs(model.body_iquat[body_id] - (1, 0, 0, 0)) > 1e-9) or np.any(model.body_ipos[body_id] != 0):
        raise ValueError("the airframe's inertia must be diagonal in its own frame, centred at its origin")


def _rotor_actuators(model: mujoco.MjModel, body_id: int) -> np.ndarray:
    ids = np.array([a for a in range(model.nu)
                    if model.actuator_trntype[a] == mujoco.mjtTrn.mjTRN_SITE
                    and model.site_bodyid[model.actuator_trnid[a, 0]] == body_id], dtype=int)
    if len(ids) != 4:
        raise ValueError(f"expected 4 site actuators on the airframe, found {len(ids)}")
    # The mixer assumes every rotor pushes along body +z, i.e. an unrotated site and a pure z force gear.
    sites = model.actuator_trnid[ids, 0]
    if np.any(np.abs(model.site_quat[sites] - (1, 0, 0, 0)) > 1e-9) or not np.allclose(
            model.actuator_gear[ids, :5], (0, 0, 1, 0, 0)):
        raise ValueError("rotor sites must be unrotated and their gears (0 0 1 0 0 k): thrust along body z")
    return ids


class Mixer:
    """Rotor thrusts from collective thrust and body torques, with saturation by priority.

    The allocation matrix maps the four thrusts ``f`` to ``(T, tau_x, tau_y, tau_z)``: ``T = sum f``,
    ``tau_x = sum y_i f_i``, ``tau_y = -sum x_i f_i`` (thrust along +z at ``(x, y)``), ``tau_z = sum g_i f_i``
    with ``g_i`` the yaw gear. Its inverse gives the unsaturated mix. Saturation, in priority order:

    1. roll/pitch: if their differential alone spans more than ``[0, max_thrust]`` it is scaled down, keeping
       its direction;
    2. collective: the equal share ``T / 4`` is shifted as little as needed to fit the roll/pitch differential;
    3. yaw: the largest fraction of its differential that keeps every rotor in range is added.
    """

    def __init__(self, rotor_xy: np.ndarray, yaw_gears: np.ndarray, max_thrust: float):
        rotor_xy = np.asarray(rotor_xy, dtype=float)
        self.allocation = np.stack([np.ones(4), rotor_xy[:, 1], -rotor_xy[:, 0], np.asarray(yaw_gears, float)])
        inverse = np.linalg.inv(self.allocation)
        if not np.allclose(inverse[:, 0], 0.25):
            raise ValueError("the collective-thrust column must spread thrust evenly (a symmetric rotor layout)")
        # Per-rotor columns of the inverse as Python floats: the mix runs on floats (see module docstring).
        self._roll = tuple(inverse[:, 1].tolist())
        self._pitch = tuple(inverse[:, 2].tolist())
        self._yaw = tuple(inverse[:, 3].tolist())
        self.max_thrust = float(max_thrust)

    @classmethod
    def from_binding(cls, binding: VehicleBinding) -> Mixer:
        return cls(binding.rotor_xy, binding.yaw_gears, binding.max_thrust)

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """``(T, tau_x, tau_y, tau_z)`` that the rotor thrusts make (the forward map)."""
        return self.allocation @ np.asarray(thrusts, dtype=float)

    def mix(self, thrust: float, tau_x: float, tau_y: float, tau_z: float) -> tuple[float, float, float, float]:
        """Rotor thrusts in ``[0, max_thrust]``, in actuator order, for a collective thrust and body torques."""
        top = self.max_thrust
        diff = [rx * tau_x + py * tau_y for rx, py in zip(self._roll, self._pitch, strict=True)]
        low, high = min(diff), max(diff)
        if high - low > top:
            scale = top / (high - low)
            diff = [d * scale for d in diff]
            low, high = low * scale, high * scale
        base = min(max(0.25 * thrust, -low), top - high)
        rotors = [base + d for d in diff]
        yaw = [y * tau_z for y in self._yaw]
        share = _yaw_share(rotors, yaw, top)
        return tuple(min(max(f + share * y, 0.0), top) for f, y in zip(rotors, yaw, strict=True))


def _yaw_share(thrusts: list[float], yaw: list[float], top: float) -> float:
    """Largest fraction in [0, 1] of the yaw differential that keeps every rotor within [0, top]."""
    share = 1.0
    for f, y in zip(thrusts, yaw, strict=True):
        if y > 1e-12:
            share = min(share, (top - f) / y)
        elif y < -1e-12:
            share = min(share, f / -y)
    return max(share, 0.0)


Vec3 = tuple[float, float, float]


def quat_to_matrix(w: float, x: float, y: float, z: float) -> tuple[Vec3, Vec3, Vec3]:
    """Columns (body x, y, z axes in world coordinates) of the rotation of a unit quaternion."""
    return ((1.0 - 2.0 * (y * y + z * z), 2.0 * (x * y + w * z), 2.0 * (x * z - w * y)),
            (2.0 * (x * y - w * z), 1.0 - 2.0 * (x * x + z * z), 2.0 * (y * z + w * x)),
            (2.0 * (x * z + w * y), 2.0 * (y * z - w * x), 1.0 - 2.0 * (x * x + y * y)))


def _dot(a: Vec3, b: Vec3) -> float:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec3, b: Vec3) -> Vec3:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _clip_norm2(x: float, y: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(x, y)
    if norm > limit:
        return x * limit / norm, y * limit / norm
    return x, y


class CascadedController:
    """The position/velocity/attitude cascade of the module docstring for one bound vehicle."""

    def __init__(self, binding: VehicleBinding, params: ControllerParams | None = None):
        self.binding = binding
        self.params = params or ControllerParams()
        self.mixer = Mixer.from_binding(binding)
        p = self.params
        jx, jy, jz = binding.inertia.tolist()
        self._inertia = (jx, jy, jz)
        self._k_att = (p.att_freq ** 2 * jx, p.att_freq ** 2 * jy, p.yaw_freq ** 2 * jz)
        self._k_rate = (2 * p.att_damping * p.att_freq * jx, 2 * p.att_damping * p.att_freq * jy,
                        2 * p.yaw_damping * p.yaw_freq * jz)
        self._int_limit_xy = p.max_int_accel / p.vel_int_gain_xy if p.vel_int_gain_xy > 0 else 0.0
        self._int_limit_z = p.max_int_accel / p.vel_int_gain_z if p.vel_int_gain_z > 0 else 0.0
        self._max_collective = p.max_collective * 4 * binding.max_thrust
        self._tan_tilt = math.tan(p.max_tilt)
        self._integral = (0.0, 0.0, 0.0)

    @property
    def integral(self) -> Vec3:
        """The velocity loop's integrated velocity error (world frame, m)."""
        return self._integral

    def reset(self) -> None:
        """Forget the integrator (call when the vehicle is placed or the episode restarts)."""
        self._integral = (0.0, 0.0, 0.0)

    def compute(self, qpos: np.ndarray, qvel: np.ndarray, target: Vec3, target_yaw: float,
                yaw_rate: float = 0.0) -> tuple[float, float, float, float]:
        """Rotor thrusts (actuator order) for the free-joint state ``qpos`` (7,) / ``qvel`` (6,).

        ``target`` is the world position to reach, ``target_yaw`` the heading (rad, 0 = east, positive
        counter-clockwise) and ``yaw_rate`` its rate of change (rad/s), fed forward so a turning heading is
        tracked without lag.
        """
        px, py, pz, qw, qx, qy, qz = qpos.tolist()
        vx, vy, vz, wx, wy, wz = qvel.tolist()
        rot = quat_to_matrix(qw, qx, qy, qz)
        vel_cmd = self._velocity_command(target[0] - px, target[1] - py, target[2] - pz)
        force = self._thrust_vector(self._acceleration_command(vel_cmd, (vx, vy, vz)))
        desired = _desired_attitude(force, target_yaw)
        collective = min(max(_dot(force, rot[2]), 0.0), self._max_collective)
        tau_x, tau_y, tau_z = self._attitude_torque(rot, desired, (wx, wy, wz), yaw_rate)
        return self.mixer.mix(collective, tau_x, tau_y, tau_z)

    def _velocity_command(self, ex: float, ey: float, ez: float) -> Vec3:
        p = self.params
        vx, vy = _clip_norm2(p.pos_gain_xy * ex, p.pos_gain_xy * ey, p.max_speed_xy)
        return vx, vy, min(max(p.pos_gain_z * ez, -p.max_descent), p.max_climb)

    def _acceleration_command(self, vel_cmd: Vec3, vel: Vec3) -> Vec3:
        p, dt = self.params, self.binding.timestep
        ex, ey, ez = vel_cmd[0] - vel[0], vel_cmd[1] - vel[1], vel_cmd[2] - vel[2]
        ix, iy, iz = self._integral
        lim_xy, lim_z = self._int_limit_xy, self._int_limit_z
        ix = min(max(ix + ex * dt, -lim_xy), lim_xy)
        iy = min(max(iy + ey * dt, -lim_xy), lim_xy)
        iz = min(max(iz + ez * dt, -lim_z), lim_z)
        self._integral = (ix, iy, iz)
        ax, ay = _clip_norm2(p.vel_gain_xy * ex + p.vel_int_gain_xy * ix,
                             p.vel_gain_xy * ey + p.vel_int_gain_xy * iy, p.max_accel_xy)
        return ax, ay, max(p.vel_gain_z * ez + p.vel_int_gain_z * iz, p.min_accel_z)

    def _thrust_vector(self, accel: Vec3) -> Vec3:
        m = self.binding.mass
        fz = m * (accel[2] + self.binding.gravity)
        # Tilt limit: give up horizontal force, never vertical, so a hard turn does not cost altitude.
        fx, fy = _clip_norm2(m * accel[0], m * accel[1], fz * self._tan_tilt)
        return fx, fy, fz

    def _attitude_torque(self, rot: tuple[Vec3, Vec3, Vec3], desired: tuple[Vec3, Vec3, Vec3],
                         omega: Vec3, yaw_rate: float) -> Vec3:
        (r0, r1, r2), (b1, b2, b3) = rot, desired
        # e_R = vee(Rd^T R - R^T Rd) / 2, with (Rd^T R)_ij = b_i . r_j.
        err = (0.5 * (_dot(b3, r1) - _dot(b2, r2)),
               0.5 * (_dot(b1, r2) - _dot(b3, r0)),
               0.5 * (_dot(b2, r0) - _dot(b1, r1)))
        # The heading turns about world z; in body coordinates that rate is R^T e3 * yaw_rate.
        rate_err = (omega[0] - r0[2] * yaw_rate, omega[1] - r1[2] * yaw_rate, omega[2] - r2[2] * yaw_rate)
        jx, jy, jz = self._inertia
        gyro = _cross(omega, (jx * omega[0], jy * omega[1], jz * omega[2]))
        ka, kr = self._k_att, self._k_rate
        return (-ka[0] * err[0] - kr[0] * rate_err[0] + gyro[0],
                -ka[1] * err[1] - kr[1] * rate_err[1] + gyro[1],
                -ka[2] * err[2] - kr[2] * rate_err[2] + gyro[2])


def _desired_attitude(force: Vec3, yaw: float) -> tuple[Vec3, Vec3, Vec3]:
    """Columns of the desired rotation: body z along the thrust vector, body x as near the heading as that
    allows."""
    norm = math.sqrt(_dot(force, force))
    b3 = (force[0] / norm, force[1] / norm, force[2] / norm)
    c, s = math.cos(yaw), math.sin(yaw)
    # b2 = b3 x (cos yaw, sin yaw, 0), normalised; never degenerate since the tilt limit keeps b3 off the
    # horizontal plane.
    b2 = (-b3[2] * s, b3[2] * c, b3[0] * s - b3[1] * c)
    n2 = math.sqrt(_dot(b2, b2))
    b2 = (b2[0] / n2, b2[1] / n2, b2[2] / n2)
    return _cross(b2, b3), b2, b3


def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class WaypointFollower:
    """Flies one vehicle in a MuJoCo (model, data) pair to a target position and heading.

    Call :meth:`step` once per physics step, before ``mj_step``: it reads the state from ``data`` and writes
    the rotor thrusts into ``data.ctrl``. The heading command turns towards the target heading at
    ``max_yaw_rate``; the speed limit is ``ControllerParams.max_speed_xy``. For a dm_control Physics pass
    ``physics.model.ptr`` and ``physics.data.ptr``.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, params: ControllerParams | None = None,
                 body: str = AIRFRAME_BODY):
        self.binding = VehicleBinding.from_model(model, body)
        self.controller = CascadedController(self.binding, params)
        self.params = self.controller.params
        self._data = data
        b = self.binding
        self._qpos = data.qpos[b.qpos_adr:b.qpos_adr + 7]
        self._qvel = data.qvel[b.qvel_adr:b.qvel_adr + 6]
        first = int(b.actuator_ids[0])
        contiguous = np.array_equal(b.actuator_ids, np.arange(first, first + 4))
        # A view when the rotors are consecutive actuators (the usual case) avoids a scatter every step.
        self._ctrl_view = data.ctrl[first:first + 4] if contiguous else None
        self._target: Vec3 = (0.0, 0.0, 0.0)
        self.target_yaw = 0.0
        self._yaw_cmd = 0.0
        self.reset()

    @property
    def target(self) -> np.ndarray:
        """The position being flown to (world, m)."""
        return np.array(self._target)

    @property
    def position(self) -> np.ndarray:
        return self._qpos[:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self._qvel[:3].copy()

    @property
    def yaw(self) -> float:
        """Heading of the body x axis, rad: 0 = east, positive counter-clockwise seen from above."""
        w, x, y, z = self._qpos[3:7].tolist()
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @property
    def heading_command(self) -> float:
        """The heading the attitude loop is currently asked for (it ramps towards ``target_yaw``)."""
        return self._yaw_cmd

    def reset(self) -> None:
        """Hold the current pose: target = current position and heading, integrator cleared. Call after
        placing the vehicle (writing ``qpos``)."""
        self.controller.reset()
        self._target = tuple(self._qpos[:3].tolist())
        self.target_yaw = self._yaw_cmd = self.yaw

    def set_target(self, position: np.ndarray, yaw: float | None = None) -> None:
        """Fly to ``position`` (world x, y, z in metres); turn to ``yaw`` (rad) if given, else keep heading."""
        x, y, z = (float(v) for v in position)
        self._target = (x, y, z)
        if yaw is not None:
            self.target_yaw = wrap_angle(float(yaw))

    def step(self) -> tuple[float, float, float, float]:
        """Compute the rotor thrusts for the current state, write them to ``data.ctrl`` and return them."""
        yaw_rate = self._advance_heading()
        thrusts = self.controller.compute(self._qpos, self._qvel, self._target, self._yaw_cmd, yaw_rate)
        if self._ctrl_view is not None:
            self._ctrl_view[:] = thrusts
        else:
            self._data.ctrl[self.binding.actuator_ids] = thrusts
        return thrusts

    def arrived(self, tol_pos: float = 0.25, tol_vel: float = 0.25, tol_yaw: float | None = None) -> bool:
        """True when within ``tol_pos`` m of the target, slower than ``tol_vel`` m/s and, if ``tol_yaw`` is
        given, within ``tol_yaw`` rad of the target heading."""
        px, py, pz = self._qpos[:3].tolist()
        vx, vy, vz = self._qvel[:3].tolist()
        tx, ty, tz = self._target
        if (px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2 > tol_pos * tol_pos:
            return False
        if vx * vx + vy * vy + vz * vz > tol_vel * tol_vel:
            return False
        return tol_yaw is None or abs(wrap_angle(self.yaw - self.target_yaw)) <= tol_yaw

    def _advance_heading(self) -> float:
        step_max = self.params.max_yaw_rate * self.binding.timestep
        delta = wrap_angle(self.target_yaw - self._yaw_cmd)
        if delta == 0.0:
            return 0.0
        turn = min(max(delta, -step_max), step_max)
        self._yaw_cmd = wrap_angle(self._yaw_cmd + turn)
        return turn / self.binding.timestep
