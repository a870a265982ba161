"""Map model, text and PNG formats, shipped maps, the city generator, target sampling and rendering."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from hrgl_bench.envs.config import task_config_for_map
from hrgl_bench.envs.grid.render import (
    COVERED_RGB,
    LANDING_RGB,
    TARGET_RGB,
    TITLE_PX,
    UAV_FILL_RGB,
    add_legend,
    map_legend,
    render_map_gallery,
    render_map_rgb,
    save_png,
)
from hrgl_bench.maps.generator import (
    CityGeneratorConfig,
    generate_city_map,
    generate_map_from_spec,
    sample_targets,
    target_eligible_cells,
)
from hrgl_bench.maps.gridmap import GridMap, MapError, read_presets
from hrgl_bench.maps.loader import load_map, load_map_file, parse_map_text
from hrgl_bench.maps.shipped import MAP_PRESETS, SHIPPED_MAPS, discover_maps
from hrgl_bench.maps.validation import validate_map
from hrgl_bench.maps.visibility import cached_visibility, footprint_offsets, seeable_cells

SHIPPED_SIZES = {"urban": (18, 18), "industrial": (24, 24), "mahan": (50, 50), "metropolis": (64, 64)}
LAYERS = ("obstacle", "nfz", "landing", "target", "heights")
HEADER = "name: t\ncell_size: 10\n---\n"  # grid rows start on line 4


def write_map(tmp_path: Path, text: str, name: str = "bad.txt") -> Path:
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return path


def load_error(tmp_path: Path, text: str) -> str:
    """The message of the MapError raised when loading ``text`` from a file."""
    path = write_map(tmp_path, text)
    with pytest.raises(MapError) as info:
        load_map_file(path)
    message = str(info.value)
    assert message.startswith(str(path)), message
    return message


def assert_same_layers(a: GridMap, b: GridMap) -> None:
    for layer in LAYERS:
        np.testing.assert_array_equal(getattr(a, layer), getattr(b, layer), err_msg=layer)


def make_map(rows: list[str], **overrides: np.ndarray) -> GridMap:
    """A GridMap parsed without validation, with some layers replaced."""
    base = parse_map_text("\n".join(rows), "mem.txt", validate=False)
    layers = {layer: overrides.get(layer, getattr(base, layer)) for layer in LAYERS}
    return GridMap(name="mem", source="mem.txt", **layers)


def has_sight_shadow(gmap: GridMap, half: int = 2) -> bool:
    """Does some free cell's footprint hold a free, in-map cell that an obstacle hides?"""
    h, w = gmap.shape
    table = cached_visibility(gmap, half)
    rows, cols = np.divmod(np.arange(h * w), w)
    padded = np.pad(gmap.obstacle, half, constant_values=True)
    free_origin = ~gmap.obstacle.ravel()
    for k, (dr, dc) in enumerate(footprint_offsets(half)):
        inside = (rows + dr >= 0) & (rows + dr < h) & (cols + dc >= 0) & (cols + dc < w)
        free_target = ~padded[rows + dr + half, cols + dc + half]
        if (free_origin & inside & free_target & ~table[:, k]).any():
            return True
    return False


# --------------------------------------------------------------------------- validation errors


def test_ragged_row_names_line_and_row(tmp_path: Path) -> None:
    msg = load_error(tmp_path, HEADER + "L.T\n..\n...\n")
    assert "ragged row" in msg and "line 5" in msg and "row 1" in msg


def test_unknown_character_names_line_row_and_column(tmp_path: Path) -> None:
    msg = load_error(tmp_path, HEADER + "L.T\n.?.\n")
    assert "unknown character '?'" in msg
    assert "line 5" in msg and "row 1" in msg and "column 1" in msg


def test_no_landing_zone(tmp_path: Path) -> None:
    assert "no landing zone" in load_error(tmp_path, HEADER + "..T\n...\n")


def test_landing_zone_on_obstacle_names_line_row_and_column() -> None:
    landing = np.array([[True, False, False], [False, False, True]])
    obstacle = np.array([[False, False, False], [False, False, True]])
    gmap = make_map(["L.T", "..."], landing=landing, obstacle=obstacle)
    with pytest.raises(MapError, match="landing zone lies on an obstacle") as info:
        validate_map(gmap, line_offset=4)
    msg = str(info.value)
    assert msg.startswith("mem.txt") and "line 5" in msg and "row 1" in msg and "column 2" in msg


