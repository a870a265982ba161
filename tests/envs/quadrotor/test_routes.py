"""Routes of the waypoint low level: leg clearance, shortening and corner radii against hand-computed values."""

import math

import numpy as np
import pytest

from hrgl_bench.envs.quadrotor.routes import Clearance, corner_radius, plan_route, shorten, vehicle_radius
from hrgl_bench.maps.graph import map_graph, shortest_path
from hrgl_bench.maps.loader import parse_map_text
from tests.envs.quadrotor.test_env import yard_task

# 10 m cells. World frame of a 4 x 5 map: x = 10 col - 25 + 5 at a centre, y = 20 - 10 row - 5.
# An L-shaped corridor: east along row 0, then south down column 4.
L_CORRIDOR = "L....\n####.\n####.\n####.\n"
# One building in the middle of a 3 x 4 yard, square x in [-10, 0], y in [-5, 5].
YARD = "L...\n.#..\n....\n"


def clearance(text: str, margin: float = 1.0, radius: float = 0.13) -> Clearance:
    return Clearance.for_map(parse_map_text(text, validate=False), radius, margin)


def test_the_l_corridor_shortens_to_exactly_two_legs_round_its_corner():
    gmap = parse_map_text(L_CORRIDOR, validate=False)
    path = shortest_path(map_graph(gmap), gmap.index_of(0, 0), gmap.index_of(3, 4))
    assert len(path) == 8  # 7 moves
    route = plan_route(path, clearance(L_CORRIDOR))
    assert route.legs == 2
    assert [gmap.cell_of(int(c)) for c in route.cells] == [(0, 4), (3, 4)]
    np.testing.assert_allclose(route.points, [[20.0, 15.0], [20.0, -15.0]])
    # The corner (20, 15) is rounded from P = 5 m before it only if the chord P = (15, 15) -> (20, -15) keeps
    # 1.13 m from the building's corner (10, 10): it passes 25 / sqrt(925) = 0.82 m from it, so no. At 2.5 m,
    # P = (17.5, 15): the chord passes |5 * -5 - (-30) * -7.5| / sqrt(925) = 3.29 m from it, so yes.
    assert route.pass_radius.tolist() == [2.5, 0.0]


def test_a_leg_that_would_clip_a_building_corner_is_refused():
    # The building's north-east corner is (0, 5); the line x + y = 5 + d sqrt(2) passes it at d = 0.5 m, outside.
    d = 0.5
    a, b = (-5.0, 10.0 + d * math.sqrt(2)), (5.0, 0.0 + d * math.sqrt(2))
    assert not clearance(YARD, margin=1.0).segment_clear(a, b)  # 0.5 m < 0.13 + 1.0
    assert not clearance(YARD, margin=0.4).segment_clear(a, b)  # 0.5 m < 0.13 + 0.4
    assert clearance(YARD, margin=0.3).segment_clear(a, b)  # 0.5 m >= 0.13 + 0.3
    # Straight through the building, and along its north face 0.5 m above it.
    assert not clearance(YARD, margin=0.0).segment_clear((-15.0, 0.0), (5.0, 0.0))
    assert not clearance(YARD, margin=1.0).segment_clear((-15.0, 5.5), (15.0, 5.5))
    assert clearance(YARD, margin=0.3).segment_clear((-15.0, 5.5), (15.0, 5.5))
    # Closer than the clearance to the map's edge (y = 15) is refused too.
    assert not clearance(YARD, margin=1.0).segment_clear((-15.0, 14.5), (15.0, 14.5))


def test_the_diagonal_past_the_building_is_one_leg_when_it_clears_and_two_when_it_does_not():
    gmap = parse_map_text(YARD, validate=False)
    # (0, 0) -> (2, 3): the centres (-15, 10) -> (15, -10) cross the building's square, so two legs are needed.
    path = shortest_path(map_graph(gmap), gmap.index_of(0, 0), gmap.index_of(2, 3))
    assert shorten(path, clearance(YARD)).size == 2
    # (0, 0) -> (0, 3) is a straight row: one leg.
    path = shortest_path(map_graph(gmap), gmap.index_of(0, 0), gmap.index_of(0, 3))
    assert shorten(path, clearance(YARD)).tolist() == [len(path) - 1]


def test_a_corner_with_a_building_inside_its_cut_is_not_rounded():
    # From (-15, 10) east to (-5, 10)... the corner C = (5, 10) turns south to (5, -10). The cut's triangle for
    # R = 5 is P = (0, 10), C, N = (5, -10): the chord passes the building's corner (0, 5) at 25 / sqrt(425) = 1.21 m
    # (>= 1.13, so rounded); with a 1.5 m margin no radius clears, and the corner is flown to a stop.
    assert corner_radius(clearance(YARD, margin=1.0), (-15.0, 10.0), (5.0, 10.0), (5.0, -10.0)) == 5.0
    assert corner_radius(clearance(YARD, margin=1.5), (-15.0, 10.0), (5.0, 10.0), (5.0, -10.0)) == 2.5
    # A building inside the triangle, its sides clear of it: the triangle (-25, 25), (25, 25), (0, -25) on a
    # map with one building at its middle.
    big = Clearance.for_map(parse_map_text(".....\n.....\n..#..\n.....\n.....\n", validate=False), 0.13, 1.0)
    assert big.segment_clear((-20.0, 20.0), (20.0, 20.0)) and big.segment_clear((20.0, 20.0), (0.0, -20.0))
    assert not big.triangle_clear((-20.0, 20.0), (20.0, 20.0), (0.0, -20.0))


def test_shorten_refuses_a_path_that_is_not_one():
    gmap = parse_map_text(YARD, validate=False)
    with pytest.raises(ValueError, match="cell 5 of the path cannot be reached by a clear leg"):
        shorten(np.array([0, 5]), clearance(YARD))
    with pytest.raises(ValueError, match="at least two cells"):
        plan_route(np.array([gmap.index_of(0, 0)]), clearance(YARD))


def test_vehicle_radius_is_the_skids_outer_corner():
    task = yard_task()
    # Skid capsules: centre y = 0.08, half length 0.09 + radius 0.008 along x, radius 0.008 across:
    # the bounding box's corner is (0.098, 0.088), 0.1317 m from the centre (the hub's corner is 0.086 m).
    assert vehicle_radius(task.model, task._body) == pytest.approx(math.hypot(0.098, 0.088), abs=1e-6)
