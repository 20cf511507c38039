"""Photos → scene → predict: the whole photo path on small photo-like renders, and its refusals."""

from __future__ import annotations

import json
import shutil

import numpy as np
import pytest
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.extract import extract_scene
from coralmeter.extract.vggt import similarity_fit
from coralmeter.io.scene import load_scene
from coralmeter.predict import ScenePrediction, format_table
from coralmeter.recipe import capture_kind
from coralmeter.reconstruct.photos import export_photos
from coralmeter.reconstruct.pipeline import (
    COLONY_PIXELS, PASSES_MASK_RATIO, RECONSTRUCT_KEY, ReconstructOptions, colony_span, default_scene_dir,
    is_photo_folder, reconstruct, register_photos,
)
from coralmeter.reconstruct.sfm import SfmOptions, pose_errors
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
    # the colony spans fewer pixels than in the photo model's training photos, and the photos are no larger
    assert report["photo_scale"] == {"colony_pixels": colony_span([frame.load_mask() for frame in scene.frames])}
    assert report["photo_scale"]["colony_pixels"] < 0.8 * COLONY_PIXELS
    assert np.mean(ious) > 0.85  # shadowed undersides near the ground are the weak part on natural backgrounds
    assert np.median(np.concatenate(depth_errors)) < 0.02
    # 1 scene unit = unit_cm: the marker's side (MARKER true units) is 3 cm.
    assert scene.unit_cm * units == pytest.approx(3.0 / MARKER, rel=0.03)
    # The cloud's robust box is the blob's box in the scene's own axes, whose azimuth SfM sets
    # (an elongated blob's box grows when turned about the vertical), in centimetres.
    scale, rotation, translation = similarity_fit(centres, true_centres)
    blob = (np.asarray(lobed_blob(4, lobes=7, subdivisions=5).vertices) - translation) @ rotation / scale
    cloud = extract_scene(out, "depth")
    assert cloud.scale * scene.unit_cm == pytest.approx(np.ptp(blob, axis=0).max() * scene.unit_cm, rel=0.03)


def test_photos_are_read_again_at_the_size_at_which_the_colony_spans_the_pixels_asked_for(rendered, sfm_scene,
                                                                                           tmp_path):
    _, report = sfm_scene
    full = report["photo_scale"]["colony_pixels"]  # at the photos' own 320×240
    out = tmp_path / "scene"
    again = reconstruct(rendered / "photos", out, ReconstructOptions(stereo="fast", max_image_size=160,
                                                                     colony_pixels=full))
    first = again["photo_scale"]["first_pass"]
    assert first["max_image_size"] == 160 and first["colony_pixels"] == pytest.approx(full / 2, rel=0.1)
    assert first["asked"] == full
    scene = load_scene(out)
    assert (scene.frames[0].camera.width, scene.frames[0].camera.height) == (320, 240)  # not above their own size
    assert again["photo_scale"]["colony_pixels"] == pytest.approx(full, rel=0.05)
    assert again["options"]["max_image_size"] == 320 and again["seconds"]["total"] > first["seconds"]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scene"]  # the first pass left nothing behind
    table = format_table(ScenePrediction(volume=1.0, volume_std=0.1, surface_area=2.0, surface_area_std=0.2,
                                         units="normalized", extractor="depth", n_points=10, checkpoint="m.pt",
                                         photos={"found": 20, "used": 20, "scene": str(out),
                                                 "colony_pixels": again["photo_scale"]["colony_pixels"],
                                                 "first_pass": first}))
    assert f"read again after a first pass at up to 160 pixels, where it spanned {first['colony_pixels']:.0f}" in table


