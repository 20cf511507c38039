"""The warnings of a measurement (coralmeter.trust), each with its stable code."""

import dataclasses
import json
import shutil

import numpy as np
import pytest
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inference import Prediction
from coralmeter.io.scene import load_scene
from coralmeter.recipe import InputRecipe
from coralmeter import trust
from coralmeter.reconstruct.pipeline import CUT_EDGE_SHARE, RECONSTRUCT_KEY, colony_span, cut_share, edge_share
from coralmeter.render import RenderConfig, render_scene
from coralmeter.trust import capture_warnings, cloud_warnings, descriptor_warnings, novelty_warnings, result_warnings
from captures import sharp_and_blurred_reef
from shapes import lobed_blob

RECIPE = InputRecipe(render={"views": 12, "width": 64})


@pytest.fixture(scope="module")
def scene_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("trust")
    lobed_blob(4).export(root / "blob.ply")
    render_scene(root / "blob.ply", root / "scene", RenderConfig(width=64, height=48, views=12, no_rgb=True), seed=2)
    return root / "scene"


def _codes(warnings):
    return [w["code"] for w in warnings]


def test_a_capture_like_the_training_ones_raises_nothing(scene_dir):
    assert capture_warnings(load_scene(scene_dir), RECIPE, needs_masks=True) == []


def test_few_views_against_the_training_scenes(scene_dir):
    scene = load_scene(scene_dir)
    few = dataclasses.replace(scene, frames=scene.frames[:5])
    assert _codes(capture_warnings(few, RECIPE, needs_masks=True)) == ["few_views"]
    assert "5 views, against 12" in capture_warnings(few, RECIPE, True)[0]["message"]
    assert capture_warnings(dataclasses.replace(scene, frames=scene.frames[:6]), RECIPE, True) == []
    with pytest.raises(CoralmeterError, match="has 2 view"):
        capture_warnings(dataclasses.replace(scene, frames=scene.frames[:2]), RECIPE, True)


def test_photographs_need_a_dozen_views(scene_dir):
    scene = load_scene(scene_dir)
    photos = dataclasses.replace(scene, frames=scene.frames[:8], meta={})
    assert _codes(capture_warnings(photos, InputRecipe(capture="photos"), True)) == ["few_views"]


def test_empty_and_full_masks_are_named(scene_dir, tmp_path):
    copy = tmp_path / "scene"
    shutil.copytree(scene_dir, copy)
    frames = json.loads((copy / "transforms.json").read_text())["frames"]
    Image.fromarray(np.zeros((48, 64), np.uint8)).save(copy / frames[3]["mask_path"])
    Image.fromarray(np.full((48, 64), 255, np.uint8)).save(copy / frames[5]["mask_path"])
    warnings = capture_warnings(load_scene(copy), RECIPE, needs_masks=True)
    assert _codes(warnings) == ["masks_empty", "mask_full"]
    assert "(views 3)" in warnings[0]["message"] and "(views 5)" in warnings[1]["message"]
    assert capture_warnings(load_scene(copy), RECIPE, needs_masks=False) == []


def test_a_colony_the_frame_cuts_in_many_views_is_colony_cut(scene_dir, tmp_path):
    """A close-up, in which the colony overflows the frame, is named; the views that show it whole are not."""
    close = tmp_path / "close"
    render_scene(scene_dir.parent / "blob.ply", close,
                 RenderConfig(width=64, height=48, views=12, no_rgb=True, margin=0.6), seed=2)
    scene = load_scene(close)
    masks = [frame.load_mask() for frame in scene.frames]
    cut = [index for index, mask in enumerate(masks) if edge_share(mask) > CUT_EDGE_SHARE]
    assert len(cut) >= 2
    warnings = [w for w in capture_warnings(scene, RECIPE, needs_masks=True) if w["code"] == "colony_cut"]
    assert len(warnings) == 1 and f"in {len(cut)} of 12 views" in warnings[0]["message"]
    assert f"(views {', '.join(map(str, cut[:8]))}" in warnings[0]["message"] and "step back" in warnings[0]["message"]
    # one cut view in twelve is below a tenth of them
    one = dataclasses.replace(scene, frames=[scene.frames[cut[0]]] + load_scene(scene_dir).frames[:11])
    assert "colony_cut" not in _codes(capture_warnings(one, RECIPE, needs_masks=True))


