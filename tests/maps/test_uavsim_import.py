"""uavSim PNG import, low buildings, map paths everywhere, fixed starts and reachability validation.

Expected counts come from the hand-worked rectangles of :mod:`tests.maps.uavsim_fixtures`.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from PIL import Image

import hrgl_bench  # noqa: F401  (registers the env ids)
from hrgl_bench.agents.planners import make_reference_policy
from hrgl_bench.cli import main as cli_main
from hrgl_bench.envs.config import Action, TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.experiment.evaluate import run_episodes
from hrgl_bench.maps.gridmap import MapError
from hrgl_bench.maps.loader import load_map, parse_map_text
from hrgl_bench.maps.uavsim_png import MapImportWarning, load_png_map
from hrgl_bench.maps.validation import describe_map
from tests.maps.uavsim_fixtures import TEST_MAPS, save_png, write_test_map


def counts(gmap) -> dict:
    d = describe_map(gmap)
    return {k: d[k] for k in ("obstacle", "low_building", "landing", "targets", "dropped_targets", "reachable")}


def expected_counts(e) -> dict:
    return {"obstacle": e.obstacle, "low_building": e.low_building, "landing": e.landing, "targets": e.targets,
            "dropped_targets": e.dropped, "reachable": e.reachable}


def quiet_load(*args, **kwargs):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        return load_png_map(*args, **kwargs)


@pytest.mark.parametrize("name", sorted(TEST_MAPS))
@pytest.mark.parametrize("scale,mode", [(255, None), (1, None), (255, "P"), (255, "RGBA"), (1, "RGBA")])
def test_test_maps_load_as_uavsim_counts_them(tmp_path: Path, name: str, scale: int, mode: str | None) -> None:
    map_png, _, expected = write_test_map(tmp_path, name, scale=scale, mode=mode)
    gmap = quiet_load(map_png, checks=None) if expected.targets else load_map(
        map_png, checks=_random_target_checks())
    assert counts(gmap) == expected_counts(expected)
    assert int(gmap.nfz.sum()) == expected.nfz


def _random_target_checks():
    from hrgl_bench.maps.validation import MapChecks

    return MapChecks(require_targets=False)


def test_dropped_and_unseeable_targets_are_reported_not_fatal(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "courtyard50")
    with pytest.warns(MapImportWarning) as caught:
        gmap = load_png_map(map_png)
    messages = " ".join(str(w.message) for w in caught)
    assert "dropped 50 target pixel(s) on obstacles" in messages and "(45, 0)" in messages
    assert "4 target(s) cannot be seen" in messages and "(24, 24)" in messages
    assert len(gmap.report.dropped_targets) == 50 and len(gmap.report.unseeable_targets) == 4
    assert describe_map(gmap)["cut_off_parts"] == 1 and describe_map(gmap)["cut_off_cells"] == 100


def test_faint_pixels_are_flags(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    gmap = quiet_load(map_png)
    assert gmap.obstacle[30, 2] and gmap.nfz[30, 2] and not gmap.low[30, 2]   # (1, 1, 0): yellow
    assert gmap.obstacle[30, 3] and gmap.nfz[30, 3]                           # (8, 11, 0): yellow
    assert gmap.low[22, 30] and not gmap.blocked[22, 30]                      # (0, 3, 0): low building


def test_target_png_beside_or_given(tmp_path: Path) -> None:
    map_png, beside, _ = write_test_map(tmp_path, "city32")
    other = tmp_path / "scenario.png"
    target = np.zeros((32, 32, 3), dtype=np.uint8)
    target[0:4, 10:14] = (0, 255, 0)
    save_png(other, target)
    assert quiet_load(map_png).target.sum() == 158                  # found beside it
    assert quiet_load(map_png, other).target.sum() == 16            # given explicitly
    assert load_map(map_png, target_map=other).target.sum() == 16


def test_all_targets_dropped_names_the_target_file(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    target = np.zeros((32, 32, 3), dtype=np.uint8)
    target[4:7, 4:7] = (0, 255, 0)
    bad = save_png(tmp_path / "on_block.png", target)
    with pytest.raises(MapError, match=r"on_block.png: the target PNG marks no target pixel \(all 9 lie on obstacles"):
        load_png_map(bad.parent / "city32.png", bad)


def test_map_without_targets_needs_random_targets(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "walled_start")
    with pytest.raises(MapError, match=r"walled_start.png: the map has no target cells \(non-black pixels of the "
                                       r"target PNG\); use random targets"):
        load_png_map(map_png)
    core = GridCore(TaskConfig(map=str(map_png), random_targets=True), 2, seed=0)
    core.reset()
    assert (core.coverage.total > 0).all()


@pytest.mark.parametrize("colour,what", [((0, 255, 255), "green"), ((255, 0, 255), "red"),
                                         ((255, 255, 255), "red"), ((128, 128, 128), "green"),
                                         ((0, 1, 1), "green")])
def test_nonsense_colours_are_rejected_naming_the_pixel(tmp_path: Path, colour, what: str) -> None:
    rgb, _, _ = TEST_MAPS["city32"]()
    rgb[12, 7] = colour
    path = save_png(tmp_path / "odd.png", rgb)
    with pytest.raises(MapError) as info:
        load_png_map(path)
    msg = str(info.value)
    assert msg.startswith(f"{path}, row 12, column 7: pixel (x=7, y=12) has colour {colour}") and what in msg


@pytest.mark.parametrize("mode", ["L", "1", "LA", "I;16"])
def test_greyscale_map_png_is_rejected(tmp_path: Path, mode: str) -> None:
    path = tmp_path / "grey.png"
    Image.new(mode, (4, 4)).save(path)
    with pytest.raises(MapError, match=f"unusable greyscale PNG mode '{mode}' for a map") as info:
        load_png_map(path)
    assert str(info.value).startswith(str(path))


def test_truncated_png_names_the_file(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    data = map_png.read_bytes()
    cut = tmp_path / "cut.png"
    cut.write_bytes(data[: len(data) // 2])
    with pytest.raises(MapError, match=r"cut.png: cannot read the PNG"):
        load_png_map(cut)


def test_other_bad_files(tmp_path: Path) -> None:
    fake = tmp_path / "fake.png"
    fake.write_text("not a png")
    with pytest.raises(MapError, match="fake.png: not a readable image"):
        load_png_map(fake)
    jpeg = tmp_path / "photo.png"
    Image.new("RGB", (4, 4)).save(jpeg, format="JPEG")
    with pytest.raises(MapError, match="photo.png: is a JPEG image"):
        load_png_map(jpeg)
    with pytest.raises(MapError, match="missing.png: file not found"):
        load_png_map(tmp_path / "missing.png")
    map_png, _, _ = write_test_map(tmp_path, "city32")
    small = save_png(tmp_path / "small.png", np.zeros((3, 3, 3)))
    with pytest.raises(MapError, match="small.png: target PNG is 3x3 but the map PNG city32.png is 32x32"):
        load_png_map(map_png, small)


def test_no_landing_message_speaks_png(tmp_path: Path) -> None:
    path = save_png(tmp_path / "nolanding.png", np.zeros((4, 4, 3)))
    with pytest.raises(MapError, match=r"nolanding.png: the map has no landing zone \(blue pixels\)"):
        load_png_map(path)


# --------------------------------------------------------------------------- low buildings


def test_low_building_blocks_sight_not_flight() -> None:
    gmap = parse_map_text("L.bT.\n.....\n", "low.txt")
    assert gmap.low[0, 2] and gmap.obstacle[0, 2] and not gmap.blocked[0, 2]
    assert gmap.heights[0, 2] == 2.0
    core = GridCore(TaskConfig(map="unused", battery_range=(9, 9), sensor_half_size=2), 1, seed=0, gmap=gmap)
    core.reset()
    east = core.actions.index(Action.EAST)
    core.step_one(east)               # (0, 1): the target behind the low building is hidden
    assert core.coverage.covered[0] == 0
    core.step_one(east)               # onto the low building itself: allowed
    assert core.cell_of(0) == (0, 2) and core.safety_activations[0] == 0
    assert parse_map_text(gmap.to_text()).low[0, 2]


def test_low_building_text_header_height() -> None:
    gmap = parse_map_text("low_building_height: 1.5\n---\nLbT\n", "h.txt")
    assert gmap.heights[0, 1] == 1.5 and "low_building_height: 1.5" in gmap.to_text()


def test_low_buildings_are_boxes_below_flight_altitude(tmp_path: Path) -> None:
    from hrgl_bench.envs.quadrotor.config import QuadrotorConfig
    from hrgl_bench.envs.quadrotor.scene import build_scene
    from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask

    gmap = parse_map_text("L.bT\n....\n..#.\n", "low.txt")
    scene = build_scene(gmap)
    assert any(rect.height == 2.0 for rect in scene.obstacle_rects)
    with pytest.raises(MapError, match="low building 2 m tall cannot be flown over at the nominal altitude 2.5 m"):
        QuadrotorCoverageTask(TaskConfig(map="x"), QuadrotorConfig(altitude=2.5), gmap=gmap)


def test_the_quadrotor_flies_over_a_low_building() -> None:
    from hrgl_bench.envs.quadrotor.task import QuadrotorCoverageTask

    gmap = parse_map_text("Lbb.T\n.....\n", "low.txt")
    task = QuadrotorCoverageTask(TaskConfig(map="x", battery_range=(20, 20), global_pool=2), seed=0, gmap=gmap)
    task.reset()
    east = task.actions.index(Action.EAST)
    for col in (1, 2, 3):
        task.step_one(east)
        assert task.cell_of(0) == (0, col) and not task.crashed[0] and not task.done[0]


# --------------------------------------------------------------------------- a map is a name or a path


def test_gym_make_taskconfig_and_vector_env_take_a_png(tmp_path: Path) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        env = gym.make("hrgl_bench/GridCoverage-Urban-v0", map=str(map_png), battery_range=(50, 150))
        assert env.unwrapped.map.shape == (32, 32) and env.unwrapped.map.target.sum() == 158
        vec = gym.make_vec("hrgl_bench/GridCoverage-Urban-v0", num_envs=3, map=str(map_png))
        assert vec.observation_space["local"].shape[0] == 3
        core = GridCore(TaskConfig(map=str(map_png)), 1)
    assert core.map.origin == "uavsim"


def test_text_map_path_keeps_its_case(tmp_path: Path) -> None:
    path = tmp_path / "Case.txt"
    path.write_text("LT.\n...\n")
    assert task_config_for_map(str(path)).map == str(path)
    assert cli_main(["demo", "--map", str(path), "--out", str(tmp_path / "out.png")]) == 0


def test_suite_file_maps_are_relative_to_the_suite(tmp_path: Path) -> None:
    from hrgl_bench.runner.profiles import PROFILES
    from hrgl_bench.runner.suites import load_suite

    (tmp_path / "maps").mkdir()
    write_test_map(tmp_path / "maps", "city32", target_beside=False)
    suite = tmp_path / "png.toml"
    suite.write_text('[suite]\nmap = "maps/city32.png"\nmilestone = 0.5\nseeds = [0]\n'
                     '[env]\ntarget_map = "maps/city32_scenario.png"\nbattery_range = [50, 150]\n'
                     'line_of_sight = "uavsim"\nstart_cell = [0, 0]\n'
                     '[methods.greedy]\n'
                     + "".join(f"[profiles.{p}]\ntotal_env_steps = 400\neval_every = 200\n"
                               for p in PROFILES))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        loaded = load_suite(suite)
    assert loaded.task.map == str((tmp_path / "maps" / "city32.png").resolve())
    assert loaded.task.target_map == str((tmp_path / "maps" / "city32_scenario.png").resolve())
    assert loaded.task.start_cell == (0, 0)


def test_cli_map_command_reports_counts(tmp_path: Path, capsys) -> None:
    map_png, _, _ = write_test_map(tmp_path, "city32")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        assert cli_main(["map", str(map_png), "--to-text", str(tmp_path / "city32.txt")]) == 0
    out = capsys.readouterr().out
    assert "obstacles 146  low buildings 17  no-fly 164  landing 18  targets 158" in out
    assert "reachable cells 860" in out and "dropped 17 target pixel(s)" in out
    again = load_map(tmp_path / "city32.txt")
    assert again.low.sum() == 17 and again.target.sum() == 158
    assert cli_main(["map", str(tmp_path / "nope.png")]) == 2  # bad input
    assert "nope.png: file not found" in capsys.readouterr().err


# --------------------------------------------------------------------------- starts and reachability


def test_fixed_start_cell_and_battery() -> None:
    core = GridCore(task_config_for_map("urban", start_cell=(5, 3), battery_range=(40, 40)), 4, seed=1)
    core.reset()
    assert all(core.cell_of(i) == (5, 3) for i in range(4)) and (core.battery == 40).all()


@pytest.mark.parametrize("cell,message", [((0, 99), "outside the 18x18 map"),
                                          ((0, 0), "the start cell is an obstacle or no-fly zone")])
def test_bad_start_cell(cell, message: str) -> None:
    with pytest.raises(MapError, match=message):
        GridCore(task_config_for_map("urban", start_cell=cell), 1)


def test_landing_zones_in_disconnected_parts_are_rejected() -> None:
    with pytest.raises(MapError, match=r"landing zones lie in 2 parts .*part 1: 1 landing cell\(s\) from \(0, 0\); "
                                       r"part 2: 2 landing cell\(s\) from \(0, 3\)"):
        parse_map_text("LT#LL\n..#..\n", "two.txt")


def test_sealed_landing_zone_is_rejected() -> None:
    with pytest.raises(MapError, match=r"line 1, row 0, column 0: the landing zone is sealed in"):
        parse_map_text("LX..\nX.T.\n", "sealed.txt")


def test_start_cell_cut_off_from_landing() -> None:
    gmap = parse_map_text("LT#.\n..#.\n", "cut.txt")
    with pytest.raises(MapError, match=r"row 0, column 3: no landing zone can be reached from the start cell"):
        GridCore(TaskConfig(map="x", start_cell=(0, 3)), 1, gmap=gmap)


# --------------------------------------------------------------------------- the greedy planner on them


@pytest.mark.parametrize("name", sorted(TEST_MAPS))
def test_greedy_planner_lands_every_episode(tmp_path: Path, name: str) -> None:
    map_png, _, expected = write_test_map(tmp_path, name)
    config = TaskConfig(map=str(map_png), battery_range=(150, 250), random_targets=not expected.targets)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", MapImportWarning)
        core = GridCore(config, 4, seed=0)
    log = run_episodes(make_reference_policy("greedy"), core, 8)
    assert log.column("landed").all()
    assert log.mean("coverage") > 0.5


def test_the_map_report_says_plainly_whether_parts_are_cut_off(tmp_path: Path) -> None:
    from hrgl_bench.maps.loader import load_map
    from hrgl_bench.maps.validation import format_report

    assert "every flyable cell can be reached from a landing zone" in format_report(load_map("urban"))
    map_png, _, _ = write_test_map(tmp_path, "courtyard50")
    with pytest.warns(MapImportWarning):
        gmap = load_png_map(map_png)
    assert "1 part(s) of 100 flyable cell(s) cannot be reached from a landing zone" in format_report(gmap)