def test_photos_whose_masks_read_again_lose_the_colony_are_read_at_the_first_pass_size(rendered, sfm_scene, tmp_path,
                                                                                       monkeypatch):
    from coralmeter.reconstruct import masks as masks_module

    _, report = sfm_scene
    full = report["photo_scale"]["colony_pixels"]  # at the photos' own 320×240
    made = masks_module.auto_masks

    def losing(images, *args, **kwargs):
        found, mask_report = made(images, *args, **kwargs)
        if max(images[0].shape[:2]) < 320:  # read smaller, the masks keep a sliver of the colony
            found = [mask & (np.arange(mask.shape[0]) % 8 == 0)[:, None] for mask in found]
        return found, mask_report

    monkeypatch.setattr(masks_module, "auto_masks", losing)
    out = tmp_path / "scene"
    again = reconstruct(rendered / "photos", out, ReconstructOptions(target="aruco:4x4:3cm", stereo="fast",
                                                                     colony_pixels=full / 2))
    first = again["photo_scale"]["first_pass"]
    assert first["max_image_size"] == 512 and first["read_again"]["max_image_size"] == pytest.approx(160, abs=8)
    assert first["read_again"]["mask_area"] < first["mask_area"] / PASSES_MASK_RATIO
    scene = load_scene(out)
    assert (scene.frames[0].camera.width, scene.frames[0].camera.height) == (320, 240)
    assert again["photo_scale"]["colony_pixels"] == pytest.approx(full, rel=0.05)
    assert again["masks"]["area_fraction"] == pytest.approx(report["masks"]["area_fraction"], rel=0.05)
    table = format_table(ScenePrediction(volume=1.0, volume_std=0.1, surface_area=2.0, surface_area_std=0.2,
                                         units="normalized", extractor="depth", n_points=10, checkpoint="m.pt",
                                         photos={"found": 20, "used": 20, "scene": str(out),
                                                 "colony_pixels": again["photo_scale"]["colony_pixels"],
                                                 "first_pass": first}))
    assert "read at the first pass's size after all: read at up to" in table


def test_sift_on_photos_doubled_finds_several_times_the_points_and_poses_no_better(rendered):
    truth = [frame.camera for frame in load_scene(rendered / "render").frames]
    found = {}
    for upsample in ("never", "always"):
        registration = register_photos(rendered / "photos", ReconstructOptions(sfm=SfmOptions(upsample=upsample)))
        found[upsample] = registration.result.report
        errors = pose_errors(registration.result.cameras, truth)
        assert errors["registered"] == 20 and errors["rotation_deg_median"] < 0.5, upsample
    assert found["never"]["first_octave"] == 0 and found["always"]["first_octave"] == -1
    assert found["always"]["points"] > 2 * found["never"]["points"]


@pytest.fixture(scope="module")
def underwater_photos(rendered):
    """The photos with EXIF giving 0.75 of their focal length: an in-air focal length under water, behind a flat port."""
    from coralmeter.reconstruct.photos import _camera_exif, exif_focal_px

    folder = rendered / "underwater"
    folder.mkdir()
    for path in sorted((rendered / "photos").iterdir()):
        image = Image.open(path)
        focal = exif_focal_px(image.getexif(), *image.size)
        image.save(folder / path.name, format="JPEG", quality=95, exif=_camera_exif(0.75 * focal, *image.size))
    return folder


def test_a_focal_length_that_does_not_fit_the_photos_is_refitted(rendered, sfm_scene, underwater_photos):
    truth = [frame.camera for frame in load_scene(rendered / "render").frames]
    # The EXIF's own focal length is kept: freed, it moves a little for a fit hardly better.
    own = sfm_scene[1]["cameras"]["focal"]
    assert not own["mismatch"] and not own["refitted"] and abs(own["factor"] - 1) < 0.1
    assert own["reprojection_px"]["free"] > 0.95 * own["reprojection_px"]["given"]
    found, cameras = {}, []
    for refit in (True, True, False):
        result = register_photos(underwater_photos, ReconstructOptions(sfm=SfmOptions(refit_focal=refit))).result
        focal = [camera.fl_x / true.fl_x for camera, true in zip(result.cameras, truth) if camera is not None]
        found[refit] = (result.report["focal"], float(np.median(focal)), result.report["reprojection_px"])
        cameras.append([None if camera is None else camera.camera_to_world for camera in result.cameras])
    assert all(a is None and b is None or np.array_equal(a, b) for a, b in zip(cameras[0], cameras[1]))  # refitted alike
    (refitted, ratio, reprojection), (kept, kept_ratio, kept_reprojection) = found[True], found[False]
    assert refitted["mismatch"] and refitted["agree"] and refitted["refitted"]
    # Focal length and distance trade off on a small, plain colony (a right one moved 6 %, above): 25 % off before
    assert abs(ratio - 1) < 0.12
    assert reprojection < 0.7 * kept_reprojection
    assert kept["mismatch"] and not kept["refitted"] and kept_ratio == pytest.approx(0.75, abs=1e-6)


