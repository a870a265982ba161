"""`hrgl-bench bench render` and `bench mcap` (smoke: the report's keys, not its speed)."""

import os

# MuJoCo picks its GL backend when first imported; these tests render headless.
os.environ.setdefault("MUJOCO_GL", "egl")

from hrgl_bench.bench.mcap import benchmark_mcap_overhead  # noqa: E402
from hrgl_bench.bench.render import benchmark_render_fps  # noqa: E402
from hrgl_bench.envs.quadrotor.scene import build_scene  # noqa: E402
from hrgl_bench.maps.loader import load_map  # noqa: E402


def test_render_benchmark_reports_every_view_and_the_pipeline():
    scene = build_scene(load_map("urban"))
    model = scene.compile()
    render = benchmark_render_fps(model, 64, 48, frames=2, target_geom_ids=scene.target_geom_ids(model))
    assert render["gl_renderer"] and set(render["views"]) == {"top", "quadrotor/chase"}
    assert render["pipeline_fps"] > 0 and render["seconds_per_minute_at_30fps"] > 0


def test_mcap_benchmark_reports_cost_and_size_per_step():
    mcap = benchmark_mcap_overhead(20)
    assert mcap["us_per_step"] > 0 and mcap["bytes_per_step"] > 0
