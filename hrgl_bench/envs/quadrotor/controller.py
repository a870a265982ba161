"""Cascaded flight controller for the quadrotor: position -> velocity -> attitude -> torque -> rotor thrusts.

Structure (all loops run at every controller update):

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

Speed: the controller is compiled with numba (``controller_thrusts``, ``mix_thrusts``) and reads its gains and
state from small float64 vectors (the ``G_*`` and ``S_*`` slots), so the env's flight loop
(:mod:`hrgl_bench.envs.quadrotor.flight`) can run it between physics steps without returning to Python. The same
functions serve :class:`WaypointFollower` and :class:`Mixer` when called from Python, so there is one controller.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import mujoco
import numpy as np
from numba import njit

from hrgl_bench.envs.quadrotor.avoidance import disabled, safe_velocity
from hrgl_bench.envs.quadrotor.vehicle import AIRFRAME_BODY


@dataclass(frozen=True)
class ControllerParams:
    """Gains and limits of the cascaded controller (:func:`controller_thrusts`) and :class:`WaypointFollower`.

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


# --- packed parameters of the compiled controller ---------------------------------------------------------
# The compiled functions read their constants from one float64 vector; these are its slots.
MIX_TOP, MIX_ROLL, MIX_PITCH, MIX_YAW = 0, 1, 5, 9
MIX_SIZE = 13
"""Mixer coefficients: the top of the thrust range, then each rotor's share of roll, pitch and yaw torque."""
(G_POS_XY, G_POS_Z, G_MAX_SPEED_XY, G_MAX_CLIMB, G_MAX_DESCENT, G_VEL_XY, G_VEL_Z, G_VEL_INT_XY, G_VEL_INT_Z,
 G_INT_LIMIT_XY, G_INT_LIMIT_Z, G_MAX_ACCEL_XY, G_MIN_ACCEL_Z, G_TAN_TILT, G_MASS, G_GRAVITY, G_DT,
 G_MAX_COLLECTIVE, G_MAX_YAW_STEP, G_JX, G_JY, G_JZ, G_KA_X, G_KA_Y, G_KA_Z, G_KR_X, G_KR_Y, G_KR_Z) = range(28)
G_MIX = 28
GAINS_SIZE = G_MIX + MIX_SIZE
# The controller's state vector: the target, the heading target and ramped command, the velocity integrator.
S_TX, S_TY, S_TZ, S_TARGET_YAW, S_YAW_CMD, S_IX, S_IY, S_IZ = range(8)
STATE_SIZE = 8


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
        self.max_thrust = float(max_thrust)
        self.coefficients = np.concatenate([[self.max_thrust], inverse[:, 1], inverse[:, 2], inverse[:, 3]])

    @classmethod
    def from_binding(cls, binding: VehicleBinding) -> Mixer:
        return cls(binding.rotor_xy, binding.yaw_gears, binding.max_thrust)

    def wrench(self, thrusts: np.ndarray) -> np.ndarray:
        """``(T, tau_x, tau_y, tau_z)`` that the rotor thrusts make (the forward map)."""
        return self.allocation @ np.asarray(thrusts, dtype=float)

    def mix(self, thrust: float, tau_x: float, tau_y: float, tau_z: float) -> tuple[float, float, float, float]:
        """Rotor thrusts in ``[0, max_thrust]``, in actuator order, for a collective thrust and body torques."""
        return mix_thrusts(self.coefficients, 0, float(thrust), float(tau_x), float(tau_y), float(tau_z))


