"""benchmarks/focal_refit.py: photos as a camera behind a flat port under water takes them, with its in-air EXIF."""

import math

import numpy as np
import pytest
from PIL import Image

from coralmeter.reconstruct.photos import _camera_exif, exif_focal_px
from benchmark_scripts import load


def _dot(width: int, height: int, u: float, v: float) -> Image.Image:
    pixels = np.zeros((height, width, 3), np.uint8)
    yy, xx = np.mgrid[0:height, 0:width] + 0.5
    pixels[np.hypot(xx - u, yy - v) < 2.5] = 255
    return Image.fromarray(pixels)


def _centre(image: Image.Image) -> np.ndarray:
    gray = np.asarray(image.convert("L"), float)
    yy, xx = np.mgrid[0:gray.shape[0], 0:gray.shape[1]] + 0.5
    return np.array([(gray * xx).sum(), (gray * yy).sum()]) / gray.sum()


def test_a_flat_port_bends_each_ray_by_snell_and_the_exif_says_the_in_air_focal_length():
    module = load("focal_refit")
    width, height, focal = 400, 300, 350.0
    for angle in (0.0, 10.0, 20.0):  # a point this far off the axis, in water
        u = width / 2 + focal * math.tan(math.radians(angle))
        bent, in_air = module._flat_port(_dot(width, height, u, height / 2), focal)
        assert in_air == focal / module.WATER_INDEX
        seen = math.degrees(math.asin(module.WATER_INDEX * math.sin(math.radians(angle))))
        expected = width / 2 + in_air * math.tan(math.radians(seen))
        assert _centre(bent)[0] == pytest.approx(expected, abs=0.3)
        assert abs(_centre(bent)[1] - height / 2) < 0.3


def test_rewritten_photos_carry_the_changed_focal_length_and_leave_no_partial_folder(tmp_path):
    module = load("focal_refit")
    source = tmp_path / "photos"
    source.mkdir()
    for index in range(2):
        _dot(64, 48, 20 + index, 24).save(source / f"{index:03d}.jpg", exif=_camera_exif(60.0, 64, 48))
    module._rewritten(source, tmp_path / "out", lambda image, focal: (image, focal * 0.75))
    written = sorted((tmp_path / "out").iterdir())
    assert [path.name for path in written] == ["000.jpg", "001.jpg"] and not (tmp_path / "out.partial").exists()
    for path in written:
        image = Image.open(path)
        assert exif_focal_px(image.getexif(), *image.size) == pytest.approx(45.0, rel=1e-4)
