"""The MuJoCo scene of a grid map: rectangle merge, world frame, geoms, export and flight in the scene."""

import dataclasses

import mujoco
import numpy as np
import pytest

from hrgl_bench.envs.quadrotor import (
    MapFrame,
    SceneParams,
    VehicleParams,
    WaypointFollower,
    build_scene,
    export_scene,
    merge_obstacle_rectangles,
    set_geom_rgba,
)
from hrgl_bench.envs.quadrotor.scene import GROUP_NFZ
from hrgl_bench.maps.gridmap import GridMap
from hrgl_bench.maps.loader import parse_map_text

SMALL_MAP = """\
name: small
cell_size: 10
---
L.TT.####
..TT.####
NN...22..
Nn..T22.T
..##...lL
"""


def blocky_map(size: int, seed: int, cell_size: float = 10.0) -> GridMap:
    """Random buildings of 1-4 x 1-4 cells in three heights, an NFZ corner, landing cells, 30 % targets."""
    rng = np.random.default_rng(seed)
    obstacle = np.zeros((size, size), dtype=bool)
    heights = np.zeros((size, size), dtype=np.float32)
    for _ in range(size * size // 20):
        r, c = rng.integers(0, size, 2)
        h, w = rng.integers(1, 5, 2)
        obstacle[r:r + h, c:c + w] = True
        heights[r:r + h, c:c + w] = rng.choice([10.0, 20.0, 30.0])
    landing = np.zeros_like(obstacle)
    landing[-1, :3] = True
    obstacle[landing] = False
    heights[~obstacle] = 0.0
    nfz = np.zeros_like(obstacle)
    nfz[:3, -4:] = True
    nfz &= ~obstacle
    target = (rng.random((size, size)) < 0.3) & ~obstacle
    return GridMap(f"blocky{size}", obstacle, nfz, landing, target, heights, cell_size)


def coverage_count(rects, shape) -> np.ndarray:
    count = np.zeros(shape, dtype=int)
    for rect in rects:
        count[rect.slices] += 1
    return count


def assert_exact_cover(obstacle: np.ndarray, heights: np.ndarray, rects) -> None:
    count = coverage_count(rects, obstacle.shape)
    assert np.array_equal(count, obstacle.astype(int))  # every obstacle cell once, no free cell
    for rect in rects:
        assert rect.n_rows >= 1 and rect.n_cols >= 1
        assert np.all(heights[rect.slices] == rect.height)
    assert len(rects) <= int(obstacle.sum())


def geom_ids(model: mujoco.MjModel, prefix: str) -> list[int]:
    return [i for i in range(model.ngeom) if (model.geom(i).name or "").startswith(prefix)]


@pytest.fixture(scope="module")
def small_map() -> GridMap:
    return parse_map_text(SMALL_MAP, validate=False)


@pytest.fixture(scope="module")
def small_scene(small_map):
    scene = build_scene(small_map)
    return scene, scene.compile()


# --- rectangle merge ------------------------------------------------------------------------------------


def test_merge_of_hand_made_grids():
    empty = np.zeros((3, 4), dtype=bool)
    assert merge_obstacle_rectangles(empty, np.zeros((3, 4))) == []
    full = np.ones((3, 4), dtype=bool)
    [rect] = merge_obstacle_rectangles(full, np.full((3, 4), 7.0))
    assert (rect.row, rect.col, rect.n_rows, rect.n_cols, rect.height) == (0, 0, 3, 4, 7.0)
    ell = np.array([[1, 0, 0], [1, 0, 0], [1, 1, 1]], dtype=bool)
    rects = merge_obstacle_rectangles(ell, np.where(ell, 5.0, 0.0))
    assert len(rects) == 2
    assert_exact_cover(ell, np.where(ell, 5.0, 0.0), rects)
    checker = (np.add.outer(np.arange(4), np.arange(4)) % 2).astype(bool)
    assert len(merge_obstacle_rectangles(checker, checker * 1.0)) == 8


def test_merge_keeps_heights_apart():
    obstacle = np.ones((2, 4), dtype=bool)
    heights = np.array([[10, 10, 20, 20], [10, 10, 20, 20]], dtype=np.float32)
    rects = merge_obstacle_rectangles(obstacle, heights)
    assert sorted((r.col, r.n_cols, r.height) for r in rects) == [(0, 2, 10.0), (2, 2, 20.0)]
    assert_exact_cover(obstacle, heights, rects)


@pytest.mark.parametrize("seed", range(12))
def test_merge_covers_random_grids_exactly(seed):
    rng = np.random.default_rng(seed)
    shape = tuple(rng.integers(1, 30, 2))
    obstacle = rng.random(shape) < rng.uniform(0.05, 0.95)
    heights = np.where(obstacle, rng.choice([5.0, 10.0, 20.0], size=shape), 0.0).astype(np.float32)
    assert_exact_cover(obstacle, heights, merge_obstacle_rectangles(obstacle, heights))


@pytest.mark.parametrize("seed", range(4))
def test_merge_is_much_smaller_on_blocky_maps(seed):
    gmap = blocky_map(40, seed)
    rects = merge_obstacle_rectangles(gmap.obstacle, gmap.heights)
    assert_exact_cover(gmap.obstacle, gmap.heights, rects)
    assert len(rects) <= gmap.obstacle.sum() / 3


def test_merge_rejects_mismatched_layers():
    with pytest.raises(ValueError):
        merge_obstacle_rectangles(np.zeros((3, 3), dtype=bool), np.zeros((3, 4)))


# --- world frame ----------------------------------------------------------------------------------------


def test_map_frame_convention():
    frame = MapFrame(n_rows=4, n_cols=6, cell_size=2.0)
    assert frame.cell_to_xy(0, 0) == (-5.0, 3.0)  # top-left cell: west and north of the centre
    assert frame.cell_to_xy(3, 5) == (5.0, -3.0)
    x1, _ = frame.cell_to_xy(0, 1)
    _, y1 = frame.cell_to_xy(1, 0)
    assert x1 > -5.0 and y1 < 3.0  # +col is east (+x), +row is south (-y)
    rows, cols = np.meshgrid(np.arange(4), np.arange(6), indexing="ij")
    xs, ys = frame.cell_to_xy(rows, cols)
    assert all(np.array_equal(a, b) for a, b in zip(frame.xy_to_cell(xs, ys), (rows, cols), strict=True))
    # Any point inside a cell maps to that cell; the map edge maps outside.
    assert frame.xy_to_cell(-5.0 + 0.99, 3.0 - 0.99) == (0, 0)
    assert frame.xy_to_cell(-6.01, 0.0)[1] == -1 and not frame.contains(*frame.xy_to_cell(-6.01, 0.0))
    assert frame.contains(3, 5) and not frame.contains(4, 0)


# --- scene contents -------------------------------------------------------------------------------------


def test_scene_obstacles_are_the_merged_rectangles(small_map, small_scene):
    scene, model = small_scene
    rects = merge_obstacle_rectangles(small_map.obstacle, small_map.heights)
    ids = geom_ids(model, "obstacle_")
    assert len(ids) == len(scene.obstacle_rects) == len(rects) <= small_map.obstacle.sum()
    assert len(ids) < small_map.obstacle.sum()
    covered = np.zeros(small_map.shape, dtype=int)
    for rect, gid in zip(scene.obstacle_rects, ids, strict=True):
        x, y, z = model.geom_pos[gid]
        hx, hy, hz = model.geom_size[gid]
        assert model.geom_type[gid] == mujoco.mjtGeom.mjGEOM_BOX
        assert 2 * hz == pytest.approx(rect.height) and z == pytest.approx(hz)
        assert model.geom_contype[gid] and model.geom_conaffinity[gid]
        r0, c0 = scene.frame.xy_to_cell(x - hx + 1e-6, y + hy - 1e-6)
        r1, c1 = scene.frame.xy_to_cell(x + hx - 1e-6, y - hy + 1e-6)
        covered[r0:r1 + 1, c0:c1 + 1] += 1
    assert np.array_equal(covered, small_map.obstacle.astype(int))


def test_scene_on_a_blocky_map_uses_far_fewer_boxes_than_cells():
    gmap = blocky_map(24, 3)
    model = build_scene(gmap).compile()
    assert len(geom_ids(model, "obstacle_")) <= gmap.obstacle.sum() / 3


def test_nfz_and_markings_do_not_collide(small_map, small_scene):
    _, model = small_scene
    nfz = geom_ids(model, "nfz_")
    assert nfz
    marks = geom_ids(model, "target_") + geom_ids(model, "landing_")
    for gid in nfz + marks:
        assert model.geom_contype[gid] == 0 and model.geom_conaffinity[gid] == 0
    assert all(model.geom_group[gid] == GROUP_NFZ and model.geom_rgba[gid, 3] < 1 for gid in nfz)
    nfz_area = sum(4 * model.geom_size[g, 0] * model.geom_size[g, 1] for g in nfz)
    assert nfz_area == pytest.approx(small_map.nfz.sum() * small_map.cell_size ** 2)
    assert len(geom_ids(model, "landing_mark_")) == small_map.landing.sum()


def test_target_geoms_are_per_cell_and_recolourable(small_map, small_scene):
    scene, model = small_scene
    ids = scene.target_geom_ids(model)
    assert np.array_equal(ids >= 0, small_map.target)
    assert len(set(ids[ids >= 0].tolist())) == small_map.target.sum()
    for (r, c), geom in scene.target_geoms.items():
        x, y = scene.frame.cell_to_xy(r, c)
        assert np.allclose(model.geom_pos[ids[r, c], :2], [x, y]) and geom.name == f"target_{r}_{c}"
    recoloured = mujoco.MjModel.from_xml_string(scene.root.to_xml_string())
    covered = np.zeros(small_map.shape, dtype=bool)
    covered[:, :4] = True
    set_geom_rgba(recoloured, ids[covered], scene.params.covered_rgba)
    # The visual scene a renderer draws takes the new colour (mjv_updateScene needs no OpenGL context).
    data = mujoco.MjData(recoloured)
    mujoco.mj_forward(recoloured, data)
    vscene = mujoco.MjvScene(recoloured, maxgeom=2000)
    mujoco.mjv_updateScene(recoloured, data, mujoco.MjvOption(), None, mujoco.MjvCamera(),
                           mujoco.mjtCatBit.mjCAT_ALL, vscene)
    drawn = {vscene.geoms[i].objid: np.array(vscene.geoms[i].rgba) for i in range(vscene.ngeom)
             if vscene.geoms[i].objtype == mujoco.mjtObj.mjOBJ_GEOM}
    for (r, c) in scene.target_geoms:
        expected = scene.params.covered_rgba if covered[r, c] else scene.params.target_rgba
        assert np.allclose(drawn[ids[r, c]], expected)


def test_cameras_lights_and_offscreen_buffer(small_scene):
    scene, model = small_scene
    assert model.vis.global_.offwidth >= 1280 and model.vis.global_.offheight >= 960
    top = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, scene.top_camera_name)
    chase = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, scene.chase_camera_name)
    assert top >= 0 and chase >= 0 and model.nlight >= 1
    assert model.cam_mode[chase] == mujoco.mjtCamLight.mjCAMLIGHT_TRACKCOM
    # The top camera looks straight down and sees the whole map at the 4:3 offscreen aspect.
    height = model.cam_pos[top, 2]
    half_fov = np.radians(model.cam_fovy[top]) / 2
    half_x, half_y = scene.frame.half_extent
    assert np.tan(half_fov) * height >= half_y and np.tan(half_fov) * height * 4 / 3 >= half_x
    assert np.allclose(model.cam_quat[top], [1, 0, 0, 0])


