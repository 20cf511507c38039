"""Scale from an ArUco marker (parsing targets, measuring markers rendered analytically on a plane) and from two
marked points a known distance apart (exact and noisy marks, a wrong mark, bad files, photos scaled or undistorted)."""

from __future__ import annotations

import dataclasses
import json
import sys
from pathlib import Path

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import Camera
from coralmeter.reconstruct.pipeline import ReconstructOptions
from coralmeter.reconstruct.scale import (
    TargetSpec, camera_pixels, marker_regions, marker_scale, parse_target, points_scale, read_scale_points,
    require_marker,
)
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


def _project(camera: Camera, points: np.ndarray) -> np.ndarray:
    """Pixels (u, v) of world points, by the camera's pinhole (OpenGL axes: it looks down -z)."""
    local = (points - camera.position) @ camera.camera_to_world[:3, :3]
    return np.c_[camera.cx + camera.fl_x * local[:, 0] / -local[:, 2], camera.cy - camera.fl_y * local[:, 1] / -local[:, 2]]


def test_marker_regions_cover_the_cards_and_nothing_far_from_them(two_markers):
    images, cameras, side = two_markers
    regions = marker_regions(images, parse_target("aruco:4x4:5cm"))
    assert len(regions) == len(images)
    for region, camera in zip(regions, cameras):
        assert region is not None and region.shape == (camera.height, camera.width)
        for x0, y0 in ((-0.35, -0.15), (0.12, -0.05)):
            # the printed card: the code and its white margin of a sixth of the side all round
            margin = side / 6
            inside = np.array([[x0 - 0.9 * margin, y0 + 0.9 * margin, 0], [x0 + side + 0.9 * margin, y0 - side - 0.9 * margin, 0],
                               [x0 + side / 2, y0 - side / 2, 0]])
            u, v = np.round(_project(camera, inside)).astype(int).T
            assert region[v, u].all()
        # nothing a side away from either card
        far = np.array([[x0 + 2 * side, y0 - 2 * side, 0] for x0, y0 in ((-0.35, -0.15), (0.12, -0.05))])
        u, v = np.round(_project(camera, far)).astype(int).T
        keep = (u >= 0) & (u < camera.width) & (v >= 0) & (v < camera.height)
        assert not region[v[keep], u[keep]].any()
    blank = np.full_like(images[0], 128)
    assert marker_regions([blank], parse_target("aruco:4x4:5cm")) == [None]
    # markers of another dictionary are not cards of this target
    assert marker_regions(images[:1], parse_target("aruco:6x6:5cm")) == [None]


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


def test_require_marker_refuses_photos_that_frame_the_marker_out_before_the_cameras(two_markers):
    images, _, _ = two_markers
    blank = np.full_like(images[0], 128)
    assert require_marker([blank, images[1], images[2]], parse_target("aruco:4x4:5cm")) == 2
    with pytest.raises(CoralmeterError, match="found in 1 of 3 photos before the cameras were sought") as info:
        require_marker([images[0], blank, blank], parse_target("aruco:4x4:5cm"))
    assert "\n" not in str(info.value)
    with pytest.raises(CoralmeterError, match="found in 0 of 6 photos"):
        require_marker(images, parse_target("aruco:6x6:5cm"))


def test_require_marker_searches_the_full_size_photos_where_the_shrunk_ones_hide_it(two_markers):
    images, _, _ = two_markers
    small = [cv2.resize(image, (40, 30), interpolation=cv2.INTER_AREA) for image in images[:3]]
    spec = parse_target("aruco:4x4:5cm")
    with pytest.raises(CoralmeterError, match="found in 0 of 3"):
        require_marker(small, spec)
    asked = []

    def full_size(index):
        asked.append(index)
        return images[index]

    assert require_marker(small, spec, full_size) == 2
    assert asked == [0, 1]  # no more photos read at full size than it takes to find two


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


# --- Scale from two marked points ---------------------------------------------------------------

POINT_A = np.array([-0.21, 0.04, 0.03])
POINT_B = POINT_A + 0.25 * np.array([0.8, 0.6, 0.0])
"""10 cm apart: 1 scene unit = 40 cm."""
NAMES = [f"IMG_{index + 1:04d}.JPG" for index in range(4)]


def _marks(cameras: list[Camera], point: np.ndarray, names: list[str] = NAMES, noise: float = 0.0,
           seed: int = 0) -> dict[str, list[float]]:
    rng = np.random.default_rng(seed)
    return {name: (camera.project(point[None])[0][0] + rng.normal(0, noise, 2) * (noise > 0)).tolist()
            for name, camera in zip(names, cameras)}


