"""`hrgl-bench bench train`: the training benchmark times the update path beside a bare-torch floor."""

from __future__ import annotations

from hrgl_bench.bench.train import format_training_rates, training_rates, update_floor


def test_training_rates_time_the_update_path_against_the_floor():
    (rate,) = training_rates(("flat",), "urban", env_steps=1600, eval_every=1600, floor_seconds=0.3)
    # Urban's flat DQN: local 4x17x17 + global 5x6x6 + battery + position = 1156 + 180 + 1 + 2 inputs, 6 actions,
    # the suite's batch of 64.
    assert rate.net == "1339->256->256->6 @64"
    assert rate.update_path_per_s > 0 and rate.floor_per_s > 0
    table = format_training_rates([rate])
    assert "| floor updates/s | path / floor |" in table and "| flat |" in table


def test_update_floor_runs_for_any_net():
    assert update_floor(10, (8,), 3, 4, seconds=0.05) > 0