def test_scene_uses_the_vehicle_parameters(small_map):
    params = SceneParams(vehicle=dataclasses.replace(VehicleParams(), max_thrust=8.0, timestep=0.008))
    model = build_scene(small_map, params).compile()
    assert np.allclose(model.actuator_ctrlrange[:, 1], 8.0)
    assert model.opt.timestep == pytest.approx(0.008)
    assert model.opt.density == pytest.approx(params.vehicle.air_density)


def test_targets_can_be_left_out(small_map):
    scene = build_scene(small_map, SceneParams(draw_targets=False))
    assert not scene.target_geoms and not geom_ids(scene.compile(), "target_")


def test_export_round_trip_loads_in_mujoco(small_map, small_scene, tmp_path):
    _, model = small_scene
    path = export_scene(small_map, tmp_path)
    assert path.exists() and path.parent == tmp_path
    loaded = mujoco.MjModel.from_xml_path(str(path))
    assert (loaded.ngeom, loaded.nbody, loaded.nu, loaded.ncam) == (model.ngeom, model.nbody, model.nu, model.ncam)
    assert np.array_equal(loaded.geom_size, model.geom_size) and np.array_equal(loaded.geom_pos, model.geom_pos)
    assert mujoco.mj_name2id(loaded, mujoco.mjtObj.mjOBJ_GEOM, "target_0_2") >= 0
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]  # the staging folder is gone