def _write(path, data) -> str:
    path.write_text(json.dumps(data) if not isinstance(data, str) else data)
    return str(path)


def _sizes(cameras: list[Camera], names: list[str] = NAMES) -> dict[str, tuple[int, int]]:
    return {name: (camera.width, camera.height) for name, camera in zip(names, cameras)}


def _measure(path, cameras, names=NAMES, **kwargs):
    pairs = read_scale_points(path, _sizes(cameras, names))
    return points_scale(pairs, dict(zip(names, cameras)), **kwargs)


def test_points_scale_from_exact_marks(tmp_path):
    cameras = _cameras(4)
    path = _write(tmp_path / "points.json", {"distance": "10cm", "a": _marks(cameras, POINT_A),
                                             "b": _marks(cameras, POINT_B)})
    estimate = _measure(path, cameras)
    assert estimate.unit_cm == pytest.approx(40.0, rel=1e-3)
    assert estimate.length_units == pytest.approx(0.25, rel=1e-3)
    assert estimate.spread is None and estimate.dropped == []
    (pair,) = estimate.pairs
    assert pair.views == {"a": NAMES, "b": NAMES}
    assert max(pair.reprojection_px.values()) < 1e-6


@pytest.mark.parametrize("seed", range(5))
def test_points_scale_within_one_percent_with_marks_a_third_of_a_pixel_off(tmp_path, seed):
    cameras = _cameras(4)
    path = _write(tmp_path / "points.json", {"distance": "100 mm", "a": _marks(cameras, POINT_A, noise=0.3, seed=seed),
                                             "b": _marks(cameras, POINT_B, noise=0.3, seed=seed + 100)})
    estimate = _measure(path, cameras)
    assert estimate.unit_cm == pytest.approx(40.0, rel=0.01)
    assert 0 < max(estimate.pairs[0].reprojection_px.values()) < 1.0


def test_several_pairs_are_averaged_with_their_spread(tmp_path):
    cameras = _cameras(5)
    names = [f"{index}.jpg" for index in range(5)]
    point_c = POINT_A + np.array([0.0, 0.0, 0.1])  # 4 cm above a
    pairs = {"pairs": [{"distance": "10cm", "a": _marks(cameras, POINT_A, names), "b": _marks(cameras, POINT_B, names)},
                       {"distance": 4, "a": _marks(cameras[:3], POINT_A, names[:3]),
                        "b": _marks(cameras[2:], point_c, names[2:])}]}
    estimate = _measure(_write(tmp_path / "p.json", pairs), cameras, names)
    assert [pair.unit_cm for pair in estimate.pairs] == pytest.approx([40.0, 40.0], rel=1e-3)
    assert estimate.unit_cm == pytest.approx(40.0, rel=1e-3) and estimate.spread < 1e-3
    assert estimate.pairs[1].views == {"a": names[:3], "b": names[2:]}


def test_a_mark_on_the_wrong_feature_is_refused_naming_the_point_and_the_photo(tmp_path):
    """Marks are placed by hand: a bad one is a mistake to correct, so it is refused, not silently dropped."""
    cameras = _cameras(4)
    a, b = _marks(cameras, POINT_A), _marks(cameras, POINT_B)
    a[NAMES[2]], b[NAMES[2]] = b[NAMES[2]], a[NAMES[2]]  # a and b swapped in the third photo
    with pytest.raises(CoralmeterError, match=f"point a's marks disagree.*its mark in {NAMES[2]} is the worst") as info:
        _measure(_write(tmp_path / "p.json", {"distance": "10cm", "a": a, "b": b}), cameras)
    assert "\n" not in str(info.value) and "correct or remove that mark" in str(info.value)
    # seen in two photos only, the culprit cannot be told: both are named
    two = {"distance": "10cm", "a": {NAMES[0]: a[NAMES[0]], NAMES[2]: a[NAMES[2]]}, "b": b}
    with pytest.raises(CoralmeterError, match=f"check its marks in {NAMES[0]} and {NAMES[2]}"):
        _measure(_write(tmp_path / "p.json", two), cameras)