@njit(cache=True)
def mix_thrusts(c: np.ndarray, at: int, thrust: float, tau_x: float, tau_y: float,
                tau_z: float) -> tuple[float, float, float, float]:
    """:meth:`Mixer.mix` on the coefficient slots ``c[at:at + MIX_SIZE]``."""
    top = c[at + MIX_TOP]
    roll, pitch, yaw = at + MIX_ROLL, at + MIX_PITCH, at + MIX_YAW
    d0 = c[roll] * tau_x + c[pitch] * tau_y
    d1 = c[roll + 1] * tau_x + c[pitch + 1] * tau_y
    d2 = c[roll + 2] * tau_x + c[pitch + 2] * tau_y
    d3 = c[roll + 3] * tau_x + c[pitch + 3] * tau_y
    low, high = min(d0, d1, d2, d3), max(d0, d1, d2, d3)
    if high - low > top:
        scale = top / (high - low)
        d0, d1, d2, d3 = d0 * scale, d1 * scale, d2 * scale, d3 * scale
        low, high = low * scale, high * scale
    base = min(max(0.25 * thrust, -low), top - high)
    f0, f1, f2, f3 = base + d0, base + d1, base + d2, base + d3
    y0, y1, y2, y3 = c[yaw] * tau_z, c[yaw + 1] * tau_z, c[yaw + 2] * tau_z, c[yaw + 3] * tau_z
    share = min(_yaw_room(f0, y0, top), _yaw_room(f1, y1, top), _yaw_room(f2, y2, top), _yaw_room(f3, y3, top))
    share = max(share, 0.0)
    return (min(max(f0 + share * y0, 0.0), top), min(max(f1 + share * y1, 0.0), top),
            min(max(f2 + share * y2, 0.0), top), min(max(f3 + share * y3, 0.0), top))


@njit(cache=True, inline="always")
def _yaw_room(thrust: float, yaw: float, top: float) -> float:
    """Largest fraction (capped at 1) of a rotor's yaw differential that keeps it within [0, top]."""
    if yaw > 1e-12:
        return min(1.0, (top - thrust) / yaw)
    if yaw < -1e-12:
        return min(1.0, thrust / -yaw)
    return 1.0


def pack_gains(binding: VehicleBinding, params: ControllerParams) -> np.ndarray:
    """The controller's constants for :func:`controller_thrusts`, in the ``G_*`` slots.

    Attitude gains are natural frequency and damping scaled by the inertia, so they do not depend on the
    airframe; ``G_DT`` is the controller's sample period, the model's timestep when it binds.
    """
    p, dt = params, binding.timestep
    jx, jy, jz = binding.inertia.tolist()
    gains = np.zeros(GAINS_SIZE)
    gains[:G_MIX] = (
        p.pos_gain_xy, p.pos_gain_z, p.max_speed_xy, p.max_climb, p.max_descent, p.vel_gain_xy, p.vel_gain_z,
        p.vel_int_gain_xy, p.vel_int_gain_z,
        p.max_int_accel / p.vel_int_gain_xy if p.vel_int_gain_xy > 0 else 0.0,
        p.max_int_accel / p.vel_int_gain_z if p.vel_int_gain_z > 0 else 0.0,
        p.max_accel_xy, p.min_accel_z, math.tan(p.max_tilt), binding.mass, binding.gravity, dt,
        p.max_collective * 4 * binding.max_thrust, p.max_yaw_rate * dt, jx, jy, jz,
        p.att_freq ** 2 * jx, p.att_freq ** 2 * jy, p.yaw_freq ** 2 * jz,
        2 * p.att_damping * p.att_freq * jx, 2 * p.att_damping * p.att_freq * jy, 2 * p.yaw_damping * p.yaw_freq * jz)
    gains[G_MIX:] = Mixer.from_binding(binding).coefficients
    return gains


@njit(cache=True)
def wrap_angle(angle: float) -> float:
    """``angle`` wrapped to [-pi, pi)."""
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


@njit(cache=True, inline="always")
def _clip_norm2(x: float, y: float, limit: float) -> tuple[float, float]:
    norm = math.hypot(x, y)
    if norm > limit:
        return x * limit / norm, y * limit / norm
    return x, y