def test_edge_share_counts_the_masks_pixels_on_the_images_outermost_rows_and_columns():
    mask = np.zeros((10, 20), bool)
    assert edge_share(mask) == 0.0
    mask[4:6, 8:12] = True  # inside
    assert edge_share(mask) == 0.0
    mask[0, :5] = True  # 5 of the 56 edge pixels
    assert edge_share(mask) == pytest.approx(5 / 56)
    assert edge_share(np.ones((10, 20), bool)) == 1.0


def test_the_span_of_a_colony_is_measured_from_the_views_that_show_it_whole():
    whole, cut = np.zeros((100, 100), bool), np.ones((100, 100), bool)
    whole[30:70, 20:80] = True  # spans 60 pixels
    cut[:, :10] = False  # the frame bounds it: 100 pixels
    assert colony_span([whole] * 3 + [cut] * 5) == 60
    assert colony_span([whole] * 2 + [cut] * 5) == 100  # too few whole views: all of them count


def test_the_cut_share_counts_the_views_the_frame_cuts_and_not_wrong_masks():
    whole, cut, full = np.zeros((100, 100), bool), np.zeros((100, 100), bool), np.ones((100, 100), bool)
    whole[30:70, 20:80] = True
    cut[:, :60] = True
    assert cut_share([whole, cut, cut, full, np.zeros((100, 100), bool)]) == pytest.approx(2 / 5)
    assert cut_share([]) == 0.0


def test_masks_far_from_the_others_in_area_are_named(scene_dir, tmp_path):
    """A mask 10 times smaller than the median view's is ``mask_mismatch``; a fan's edge-on view (a fifth) is not."""
    copy = tmp_path / "scene"
    shutil.copytree(scene_dir, copy)
    frames = json.loads((copy / "transforms.json").read_text())["frames"]
    scene = load_scene(copy)
    areas = [int(frame.load_mask().sum()) for frame in scene.frames]
    median = float(np.median(areas))

    def keep(index: int, pixels: int) -> None:  # the mask's first ``pixels`` colony pixels, row by row
        mask = scene.frames[index].load_mask()
        rows, columns = np.nonzero(mask)
        smaller = np.zeros_like(mask)
        smaller[rows[:pixels], columns[:pixels]] = True
        Image.fromarray(smaller.astype(np.uint8) * 255).save(copy / frames[index]["mask_path"])

    keep(2, int(median / 5))
    assert capture_warnings(load_scene(copy), RECIPE, needs_masks=True) == []
    keep(7, int(median / 12))
    warnings = capture_warnings(load_scene(copy), RECIPE, needs_masks=True)
    assert _codes(warnings) == ["mask_mismatch"] and "(views 7)" in warnings[0]["message"]


def test_photos_that_did_not_register_are_named(scene_dir):
    scene = load_scene(scene_dir)
    report = {"photos": 14, "used": 12, "cameras": {"missing_photos": ["003.jpg", "009.jpg"]}}
    photos = dataclasses.replace(scene, meta={"coralmeter_reconstruct": report})
    warnings = capture_warnings(photos, InputRecipe(capture="photos"), needs_masks=False)
    assert _codes(warnings) == ["views_unregistered"]
    assert "2 of the 14 photos" in warnings[0]["message"] and "003.jpg, 009.jpg" in warnings[0]["message"]
    report.update(photos=12, cameras={"missing_photos": []})
    assert capture_warnings(photos, InputRecipe(capture="photos"), needs_masks=False) == []


