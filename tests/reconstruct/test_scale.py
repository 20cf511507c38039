"""Scale from an ArUco marker: parsing targets, and measuring markers rendered analytically on a plane."""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import Camera
from coralmeter.reconstruct.scale import TargetSpec, marker_scale, parse_target
from coralmeter.render.cameras import look_at

cv2 = pytest.importorskip("cv2")

WIDTH, HEIGHT = 640, 480


def _cameras(count: int, distance: float = 1.6, fov_deg: float = 45.0, seed: int = 0) -> list[Camera]:
    """Cameras on a ring above the plane z = 0, looking near the origin, focal lengths a little different."""
    rng = np.random.default_rng(seed)
    cameras = []
    for index in range(count):
        azimuth = 2 * np.pi * index / count + rng.uniform(-0.2, 0.2)
        elevation = np.radians(rng.uniform(40.0, 75.0))
        eye = distance * np.array([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation),
                                   np.sin(elevation)])
        focal = HEIGHT / (2 * np.tan(np.radians(fov_deg) / 2)) * rng.uniform(0.9, 1.1)
        cameras.append(Camera(WIDTH, HEIGHT, focal, focal, WIDTH / 2 + rng.uniform(-5, 5), HEIGHT / 2 + rng.uniform(-5, 5),
                              look_at(eye, rng.uniform(-0.05, 0.05, 3) * [1, 1, 0])))
    return cameras