@njit(cache=True)
def controller_thrusts(g: np.ndarray, s: np.ndarray, qpos: np.ndarray, qvel: np.ndarray, avoid: np.ndarray,
                       tops: np.ndarray) -> tuple[float, float, float, float]:
    """One controller update: rotor thrusts (actuator order) for the free-joint state ``qpos`` (7,) /
    ``qvel`` (6,), advancing the heading ramp and the integrator held in ``s`` (the ``S_*`` slots); the
    commanded horizontal velocity passes the obstacle-avoidance layer ``avoid``/``tops`` (:mod:`.avoidance`)."""
    # Heading: turn the command towards the target at the rate limit; the rate is fed forward.
    delta = wrap_angle(s[S_TARGET_YAW] - s[S_YAW_CMD])
    yaw_rate = 0.0
    if delta != 0.0:
        turn = min(max(delta, -g[G_MAX_YAW_STEP]), g[G_MAX_YAW_STEP])
        s[S_YAW_CMD] = wrap_angle(s[S_YAW_CMD] + turn)
        yaw_rate = turn / g[G_DT]
    px, py, pz, qw, qx, qy, qz = qpos[0], qpos[1], qpos[2], qpos[3], qpos[4], qpos[5], qpos[6]
    vx, vy, vz, wx, wy, wz = qvel[0], qvel[1], qvel[2], qvel[3], qvel[4], qvel[5]
    # Body axes (columns of R) from the quaternion.
    r0x, r0y, r0z = 1.0 - 2.0 * (qy * qy + qz * qz), 2.0 * (qx * qy + qw * qz), 2.0 * (qx * qz - qw * qy)
    r1x, r1y, r1z = 2.0 * (qx * qy - qw * qz), 1.0 - 2.0 * (qx * qx + qz * qz), 2.0 * (qy * qz + qw * qx)
    r2x, r2y, r2z = 2.0 * (qx * qz + qw * qy), 2.0 * (qy * qz - qw * qx), 1.0 - 2.0 * (qx * qx + qy * qy)
    # 1. Position loop.
    cvx, cvy = _clip_norm2(g[G_POS_XY] * (s[S_TX] - px), g[G_POS_XY] * (s[S_TY] - py), g[G_MAX_SPEED_XY])
    cvx, cvy = safe_velocity(avoid, tops, px, py, pz, cvx, cvy, vx, vy)
    cvz = min(max(g[G_POS_Z] * (s[S_TZ] - pz), -g[G_MAX_DESCENT]), g[G_MAX_CLIMB])
    # 2. Velocity loop with a clamped integrator.
    ex, ey, ez = cvx - vx, cvy - vy, cvz - vz
    dt, lim_xy, lim_z = g[G_DT], g[G_INT_LIMIT_XY], g[G_INT_LIMIT_Z]
    s[S_IX] = min(max(s[S_IX] + ex * dt, -lim_xy), lim_xy)
    s[S_IY] = min(max(s[S_IY] + ey * dt, -lim_xy), lim_xy)
    s[S_IZ] = min(max(s[S_IZ] + ez * dt, -lim_z), lim_z)
    ax, ay = _clip_norm2(g[G_VEL_XY] * ex + g[G_VEL_INT_XY] * s[S_IX],
                         g[G_VEL_XY] * ey + g[G_VEL_INT_XY] * s[S_IY], g[G_MAX_ACCEL_XY])
    az = max(g[G_VEL_Z] * ez + g[G_VEL_INT_Z] * s[S_IZ], g[G_MIN_ACCEL_Z])
    # 3. Thrust vector; the tilt limit gives up horizontal force, never vertical, so a hard turn keeps altitude.
    m = g[G_MASS]
    fz = m * (az + g[G_GRAVITY])
    fx, fy = _clip_norm2(m * ax, m * ay, fz * g[G_TAN_TILT])
    # 4. Desired attitude: body z along the force, body x as near the heading as that allows. b2 = b3 x
    # (cos yaw, sin yaw, 0) is never degenerate since the tilt limit keeps b3 off the horizontal plane.
    norm = math.sqrt(fx * fx + fy * fy + fz * fz)
    b3x, b3y, b3z = fx / norm, fy / norm, fz / norm
    c, sn = math.cos(s[S_YAW_CMD]), math.sin(s[S_YAW_CMD])
    b2x, b2y, b2z = -b3z * sn, b3z * c, b3x * sn - b3y * c
    n2 = math.sqrt(b2x * b2x + b2y * b2y + b2z * b2z)
    b2x, b2y, b2z = b2x / n2, b2y / n2, b2z / n2
    b1x, b1y, b1z = b2y * b3z - b2z * b3y, b2z * b3x - b2x * b3z, b2x * b3y - b2y * b3x
    collective = min(max(fx * r2x + fy * r2y + fz * r2z, 0.0), g[G_MAX_COLLECTIVE])
    # e_R = vee(Rd^T R - R^T Rd) / 2, with (Rd^T R)_ij = b_i . r_j.
    er0 = 0.5 * ((b3x * r1x + b3y * r1y + b3z * r1z) - (b2x * r2x + b2y * r2y + b2z * r2z))
    er1 = 0.5 * ((b1x * r2x + b1y * r2y + b1z * r2z) - (b3x * r0x + b3y * r0y + b3z * r0z))
    er2 = 0.5 * ((b2x * r0x + b2y * r0y + b2z * r0z) - (b1x * r1x + b1y * r1y + b1z * r1z))
    # The heading turns about world z; in body coordinates that rate is R^T e3 * yaw_rate.
    ew0, ew1, ew2 = wx - r0z * yaw_rate, wy - r1z * yaw_rate, wz - r2z * yaw_rate
    hx, hy, hz = g[G_JX] * wx, g[G_JY] * wy, g[G_JZ] * wz
    tau_x = -g[G_KA_X] * er0 - g[G_KR_X] * ew0 + (wy * hz - wz * hy)
    tau_y = -g[G_KA_Y] * er1 - g[G_KR_Y] * ew1 + (wz * hx - wx * hz)
    tau_z = -g[G_KA_Z] * er2 - g[G_KR_Z] * ew2 + (wx * hy - wy * hx)
    # 5. Mixer.
    return mix_thrusts(g, G_MIX, collective, tau_x, tau_y, tau_z)