def test_marks_on_photos_that_did_not_register_are_left_out(tmp_path, caplog):
    cameras = _cameras(4)
    path = _write(tmp_path / "p.json", {"distance": "10cm", "a": _marks(cameras, POINT_A),
                                        "b": _marks(cameras, POINT_B)})
    pairs = read_scale_points(path, _sizes(cameras))
    registered = dict(zip(NAMES[1:], cameras[1:]))
    estimate = points_scale(pairs, registered)
    assert estimate.unit_cm == pytest.approx(40.0, rel=1e-3)
    assert estimate.dropped == [NAMES[0]] and estimate.pairs[0].views["a"] == NAMES[1:]
    assert f"point a's marks in {NAMES[0]} left out" in caplog.text
    with pytest.raises(CoralmeterError, match=f"point a is marked in 1 registered photo.*{NAMES[3]}.*did not register: "
                                              f"mark it in at least 2 of the registered photos: {NAMES[3]}$") as info:
        points_scale(pairs, {NAMES[3]: cameras[3]})
    assert "\n" not in str(info.value)


def test_marks_in_full_size_pixels_land_on_cameras_of_photos_scaled_down(tmp_path):
    """As `_load_photos` does: a 1281x961 photo is scaled to fit 640 px, its camera's intrinsics with it."""
    full = [dataclasses.replace(camera, width=1281, height=961, fl_x=camera.fl_x * 2, fl_y=camera.fl_y * 2,
                                cx=camera.cx * 2, cy=camera.cy * 2) for camera in _cameras(4)]
    factor = 640 / 1281
    size = (round(1281 * factor), round(961 * factor))
    sx, sy = size[0] / 1281, size[1] / 961
    small = [dataclasses.replace(camera, width=size[0], height=size[1], fl_x=camera.fl_x * sx, fl_y=camera.fl_y * sy,
                                 cx=camera.cx * sx, cy=camera.cy * sy) for camera in full]
    uv = full[0].project(POINT_A[None])[0]
    assert camera_pixels(uv, (1281, 961), small[0]) == pytest.approx(small[0].project(POINT_A[None])[0], abs=1e-9)
    path = _write(tmp_path / "p.json", {"distance": "10cm", "a": _marks(full, POINT_A), "b": _marks(full, POINT_B)})
    pairs = read_scale_points(path, _sizes(full))
    estimate = points_scale(pairs, dict(zip(NAMES, small)), photo_sizes=_sizes(full))
    assert estimate.unit_cm == pytest.approx(40.0, rel=1e-3)
    # read as if the marks were already the cameras' pixels, they are twice too far apart: refused
    with pytest.raises(CoralmeterError, match="marks disagree"):
        points_scale(pairs, dict(zip(NAMES, small)))


def test_marks_on_distorted_photos_are_undistorted_as_the_photos_are():
    camera = _cameras(1)[0]
    lens = (-0.12, 0.03, 0.001, -0.0015)
    pinhole = np.array([[5.0, 7.0], [320.0, 240.0], [630.5, 470.25], [100.0, 400.0]])
    # Where OpenCV's lens model puts those pinhole pixels (OpenCV's pixel centres are whole numbers).
    K = camera.intrinsics.copy()
    K[:2, 2] -= 0.5
    rays = np.c_[(pinhole - [camera.cx, camera.cy]) / [camera.fl_x, camera.fl_y], np.ones(len(pinhole))]
    distorted = cv2.projectPoints(rays, np.zeros(3), np.zeros(3), K, np.array(lens))[0].reshape(-1, 2) + 0.5
    assert np.abs(distorted - pinhole).max() > 5  # a real lens
    back = camera_pixels(distorted, (camera.width, camera.height), camera, lens)
    assert back == pytest.approx(pinhole, abs=1e-6)
    assert camera_pixels(distorted, (camera.width, camera.height), camera, (0.0,) * 4) == pytest.approx(distorted)


def _good(cameras) -> dict:
    return {"distance": "10cm", "a": _marks(cameras, POINT_A), "b": _marks(cameras, POINT_B)}


DROP = object()
"""In an override of the good file's keys: remove that key."""