def test_the_same_photos_register_to_the_same_cameras_every_time(rendered):
    runs = [register_photos(rendered / "photos", ReconstructOptions()).result for _ in range(3)]
    for result in runs[1:]:
        assert result.report["points"] == runs[0].report["points"]
        for camera, first in zip(result.cameras, runs[0].cameras):
            assert (camera is None) == (first is None)
            if camera is not None:
                assert np.array_equal(camera.camera_to_world, first.camera_to_world)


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
    assert result["photos"]["scene"] == str(tmp_path / "s") and result["photos"]["colony_pixels"] > 0
    assert "first_pass" not in result["photos"]  # the photos are no larger than they are read at
    assert result["volume"] > 0 and result["surface_area"] > 0


def test_refusals_are_one_line_and_leave_nothing_behind(rendered, tmp_path):
    photos = rendered / "photos"
    with pytest.raises(CoralmeterError, match="lies inside the photo folder"):
        reconstruct(photos, photos / "scene")
    with pytest.raises(CoralmeterError, match="--focal-px must be a positive"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(focal_px=-3))
    with pytest.raises(CoralmeterError, match="--colony-pixels must be 0"):
        reconstruct(photos, tmp_path / "a", ReconstructOptions(colony_pixels=5))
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


def test_photos_without_the_marker_are_refused_before_the_cameras_are_sought(rendered, tmp_path, monkeypatch):
    import coralmeter.reconstruct.pipeline as pipeline

    def no_sfm(*args, **kwargs):
        raise AssertionError("SfM ran")

    monkeypatch.setattr(pipeline, "_cameras", no_sfm)
    with pytest.raises(CoralmeterError, match="found in 0 of 20 photos before the cameras were sought"):
        reconstruct(rendered / "photos", tmp_path / "a", ReconstructOptions(target="aruco:6x6:3cm"))
    # Read too small to show the marker, the photos are searched again at their full size before any refusal.
    from coralmeter.reconstruct.photos import read_photos
    from coralmeter.reconstruct.scale import parse_target, require_marker

    small = ReconstructOptions(target="aruco:4x4:3cm", max_image_size=64, colony_pixels=0)
    with pytest.raises(CoralmeterError, match="found in [01] of 20"):
        require_marker(pipeline._load_photos(read_photos(rendered / "photos"), small)[0], parse_target(small.target))
    with pytest.raises(AssertionError, match="SfM ran"):
        reconstruct(rendered / "photos", tmp_path / "a", small)
    assert not (tmp_path / "a").exists()


def test_a_scene_that_stereo_finds_no_depth_in_is_refused_with_what_to_do(tmp_path, monkeypatch):
    from coralmeter.io.scene import write_transforms
    from coralmeter.reconstruct import pipeline

    cameras, names = _given_camera_setup(tmp_path, monkeypatch)
    write_transforms(tmp_path / "given", [{"file_path": f"images/{name}"} for name in names], cameras)
    monkeypatch.setattr(pipeline, "_stereo", lambda cameras, *_: [
        (np.zeros((c.height, c.width), np.float32), np.zeros((c.height, c.width), np.float32)) for c in cameras])
    options = ReconstructOptions(cameras=tmp_path / "given" / "transforms.json", masks=tmp_path / "masks")
    with pytest.raises(CoralmeterError, match=r"^stereo found no depth on the colony in any of the 4 registered "
                                              r"photos \(their masks cover 25.0-25.0 % of the image\): too few "
                                              r"photos, or too far apart.*take 20 or more overlapping photos") as error:
        reconstruct(tmp_path / "photos", tmp_path / "scene", options)
    assert "\n" not in str(error.value) and not (tmp_path / "scene").exists()


