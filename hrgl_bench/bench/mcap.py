"""MCAP logging benchmark: ``hrgl-bench bench mcap``, the per-step cost of a rollout log."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from hrgl_bench.envs.grid.render import render_map_rgb
from hrgl_bench.maps.loader import load_map
from hrgl_bench.media.mcap_log import RolloutLogger


def benchmark_mcap_overhead(steps: int = 2000, map_name: str = "urban", *,
                            image_size: tuple[int, int] | None = None) -> dict[str, Any]:
    """Per-step cost of :class:`~hrgl_bench.media.mcap_log.RolloutLogger` on a random walk over ``map_name``.

    Every step logs pose, action, metrics and a changed coverage layer (the worst case: the layer is re-sent
    each step), plus a subgoal change every 10 steps and, with ``image_size = (width, height)``, a JPEG frame.
    Only the logger's own calls are timed.
    """
    gmap = load_map(map_name)
    rng = np.random.default_rng(0)
    h, w = gmap.shape
    uncovered = gmap.target.copy()
    # A picture of the map stands in for a camera frame: noise would make JPEG sizes meaningless.
    image = None if image_size is None else np.asarray(
        Image.fromarray(render_map_rgb(gmap, cell_px=8)).resize(image_size), dtype=np.uint8)
    elapsed = 0.0
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "bench.mcap"
        log = RolloutLogger(path, gmap)
        for step in range(steps):
            r, c = int(rng.integers(h)), int(rng.integers(w))
            uncovered[r, c] = not uncovered[r, c]
            metrics = {"coverage": float(step) / steps, "battery": steps - step, "landed": False}
            subgoal = (r // 10 * 10, c // 10 * 10) if step % 10 == 0 else None
            start = time.perf_counter()
            log.log_step(step * 1_000_000_000, log.cell_position(r, c), 0.0, step % 6, metrics,
                         uncovered=uncovered, subgoal_cell=subgoal, image=image)
            elapsed += time.perf_counter() - start
        start = time.perf_counter()
        log.close()  # the last chunk, the index and the summary count too
        elapsed += time.perf_counter() - start
        size = path.stat().st_size
    return {"steps": steps, "map": map_name, "image_size": image_size, "us_per_step": 1e6 * elapsed / steps,
            "bytes_per_step": size / steps, "file_bytes": size}