@pytest.mark.parametrize(("content", "message"), [
    (None, "does not exist"),
    ("{not json", "is not valid JSON"),
    ("[1, 2]", "holds a JSON list, not an object"),
    ({"distance": DROP}, "the file has no distance"),
    ({"distance": "0cm"}, "distance '0cm' is not a positive length"),
    ({"distance": "-3cm"}, "is not a positive length"),
    ({"distance": "ten cm"}, "is not a positive length"),
    ({"distance": True}, "is not a positive length"),
    ({"distance": None}, "is not a positive length"),
    ({"c": {}}, "unknown key 'c'"),
    ({"b": DROP}, "the file has no 'b'"),
    ({"a": {}}, "point a must be an object of marks"),
    ({"a": [[1, 2]]}, "point a must be an object of marks"),
    ({"a": {"IMG_0001.JPG": [1]}}, r"point a's mark in IMG_0001.JPG is \[1\]"),
    ({"a": {"IMG_0001.JPG": [1, "2"]}}, "two finite numbers"),
    ({"a": {"IMG_0001.JPG": [1, 2, 3]}}, "two finite numbers"),
    ('{"distance": "10cm", "a": {"IMG_0001.JPG": [NaN, 2]}}', "two finite numbers"),
    ('{"distance": "10cm", "a": {"IMG_0001.JPG": [1, 2], "IMG_0001.JPG": [3, 4]}}', "'IMG_0001.JPG' twice"),
    ({"a": {"IMG_0001.JPG": [1, 2], "IMG_9.JPG": [1, 2]}}, "marked in 'IMG_9.JPG', which is not a photo in"),
    ({"a": {"IMG_0001.JPG": [1, 2]}}, r"point a is marked in 1 photo \(IMG_0001.JPG\): mark it in 2 photos or more"),
    ({"a": {"IMG_0001.JPG": [641, 2], "IMG_0002.JPG": [1, 2]}}, r"mark \(641, 2\) lies outside IMG_0001.JPG, which is 640x480"),
    ({"b": {"IMG_0001.JPG": [1, -0.5], "IMG_0002.JPG": [1, 2]}}, "point b's mark .* lies outside"),
    ({"a": {"IMG_0001.JPG": [1, 2], "IMG_0001": [1, 2]}}, "marked twice in IMG_0001.JPG"),
    ({"pairs": [], "distance": DROP, "a": DROP, "b": DROP}, "non-empty list"),
    ({"pairs": [{"distance": "1cm"}]}, "'a' beside 'pairs': put each pair's distance, a and b inside"),
    ({"pairs": [{"distance": "1cm", "a": {"IMG_0001.JPG": [1, 2], "IMG_0002.JPG": [1, 2]}}], "distance": DROP, "a": DROP, "b": DROP},
     "pair 1 has no 'b'"),
    ({"pairs": [{"distance": "1cm", "a": {"IMG_0001.JPG": [1, 2], "IMG_0002.JPG": [1, 2]},
                 "b": {"IMG_0001.JPG": [1, 2], "X.JPG": [1, 2]}}], "distance": DROP,
      "a": DROP, "b": DROP}, "pair 1 point b is marked in 'X.JPG'"),
])
def test_bad_scale_points_are_refused_in_one_line(tmp_path, content, message):
    """``content``: the file's text, or the keys of a good file to change (DROP: remove)."""
    cameras = _cameras(4)
    path = tmp_path / "points.json"
    if isinstance(content, dict):
        content = {key: value for key, value in {**_good(cameras), **content}.items() if value is not DROP}
    if content is not None:
        _write(path, content)
    with pytest.raises(CoralmeterError, match=message) as info:
        read_scale_points(path, _sizes(cameras), folder=tmp_path)
    assert "\n" not in str(info.value) and str(path) in str(info.value)


def test_photos_may_be_named_by_stem(tmp_path):
    cameras = _cameras(4)
    marks = {"distance": "10cm", "a": {Path(name).stem: uv for name, uv in _marks(cameras, POINT_A).items()},
             "b": _marks(cameras, POINT_B)}
    (pair,) = read_scale_points(_write(tmp_path / "p.json", marks), _sizes(cameras))
    assert sorted(pair.marks["a"]) == NAMES


def test_points_that_fall_together_are_refused(tmp_path):
    cameras = _cameras(4)
    marks = _marks(cameras, POINT_A)
    with pytest.raises(CoralmeterError, match="triangulate to the same place"):
        _measure(_write(tmp_path / "p.json", {"distance": "10cm", "a": marks, "b": marks}), cameras)


@pytest.mark.parametrize("other", [{"target": "aruco:4x4:5cm"}, {"max_dimension": "12cm"}])
def test_one_scale_only(tmp_path, other):
    path = _write(tmp_path / "p.json", _good(_cameras(4)))
    with pytest.raises(CoralmeterError, match="give one scale, not --(target|max-dimension) and --scale-points"):
        ReconstructOptions(scale_points=path, **other).validate()
    with pytest.raises(CoralmeterError, match="give one scale, not --target and --max-dimension"):
        ReconstructOptions(target="aruco:4x4:5cm", max_dimension="12cm").validate()
    ReconstructOptions(scale_points=path).validate()
    with pytest.raises(CoralmeterError, match="--scale-points .* does not exist"):
        ReconstructOptions(scale_points=str(tmp_path / "missing.json")).validate()


