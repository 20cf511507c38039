import dataclasses
import json

import numpy as np
import pytest
import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.extract import extract_scene
from coralmeter.extract.base import PointCloud
from coralmeter.models import descriptors
from coralmeter.models.descriptors import (N_DESCRIPTORS, N_LOCAL, DescriptorCache, descriptor_count, descriptor_key,
                                           local_shape_descriptors, model_descriptors)
from coralmeter.models.settings import ModelSettings
from coralmeter.models.silhouettes import N_SILHOUETTE, silhouette_descriptors, view_statistics
from coralmeter.render import RenderConfig, render_scene

RIDGE_MEDIAN = 3 + 2  # index of the 50th percentile among a view's statistics
MEAN_RIDGE_MEDIAN = 7 + 2  # index of the views' mean ridge median among the descriptors


def _disk(radius: int, size: int = 128) -> np.ndarray:
    v, u = np.mgrid[:size, :size]
    return (u - size / 2 + 0.5) ** 2 + (v - size / 2 + 0.5) ** 2 <= radius**2


def test_view_statistics_of_a_disk():
    pixel = 0.01
    area, first, second, *widths = view_statistics(_disk(40), pixel)
    radius = 40 * pixel
    assert area == pytest.approx(np.pi * radius**2, rel=0.02)
    assert first == pytest.approx(np.pi * radius**3 / 3, rel=0.05)  # ∫ (R - ρ) 2πρ dρ
    assert second == pytest.approx(np.pi * radius**4 / 6, rel=0.05)
    assert widths[2] == pytest.approx(radius, rel=0.05)  # the ridge of a disk is its centre


def test_view_statistics_read_a_strip_width():
    mask = np.zeros((100, 300), dtype=bool)
    mask[40:60, 20:280] = True  # 20 pixels wide
    widths = view_statistics(mask, 0.5)[3:]
    assert widths[2] == pytest.approx(10 * 0.5, rel=0.1)
    assert view_statistics(np.zeros((50, 50), dtype=bool), 0.5) is None


def _tube_scene(root, radius: float, scale: float = 1.0):
    mesh = trimesh.creation.cylinder(radius=radius, height=1.0, sections=48)
    mesh.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    mesh.apply_scale(scale)
    render_scene(mesh, root, RenderConfig(width=160, height=120, views=8, no_rgb=True), seed=0)
    return extract_scene(root, "depth")


@pytest.fixture(scope="module")
def tubes(tmp_path_factory):
    root = tmp_path_factory.mktemp("tubes")
    return {name: (root / name, _tube_scene(root / name, radius, scale))
            for name, radius, scale in (("thin", 0.04, 1.0), ("thick", 0.08, 1.0), ("thin_large", 0.04, 3.0))}


def test_silhouettes_measure_a_tube_radius(tubes):
    thin = silhouette_descriptors(*tubes["thin"])
    thick = silhouette_descriptors(*tubes["thick"])
    assert thin.shape == (N_SILHOUETTE,) and np.isfinite(thin).all()
    assert np.exp(thick[MEAN_RIDGE_MEDIAN] - thin[MEAN_RIDGE_MEDIAN]) == pytest.approx(2.0, rel=0.15)
    # the integral of the distance grows like the volume: four times for twice the radius
    assert np.exp(thick[3] - thin[3]) == pytest.approx(4.0, rel=0.25)


def test_silhouettes_are_in_normalised_units(tubes):
    small = silhouette_descriptors(*tubes["thin"])
    large = silhouette_descriptors(*tubes["thin_large"])
    np.testing.assert_allclose(large, small, atol=0.05)


def test_silhouettes_need_masks(tubes, tmp_path):
    scene_dir, cloud = tubes["thin"]
    transforms = json.loads((scene_dir / "transforms.json").read_text())
    for frame in transforms["frames"]:
        frame.pop("mask_path", None)
    (tmp_path / "transforms.json").write_text(json.dumps(transforms))
    with pytest.raises(CoralmeterError, match="mask"):
        silhouette_descriptors(tmp_path, cloud)