class WaypointFollower:
    """Flies one vehicle in a MuJoCo (model, data) pair to a target position and heading.

    Call :meth:`step` once per physics step, before ``mj_step``: it reads the state from ``data`` and writes
    the rotor thrusts into ``data.ctrl``. The heading command turns towards the target heading at
    ``max_yaw_rate``; the speed limit is ``ControllerParams.max_speed_xy``. For a dm_control Physics pass
    ``physics.model.ptr`` and ``physics.data.ptr``.

    The controller itself is :func:`controller_thrusts`; this class holds its packed constants (``gains``)
    and state (``state``), which the env's compiled flight loop drives directly.
    """

    def __init__(self, model: mujoco.MjModel, data: mujoco.MjData, params: ControllerParams | None = None,
                 body: str = AIRFRAME_BODY):
        self.binding = b = VehicleBinding.from_model(model, body)
        self.params = params or ControllerParams()
        self.gains = pack_gains(b, self.params)
        self.state = np.zeros(STATE_SIZE)
        self.avoid, self.tops = disabled()
        """The obstacle-avoidance layer's constants and building tops (:mod:`.avoidance`); off until
        :meth:`set_avoidance`."""
        self._data = data
        # Views of the airframe's free joint in MuJoCo's data, read by the compiled flight loop as well.
        self.qpos = data.qpos[b.qpos_adr:b.qpos_adr + 7]
        self.qvel = data.qvel[b.qvel_adr:b.qvel_adr + 6]
        self.reset()

    @property
    def target(self) -> np.ndarray:
        """The position being flown to (world, m)."""
        return self.state[S_TX:S_TZ + 1].copy()

    @property
    def target_yaw(self) -> float:
        return float(self.state[S_TARGET_YAW])

    @property
    def integral(self) -> np.ndarray:
        """The velocity loop's integrated velocity error (world frame, m)."""
        return self.state[S_IX:S_IZ + 1].copy()

    @property
    def position(self) -> np.ndarray:
        return self.qpos[:3].copy()

    @property
    def velocity(self) -> np.ndarray:
        return self.qvel[:3].copy()

    @property
    def yaw(self) -> float:
        """Heading of the body x axis, rad: 0 = east, positive counter-clockwise seen from above."""
        w, x, y, z = self.qpos[3:7].tolist()
        return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))

    @property
    def heading_command(self) -> float:
        """The heading the attitude loop is currently asked for (it ramps towards ``target_yaw``)."""
        return float(self.state[S_YAW_CMD])

    def reset(self) -> None:
        """Hold the current pose: target = current position and heading, integrator cleared. Call after
        placing the vehicle (writing ``qpos``)."""
        yaw = self.yaw
        self.state[:] = 0.0
        self.state[S_TX:S_TZ + 1] = self.qpos[:3]
        self.state[S_TARGET_YAW] = self.state[S_YAW_CMD] = yaw

    def set_target(self, position, yaw: float | None = None) -> None:
        """Fly to ``position`` (world x, y, z in metres); turn to ``yaw`` (rad) if given, else keep heading."""
        x, y, z = (float(v) for v in position)
        state = self.state
        state[S_TX], state[S_TY], state[S_TZ] = x, y, z
        if yaw is not None:
            state[S_TARGET_YAW] = wrap_angle(float(yaw))

    def set_avoidance(self, avoid: np.ndarray, tops: np.ndarray) -> None:
        """Filter the commands through the obstacle-avoidance layer of :func:`.avoidance.pack_avoidance`."""
        self.avoid, self.tops = np.asarray(avoid, dtype=np.float64), np.asarray(tops, dtype=np.float64)

    def step(self) -> tuple[float, float, float, float]:
        """Compute the rotor thrusts for the current state, write them to ``data.ctrl`` and return them."""
        thrusts = controller_thrusts(self.gains, self.state, self.qpos, self.qvel, self.avoid, self.tops)
        self._data.ctrl[self.binding.actuator_ids] = thrusts
        return thrusts

    def arrived(self, tol_pos: float = 0.25, tol_vel: float = 0.25, tol_yaw: float | None = None) -> bool:
        """True when within ``tol_pos`` m of the target, slower than ``tol_vel`` m/s and, if ``tol_yaw`` is
        given, within ``tol_yaw`` rad of the target heading."""
        px, py, pz = self.qpos[:3].tolist()
        vx, vy, vz = self.qvel[:3].tolist()
        tx, ty, tz = self.state[S_TX:S_TZ + 1].tolist()
        if (px - tx) ** 2 + (py - ty) ** 2 + (pz - tz) ** 2 > tol_pos * tol_pos:
            return False
        if vx * vx + vy * vy + vz * vz > tol_vel * tol_vel:
            return False
        return tol_yaw is None or abs(wrap_angle(self.yaw - self.target_yaw)) <= tol_yaw


def bind_follower(model: mujoco.MjModel, data: mujoco.MjData, params: ControllerParams, body: str,
                  control_period: int) -> WaypointFollower:
    """A :class:`WaypointFollower` to be stepped once every ``control_period`` physics steps.

    The follower reads its sample period from the model's timestep when it binds (its velocity integrator and
    heading ramp integrate over it), so the model shows the control period for that moment only.
    """
    physics_dt = float(model.opt.timestep)
    model.opt.timestep = physics_dt * control_period
    try:
        return WaypointFollower(model, data, params, body)
    finally:
        model.opt.timestep = physics_dt