def test_cli_takes_scale_points_and_refuses_two_scales_in_one_line(tmp_path, capsys):
    from coralmeter.cli import main

    path = _write(tmp_path / "p.json", _good(_cameras(4)))
    code = main(["reconstruct", str(tmp_path / "photos"), "--out", str(tmp_path / "scene"),
                 "--scale-points", path, "--max-dimension", "12cm"])
    error = capsys.readouterr().err
    assert code == 2 and error.count("\n") == 1
    assert "give one scale, not --max-dimension and --scale-points" in error
    code = main(["reconstruct", str(tmp_path / "photos"), "--out", str(tmp_path / "scene"), "--scale-points", path])
    assert code == 2 and "photo folder" in capsys.readouterr().err  # read past the options: no photos there
    assert not (tmp_path / "scene").exists()


def test_reconstruct_records_the_points_scale_and_refuses_a_bad_mark_before_stereo(tmp_path, monkeypatch):
    """Through `reconstruct` with given cameras: 160x120 photos scaled to 80x60, marks in full-size pixels.
    Stereo is stubbed (the scale needs only the cameras); a bad mark is refused before it runs."""
    from PIL import Image

    from coralmeter.io.scene import load_scene, write_transforms
    from coralmeter.reconstruct import pipeline

    stereo_runs = []

    def no_stereo(cameras, *_):  # a depth of 1 everywhere: a scene with no depth on the colony is refused
        stereo_runs.append(len(cameras))
        return [(np.ones((c.height, c.width), np.float32), np.ones((c.height, c.width), np.float32)) for c in cameras]

    monkeypatch.setattr(pipeline, "_stereo", no_stereo)
    rng = np.random.default_rng(0)
    photos, masks, given = tmp_path / "photos", tmp_path / "masks", tmp_path / "given"
    for folder in (photos, masks, given):
        folder.mkdir()
    cameras = []
    for index in range(4):
        azimuth = np.pi / 2 * index
        eye = 1.6 * np.array([np.cos(azimuth) * np.cos(0.8), np.sin(azimuth) * np.cos(0.8), np.sin(0.8)])
        cameras.append(Camera(160, 120, 150.0, 150.0, 80.0, 60.0, look_at(eye, np.zeros(3))))
        Image.fromarray(rng.integers(0, 255, (120, 160, 3), dtype=np.uint8)).save(photos / f"{index:03d}.png")
        mask = np.zeros((120, 160), np.uint8)
        mask[30:90, 40:120] = 255
        Image.fromarray(mask).save(masks / f"{index:03d}.png")
    write_transforms(given, [{"file_path": f"images/{index:03d}.png"} for index in range(4)], cameras)
    names = [f"{index:03d}.png" for index in range(4)]
    marks = {"distance": "10cm", "a": _marks(cameras, POINT_A, names), "b": _marks(cameras, POINT_B, names)}
    options = ReconstructOptions(cameras=given / "transforms.json", masks=masks, max_image_size=80, colony_pixels=0,
                                 scale_points=_write(tmp_path / "p.json", marks))
    report = pipeline.reconstruct(photos, tmp_path / "scene", options)
    scene = load_scene(tmp_path / "scene")
    # align_to_scene moves the cameras to a fixed distance: the scene unit is the given one (40 cm) over that zoom.
    zoom = np.linalg.norm(scene.frames[0].camera.position) / np.linalg.norm(cameras[0].position)
    assert scene.frames[0].camera.width == 80
    assert scene.unit_cm == pytest.approx(40.0 / zoom, rel=1e-3)
    assert report["scale"]["source"] == "points" and report["scale"]["unit_cm"] == pytest.approx(scene.unit_cm)
    assert report["scale"]["pairs"][0]["views"] == {"a": names, "b": names}
    assert report["steps"][-1] == "scale" and stereo_runs == [4]
    marks["a"][names[1]] = [marks["a"][names[1]][0] + 30, marks["a"][names[1]][1]]
    _write(tmp_path / "p.json", marks)
    with pytest.raises(CoralmeterError, match=f"point a's marks disagree.*its mark in {names[1]} is the worst"):
        pipeline.reconstruct(photos, tmp_path / "other", options)
    assert stereo_runs == [4] and not (tmp_path / "other").exists()
