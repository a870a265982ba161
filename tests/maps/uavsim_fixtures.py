"""uavSim-style test maps drawn from uavSim's rules as its code states them (no uavSim files are used).

uavSim reads a map PNG channel by channel, each channel a flag when non-zero: red = no-fly zone, green =
obstacle (blocks sight; without red it can be flown over), blue = start/landing; targets are the non-black
pixels of a scenario's target PNG, minus obstacles. Each builder below returns the pixels and, beside them,
the counts worked out by hand from the rectangles it draws, so tests compare the importer with those.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

YELLOW, RED, GREEN, BLUE = (255, 255, 0), (255, 0, 0), (0, 255, 0), (0, 0, 255)


@dataclass(frozen=True)
class Expected:
    obstacle: int       # buildings that block flight (yellow), faint ones included
    low_building: int   # green-only cells
    nfz: int            # red cells, yellow included
    landing: int
    targets: int        # kept target pixels
    dropped: int        # target pixels on green cells
    reachable: int


def city32() -> tuple[np.ndarray, np.ndarray, Expected]:
    """A 32x32 Manhattan-like map with 18 landing cells (as uavSim's manhattan32) and faint pixels."""
    rgb = np.zeros((32, 32, 3), dtype=np.uint8)
    blocks = (4, 11, 18, 25)
    for r in blocks:
        for c in blocks:
            rgb[r:r + 3, c:c + 3] = YELLOW                  # 16 blocks x 9 = 144 tall buildings
    for r, c in ((8, 8), (8, 15), (15, 8), (15, 15)):
        rgb[r:r + 2, c:c + 2] = GREEN                       # 4 x 4 = 16 low buildings in the streets
    rgb[29:32, 22:28] = RED                                 # 18 NFZ cells
    rgb[0:3, 0:6] = BLUE                                    # 18 landing cells
    rgb[30, 2] = (1, 1, 0)                                  # faint pixels uavSim reads as yellow: +2 tall
    rgb[30, 3] = (8, 11, 0)
    rgb[22, 30] = (0, 3, 0)                                 # faint green: +1 low building
    target = np.zeros((32, 32, 3), dtype=np.uint8)
    target[7:11, :] = GREEN      # 128 pixels; 8 lie on the low buildings at rows 8-9, cols 8-9 and 15-16
    target[14:18, 20:28] = GREEN  # 32 pixels on streets
    target[18:21, 18:21] = GREEN  # 9 pixels, all on a yellow block: dropped
    target[29:32, 22:24] = GREEN  # 6 pixels inside the NFZ: kept (seen from outside)
    # Flyable: 1024 - 146 tall - 18 NFZ = 860, all one street grid.
    return rgb, target, Expected(obstacle=146, low_building=17, nfz=18 + 146, landing=18, targets=158,
                                 dropped=17, reachable=860)


def walled_start() -> tuple[np.ndarray, None, Expected]:
    """A 16x16 map whose landing pad is ringed by low buildings: walled in if green blocked flight."""
    rgb = np.zeros((16, 16, 3), dtype=np.uint8)
    rgb[5:11, 5:11] = GREEN      # the ring: 36 - 16 = 20 cells
    rgb[6:10, 6:10] = 0
    rgb[7:9, 7:9] = BLUE         # 4 landing cells
    rgb[0:2, 12:16] = RED        # 8 NFZ cells
    return rgb, None, Expected(obstacle=0, low_building=20, nfz=8, landing=4, targets=0, dropped=0,
                               reachable=256 - 8)


def courtyard50() -> tuple[np.ndarray, np.ndarray, Expected]:
    """A 50x50 map (urban50's size, 40 landing cells) with a sealed courtyard and targets nobody sees."""
    rgb = np.zeros((50, 50, 3), dtype=np.uint8)
    rgb[10:40, 10:40] = YELLOW   # one big block, 900 cells ...
    rgb[20:30, 20:30] = 0        # ... with a 10x10 courtyard cut out: 800 tall cells, 100 sealed cells
    rgb[0:4, 0:10] = BLUE        # 40 landing cells
    rgb[45:50, 0:10] = GREEN     # 50 low buildings
    rgb[0:5, 40:50] = RED        # 50 NFZ cells
    target = np.zeros((50, 50, 3), dtype=np.uint8)
    target[24:26, 24:26] = (0, 255, 0)   # 4 targets in the middle of the courtyard: no reachable cell sees them
    target[44:50, 0:10] = (0, 200, 0)    # 60 pixels, 50 on the low buildings: 10 kept, 50 dropped
    target[5:10, 0:50] = (0, 255, 0)     # 250 on the street north of the block
    # Flyable and reachable: 2500 - 800 tall - 50 NFZ - 100 courtyard = 1550.
    return rgb, target, Expected(obstacle=800, low_building=50, nfz=50 + 800, landing=40, targets=264,
                                 dropped=50, reachable=1550)


TEST_MAPS = {"city32": city32, "walled_start": walled_start, "courtyard50": courtyard50}


def save_png(path: Path, pixels: np.ndarray, mode: str | None = None) -> Path:
    pixels = pixels.astype(np.uint8)
    image = Image.fromarray(pixels)
    if mode == "P":  # an exact palette of the colours used
        colours, index = np.unique(pixels.reshape(-1, 3), axis=0, return_inverse=True)
        image = Image.fromarray(index.reshape(pixels.shape[:2]).astype(np.uint8), mode="P")
        image.putpalette(colours.astype(np.uint8).ravel().tolist())
    elif mode is not None:
        image = image.convert(mode)
    image.save(path)
    return path


def write_test_map(tmp: Path, name: str, *, scale: int = 255, mode: str | None = None,
                   target_beside: bool = True) -> tuple[Path, Path | None, Expected]:
    """Write one test map as uavSim would store it; ``scale=1`` stores 0/1 instead of 0/255."""
    rgb, target, expected = TEST_MAPS[name]()
    if scale != 255:
        rgb = np.where(rgb == 255, scale, rgb)
    map_png = save_png(tmp / f"{name}.png", rgb, mode)
    target_png = None
    if target is not None:
        target_png = tmp / (f"{name}_target.png" if target_beside else f"{name}_scenario.png")
        save_png(target_png, np.where(target > 0, max(scale, 1) if scale != 255 else target, 0))
    return map_png, target_png, expected