PHOTO_SIZE = (160, 120)
LENS = (0.02, -0.01, 0.001, -0.0005)


def _given_camera_setup(tmp_path, monkeypatch) -> tuple[list, list[str]]:
    """Four 160x120 noise photos with masks, their true cameras at that size (per photo intrinsics, off-centre
    principal points), and stereo stubbed: given cameras need no SfM, and the intrinsics no depth maps."""
    from PIL import Image

    from coralmeter.io.scene import Camera
    from coralmeter.reconstruct import pipeline
    from coralmeter.render.cameras import look_at

    def no_stereo(cameras, images, masks, *_):  # a depth of 1 on the colony
        return [(m.astype(np.float32), m.astype(np.float32)) for m in masks]

    monkeypatch.setattr(pipeline, "_stereo", no_stereo)
    rng = np.random.default_rng(0)
    width, height = PHOTO_SIZE
    (tmp_path / "photos").mkdir()
    (tmp_path / "masks").mkdir()
    names, cameras = [], []
    for index in range(4):
        azimuth = np.pi / 2 * index
        eye = 1.6 * np.array([np.cos(azimuth) * np.cos(0.8), np.sin(azimuth) * np.cos(0.8), np.sin(0.8)])
        cameras.append(Camera(width, height, 150.0 + 3 * index, 152.5 - index, 81.25 - index, 58.5 + 0.5 * index,
                              look_at(eye, np.zeros(3))))
        names.append(f"{index:03d}.png")
        Image.fromarray(rng.integers(0, 255, (height, width, 3), dtype=np.uint8)).save(tmp_path / "photos" / names[-1])
        mask = np.zeros((height, width), np.uint8)
        mask[30:90, 40:120] = 255
        Image.fromarray(mask).save(tmp_path / "masks" / names[-1])
    return cameras, names


def _at_size(camera, width: int, height: int):
    """The camera as it is for an image of ``width`` x ``height`` pixels of the same view."""
    from coralmeter.io.scene import Camera

    sx, sy = width / camera.width, height / camera.height
    return Camera(width, height, camera.fl_x * sx, camera.fl_y * sy, camera.cx * sx, camera.cy * sy,
                  camera.camera_to_world)


def _write_colmap_model(folder, cameras, names, size: tuple[int, int]) -> None:
    """A COLMAP model (OPENCV cameras with ``LENS``, one per photo) of ``cameras`` made at ``size`` pixels."""
    import pycolmap

    from coralmeter.reconstruct.sfm import camera_to_opencv_pose

    reconstruction = pycolmap.Reconstruction()
    for index, (camera, name) in enumerate(zip(cameras, names), start=1):
        model = _at_size(camera, *size)
        reconstruction.add_camera_with_trivial_rig(pycolmap.Camera(
            model="OPENCV", width=model.width, height=model.height, camera_id=index,
            params=[model.fl_x, model.fl_y, model.cx, model.cy, *LENS]))
        rotation, translation = camera_to_opencv_pose(camera)
        reconstruction.add_image_with_trivial_frame(pycolmap.Image(name=name, camera_id=index, image_id=index),
                                                    pycolmap.Rigid3d(np.hstack([rotation, translation[:, None]])))
    folder.mkdir()
    reconstruction.write(str(folder))


def _assert_intrinsics(found, truth) -> None:
    assert (found.width, found.height) == (truth.width, truth.height)
    np.testing.assert_allclose([found.fl_x, found.fl_y, found.cx, found.cy], [truth.fl_x, truth.fl_y, truth.cx, truth.cy],
                               rtol=1e-6)