@pytest.mark.parametrize(("check", "code", "says"), [
    ({"factor": 1.002, "spread": [0.998, 1.003], "given_px": 500.0, "mismatch": False, "agree": True,
      "refitted": False}, None, None),
    ({"factor": 1.314, "spread": [0.988, 1.004], "given_px": 509.0, "mismatch": True, "agree": True,
      "refitted": True}, "focal_refitted", "(509 px at the size the photos were read) did not fit them: bundle "
                                           "adjustment moved it ×1.31, and the cameras use that"),
    ({"factor": 1.314, "spread": [0.988, 1.004], "given_px": 509.0, "mismatch": True, "agree": True,
      "refitted": True, "camera_model": "PINHOLE"}, "focal_refitted", "with --sfm.camera-model OPENCV too"),
    ({"factor": 1.314, "spread": [0.988, 1.004], "given_px": 509.0, "mismatch": True, "agree": True,
      "refitted": True, "camera_model": "OPENCV"}, "focal_refitted", "the cameras use that"),
    ({"factor": 1.314, "spread": [0.988, 1.004], "given_px": 509.0, "mismatch": True, "agree": True,
      "refitted": False}, "focal_mismatch", "kept as given (--sfm.no-refit-focal)"),
    ({"factor": 1.2, "spread": [0.7, 1.1], "given_px": 509.0, "mismatch": True, "agree": False,
      "refitted": False}, "focal_mismatch", "moved unlike (from ×0.84 to ×1.32)"),
])
def test_a_focal_length_that_did_not_fit_the_photos_is_named(scene_dir, check, code, says):
    scene = load_scene(scene_dir)
    photos = dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {"photos": 12, "used": 12, "cameras": {"focal": check}}})
    warnings = capture_warnings(photos, InputRecipe(capture="photos"), needs_masks=False)
    assert _codes(warnings) == ([code] if code else [])
    if says:
        assert says in warnings[0]["message"]
    if check.get("camera_model") == "OPENCV":
        assert "OPENCV" not in warnings[0]["message"]


def test_a_photo_scene_whose_colony_spans_other_pixels_than_the_training_photos_is_capture_differs(scene_dir,
                                                                                                    monkeypatch):
    """The photo model reads a colony seen larger or smaller, in pixels, than in its training photos otherwise."""
    scene = load_scene(scene_dir)
    span = colony_span([frame.load_mask() for frame in scene.frames])
    photos = dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {}})

    def differs(trained):
        monkeypatch.setattr(trust, "TRAINED_SPAN", trained)
        return [w["message"] for w in capture_warnings(photos, InputRecipe(capture="photos"), True)
                if w["code"] == "capture_differs"]

    assert differs((span * 0.9, span * 1.1)) == [] and differs((span, span / 1.05)) == []  # within the margin
    larger = differs((span / 3, span / 2))
    assert len(larger) == 1 and f"spans {span:.0f} pixels" in larger[0] and "seen larger as smaller" in larger[0]
    assert "--colony-pixels 282" in larger[0]
    # read at that size because, read smaller, the masks lost the colony: rereading would not help
    photos = dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {"photo_scale": {"first_pass": {"read_again": {
        "max_image_size": 282, "colony_pixels": span / 2, "mask_area": 0.05}}}}})
    kept = differs((span / 3, span / 2))
    assert "read at 282 pixels, their masks lost the colony" in kept[0] and "--colony-pixels" not in kept[0]
    photos = dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {}})
    smaller = differs((span * 2, span * 3))
    assert f"only {span:.0f} pixels" in smaller[0] and "photograph the colony larger" in smaller[0]
    # a scene made elsewhere, or read by a rendered-depth model, is not compared
    assert not [w for w in capture_warnings(dataclasses.replace(scene, meta={}), InputRecipe(capture="photos"), True)
                if w["code"] == "capture_differs"]
    assert not [w for w in capture_warnings(photos, RECIPE, True) if w["code"] == "capture_differs"]