def _plane_texture(markers: list[tuple[int, float, float, float]], dictionary: int, extent: float = 1.2,
                   resolution: int = 2400, seed: int = 0) -> tuple[np.ndarray, float]:
    """A grey textured plane with printed markers (id, x, y of the top-left corner, side) on white paper.

    Shape:
        returns: (R, R) uint8 texture covering [-extent, extent]^2, columns along +x, rows along -y (so
        the markers read unmirrored from above); and its texel size.
    """
    rng = np.random.default_rng(seed)
    texel = 2 * extent / resolution
    coarse = rng.uniform(90, 170, (resolution // 40, resolution // 40)).astype(np.float32)
    texture = cv2.resize(coarse, (resolution, resolution), interpolation=cv2.INTER_CUBIC)
    texture += rng.normal(0, 12, (resolution, resolution)).astype(np.float32)
    texture = np.clip(texture, 0, 255).astype(np.uint8)
    aruco = cv2.aruco.getPredefinedDictionary(dictionary)
    for marker_id, x0, y0, side in markers:
        pixels = round(side / texel)
        margin = pixels // 6
        column, row = round((x0 + extent) / texel), round((extent - y0) / texel)
        texture[row - margin:row + pixels + margin, column - margin:column + pixels + margin] = 255
        texture[row:row + pixels, column:column + pixels] = cv2.aruco.generateImageMarker(aruco, marker_id, pixels)
    return texture, texel


def _render(camera: Camera, texture: np.ndarray, texel: float, extent: float = 1.2, supersample: int = 2) -> np.ndarray:
    """What the camera sees of the textured plane z = 0 (box-filtered over supersample^2 rays per pixel)."""
    v, u = np.mgrid[0:camera.height * supersample, 0:camera.width * supersample]
    u = (u.ravel() + 0.5) / supersample
    v = (v.ravel() + 0.5) / supersample
    directions = np.c_[(u - camera.cx) / camera.fl_x, -(v - camera.cy) / camera.fl_y, -np.ones_like(u)]
    directions = directions @ camera.camera_to_world[:3, :3].T
    origin = camera.position
    with np.errstate(divide="ignore"):
        distance = -origin[2] / directions[:, 2]
    ground = distance > 0
    hit = origin + directions * np.where(ground, distance, 0.0)[:, None]
    column = np.clip(((hit[:, 0] + extent) / texel).astype(int), 0, texture.shape[1] - 1)
    row = np.clip(((extent - hit[:, 1]) / texel).astype(int), 0, texture.shape[0] - 1)
    grey = np.where(ground, texture[row, column], 200).astype(np.float32)
    grey = grey.reshape(camera.height, supersample, camera.width, supersample)
    grey = grey.mean(axis=(1, 3))
    return np.repeat(np.clip(grey + 0.5, 0, 255).astype(np.uint8)[..., None], 3, axis=2)


@pytest.mark.parametrize(("text", "dictionary", "side_cm"), [
    ("aruco:4x4:5cm", "4x4_50", 5.0),
    ("ArUco:5X5_250:40mm", "5x5_250", 4.0),
    (" aruco : 6x6_1000 : 0.1 m ", "6x6_1000", 10.0),
    ("aruco:dict_7x7_100:3", "7x7_100", 3.0),
])
def test_parse_target_reads_dictionary_and_side(text, dictionary, side_cm):
    spec = parse_target(text)
    assert spec.dictionary == dictionary
    assert spec.side_cm == pytest.approx(side_cm)


@pytest.mark.parametrize("text", ["", "aruco", "aruco:4x4", "charuco:4x4:5cm", "aruco:4x5:5cm", "aruco:3x3:5cm",
                                  "aruco:4x4_64:5cm", "aruco:4x4:0cm", "aruco:4x4:-5cm", "aruco:4x4:5 furlongs",
                                  "aruco:4x4:5cm:extra"])
def test_parse_target_refuses_bad_text_in_one_line(text):
    with pytest.raises(CoralmeterError) as info:
        parse_target(text)
    assert "\n" not in str(info.value)
    assert "--max-dimension" not in str(info.value)


def test_target_spec_refuses_bad_values():
    with pytest.raises(CoralmeterError, match="dictionary"):
        TargetSpec("apriltag", 5.0)
    with pytest.raises(CoralmeterError, match="positive"):
        TargetSpec("4x4", 0.0)


@pytest.fixture(scope="module")
def two_markers():
    """Two 4x4 markers of side 0.25 scene units (printed 5 cm: 1 unit = 20 cm) seen by 6 cameras."""
    side = 0.25
    texture, texel = _plane_texture([(7, -0.35, -0.15, side), (23, 0.12, -0.05, side)], cv2.aruco.DICT_4X4_50)
    cameras = _cameras(6)
    return [_render(camera, texture, texel) for camera in cameras], cameras, side


def test_marker_scale_measures_the_side_within_one_percent(two_markers):
    images, cameras, side = two_markers
    estimate = marker_scale(images, cameras, parse_target("aruco:4x4:5cm"))
    assert estimate.views == len(images)
    assert estimate.markers == 2
    assert estimate.side_units == pytest.approx(side, rel=0.01)
    assert estimate.unit_cm == pytest.approx(5.0 / side, rel=0.01)
    assert estimate.spread < 0.01


def test_marker_scale_leaves_out_a_photo_that_disagrees(two_markers):
    """A photo whose camera is turned 4° off sees the corners many pixels from where the others put them
    (kept, it would bias the side by 1.5 %)."""
    images, cameras, side = two_markers
    turn = np.eye(4)
    turn[:3, :3] = cv2.Rodrigues(np.radians([3.0, 3.0, 0.0]))[0]
    wrong = dataclasses.replace(cameras[0], camera_to_world=cameras[0].camera_to_world @ turn)
    estimate = marker_scale(images, [wrong, *cameras[1:]], parse_target("aruco:4x4:5cm"))
    assert estimate.side_units == pytest.approx(side, rel=0.01)
    assert estimate.views == len(images)


def test_marker_scale_needs_two_views(two_markers):
    images, cameras, _ = two_markers
    blank = np.full_like(images[0], 128)
    with pytest.raises(CoralmeterError, match="found in 1 of 3 photos") as info:
        marker_scale([images[0], blank, blank], cameras[:3], parse_target("aruco:4x4:5cm"))
    assert "\n" not in str(info.value)


def test_marker_scale_ignores_other_dictionaries(two_markers):
    images, cameras, _ = two_markers
    with pytest.raises(CoralmeterError, match="found in 0 of"):
        marker_scale(images, cameras, parse_target("aruco:6x6:5cm"))


def test_marker_scale_wants_one_camera_per_photo(two_markers):
    images, cameras, _ = two_markers
    with pytest.raises(CoralmeterError, match="one camera per photo"):
        marker_scale(images, cameras[:-1], parse_target("aruco:4x4:5cm"))


def test_marker_scale_without_opencv_names_the_extra(monkeypatch, two_markers):
    images, cameras, _ = two_markers
    monkeypatch.setitem(sys.modules, "cv2", None)
    with pytest.raises(MissingExtraError, match="opencv-python-headless.*photos"):
        marker_scale(images, cameras, parse_target("aruco:4x4:5cm"))
