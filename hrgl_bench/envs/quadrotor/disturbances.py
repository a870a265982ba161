"""Robustness variants of the quadrotor task: wind gusts, mass and thrust errors, and position noise.

Each disturbance is a frozen dataclass (its parameters) whose :meth:`attach` changes one
:class:`~hrgl_bench.envs.quadrotor.task.QuadrotorCoverageTask` through the task's documented hooks
(``tick_hooks``, ``reset_hooks``, ``position_error``) or its compiled model. They compose: attach several to one
task with :func:`apply_disturbances`, which gives each its own random stream spawned from one seed, so a seed fixes
every gust and every noise sample of every episode, in order.

* :class:`WindGusts`: a horizontal wind of a mean speed plus gusts (an Ornstein-Uhlenbeck process per axis),
  pushing the airframe through ``data.xfrc_applied`` with a quadratic drag ``0.5 rho CdA |w| w``. The wind's
  heading is drawn per episode unless fixed. The force is the wind's push on a vehicle at rest; the part of the
  drag that comes from the vehicle's own motion is MuJoCo's fluid model, as without wind (so drag on a moving
  vehicle is approximated by the sum of the two).
* :class:`MassScale`: the airframe is heavier (or lighter) than the controller's model: its mass and inertia are
  scaled in the compiled model after the controller has bound to the nominal values. The vertical velocity
  integrator has to carry the difference (its clamp, 2 m/s^2, is about 20 % of g).
* :class:`ThrustScale`: each rotor makes ``factor`` newtons per commanded newton (worn props, a sagging battery),
  with its yaw torque scaled alike. The energy model charges the commanded thrust, so the loss costs energy.
* :class:`PositionNoise`: the navigation position estimate wanders around the truth (GNSS-like, time-correlated
  horizontal error of a given standard deviation). The controller, the arrival test and the cell the agent
  observes see the estimate (see ``position_error`` below); the camera and
  collisions see the truth.

The battery units stay the nominal vehicle's (the calibration flies the undisturbed model), so a disturbance that
costs energy drains the battery faster per action, as it would for a planner that budgets in actions.

The task's hooks, which every disturbance here uses and a new one may use alike:

* ``tick_hooks``: callables ``hook(task)`` run once per control tick, before the controller computes the rotor
  thrusts (e.g. to write an external force into ``data.xfrc_applied``, or to move ``position_error``);
* ``reset_hooks``: callables ``hook(task)`` run at every reset, after the vehicle is placed;
* ``position_error`` (3,) m, zero by default: the error of the navigation position estimate (estimate = truth +
  error; hooks write it in place). The waypoint follower, the arrival test, ``waypoint`` offsets and the cell
  the agent observes (``pos``, and so the discrete move table) use the estimate; contacts, the camera, NFZ
  entries, landing pads and the ``vehicle`` observation key use the truth. The follower gets the estimate by
  being given the target shifted by ``-error`` (its position loop is then exactly that of a controller reading
  the estimate; velocities stay true).

With no hooks and a zero error the flight is exactly the unhooked one.

:data:`VARIANTS` names the variants the transfer evaluation reports, with documented defaults.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, ClassVar, Protocol

import numpy as np

if TYPE_CHECKING:

    from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask

# Normal draws are taken in blocks: one generator call per tick would cost more than the tick's own arithmetic.
NOISE_BLOCK = 4096


class Disturbance(Protocol):
    name: ClassVar[str]

    def attach(self, task: QuadrotorCoverageTask, rng: np.random.Generator) -> None:
        """Change ``task`` (before its next reset); ``rng`` is this disturbance's own random stream."""

    def describe(self) -> str:
        """A short human label, e.g. 'mass x1.2'."""


class _NormalStream:
    """Standard normal draws from ``rng``, served one at a time from pre-drawn blocks (same sequence either way
    for a given generator)."""

    def __init__(self, rng: np.random.Generator):
        self._rng = rng
        self._block = np.empty(0)
        self._next = 0

    def take(self) -> float:
        if self._next >= len(self._block):
            self._block = self._rng.standard_normal(NOISE_BLOCK)
            self._next = 0
        value = float(self._block[self._next])
        self._next += 1
        return value