# --- flight in the scene --------------------------------------------------------------------------------


def test_vehicle_stands_on_the_start_cell_then_hovers_and_lands(small_map, small_scene):
    scene, model = small_scene
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    follower = WaypointFollower(model, data, body=scene.airframe_body)
    start = scene.spawn_position(*scene.start_cell)
    assert scene.start_cell == (0, 0) and small_map.landing[scene.start_cell]
    assert np.allclose(follower.position, start)

    def fly(seconds: float) -> np.ndarray:
        zs = []
        for _ in range(int(round(seconds / model.opt.timestep))):
            follower.step()
            mujoco.mj_step(model, data)
            zs.append(data.qpos[follower.binding.qpos_adr + 2])
        return np.array(zs)

    fly(1.0)  # sitting on the ground with the target where it stands: it stays put
    assert np.allclose(follower.position, start, atol=0.01)
    follower.set_target(start + [0.0, 0.0, 5.0])
    fly(4.0)
    assert follower.arrived(0.05, 0.05) and data.ncon == 0
    assert np.abs(fly(5.0) - start[2] - 5.0).max() < 0.05
    follower.set_target(start - [0.0, 0.0, 0.05])  # aim just below the rest height: settle on the skids
    fly(5.0)
    assert data.ncon >= 2 and follower.position[2] == pytest.approx(start[2], abs=0.01)
    assert scene.frame.xy_to_cell(*follower.position[:2]) == scene.start_cell
