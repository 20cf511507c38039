"""Structure from motion: axis conventions, alignment to the scene's axes, pose errors, refusals."""

from __future__ import annotations

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import Camera
from coralmeter.reconstruct.sfm import (
    SCENE_CAMERA_DISTANCE, Intrinsics, SfmOptions, align_to_scene, camera_to_opencv_pose, convergence_point,
    _model_summary, _usable, opencv_pose_to_camera, pose_errors, up_direction,
)
from coralmeter.render.cameras import look_at


def ring(count: int = 12, elevation_deg: float = 30.0, distance: float = 3.0, centre=(0.0, 0.0, 0.0)) -> list[Camera]:
    elevation = np.radians(elevation_deg)
    cameras = []
    for azimuth in np.linspace(0, 2 * np.pi, count, endpoint=False):
        eye = np.asarray(centre) + distance * np.array([np.cos(elevation) * np.cos(azimuth),
                                                        np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        cameras.append(Camera(64, 48, 60.0, 60.0, 32.0, 24.0, look_at(eye, np.asarray(centre, float))))
    return cameras


def random_similarity(seed: int) -> tuple[np.ndarray, float, np.ndarray]:
    rng = np.random.default_rng(seed)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    if np.linalg.det(q) < 0:
        q[:, 0] *= -1
    return q, float(rng.uniform(0.2, 5.0)), rng.normal(size=3) * 4


def moved(camera: Camera, rotation: np.ndarray, scale: float, shift: np.ndarray) -> Camera:
    matrix = np.eye(4)
    matrix[:3, :3] = rotation @ camera.camera_to_world[:3, :3]
    matrix[:3, 3] = scale * rotation @ camera.position + shift
    return Camera(camera.width, camera.height, camera.fl_x, camera.fl_y, camera.cx, camera.cy, matrix)


def test_opencv_pose_round_trip_and_projection_agree():
    intrinsics = Intrinsics(64, 48, 60.0, 58.0, 31.0, 25.0)
    camera = ring(5)[2]
    camera = Camera(64, 48, 60.0, 58.0, 31.0, 25.0, camera.camera_to_world)
    rotation, translation = camera_to_opencv_pose(camera)
    back = opencv_pose_to_camera(rotation, translation, intrinsics)
    np.testing.assert_allclose(back.camera_to_world, camera.camera_to_world, atol=1e-12)
    # The OpenCV pose projects like our camera: x = K (R X + t), +y down.
    points = np.random.default_rng(0).normal(scale=0.3, size=(20, 3))
    cam = points @ rotation.T + translation
    assert (cam[:, 2] > 0).all()
    uv_cv = (cam @ camera.intrinsics.T)[:, :2] / cam[:, 2:3]
    uv, depth = camera.project(points)
    np.testing.assert_allclose(uv, uv_cv, atol=1e-9)
    np.testing.assert_allclose(depth, cam[:, 2], atol=1e-12)


def test_convergence_point_and_up_of_a_ring():
    cameras = ring(10, centre=(0.3, -0.2, 0.1))
    np.testing.assert_allclose(convergence_point(cameras), [0.3, -0.2, 0.1], atol=1e-9)
    np.testing.assert_allclose(up_direction(cameras, convergence_point(cameras)), [0, 0, 1], atol=1e-9)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_align_undoes_an_arbitrary_similarity(seed):
    """COLMAP's world is arbitrary: alignment brings the colony to the origin, +Z up, fixed camera distance."""
    truth = ring(12)
    rotation, scale, shift = random_similarity(seed)
    arbitrary = [moved(camera, rotation, scale, shift) for camera in truth]
    points = np.random.default_rng(seed).normal(scale=0.2, size=(50, 3))
    aligned, aligned_points, similarity = align_to_scene(arbitrary, points * scale @ rotation.T + shift)
    for camera in aligned:
        assert camera.position[2] > 0, "cameras above the colony"
        assert np.isclose(np.linalg.norm(camera.position), SCENE_CAMERA_DISTANCE)
    np.testing.assert_allclose(convergence_point(aligned), 0.0, atol=1e-9)
    errors = pose_errors(aligned, truth)
    assert errors["rotation_deg_max"] < 1e-4 and errors["centre_max"] < 1e-9 and not errors["mirrored"]
    # Points move with the cameras: the ratio of distances is kept.
    factor = SCENE_CAMERA_DISTANCE / 3.0
    np.testing.assert_allclose(np.linalg.norm(aligned_points[0] - aligned_points[1]),
                               factor * np.linalg.norm(points[0] - points[1]), rtol=1e-9)


def test_up_of_cameras_on_a_line_falls_back_to_their_up_axes():
    cameras = ring(12)[:2]
    up = up_direction(cameras, np.zeros(3))
    assert up[2] > 0.8


def test_pose_errors_sees_rotation_noise():
    truth = ring(12)
    noisy = []
    rng = np.random.default_rng(3)
    for camera in truth:
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        angle = np.radians(1.0)
        skew = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
        turn = np.eye(3) + np.sin(angle) * skew + (1 - np.cos(angle)) * skew @ skew
        matrix = camera.camera_to_world.copy()
        matrix[:3, :3] = matrix[:3, :3] @ turn
        noisy.append(Camera(64, 48, 60.0, 60.0, 32.0, 24.0, matrix))
    errors = pose_errors(noisy, truth)
    assert errors["rotation_deg_median"] == pytest.approx(1.0, abs=1e-6)
    assert pose_errors(truth[:2], truth) == {"registered": 2}


def test_options_refuse_unknown_choices():
    with pytest.raises(CoralmeterError, match="--sfm.mapper 'glomap' is unknown: choose one of auto, incremental, glo"):
        SfmOptions(mapper="glomap").validate()
    with pytest.raises(CoralmeterError, match="camera-model"):
        SfmOptions(camera_model="FISHEYE").validate()
    with pytest.raises(CoralmeterError, match="max_reprojection_px"):
        SfmOptions(max_reprojection_px=0).validate()
    with pytest.raises(CoralmeterError, match="--sfm.upsample 'twice' is unknown: choose one of auto, always, never"):
        SfmOptions(upsample="twice").validate()


@pytest.mark.parametrize(("upsample", "registered_as_they_are", "passes", "kept"), [
    ("auto", 8, [0], 0),  # every photo registered: no second pass
    ("auto", 5, [0, -1], -1),  # photos left out: SIFT again on photos doubled, and that model kept
    ("always", 5, [-1], -1),
    ("never", 5, [0], 0),
])
def test_sift_on_doubled_photos_runs_only_when_the_photos_as_they_are_leave_some_unregistered(
        tmp_path, monkeypatch, upsample, registered_as_they_are, passes, kept):
    pytest.importorskip("pycolmap")
    from coralmeter.reconstruct import sfm

    names = [f"{i:03d}.jpg" for i in range(8)]
    ran = []

    def features(pycolmap, image_dir, names, intrinsics, work_dir, options, mask_dir, first_octave):
        ran.append(first_octave)
        return work_dir / "database.db", True, "exhaustive"

    def best_model(pycolmap, database_path, image_dir, names, known, work_dir, options, first_octave, tried, best):
        registered = registered_as_they_are if first_octave == 0 else len(names)
        summary = {"registered": registered, "registered_photos": names[:registered], "weak_photos": [],
                   "missing_photos": names[registered:], "reprojection_px": 0.3, "points": 100 * (2 - first_octave),
                   "mapper": "incremental", "first_octave": first_octave, "refused": None}
        tried.append(summary)
        return best if best is not None and not sfm._better(summary, best[1]) else (_Model([], 0, 0.3), summary)

    monkeypatch.setattr(sfm, "_features_and_matches", features)
    monkeypatch.setattr(sfm, "_best_model", best_model)
    monkeypatch.setattr(sfm, "_cameras_from", lambda model, names, registered: ([None] * len(names), []))
    result = sfm.run_sfm(tmp_path, names, [None] * len(names), tmp_path / "work", SfmOptions(upsample=upsample))
    assert ran == passes
    assert result.report["first_octave"] == kept and result.report["points"] == 100 * (2 - kept)


class _Image:
    def __init__(self, name: str, observations: int, has_pose: bool = True):
        self.name, self.has_pose, self._observations = name, has_pose, observations

    def get_observation_points2D(self):
        return [object()] * self._observations


class _Model:
    """The part of a pycolmap reconstruction that the model checks read."""

    def __init__(self, images: list[_Image], points: int, reprojection_px: float):
        self.images = dict(enumerate(images))
        self._points, self._reprojection = points, reprojection_px

    def num_points3D(self):
        return self._points

    def compute_mean_reprojection_error(self):
        return self._reprojection

    @property
    def points3D(self):
        return {}


def test_photos_a_model_barely_observes_are_not_registered_and_a_model_of_a_point_is_refused():
    names = [f"{i:03d}.jpg" for i in range(8)]
    # What global mapping gave for 8 photos of a tabular colony: 4 posed photos, 1 point, 0 px.
    degenerate = _Model([_Image(n, k) for n, k in zip(names[:4], (1, 1, 0, 1))], points=1, reprojection_px=0.0)
    options = SfmOptions()
    summary = _model_summary(degenerate, names, options.min_photo_points)
    assert summary["registered"] == 0 and summary["weak_photos"] == names[:4]
    assert _usable(summary, options) == "registers only 0 photos (4 more posed, each observing fewer than 15 of its 1 points)"
    # A sound model keeps every photo tied to its points and leaves out only the loose one.
    sound = _Model([_Image(n, 300) for n in names[:7]] + [_Image(names[7], 3)], points=850, reprojection_px=0.2)
    summary = _model_summary(sound, names, options.min_photo_points)
    assert summary["registered"] == 7 and summary["missing_photos"] == [names[7]] and _usable(summary, options) is None
    with pytest.raises(CoralmeterError, match="min_photo_points"):
        SfmOptions(min_photo_points=-1).validate()