@pytest.mark.parametrize(("model_size", "max_image_size"), [
    ((320, 240), 1024),  # the model made at twice the photos' size
    ((160, 120), 80),  # photos scaled down to 80x60
    ((320, 240), 80),  # both
    ((321, 240), 1024),  # an aspect ratio 0.3 % off (a model of photos cropped by a pixel): scaled per axis
])
def test_colmap_model_cameras_are_scaled_to_the_photos_as_used(tmp_path, monkeypatch, model_size, max_image_size):
    cameras, names = _given_camera_setup(tmp_path, monkeypatch)
    _write_colmap_model(tmp_path / "model", cameras, names, model_size)
    options = ReconstructOptions(colmap_model=tmp_path / "model", masks=tmp_path / "masks",
                                 max_image_size=max_image_size, colony_pixels=0)
    used = (80, 60) if max_image_size == 80 else PHOTO_SIZE
    truth = [_at_size(camera, *used) for camera in cameras]
    registration = register_photos(tmp_path / "photos", options)
    assert registration.result.report["mapper"] == "colmap-model"
    for found, true in zip(registration.result.cameras, truth):
        _assert_intrinsics(found, true)
    assert registration.result.distortion == [pytest.approx(LENS, rel=1e-12)] * 4, "distortion is normalised: kept"
    reconstruct(tmp_path / "photos", tmp_path / "scene", options)
    scene = load_scene(tmp_path / "scene")
    assert len(scene.frames) == 4
    for frame, true in zip(scene.frames, truth):
        _assert_intrinsics(frame.camera, true)
        assert frame.load_image().shape == (used[1], used[0], 3)
    errors = pose_errors([frame.camera for frame in scene.frames], cameras)
    assert errors["rotation_deg_max"] < 1e-4 and errors["centre_max"] < 1e-6


def test_colmap_model_of_another_aspect_ratio_is_refused_in_one_line(tmp_path, monkeypatch):
    cameras, names = _given_camera_setup(tmp_path, monkeypatch)
    _write_colmap_model(tmp_path / "model", cameras, names, (320, 200))
    options = ReconstructOptions(colmap_model=tmp_path / "model", masks=tmp_path / "masks")
    with pytest.raises(CoralmeterError, match=r"^--colmap-model .*model: the camera of 000.png is 320x200 pixels but "
                                              r"the photo is 160x120, another aspect ratio .*: give cameras made "
                                              r"from these photos$") as error:
        reconstruct(tmp_path / "photos", tmp_path / "scene", options)
    assert "\n" not in str(error.value) and not (tmp_path / "scene").exists()


def test_transforms_json_cameras_are_scaled_to_the_photos_and_another_aspect_refused(tmp_path, monkeypatch):
    from coralmeter.io.scene import write_transforms

    cameras, names = _given_camera_setup(tmp_path, monkeypatch)
    frames = [{"file_path": f"images/{name}"} for name in names]
    write_transforms(tmp_path / "given", frames, [_at_size(camera, 320, 240) for camera in cameras])
    options = ReconstructOptions(cameras=tmp_path / "given" / "transforms.json", masks=tmp_path / "masks",
                                 max_image_size=80, colony_pixels=0)
    reconstruct(tmp_path / "photos", tmp_path / "scene", options)
    for frame, camera in zip(load_scene(tmp_path / "scene").frames, cameras):
        _assert_intrinsics(frame.camera, _at_size(camera, 80, 60))
    write_transforms(tmp_path / "other", frames, [_at_size(camera, 320, 200) for camera in cameras])
    with pytest.raises(CoralmeterError, match=r"^--cameras .*transforms.json: the camera of 000.png is 320x200 pixels "
                                              r"but the photo is 160x120, another aspect ratio"):
        reconstruct(tmp_path / "photos", tmp_path / "other_scene",
                    ReconstructOptions(cameras=tmp_path / "other" / "transforms.json", masks=tmp_path / "masks"))


