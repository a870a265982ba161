"""What the media tests share: decoding an MP4 the package wrote."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from hrgl_bench.media.video import imageio_ffmpeg


def read_video(path: str | Path) -> tuple[dict[str, Any], list[np.ndarray]]:
    """Decode an MP4 back into ``(metadata, frames)`` with the bundled ffmpeg."""
    reader = imageio_ffmpeg().read_frames(str(path))
    meta = reader.__next__()
    width, height = meta["size"]
    frames = [np.frombuffer(buf, dtype=np.uint8).reshape(height, width, 3) for buf in reader]
    return meta, frames