def test_a_photo_scene_of_blurred_photos_is_capture_differs(tmp_path, monkeypatch):
    """Photos blurrier than the training photos (their finest texture spans more pixels) are read otherwise."""
    import cv2

    from coralmeter.reconstruct import masks

    sharp_and_blurred_reef(tmp_path)

    def scale_and_warnings(name):
        scene = load_scene(tmp_path / name)
        photos = dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {}})
        scale = np.median([masks.texture_scale(cv2, cv2.cvtColor(f.load_image(), cv2.COLOR_RGB2GRAY).astype(np.float32))
                           for f in scene.frames])
        return scale, [w["message"] for w in capture_warnings(photos, InputRecipe(capture="photos"), False)
                       if w["code"] == "capture_differs"], scene

    sharp, _, _ = scale_and_warnings("sharp")
    blurred, _, scene = scale_and_warnings("blurred")
    assert blurred > sharp + 0.3
    monkeypatch.setattr(masks, "AGREEMENT_BLURRED_SCALE", (sharp + blurred) / 2)
    _, none, _ = scale_and_warnings("sharp")
    _, found, _ = scale_and_warnings("blurred")
    assert none == [] and len(found) == 1
    assert f"spans {blurred:.2f} pixels" in found[0] and "in focus" in found[0] and "widens σ" in found[0]
    # a scene made elsewhere, or read by a rendered-depth model, is not checked
    for other in (capture_warnings(scene, InputRecipe(capture="photos"), False),
                  capture_warnings(dataclasses.replace(scene, meta={RECONSTRUCT_KEY: {}}), RECIPE, False)):
        assert "capture_differs" not in _codes(other)


def _cloud(outliers, before=1000):
    return PointCloud(np.zeros((10, 3)), np.ones(10), np.zeros(3), 1.0,
                      meta={"n_before_selection": before, "n_outliers_for_scale": outliers})


def test_clouds_that_lost_most_points_to_outliers():
    assert cloud_warnings(_cloud(400)) == []
    assert _codes(cloud_warnings(_cloud(600))) == ["points_filtered"]


def test_descriptors_beyond_the_training_range():
    assert descriptor_warnings(0, 61) == []
    assert "3 of 61" in descriptor_warnings(3, 61)[0]["message"]


def test_result_warnings_name_a_forced_extractor_and_an_uncalibrated_sigma(scene_dir):
    scene = load_scene(scene_dir)
    cloud = PointCloud(np.zeros((10, 3)), np.ones(10), np.zeros(3), 1.0, meta={"extractor": "carve", "settings": {}})
    prediction = Prediction(1.0, 0.1, 1.0, 0.1, 10)
    recipe = dataclasses.replace(RECIPE, render={})
    assert _codes(result_warnings(recipe, scene, cloud, prediction, calibrated=False)) == [
        "extractor_forced", "sigma_uncalibrated"]


def test_unfamiliar_names_a_second_model_that_reads_the_colony_otherwise():
    novelty = {"descriptor_distance": None, "embedding_distance": None, "unfamiliar_shape": False,
               "beyond_calibration": [], "alarm_widening": None, "widening": {"volume": 2.0, "surface_area": 1.2},
               "second_opinion": {"checkpoint": "/weights/default.pt", "volume": 2.0, "surface_area": 1.05}}
    (entry,) = novelty_warnings(Prediction(1.0, 0.3, 1.0, 0.2, 10, novelty=novelty))
    assert entry["code"] == "unfamiliar"
    assert "a second model (default.pt) reads it as 2.00× the volume and 1.05× the area" in entry["message"]
    agreeing = dict(novelty, second_opinion={"checkpoint": "/weights/default.pt", "volume": 1.05, "surface_area": 0.95})
    (entry,) = novelty_warnings(Prediction(1.0, 0.3, 1.0, 0.2, 10, novelty=agreeing))
    assert "second model" not in entry["message"]
