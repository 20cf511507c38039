"""Photos → scene → predict: the whole photo path on small photo-like renders, and its refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract import extract_scene
from coralmeter.io.scene import load_scene
from coralmeter.recipe import capture_kind
from coralmeter.reconstruct.photos import export_photos
from coralmeter.reconstruct.pipeline import (
    RECONSTRUCT_KEY, ReconstructOptions, default_scene_dir, is_photo_folder, reconstruct,
)
from coralmeter.reconstruct.sfm import pose_errors
from coralmeter.render import RenderConfig, render_scene
from shapes import lobed_blob

pytest.importorskip("cv2")
pytest.importorskip("pycolmap")

MARKER = 0.3


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """A textured blob on a textured reef floor with an ArUco marker, 20 ring views at 320x240."""
    root = tmp_path_factory.mktemp("photo_path")
    mesh = lobed_blob(4, lobes=7, subdivisions=5)
    # a mid-tone colony under dimmer lights (the default colour and lights saturate to white)
    mesh.visual.vertex_colors = np.tile([150, 112, 84, 255], (len(mesh.vertices), 1)).astype(np.uint8)
    render_scene(mesh, root / "render", RenderConfig(width=320, height=240, views=20, texture=1.0, background="reef",
                                                    marker=MARKER, fov_range_deg=(30.0, 30.0), light_intensity=0.1), seed=5)
    export_photos(root / "render", root / "photos")
    return root


@pytest.fixture(scope="module")
def sfm_scene(rendered):
    """The photos reconstructed from scratch: SfM, GrabCut masks, stereo, marker scale."""
    out = rendered / "scene"
    report = reconstruct(rendered / "photos", out, ReconstructOptions(target="aruco:4x4:3cm", stereo="fast"))
    return out, report


def test_photos_become_a_scene_with_true_poses_masks_depth_and_scale(rendered, sfm_scene):
    out, report = sfm_scene
    truth = load_scene(rendered / "render")
    scene = load_scene(out)
    assert report["steps"] == ["read", "cameras", "masks", "stereo", "scale"]
    assert report["photos"] == 20 and report["used"] >= 18
    assert capture_kind(scene) == "photos" and RECONSTRUCT_KEY in scene.meta
    used = [int(name.split(".")[0]) for name in report["used_photos"]]
    errors = pose_errors([frame.camera for frame in scene.frames], [truth.frames[i].camera for i in used])
    assert errors["rotation_deg_median"] < 1.0 and errors["centre_median"] < 0.01 and not errors["mirrored"]
    ious, depth_errors = [], []
    centres = np.array([f.camera.position for f in scene.frames])
    true_centres = np.array([truth.frames[i].camera.position for i in used])
    units = (np.linalg.norm(centres - centres.mean(0), axis=1).sum()
             / np.linalg.norm(true_centres - true_centres.mean(0), axis=1).sum())
    for frame, index in zip(scene.frames, used):
        mask, true_mask = frame.load_mask(), truth.frames[index].load_mask()
        ious.append((mask & true_mask).sum() / (mask | true_mask).sum())
        depth, true_depth = frame.load_depth(), truth.frames[index].load_depth() * units
        both = (depth > 0) & (true_depth > 0)
        depth_errors.append(np.abs(depth[both] / true_depth[both] - 1.0))
        confidence = frame.load_depth_confidence()
        assert (confidence[depth == 0] == 0).all() and confidence.max() <= 1 and (depth[~mask] == 0).all()
    assert np.mean(ious) > 0.85  # shadowed undersides near the ground are the weak part on natural backgrounds
    assert np.median(np.concatenate(depth_errors)) < 0.02
    # 1 scene unit = unit_cm: the marker's side (MARKER true units) is 3 cm.
    assert scene.unit_cm * units == pytest.approx(3.0 / MARKER, rel=0.03)
    cloud = extract_scene(out, "depth")
    assert cloud.scale * scene.unit_cm == pytest.approx(3.0 / MARKER, rel=0.08)  # the blob's largest side is 1 unit


def test_true_cameras_from_a_transforms_json(rendered, tmp_path):
    report = reconstruct(rendered / "photos", tmp_path / "scene",
                         ReconstructOptions(cameras=rendered / "render" / "transforms.json", stereo="fast",
                                            max_dimension="10cm"))
    assert report["cameras"]["mapper"] == "transforms.json" and report["used"] == 20
    scene = load_scene(tmp_path / "scene")
    errors = pose_errors([f.camera for f in scene.frames], [f.camera for f in load_scene(rendered / "render").frames])
    assert errors["rotation_deg_max"] < 1e-4
    assert report["scale"]["source"] == "max_dimension"
    cloud = extract_scene(tmp_path / "scene", "depth")
    assert cloud.scale * scene.unit_cm == pytest.approx(10.0, rel=0.03)


def test_predict_takes_a_photo_folder_and_writes_the_scene_beside_it(rendered, sfm_scene, tmp_path):
    from coralmeter.cli import main

    photos = tmp_path / "colony"
    shutil.copytree(rendered / "photos", photos)
    assert is_photo_folder(photos) and not is_photo_folder(sfm_scene[0])
    # the same cameras as the SfM fixture's, so the test does not run SfM twice
    cameras = tmp_path / "cameras" / "transforms.json"
    cameras.parent.mkdir()
    shutil.copy(rendered / "render" / "transforms.json", cameras)
    code = main(["predict", str(photos), "--json", "--no-cache", "--photos.cameras", str(cameras),
                 "--photos.stereo", "fast", "--photos.target", "aruco:4x4:3cm"])
    assert code == 0
    assert (default_scene_dir(photos) / "transforms.json").is_file()
    assert not (photos / "transforms.json").exists() and sorted(p.name for p in photos.iterdir())[0] == "000.jpg"


def test_predict_json_says_what_ran(rendered, tmp_path, capsys):
    from coralmeter.cli import main

    code = main(["predict", str(rendered / "photos"), "--json", "--no-cache", "--scene-out", str(tmp_path / "s"),
                 "--photos.cameras", str(rendered / "render" / "transforms.json"), "--photos.stereo", "fast"])
    assert code == 0
    result = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert result["steps"] == ["reconstruct", "extract", "predict"]
    assert result["photos"]["found"] == 20 and result["photos"]["used"] == 20
    assert result["photos"]["scene"] == str(tmp_path / "s")
    assert result["volume"] > 0 and result["surface_area"] > 0


def test_refusals_are_one_line_and_leave_nothing_behind(rendered, tmp_path):
    photos = rendered / "photos"
    with pytest.raises(CoralmeterError, match="lies inside the photo folder"):
        reconstruct(photos, photos / "scene")
    with pytest.raises(CoralmeterError, match="--focal-px must be a positive"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(focal_px=-3))
    with pytest.raises(CoralmeterError, match="--stereo 'slow' is unknown"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(stereo="slow"))
    with pytest.raises(CoralmeterError, match="is not a folder"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(masks=tmp_path / "nothing"))
    masks = tmp_path / "masks"
    masks.mkdir()
    with pytest.raises(CoralmeterError, match="has no mask for 000.jpg"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(masks=masks))
    intrinsics = tmp_path / "intrinsics.json"
    intrinsics.write_text(json.dumps({"fl_x": 300}))
    with pytest.raises(CoralmeterError, match="lacks a number for 'fl_y'"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(intrinsics=intrinsics))
    with pytest.raises(CoralmeterError, match="not a COLMAP model folder"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(colmap_model=tmp_path))
    one = tmp_path / "one"
    one.mkdir()
    shutil.copy(photos / "000.jpg", one)
    with pytest.raises(CoralmeterError, match="structure from motion registered no usable model"):
        reconstruct(one, tmp_path / "a")
    assert not (tmp_path / "a").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".a.")]