def test_landing_zone_on_nfz_is_rejected() -> None:
    gmap = make_map(["LNT", "..."], landing=np.array([[True, True, False], [False, False, False]]))
    with pytest.raises(MapError, match=r"no-fly zone.*row 0, column 1|row 0, column 1.*no-fly zone"):
        validate_map(gmap)


def test_no_targets(tmp_path: Path) -> None:
    assert "no target cells" in load_error(tmp_path, HEADER + "L..\n...\n")


def test_enclosed_target_is_unseeable(tmp_path: Path) -> None:
    rows = ["L....", "..###", "..#T#", "..###"]
    msg = load_error(tmp_path, HEADER + "\n".join(rows) + "\n")
    assert "cannot be seen" in msg and "line 6" in msg and "row 2" in msg and "column 3" in msg


def test_target_seen_only_from_an_unreachable_pocket(tmp_path: Path) -> None:
    # The pocket at column 6 sees the target, but walls keep the UAV from ever getting there.
    rows = ["L...#..", "....#T.", "....#..", "....#.."]
    msg = load_error(tmp_path, HEADER + "\n".join(rows) + "\n")
    assert "cannot be seen" in msg and "row 1" in msg and "column 5" in msg


def test_empty_file(tmp_path: Path) -> None:
    assert "no grid rows" in load_error(tmp_path, "")


def test_header_without_rows(tmp_path: Path) -> None:
    assert "no grid rows" in load_error(tmp_path, "name: x\n---\n\n")


def test_unknown_header_key(tmp_path: Path) -> None:
    msg = load_error(tmp_path, "name: t\ncolour: red\n---\nLT\n")
    assert "unknown header key 'colour'" in msg and "line 2" in msg


@pytest.mark.parametrize(("value", "expected"), [("abc", "expects a number"), ("-3", "positive number"),
                                                 ("nan", "positive number")])
def test_bad_header_value(tmp_path: Path, value: str, expected: str) -> None:
    msg = load_error(tmp_path, f"# a comment\ncell_size: {value}\n---\nLT\n")
    assert expected in msg and "line 2" in msg and "cell_size" in msg


def test_header_line_without_colon(tmp_path: Path) -> None:
    assert "key: value" in load_error(tmp_path, "just words\n---\nLT\n")


def test_unknown_map_name_lists_shipped_maps() -> None:
    with pytest.raises(MapError) as info:
        load_map("nope")
    msg = str(info.value)
    assert "unknown map name 'nope'" in msg
    for name in SHIPPED_MAPS:
        assert name in msg


# --------------------------------------------------------------------------- text round trip


def test_text_round_trip_of_a_hand_written_map() -> None:
    text = "name: small\ncell_size: 5\n---\nL.TN\n1n.9\nXlb#\n"
    gmap = parse_map_text(text, "small.txt")
    again = parse_map_text(gmap.to_text())
    assert_same_layers(gmap, again)
    assert again.name == "small" and again.cell_size == 5.0


@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_text_round_trip_of_shipped_maps(name: str) -> None:
    gmap = load_map(name)
    again = parse_map_text(gmap.to_text(), f"{name}-again")
    assert_same_layers(gmap, again)
    assert again.cell_size == gmap.cell_size


def test_text_round_trip_of_a_generated_map() -> None:
    gmap = generate_city_map(24, 30, 5)
    assert_same_layers(gmap, parse_map_text(gmap.to_text()))


# --------------------------------------------------------------------------- shipped maps


@pytest.mark.parametrize("name", SHIPPED_MAPS)
def test_shipped_map_is_hard_in_the_intended_ways(name: str) -> None:
    gmap = load_map(name)
    assert gmap.shape == SHIPPED_SIZES[name] and gmap.name == name
    _, regions = ndimage.label(gmap.target)
    assert regions > 1, "targets must form several separate regions"
    free = int((~gmap.obstacle).sum())
    assert 0.2 <= gmap.target.sum() / free <= 0.45
    assert gmap.landing.any() and gmap.nfz.any()
    assert len(np.unique(gmap.heights[gmap.obstacle])) >= 3, "buildings of varied heights"
    assert has_sight_shadow(gmap)
    assert not (gmap.target & ~seeable_cells(gmap, 2)).any()