def _registration(ground: int, registered: int = 8, first_octave: int = 0, table: bool = False):
    """A fake SfM result: 8 cameras in a ring above the origin, 600 points on a column there and ``ground`` more
    on a flat floor around its foot; with ``table``, a tabular colony's points instead."""
    from coralmeter.io.scene import Camera
    from coralmeter.reconstruct.sfm import SfmResult
    from coralmeter.render.cameras import look_at

    rng = np.random.default_rng(1)
    cameras = []
    for index in range(8):
        azimuth = 2 * np.pi * index / 8
        eye = 2.5 * np.array([np.cos(azimuth) * np.cos(0.5), np.sin(azimuth) * np.cos(0.5), np.sin(0.5)])
        cameras.append(Camera(160, 120, 150.0, 150.0, 80.0, 60.0, look_at(eye, np.zeros(3))) if index < registered
                       else None)
    around = rng.uniform(0.0, 2 * np.pi, 600)  # a tall column's surface: no flat slice holds 5 % of it
    points = np.c_[0.1 * np.cos(around), 0.1 * np.sin(around), rng.uniform(-0.3, 2.0, 600)]
    if ground:
        floor = np.c_[rng.uniform(-1.2, 1.2, (ground, 2)), np.full(ground, -0.3)]
        points = np.concatenate([points, floor])
    if table:  # a tabular colony's flat top, a few points above it, its stalk; no ground
        radius, around = np.sqrt(rng.uniform(0.0, 0.25, 600)), rng.uniform(0.0, 2 * np.pi, 600)
        top = np.c_[radius * np.cos(around), radius * np.sin(around), np.full(600, 0.5)]
        points = np.concatenate([top, rng.uniform(-0.2, 0.2, (8, 3)) + [0.0, 0.0, 0.7],
                                 np.c_[rng.normal(0.0, 0.03, (20, 2)), rng.uniform(-0.3, 0.45, 20)]])
    report = {"first_octave": first_octave, "models_tried": [{"first_octave": first_octave}],
              "seconds": {"features_and_matching": 1.0, "mapping": 1.0}}
    return SfmResult(cameras=cameras, distortion=[(0.0,) * 4] * 8, points=points, report=report)


@pytest.mark.parametrize(("case", "calls", "kept"), [
    ("no ground", 2, "doubled"),
    ("too little ground", 2, "doubled"),  # a plane, but of 100 of 700 points: a slice of a colony can be one
    ("table top", 2, "doubled"),  # the plane found is the colony's top: 8 of 628 points lie above it
    ("ground", 1, "first"),
    ("masks given", 1, "first"),
    ("upsample never", 1, "first"),
    ("doubled registers fewer", 2, "first"),
    ("doubled refused", 2, "first"),
])
def test_sift_runs_again_on_photos_doubled_when_a_natural_background_shows_no_ground(tmp_path, monkeypatch, case,
                                                                                      calls, kept):
    from coralmeter.reconstruct import pipeline

    first = _registration(ground={"ground": 300, "too little ground": 100}.get(case, 0), table=case == "table top")
    doubled = _registration(ground=300, registered=5 if case == "doubled registers fewer" else 8, first_octave=-1)
    seen = []

    def fake_sfm(image_dir, names, intrinsics, work_dir, options, mask_dir=None):
        seen.append(options.upsample)
        if len(seen) == 1:
            return first
        if case == "doubled refused":
            raise CoralmeterError("structure from motion registered no usable model")
        return doubled

    monkeypatch.setattr(pipeline, "run_sfm", fake_sfm)
    names = [f"{index:03d}.png" for index in range(8)]
    images = [np.zeros((120, 160, 3), np.uint8)] * 8
    masks = [np.ones((120, 160), bool)] * 8 if case == "masks given" else None
    options = ReconstructOptions(sfm=SfmOptions(upsample="never" if case == "upsample never" else "auto"))
    result = pipeline._run_sfm(tmp_path, names, images, [None] * 8, masks, options)
    assert len(seen) == calls and seen[1:] == ["always"] * (calls - 1)
    assert result is (doubled if kept == "doubled" else first)
    if kept == "doubled":
        assert result.report["doubled_for_ground"] is True
        assert [model["first_octave"] for model in result.report["models_tried"]] == [0, -1]
        assert result.report["seconds"] == {"features_and_matching": 2.0, "mapping": 2.0}