class _OrnsteinUhlenbeck2D:
    """Two independent stationary OU processes of standard deviation ``std`` and correlation time ``tau``,
    sampled every ``dt`` seconds (exact discretisation, so the statistics do not depend on ``dt``)."""

    def __init__(self, std: float, tau: float, dt: float, noise: _NormalStream):
        self.std, self.noise = std, noise
        self.x = self.y = 0.0
        self._decay = math.exp(-dt / tau)
        self._kick = std * math.sqrt(1.0 - self._decay * self._decay)

    def restart(self) -> None:
        """Draw a new state from the stationary distribution (a fresh episode)."""
        self.x, self.y = self.std * self.noise.take(), self.std * self.noise.take()

    def advance(self) -> tuple[float, float]:
        a, k = self._decay, self._kick
        self.x = a * self.x + k * self.noise.take()
        self.y = a * self.y + k * self.noise.take()
        return self.x, self.y


def _check_positive(owner: object, names: Sequence[str]) -> None:
    for name in names:
        value = getattr(owner, name)
        if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
            raise ValueError(f"{type(owner).__name__}.{name} must be a positive number, got {value!r}")


@dataclass(frozen=True)
class WindGusts:
    """A horizontal mean wind with Ornstein-Uhlenbeck gusts, applied as a force on the airframe.

    Attributes:
        mean_speed: mean wind speed, m/s (6 m/s: a moderate breeze, Beaufort 4).
        gust_std: standard deviation of each horizontal gust component, m/s.
        gust_time: correlation time of the gusts, s.
        drag_area: drag coefficient times area of the vehicle side-on, m^2 (the fluid model's 0.02 m^2 box
            face, plus arms, motors and the rotors' in-plane drag).
        heading: direction the air moves toward, rad (0 = east, counter-clockwise); None draws one per episode.
    """

    mean_speed: float = 6.0
    gust_std: float = 2.0
    gust_time: float = 3.0
    drag_area: float = 0.05
    heading: float | None = None
    name: ClassVar[str] = "wind"

    def __post_init__(self) -> None:
        _check_positive(self, ("gust_time", "drag_area"))
        if not (math.isfinite(self.mean_speed) and self.mean_speed >= 0):
            raise ValueError(f"WindGusts.mean_speed must be >= 0, got {self.mean_speed!r}")
        if not (math.isfinite(self.gust_std) and self.gust_std >= 0):
            raise ValueError(f"WindGusts.gust_std must be >= 0, got {self.gust_std!r}")
        if self.heading is not None and not math.isfinite(self.heading):
            raise ValueError(f"WindGusts.heading must be finite or None, got {self.heading!r}")

    def describe(self) -> str:
        return f"wind {self.mean_speed:g} m/s, gusts sd {self.gust_std:g} m/s"

    def attach(self, task: QuadrotorCoverageTask, rng: np.random.Generator) -> None:
        task.tick_hooks.append(_WindHook(self, task, rng).tick)


class _WindHook:
    def __init__(self, params: WindGusts, task: QuadrotorCoverageTask, rng: np.random.Generator):
        self.params = params
        self._rng = rng
        self._gust = _OrnsteinUhlenbeck2D(params.gust_std, params.gust_time, task.tick, _NormalStream(rng))
        density = task.quad.vehicle.air_density
        self._coef = 0.5 * density * params.drag_area
        self._force = task.data.xfrc_applied[task.follower.binding.body_id]
        self.mean = (0.0, 0.0)
        task.reset_hooks.append(self.reset)

    def reset(self, task: QuadrotorCoverageTask) -> None:
        heading = self.params.heading if self.params.heading is not None else self._rng.uniform(0, 2 * math.pi)
        speed = self.params.mean_speed
        self.mean = (speed * math.cos(heading), speed * math.sin(heading))
        self._gust.restart()
        self._apply(self._gust.x, self._gust.y)

    def tick(self, task: QuadrotorCoverageTask) -> None:
        self._apply(*self._gust.advance())

    def _apply(self, gx: float, gy: float) -> None:
        wx, wy = self.mean[0] + gx, self.mean[1] + gy
        scale = self._coef * math.hypot(wx, wy)
        self._force[0], self._force[1] = scale * wx, scale * wy


def _vehicle_bodies(task: QuadrotorCoverageTask) -> np.ndarray:
    """Every body of the vehicle: the tree under its free joint."""
    model = task.model
    root = model.body_rootid[task.follower.binding.body_id]
    return np.flatnonzero(model.body_rootid == root)


@dataclass(frozen=True)
class MassScale:
    """The vehicle's mass and inertia are ``factor`` times what its controller assumes."""

    factor: float = 1.2
    name: ClassVar[str] = "mass"

    def __post_init__(self) -> None:
        _check_positive(self, ("factor",))

    def describe(self) -> str:
        return f"mass {self.factor - 1:+.0%}"

    def attach(self, task: QuadrotorCoverageTask, rng: np.random.Generator) -> None:
        bodies = _vehicle_bodies(task)
        task.model.body_mass[bodies] *= self.factor
        task.model.body_inertia[bodies] *= self.factor
        task.refresh_model_constants()