def test_big_maps_have_several_landing_cells_and_nfz_targets() -> None:
    for name in ("mahan", "metropolis"):
        gmap = load_map(name)
        assert gmap.landing.sum() >= 9
        assert (gmap.nfz & gmap.target).any()


def test_shipped_maps_are_distinct() -> None:
    texts = {load_map(name).to_text().split("---", 1)[1] for name in SHIPPED_MAPS}
    assert len(texts) == len(SHIPPED_MAPS)


# --------------------------------------------------------------------------- generator


@pytest.mark.parametrize("size", [(12, 12), (18, 18), (24, 33)])
def test_generated_maps_always_validate(size: tuple[int, int]) -> None:
    for seed in range(50):
        gmap = generate_city_map(*size, seed)
        assert gmap.shape == size
        validate_map(gmap, sensor_half_size=2)
        assert not (gmap.target & gmap.obstacle).any()


def test_generated_maps_validate_for_tight_configs() -> None:
    tight = CityGeneratorConfig(building_density=1.0, passage_probability=0.0, nfz_count=(4, 6),
                                nfz_size=(3, 8), landing_pad_size=3, target_fraction=(0.4, 0.45))
    for seed in range(10):
        validate_map(generate_city_map(16, 20, seed, config=tight))
    validate_map(generate_city_map(4, 4, 0))


def test_generator_is_deterministic_per_seed() -> None:
    first = generate_city_map(32, 32, 3)
    again = generate_city_map(32, 32, 3)
    assert first.to_text() == again.to_text()
    assert generate_city_map(32, 32, 4).to_text() != first.to_text()


def test_generated_maps_look_like_cities() -> None:
    gmap = generate_city_map(48, 48, 1)
    free = int((~gmap.obstacle).sum())
    assert 0.2 <= gmap.target.sum() / free <= 0.45
    assert 0.2 < gmap.obstacle.mean() < 0.8
    assert gmap.nfz.any() and gmap.landing.sum() >= 4
    assert len(np.unique(gmap.heights[gmap.obstacle])) >= 3


def test_map_spec_and_load_map_agree() -> None:
    gmap = load_map("generated:20x24:seed=3")
    assert gmap.shape == (20, 24)
    assert gmap.to_text() == generate_city_map(20, 24, 3).to_text()
    tuned = generate_map_from_spec("generated:20x24:seed=3:nfz_count=0-0:building_density=0.5")
    assert not tuned.nfz.any()


@pytest.mark.parametrize(("spec", "expected"), [
    ("generated", "looks like"),
    ("generated:32", "bad size"),
    ("generated:axb", "bad size"),
    ("generated:32x32:seed=-1", "non-negative integer"),
    ("generated:32x32:seed", "key=value"),
    ("generated:32x32:colour=3", "unknown option 'colour'"),
    ("generated:32x32:nfz_count=5", "low-high"),
    ("generated:32x32:building_density=lots", "bad value 'lots'"),
    ("generated:32x32:building_density=2", "building_density must lie in"),
    ("generated:2x2", "at least 4x4"),
])
def test_bad_map_specs(spec: str, expected: str) -> None:
    with pytest.raises(MapError, match=expected) as info:
        generate_map_from_spec(spec)
    assert str(info.value).startswith(spec)


# --------------------------------------------------------------------------- per-episode targets


def test_sample_targets_is_deterministic() -> None:
    gmap = load_map("mahan")
    a = sample_targets(gmap, np.random.default_rng(7))
    b = sample_targets(gmap, np.random.default_rng(7))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, sample_targets(gmap, np.random.default_rng(8)))


@pytest.mark.parametrize("name", ["urban", "metropolis"])
def test_sample_targets_respects_fraction_sight_and_obstacles(name: str) -> None:
    gmap = load_map(name)
    eligible = target_eligible_cells(gmap)
    seeable = seeable_cells(gmap, 2)
    rng = np.random.default_rng(0)
    fractions = []
    for _ in range(40):
        targets = sample_targets(gmap, rng, (0.2, 0.5))
        assert targets.dtype == bool and targets.shape == gmap.shape
        assert not (targets & gmap.obstacle).any()
        assert not (targets & ~seeable).any()
        fractions.append(targets.sum() / eligible.sum())
    assert min(fractions) >= 0.2 - 0.01 and max(fractions) <= 0.5 + 0.01
    assert max(fractions) - min(fractions) > 0.1, "the fraction should vary between episodes"


