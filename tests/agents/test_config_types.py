"""Method configs built in Python check their field types, naming the field (as suite tables do on load)."""

from __future__ import annotations

import numpy as np
import pytest

from hrgl_bench.agents.dqn.learner import DQNConfig
from hrgl_bench.agents.hierarchy.adjacency import AdjacencyConfig
from hrgl_bench.agents.hierarchy.config import HierarchyConfig, LandmarkConfig
from hrgl_bench.typed import ConfigError


@pytest.mark.parametrize("cls,field,value", [
    (DQNConfig, "batch_size", 2.5),
    (DQNConfig, "lr", "fast"),
    (DQNConfig, "amsgrad", "no"),
    (DQNConfig, "hidden_sizes", (256.0, 256)),
    (DQNConfig, "loss", "l1"),
    (DQNConfig, "grad_clip_norm", "10"),
    (HierarchyConfig, "hindsight", "no"),
    (HierarchyConfig, "subgoal_horizon", 2.5),
    (HierarchyConfig, "high", "fast"),
    (HierarchyConfig, "voluntary_return", 1),
    (LandmarkConfig, "queue_size", "50"),
    (LandmarkConfig, "use_target", "yes"),
    (LandmarkConfig, "space", "uv"),
    (AdjacencyConfig, "lr", "fast"),
    (AdjacencyConfig, "k_steps", True),
])
def test_wrong_types_are_refused_naming_the_field(cls, field, value):
    with pytest.raises(ConfigError) as info:
        cls(**{field: value})
    assert info.value.key.startswith(field)


def test_accepted_values_are_normalised():
    config = DQNConfig(hidden_sizes=[64, 32], lr=1, batch_size=np.int64(32), seed=np.uint32(7))
    assert config.hidden_sizes == (64, 32) and isinstance(config.lr, float) and config.lr == 1.0
    assert type(config.batch_size) is int and config.batch_size == 32 and type(config.seed) is int
    assert DQNConfig(grad_clip_norm=None).grad_clip_norm is None
    assert HierarchyConfig(high=DQNConfig(lr=1e-3)).high.lr == 1e-3


def test_ranges_are_still_checked_after_types():
    with pytest.raises(ValueError, match="invalid LandmarkConfig: queue_size must be >= 1"):
        LandmarkConfig(queue_size=0)
    with pytest.raises(ValueError, match="batch_size must be >= 1"):
        DQNConfig(batch_size=0)
