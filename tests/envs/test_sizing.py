"""Memory and time grow with the map: the 512x512 goal, the refusal of what does not fit, size bounds."""

from __future__ import annotations

from pathlib import Path

import pytest

from hrgl_bench.bench.map import city_text, run_map_benchmark
from hrgl_bench.envs.config import TaskConfig, task_config_for_map
from hrgl_bench.envs.grid.core import GridCore
from hrgl_bench.envs.sizing import MEMORY_ENV, estimate_core_bytes
from hrgl_bench.maps import uavsim_rays, visibility
from hrgl_bench.maps.gridmap import MapError


def test_a_512_map_loads_validates_and_builds_64_envs_within_2_gb() -> None:
    # How long it takes is a benchmark's business (`hrgl-bench bench`), not a test's: a loaded machine is slow.
    result = run_map_benchmark(512, 64)
    assert result["shape"] == [512, 512] and result["num_envs"] == 64
    assert result["peak_rss_mib"] <= 2048


def test_the_estimate_grows_with_cells_not_their_square() -> None:
    config = TaskConfig()
    small, big = (estimate_core_bytes((n, n), config, 64).total for n in (512, 1024))
    assert 3.5 <= big / small <= 4.5
    # The old per-cell one-hot alone was H*W*ceil(H/3)*ceil(W/3)*4 bytes: 30.7 GB at 512x512.
    assert estimate_core_bytes((512, 512), config, 64).total < 2 * 2**30


def test_a_core_that_would_not_fit_is_refused_saying_what_fits(tmp_path: Path, monkeypatch) -> None:
    path = tmp_path / "city128.txt"
    path.write_text(city_text(128))
    monkeypatch.setenv(MEMORY_ENV, "0.06")
    with pytest.raises(MapError) as info:
        GridCore(TaskConfig(map=str(path)), 512)
    msg = str(info.value)
    assert msg.startswith(f"{path}: a 128x128 map with 512 env(s)") and "over the limit of 0.1 GiB" in msg
    fits = int(msg.split("at most ")[1].split(" env")[0])
    assert 1 <= fits < 512
    GridCore(TaskConfig(map=str(path)), fits)       # what it says fits does fit
    with pytest.raises(MapError):
        GridCore(TaskConfig(map=str(path)), fits + 1)


def test_sensor_and_crop_sizes_are_bounded_by_the_map(monkeypatch) -> None:
    # A refused size is refused before anything the size of the map times the footprint is built.
    def no_tables(*args, **kwargs):
        raise AssertionError("a visibility table was built for a task that is refused")

    monkeypatch.setattr(visibility, "visibility_table", no_tables)
    monkeypatch.setattr(uavsim_rays, "uavsim_visibility_table", no_tables)
    with pytest.raises(MapError, match=r"sensor_half_size 100 is larger than a 18x18 map can use: at most 17"):
        GridCore(task_config_for_map("urban", sensor_half_size=100), 1)
    with pytest.raises(MapError, match=r"local_size 101 is larger than a 18x18 map can use: at most 35"):
        GridCore(task_config_for_map("urban", local_size=101), 1)
    monkeypatch.undo()
    GridCore(task_config_for_map("urban", sensor_half_size=17, local_size=35), 1)