def test_sampled_targets_form_a_valid_map_and_are_never_empty() -> None:
    gmap = load_map("industrial")
    rng = np.random.default_rng(1)
    for _ in range(20):
        targets = sample_targets(gmap, rng, (0.001, 0.001))
        assert targets.sum() >= 1
        fresh = GridMap(name="x", obstacle=gmap.obstacle, nfz=gmap.nfz, landing=gmap.landing,
                        target=targets, heights=gmap.heights)
        validate_map(fresh)


def test_sample_targets_rejects_a_bad_range() -> None:
    with pytest.raises(ValueError, match="fraction_range"):
        sample_targets(load_map("urban"), np.random.default_rng(0), (0.6, 0.2))


# --------------------------------------------------------------------------- rendering


def test_render_size_and_content() -> None:
    gmap = load_map("urban")
    rgb = render_map_rgb(gmap, cell_px=8)
    assert rgb.dtype == np.uint8 and rgb.shape == (18 * 8, 18 * 8, 3)
    assert len(np.unique(rgb.reshape(-1, 3), axis=0)) >= 6
    titled = render_map_rgb(gmap, cell_px=8, title="urban")
    assert titled.shape == (18 * 8 + TITLE_PX, 18 * 8, 3)


def test_render_draws_coverage_and_uav() -> None:
    gmap = load_map("urban")
    uncovered = gmap.target.copy()
    r, c = map(int, np.argwhere(gmap.target)[0])
    uncovered[r, c] = False
    start = tuple(map(int, np.argwhere(gmap.landing)[0]))
    trajectory = [start, (start[0] - 1, start[1]), (start[0] - 2, start[1])]
    px = 16
    rgb = render_map_rgb(gmap, uncovered=uncovered, position=trajectory[-1], trajectory=trajectory,
                         footprint_half_size=2, cell_px=px)
    pr, pc = trajectory[-1]
    np.testing.assert_array_equal(rgb[pr * px + px // 2, pc * px + px // 2], UAV_FILL_RGB)
    # Away from the grid lines, a covered cell shows the covered colour, an uncovered one the target colour.
    np.testing.assert_array_equal(rgb[r * px + 3, c * px + 3], COVERED_RGB.astype(np.uint8))
    r2, c2 = map(int, np.argwhere(uncovered)[-1])
    np.testing.assert_array_equal(rgb[r2 * px + 3, c2 * px + 3], TARGET_RGB.astype(np.uint8))
    flat = np.asarray([p[0] * 18 + p[1] for p in trajectory])
    np.testing.assert_array_equal(render_map_rgb(gmap, trajectory=flat, cell_px=px),
                                  render_map_rgb(gmap, trajectory=trajectory, cell_px=px))


def test_render_rejects_bad_inputs() -> None:
    gmap = load_map("urban")
    with pytest.raises(ValueError, match="outside"):
        render_map_rgb(gmap, position=(18, 0))
    with pytest.raises(ValueError, match="uncovered"):
        render_map_rgb(gmap, uncovered=np.zeros((3, 3), dtype=bool))


def test_save_png_and_gallery(tmp_path: Path) -> None:
    out = save_png(render_map_rgb(load_map("urban"), cell_px=4), tmp_path / "deep" / "u.png")
    with Image.open(out) as img:
        assert img.size == (72, 72) and img.mode == "RGB"
    paths = render_map_gallery(tmp_path / "gallery", cell_px=2)
    assert [p.stem for p in paths] == list(SHIPPED_MAPS)
    for path, name in zip(paths, SHIPPED_MAPS, strict=True):
        h, w = SHIPPED_SIZES[name]
        gmap = load_map(name)
        entries = map_legend(gmap, covered=False, trajectory=False, uav=False, footprint=False)
        legend_px = add_legend(np.zeros((1, w * 2, 3), dtype=np.uint8), entries).shape[0] - 1
        with Image.open(path) as img:
            assert img.size == (w * 2, h * 2 + TITLE_PX + legend_px)


def test_the_legend_names_what_is_drawn_and_fits_the_width() -> None:
    gmap = load_map("urban")
    labels = [e.label for e in map_legend(gmap, covered=True, trajectory=True, uav=True, footprint=True)]
    assert labels == ["free", "building (darker: taller)", "no-fly zone", "landing zone", "target", "covered target",
                      "path (dot: start)", "UAV", "camera footprint"]
    bare = [e.label for e in map_legend(gmap, covered=False, trajectory=False, uav=False, footprint=False)]
    assert "covered target" not in bare and "UAV" not in bare and "path (dot: start)" not in bare
    plain = render_map_rgb(gmap, cell_px=16, position=(17, 5), footprint_half_size=2)
    with_legend = render_map_rgb(gmap, cell_px=16, position=(17, 5), footprint_half_size=2, legend=True)
    np.testing.assert_array_equal(with_legend[:plain.shape[0]], plain)  # the map is untouched, the band below
    band = with_legend[plain.shape[0]:]
    assert band.shape[0] > 0 and (band != 255).any()
    # Each swatch's colour is in the band: the landing zone's blue, the UAV's orange.
    for colour in (LANDING_RGB, UAV_FILL_RGB):
        assert (band == np.asarray(colour, dtype=np.uint8)).all(axis=2).any(), colour


def test_render_uses_episode_targets_when_given() -> None:
    gmap = load_map("urban")
    targets = sample_targets(gmap, np.random.default_rng(3))
    r, c = map(int, np.argwhere(targets & ~gmap.target & ~gmap.landing & ~gmap.nfz)[0])
    px = 8
    rgb = render_map_rgb(gmap, targets=targets, cell_px=px)
    np.testing.assert_array_equal(rgb[r * px + 3, c * px + 3], TARGET_RGB.astype(np.uint8))
    plain = render_map_rgb(gmap, cell_px=px)
    assert not np.array_equal(plain[r * px + 3, c * px + 3], TARGET_RGB.astype(np.uint8))


# --------------------------------------------------------------------------- shipped maps and their presets


def test_shipped_maps_are_the_asset_files_with_their_header_presets() -> None:
    assert SHIPPED_MAPS == ("urban", "industrial", "mahan", "metropolis")  # smallest first
    assert MAP_PRESETS["urban"] == {"global_pool": 3, "battery_range": (50, 100)}
    assert MAP_PRESETS["metropolis"] == {"global_pool": 8, "battery_range": (350, 450)}
    config = task_config_for_map("industrial")
    assert (config.global_pool, config.battery_range) == (4, (80, 140))


def test_a_map_file_dropped_in_is_discovered_in_size_order(tmp_path: Path) -> None:
    presets = "global_pool: 2\nbattery_range: 10, 20\n"
    write_map(tmp_path, f"name: b\n{presets}---\nL.T\n", "big.txt")
    write_map(tmp_path, f"name: a\n{presets.replace('2', '1', 1)}---\nLT\n", "Small.txt")
    write_map(tmp_path, "not a map", "notes.md")
    found = discover_maps(tmp_path)
    assert list(found) == ["small", "big"]
    assert found["small"] == ({"global_pool": 1, "battery_range": (10, 20)}, (1, 2))


def test_a_shipped_map_must_give_its_presets(tmp_path: Path) -> None:
    write_map(tmp_path, "name: c\nglobal_pool: 3\n---\nLT\n", "c.txt")
    with pytest.raises(MapError, match="must give battery_range"):
        discover_maps(tmp_path)


@pytest.mark.parametrize(("line", "message"), [
    ("global_pool: 0", "must be >= 1"), ("global_pool: 2.5", "expects a positive integer"),
    ("battery_range: 30, 20", "lo <= hi"), ("battery_range: 30", "expects two integers"),
    ("battery_range: 1, ²", "expects two integers"),
])
def test_bad_presets_name_their_line(tmp_path: Path, line: str, message: str) -> None:
    msg = load_error(tmp_path, f"name: t\n{line}\n---\nLT\n")
    assert message in msg and "line 2" in msg, msg


def test_presets_are_not_part_of_the_map_model() -> None:
    text = "name: t\nglobal_pool: 2\nbattery_range: 5, 9\n---\nLT\n"
    assert read_presets(text) == {"global_pool": 2, "battery_range": (5, 9)}
    assert_same_layers(parse_map_text(text), parse_map_text("name: t\n---\nLT\n"))