def test_descriptor_cache_reuses_values_only_for_the_same_cloud_scene_and_version(tubes, tmp_path, monkeypatch):
    scene_dir, cloud = tubes["thin"]
    settings = ModelSettings(local_shape=True, silhouettes=True)
    path = tmp_path / "cache.json"
    points_before = cloud.points.copy()
    first = model_descriptors(settings, cloud, scene_dir, DescriptorCache(path))
    stored = json.loads(path.read_text())
    assert set(stored) == {"local_shape", "silhouettes"}
    np.testing.assert_array_equal(cloud.points, points_before)  # the cloud itself is not touched

    def fail(*args):
        raise AssertionError("recomputed")

    groups = {name: dataclasses.replace(group, compute=fail) for name, group in descriptors.GROUPS.items()}
    monkeypatch.setattr(descriptors, "GROUPS", groups)
    np.testing.assert_array_equal(model_descriptors(settings, cloud, scene_dir, DescriptorCache(path)), first)

    moved = PointCloud(cloud.points + 1e-3, cloud.confidence, cloud.centre, cloud.scale, cloud.meta)
    with pytest.raises(AssertionError, match="recomputed"):
        model_descriptors(ModelSettings(local_shape=True), moved, scene_dir, DescriptorCache(path))
    newer = {**groups, "local_shape": dataclasses.replace(groups["local_shape"], version=99)}
    monkeypatch.setattr(descriptors, "GROUPS", newer)
    with pytest.raises(AssertionError, match="recomputed"):
        model_descriptors(ModelSettings(local_shape=True), cloud, scene_dir, DescriptorCache(path))


def test_descriptor_key_follows_the_masks_for_silhouettes_only(tubes, tmp_path):
    import shutil

    scene_dir, cloud = tubes["thin"]
    copy = tmp_path / "scene"
    shutil.copytree(scene_dir, copy)
    assert descriptor_key("silhouettes", cloud, copy) == descriptor_key("silhouettes", cloud, scene_dir)
    mask = sorted((copy / "masks").glob("*.png"))[0]
    from PIL import Image

    Image.fromarray(np.zeros_like(np.asarray(Image.open(mask)))).save(mask)
    assert descriptor_key("silhouettes", cloud, copy) != descriptor_key("silhouettes", cloud, scene_dir)
    assert descriptor_key("local_shape", cloud, copy) == descriptor_key("local_shape", cloud, scene_dir)


def test_a_damaged_cache_file_is_recomputed(tubes, tmp_path):
    scene_dir, cloud = tubes["thin"]
    path = tmp_path / "cache.json"
    path.write_text("{not json")
    values = model_descriptors(ModelSettings(local_shape=True), cloud, scene_dir, DescriptorCache(path))
    assert values.shape == (N_LOCAL,) and "local_shape" in json.loads(path.read_text())


def test_model_descriptors_assemble_the_groups_asked_for(tubes):
    scene_dir, cloud = tubes["thin"]
    settings = ModelSettings(descriptors=True, local_shape=True, silhouettes=True)
    values = model_descriptors(settings, cloud, scene_dir)
    assert values.shape == (descriptor_count(settings),) == (N_DESCRIPTORS + N_LOCAL + N_SILHOUETTE,)
    assert model_descriptors(ModelSettings(), cloud, scene_dir) is None
    with pytest.raises(CoralmeterError, match="scene"):
        model_descriptors(ModelSettings(silhouettes=True), cloud)


def _plates(gap: float, count: int, seed: int = 0) -> np.ndarray:
    """Two parallel unit squares ``gap`` apart (one when gap = 0), sampled uniformly with noise."""
    rng = np.random.default_rng(seed)
    points = np.c_[rng.uniform(-0.5, 0.5, (count, 2)), rng.normal(0.0, 0.002, count)]
    if gap:
        points[: count // 2, 2] += gap
    return points


def test_local_shape_tells_a_thick_sheet_from_a_thin_one():
    thin = local_shape_descriptors(_plates(0.0, 100_000))
    thick = local_shape_descriptors(_plates(0.03, 100_000))
    assert thin.shape == (N_LOCAL,)
    largest_k_median = 2 * 8 + 2
    assert thick[largest_k_median] > thin[largest_k_median] + 1.0


def test_local_shape_does_not_depend_on_point_density():
    sparse = local_shape_descriptors(_plates(0.03, 100_000, seed=1))
    dense = local_shape_descriptors(_plates(0.03, 400_000, seed=2))
    np.testing.assert_allclose(dense, sparse, atol=0.15)


def test_silhouettes_need_a_cloud_in_the_scene_frame(tubes):
    scene_dir, cloud = tubes["thin"]
    foreign = PointCloud(cloud.points, cloud.confidence, cloud.centre, cloud.scale,
                         meta={"frame": "vggt_first_camera (OpenCV axes, VGGT's scale)"})
    with pytest.raises(CoralmeterError, match="scene's frame"):
        silhouette_descriptors(scene_dir, foreign)
