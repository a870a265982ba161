"""Videos and rollout recording: headless MP4s (:mod:`.video`), MCAP logs that Foxglove opens
(:mod:`.mcap_log`), their JSON schemas (:mod:`.foxglove_schemas`) and a summary of a file (:mod:`.inspect`)."""

from hrgl_bench.media.mcap_log import GridStep, RolloutLogger, iter_grid_steps, log_grid_rollout
from hrgl_bench.media.mcap_read import LoggedMessage, McapContents, McapReadError, read_mcap

__all__ = ["GridStep", "LoggedMessage", "McapContents", "McapReadError", "RolloutLogger", "iter_grid_steps",
           "log_grid_rollout", "read_mcap"]
