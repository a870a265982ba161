"""Property tests: the text parser and the PNG importer turn any malformed input into a MapError, nothing else."""

from __future__ import annotations

import io
import tempfile
import warnings
from pathlib import Path

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from PIL import Image

from hrgl_bench.maps.gridmap import VALID_CHARS, GridMap, MapError
from hrgl_bench.maps.loader import parse_map_text
from hrgl_bench.maps.uavsim_png import MapImportWarning, load_png_map

FUZZ = settings(max_examples=1500, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)
PNG_FUZZ = settings(max_examples=600, deadline=None, suppress_health_check=[HealthCheck.too_slow], database=None)

# Mostly map characters and header syntax, with some of everything else.
MAP_TEXT = st.text(alphabet=st.one_of(st.sampled_from(VALID_CHARS + "\n\n\n-:# 0.e"), st.characters()),
                   max_size=120)
HEADER_LINE = st.builds(lambda k, v: f"{k}: {v}", st.sampled_from(["name", "cell_size", "building_height",
                                                                  "height_step", "low_building_height", "x"]),
                        st.one_of(st.floats(allow_nan=True, allow_infinity=True).map(str), st.text(max_size=6)))


def parse_or_map_error(text: str) -> None:
    try:
        gmap = parse_map_text(text, "fuzz.txt")
    except MapError:
        return
    assert isinstance(gmap, GridMap)
    assert parse_map_text(gmap.to_text(), "again.txt").shape == gmap.shape


@FUZZ
@given(MAP_TEXT)
def test_text_parser_raises_only_map_errors(text: str) -> None:
    parse_or_map_error(text)


@FUZZ
@given(st.lists(HEADER_LINE, max_size=4), st.lists(st.text(alphabet=VALID_CHARS, min_size=1, max_size=6),
                                                   min_size=1, max_size=6))
def test_text_parser_with_headers_raises_only_map_errors(header: list[str], rows: list[str]) -> None:
    parse_or_map_error("\n".join(header + ["---"] + rows))


def import_or_map_error(data: bytes, target: bytes | None = None) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "m.png"
        path.write_bytes(data)
        tpath = None
        if target is not None:
            tpath = Path(tmp) / "t.png"
            tpath.write_bytes(target)
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", MapImportWarning)
                gmap = load_png_map(path, tpath)
        except MapError:
            return
        assert isinstance(gmap, GridMap)


def png_bytes(pixels: np.ndarray, mode: str) -> bytes:
    image = Image.fromarray(pixels.astype(np.uint8))
    if mode != "RGB":
        image = image.convert(mode)
    buffer = io.BytesIO()
    image.save(buffer, format="PNG")
    return buffer.getvalue()


# Small images whose pixels are mostly uavSim's colours, with faint and nonsense ones mixed in.
PIXEL = st.sampled_from([(0, 0, 0), (255, 0, 0), (0, 255, 0), (255, 255, 0), (0, 0, 255), (1, 1, 0), (0, 1, 1),
                         (255, 255, 255), (0, 0, 1), (7, 0, 0)])
IMAGE = st.integers(1, 7).flatmap(lambda h: st.integers(1, 7).flatmap(
    lambda w: st.lists(PIXEL, min_size=h * w, max_size=h * w).map(lambda px: np.array(px).reshape(h, w, 3))))


@PNG_FUZZ
@given(IMAGE, st.sampled_from(["RGB", "RGBA", "P", "L", "1"]), st.one_of(st.none(), IMAGE))
def test_png_importer_raises_only_map_errors_on_images(pixels: np.ndarray, mode: str, target) -> None:
    import_or_map_error(png_bytes(pixels, mode), None if target is None else png_bytes(target, "RGB"))


@PNG_FUZZ
@given(IMAGE, st.data())
def test_png_importer_raises_only_map_errors_on_corrupt_files(pixels: np.ndarray, data) -> None:
    good = png_bytes(pixels, "RGB")
    cut = data.draw(st.integers(0, len(good)))
    flips = data.draw(st.lists(st.tuples(st.integers(0, max(len(good) - 1, 0)), st.integers(0, 255)), max_size=4))
    corrupt = bytearray(good[:cut] if data.draw(st.booleans()) else good)
    for index, value in flips:
        if index < len(corrupt):
            corrupt[index] = value
    import_or_map_error(bytes(corrupt))


@PNG_FUZZ
@given(st.binary(max_size=200))
def test_png_importer_raises_only_map_errors_on_random_bytes(data: bytes) -> None:
    import_or_map_error(b"\x89PNG\r\n\x1a\n" + data if data[:1] == b"\x00" else data)