@dataclass(frozen=True)
class ThrustScale:
    """Each rotor makes ``factor`` newtons (and yaw torque alike) per newton its controller commands."""

    factor: float = 0.85
    name: ClassVar[str] = "thrust"

    def __post_init__(self) -> None:
        _check_positive(self, ("factor",))

    def describe(self) -> str:
        return f"thrust {self.factor - 1:+.0%}"

    def attach(self, task: QuadrotorCoverageTask, rng: np.random.Generator) -> None:
        rotors = task.follower.binding.actuator_ids
        task.model.actuator_gear[rotors] *= self.factor
        task.refresh_model_constants()


@dataclass(frozen=True)
class PositionNoise:
    """A slowly drifting horizontal error of the navigation position estimate (GNSS-like).

    Each axis is a stationary Ornstein-Uhlenbeck process, smoothed by a first-order low-pass (the navigation
    filter), so the estimate wanders smoothly: its error's rate is about ``std / sqrt(correlation_time *
    smoothing_time)`` (0.18 m/s with the defaults), below the arrival speed, so a hover can still count as
    arrived while the vehicle drifts with its estimate.

    Attributes:
        std_cells: standard deviation of each horizontal error component, in cells (0.2 cells = 2 m on the
            shipped 10 m cells: consumer GNSS).
        correlation_time: correlation time of the error, s (GNSS errors drift over tens of seconds).
        smoothing_time: time constant of the low-pass, s.
    """

    std_cells: float = 0.2
    correlation_time: float = 60.0
    smoothing_time: float = 2.0
    name: ClassVar[str] = "noise"

    def __post_init__(self) -> None:
        _check_positive(self, ("std_cells", "correlation_time", "smoothing_time"))

    def describe(self) -> str:
        return f"position noise sd {self.std_cells:g} cells"

    def attach(self, task: QuadrotorCoverageTask, rng: np.random.Generator) -> None:
        _NoiseHook(self, task, rng)


class _NoiseHook:
    def __init__(self, params: PositionNoise, task: QuadrotorCoverageTask, rng: np.random.Generator):
        std = params.std_cells * float(task.map.cell_size)
        self._drift = _OrnsteinUhlenbeck2D(std, params.correlation_time, task.tick, _NormalStream(rng))
        self._blend = 1.0 - math.exp(-task.tick / params.smoothing_time)
        # Written in place: the task reads these very arrays.
        self._error, self._rate = task.position_error, task.position_error_rate
        self._inv_tick = 1.0 / task.tick
        task.navigation_sd = std
        task.reset_hooks.append(self.reset)
        task.tick_hooks.append(self.tick)

    def reset(self, task: QuadrotorCoverageTask) -> None:
        self._drift.restart()
        self._error[0], self._error[1] = self._drift.x, self._drift.y

    def tick(self, task: QuadrotorCoverageTask) -> None:
        x, y = self._drift.advance()
        b, error = self._blend, self._error
        step_x, step_y = b * (x - error[0]), b * (y - error[1])
        error[0] += step_x
        error[1] += step_y
        self._rate[0], self._rate[1] = step_x * self._inv_tick, step_y * self._inv_tick


def apply_disturbances(task: QuadrotorCoverageTask, disturbances: Iterable[Disturbance], seed: int) -> None:
    """Attach ``disturbances`` to ``task`` (before its next reset), each with its own stream spawned from
    ``seed``."""
    chosen = list(disturbances)
    streams = np.random.SeedSequence(seed).spawn(len(chosen))
    for disturbance, stream in zip(chosen, streams, strict=True):
        disturbance.attach(task, np.random.default_rng(stream))


@dataclass(frozen=True)
class Variant:
    """A named robustness variant: the disturbances it attaches (none for the nominal flight)."""

    name: str
    disturbances: tuple[Disturbance, ...]

    @property
    def label(self) -> str:
        return "nominal" if not self.disturbances else ", ".join(d.describe() for d in self.disturbances)


VARIANTS: dict[str, Variant] = {v.name: v for v in (
    Variant("nominal", ()),
    Variant("wind", (WindGusts(),)),
    Variant("mass", (MassScale(1.2),)),
    Variant("thrust", (ThrustScale(0.85),)),
    Variant("noise", (PositionNoise(0.2),)),
)}
"""The variants of the robustness table, nominal first."""


def variant(name: str) -> Variant:
    """The variant called ``name``; unknown names list the valid ones."""
    try:
        return VARIANTS[name]
    except KeyError:
        raise ValueError(f"unknown robustness variant '{name}' (valid: {', '.join(VARIANTS)})") from None
