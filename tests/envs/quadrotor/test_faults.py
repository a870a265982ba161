"""The fault rules of a quadrotor flight on hand-made states: why a state counts as diverged, and what a contact
means (hrgl_bench/envs/quadrotor/faults.py)."""

import mujoco
import numpy as np
import pytest

from hrgl_bench.envs.quadrotor.config import Outcome, QuadrotorConfig
from hrgl_bench.envs.quadrotor.faults import contact_outcome, divergence_reason, touchdown
from hrgl_bench.envs.quadrotor.flight import WorldBox
from hrgl_bench.maps.loader import load_map

QUAD = QuadrotorConfig()  # divergence_speed 50 m/s, divergence_rate 100 rad/s, landing_speed 1 m/s
WORLD = WorldBox(10.0, 20.0, -1.0, 60.0)
NO_WARNINGS = np.zeros(len(mujoco.mjtWarning.__members__), dtype=np.int64)
LEVEL = np.array([1.0, 2.0, 3.0, 1.0, 0.0, 0.0, 0.0])  # x, y, z and the identity quaternion


def test_the_pinned_limits():
    assert (QUAD.divergence_speed, QUAD.divergence_rate, QUAD.landing_speed) == (50.0, 100.0, 1.0)


@pytest.mark.parametrize(("qpos", "qvel", "reason"), [
    (LEVEL, np.zeros(6), ""),
    (LEVEL, np.array([30.0, 40.0, 0.0, 0, 0, 0]), ""),                       # 50 m/s exactly: not beyond
    (LEVEL, np.array([30.0, 40.0, 1.0, 0, 0, 0]), "speed 50 m/s exceeds divergence_speed 50"),
    (LEVEL, np.array([0, 0, 0, 0.0, -101.0, 0.0]), "body rate 101 rad/s exceeds divergence_rate 100"),
    (LEVEL, np.array([np.nan, 0, 0, 0, 0, 0]), "non-finite position or velocity"),
    (np.array([10.0, 0, 3, 1, 0, 0, 0]), np.zeros(6), "left the world box at (10, 0, 3)"),  # on the edge: out
    (np.array([0.0, -19.9, 59.9, 1, 0, 0, 0]), np.zeros(6), ""),
    (np.array([0.0, 0.0, -1.0, 1, 0, 0, 0]), np.zeros(6), "left the world box at (0, 0, -1)"),
])
def test_divergence_reasons(qpos, qvel, reason):
    assert divergence_reason(NO_WARNINGS, qpos, qvel, QUAD, WORLD) == reason


def test_a_mujoco_warning_is_named_first():
    counts = NO_WARNINGS.copy()
    counts[int(mujoco.mjtWarning.mjWARN_BADQACC)] = 2
    assert divergence_reason(counts, LEVEL, np.array([99.0, 0, 0, 0, 0, 0]), QUAD, WORLD) == \
        "MuJoCo warning(s) mjWARN_BADQACC"


@pytest.fixture(scope="module")
def urban():
    return load_map("urban")


def test_touchdown_on_and_off_a_pad(urban):
    pad = tuple(int(v) for v in np.argwhere(urban.landing)[0])
    field = tuple(int(v) for v in np.argwhere(~urban.landing & ~urban.obstacle)[0])
    assert touchdown(1.0, pad, urban, 1.0) is Outcome.LANDED
    assert touchdown(1.01, pad, urban, 1.0) is Outcome.HARD_LANDING
    assert touchdown(0.1, field, urban, 1.0) is Outcome.GROUND
    assert touchdown(0.1, (-1, 0), urban, 1.0) is Outcome.GROUND  # off the map: never a pad


def test_contacts(urban):
    pad = tuple(int(v) for v in np.argwhere(urban.landing)[0])
    vehicle, ground, building = {3, 4}, 0, 7
    assert contact_outcome([], vehicle, ground, 0.5, pad, urban, 1.0) is None
    assert contact_outcome([[7, 8]], vehicle, ground, 0.5, pad, urban, 1.0) is None  # not the vehicle's
    assert contact_outcome([[0, 3]], vehicle, ground, 0.5, pad, urban, 1.0) is Outcome.LANDED
    assert contact_outcome([[4, 0]], vehicle, ground, 2.0, pad, urban, 1.0) is Outcome.HARD_LANDING
    # A building anywhere in the list is a collision, even after a ground contact.
    assert contact_outcome([[0, 3], [4, building]], vehicle, ground, 0.5, pad, urban, 1.0) is Outcome.COLLISION
