"""Image sizes from PNG/JPEG headers, checked against OpenCV's decoder; truncated and foreign files refused."""

from pathlib import Path

import cv2
import numpy as np
import pytest

from dynopets.session.imageheader import ImageHeaderError, image_size


def _img(h: int, w: int, c: int, seed: int) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 255, size=(h, w, c) if c > 1 else (h, w), dtype=np.uint8)


@pytest.mark.parametrize(
    "name,params,shape",
    [
        ("a.png", [], (37, 53, 3)),
        ("b.png", [], (480, 640, 1)),
        ("c.jpg", [cv2.IMWRITE_JPEG_QUALITY, 90], (240, 320, 3)),
        ("d.jpg", [cv2.IMWRITE_JPEG_PROGRESSIVE, 1], (33, 1001, 3)),  # SOF2
        ("e.jpg", [], (300, 7, 1)),  # grayscale
        ("f.png", [cv2.IMWRITE_PNG_COMPRESSION, 0], (5, 4, 3)),
    ],
)
def test_size_matches_decoder(tmp_path: Path, name, params, shape):
    h, w, c = shape
    p = tmp_path / name
    assert cv2.imwrite(str(p), _img(h, w, c, h * w), params)
    assert image_size(p) == cv2.imread(str(p), cv2.IMREAD_UNCHANGED).shape[:2] == (h, w)


def test_uint16_png(tmp_path: Path):
    p = tmp_path / "d.png"
    cv2.imwrite(str(p), np.full((12, 34), 1000, np.uint16))
    assert image_size(p) == (12, 34)


def test_padding_after_the_end_marker_is_accepted(tmp_path: Path):
    p = tmp_path / "a.jpg"
    cv2.imwrite(str(p), _img(20, 30, 3, 1))
    p.write_bytes(p.read_bytes() + b"\x00" * 100)
    assert image_size(p) == (20, 30)


@pytest.mark.parametrize("name", ["a.jpg", "a.png"])
def test_truncated_file_is_refused(tmp_path: Path, name):
    p = tmp_path / name
    cv2.imwrite(str(p), _img(64, 64, 3, 2))
    data = p.read_bytes()
    p.write_bytes(data[: len(data) // 2])
    with pytest.raises(ImageHeaderError, match="truncated"):
        image_size(p)


def test_foreign_and_cut_headers_are_refused(tmp_path: Path):
    p = tmp_path / "x.jpg"
    p.write_bytes(b"GIF89a" + b"\x00" * 50)
    with pytest.raises(ImageHeaderError, match="neither"):
        image_size(p)
    p.write_bytes(b"\x89PNG\r\n\x1a\n" + b"\x00" * 4)
    with pytest.raises(ImageHeaderError, match="IHDR"):
        image_size(p)
    p.write_bytes(b"\xff\xd8\xff\xe0\x00\x10JFIF\x00" + b"\x00" * 7 + b"\xff\xd9")
    with pytest.raises(ImageHeaderError, match="SOF"):
        image_size(p)
