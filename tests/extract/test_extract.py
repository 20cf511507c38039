"""Registry, dataset runs, normalisation, selection and bad input of the extract stage."""

from __future__ import annotations

import csv
import shutil

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract import EXTRACTORS, EXTRACTOR_OPTIONS, DepthOptions, PointCloud, extract_dataset, extract_scene
from coralmeter.extract.base import downsample, robust_bounds, select_points
from coralmeter.io.dataset import CSV_COLUMNS, Dataset


def test_registry_names_match_options():
    assert set(EXTRACTORS) == set(EXTRACTOR_OPTIONS) == {"depth", "carve", "vggt"}


@pytest.mark.parametrize("extractor", ["depth", "carve"])
def test_shapes_dtypes_and_npz_round_trip(blob_scene, tmp_path, extractor):
    options = {"samples": 5000, "resolution": 48} if extractor == "carve" else {}
    cloud = extract_scene(blob_scene, extractor, **options)
    assert cloud.points.dtype == np.float32 and cloud.points.shape == (len(cloud), 3)
    assert cloud.confidence.dtype == np.float32 and cloud.confidence.shape == (len(cloud),)
    assert (cloud.confidence > 0).all()
    assert cloud.meta["extractor"] == extractor and cloud.meta["views_used"] == 12 and cloud.meta["seconds"] > 0
    cloud.save(tmp_path / "cloud.npz")
    loaded = PointCloud.load(tmp_path / "cloud.npz")
    np.testing.assert_array_equal(loaded.points, cloud.points)
    np.testing.assert_array_equal(loaded.confidence, cloud.confidence)
    np.testing.assert_allclose(loaded.centre, cloud.centre)
    assert loaded.scale == cloud.scale and loaded.meta["settings"] == cloud.meta["settings"]
    assert loaded.features().shape == (len(cloud), 4)


@pytest.mark.parametrize("fixture", ["box_scene", "blob"])
def test_normalised_extent_matches_mesh_even_with_outliers(request, fixture, blob_mesh, blob_scene):
    mesh, scene = (blob_mesh, blob_scene) if fixture == "blob" else request.getfixturevalue(fixture)
    cloud = extract_scene(scene, "depth")
    assert cloud.scale == pytest.approx(mesh.extents.max(), rel=0.01)
    np.testing.assert_allclose(cloud.centre, mesh.bounds.mean(axis=0), atol=0.01)
    rng = np.random.default_rng(3)
    outliers = rng.uniform(-4.0, 4.0, size=(len(cloud) // 100, 3))
    centre, scale, inliers = robust_bounds(np.r_[cloud.points, outliers])
    assert scale == pytest.approx(mesh.extents.max(), rel=0.01)
    np.testing.assert_allclose(centre, mesh.bounds.mean(axis=0), atol=0.01)
    normalised = (np.r_[cloud.points, outliers][inliers] - centre) / scale
    assert normalised.max(axis=0) - normalised.min(axis=0) == pytest.approx(mesh.extents / mesh.extents.max(), abs=0.01)


def test_top25_keeps_a_quarter(blob_scene):
    full = extract_scene(blob_scene, "depth")
    top = extract_scene(blob_scene, "depth", selection="top25")
    assert len(top) == int(np.ceil(len(full) / 4))
    assert top.confidence.min() >= np.quantile(full.confidence, 0.74)
    assert top.scale == full.scale
    assert len(select_points(np.arange(10.0), "top25")) == 3


def test_downsample_caps_and_keeps_extent():
    rng = np.random.default_rng(0)
    points = rng.normal(size=(50_000, 3))
    points /= np.linalg.norm(points, axis=1, keepdims=True)
    confidence = rng.random(len(points))
    for method in ("voxel", "random"):
        kept = downsample(points, confidence, 5000, method)
        assert 2500 <= len(kept) <= 5000
        assert np.ptp(points[kept], axis=0) == pytest.approx(np.ptp(points, axis=0), rel=0.05)
    assert len(downsample(points, confidence, 0)) == len(points)


def test_capped_extraction(blob_scene):
    assert len(extract_scene(blob_scene, "depth", max_points=2000)) <= 2000


def _dataset(tmp_path, scene):
    root = tmp_path / "dataset"
    for coral in ("a", "b"):
        shutil.copytree(scene, root / "corals" / coral / "scene")
    with open(root / "corals.csv", "w", newline="") as handle:
        writer = csv.DictWriter(handle, CSV_COLUMNS)
        writer.writeheader()
        for coral in ("a", "b"):
            writer.writerow(dict(id=coral, morphology="blob", seed=0, volume=0.3, surface_area=2.5, extent_x=1,
                                 extent_y=0.85, extent_z=0.75, source="test", split="train"))
    return root


def test_extract_dataset_writes_missing_and_skips_done(tmp_path, blob_scene):
    root = _dataset(tmp_path, blob_scene)
    dataset = Dataset(root)
    first = extract_dataset(root, "depth", options={"selection": "top25"}, progress=False)
    assert first == {"written": 2, "skipped": 0}
    cloud = PointCloud.load(dataset.points_path("a", "depth"))
    assert cloud.meta["settings"]["selection"] == "top25"
    dataset.points_path("b", "depth").unlink()
    assert extract_dataset(root, "depth", options=DepthOptions(selection="top25"), progress=False) == {"written": 1, "skipped": 1}
    assert not list((root / "corals" / "a" / "points").glob(".*"))


def test_extract_dataset_refuses_clouds_made_with_other_settings(tmp_path, blob_scene):
    root = _dataset(tmp_path, blob_scene)
    extract_dataset(root, "depth", progress=False)
    before = Dataset(root).points_path("a", "depth").read_bytes()
    with pytest.raises(CoralmeterError, match=r"other settings \(smooth_radius: 0.0 → 0.02\): delete"):
        extract_dataset(root, "depth", options={"smooth_radius": 0.02}, progress=False)
    assert Dataset(root).points_path("a", "depth").read_bytes() == before
    # settings added since a cloud was made take their defaults: an older cloud is still done
    assert extract_dataset(root, "depth", options={"smooth_radius": 0.0}, progress=False) == {"written": 0, "skipped": 2}


def test_bad_input_gives_one_line_errors(tmp_path, blob_scene):
    with pytest.raises(CoralmeterError, match="does not exist"):
        extract_scene(tmp_path / "nowhere")
    with pytest.raises(CoralmeterError, match="unknown extractor 'nerf': choose one of depth, carve, vggt"):
        extract_scene(blob_scene, "nerf")
    with pytest.raises(CoralmeterError, match="unknown option"):
        extract_scene(blob_scene, "depth", voxels=3)
    with pytest.raises(CoralmeterError, match="unknown selection"):
        extract_scene(blob_scene, "depth", selection="top10")
    with pytest.raises(CoralmeterError, match="not a dataset folder"):
        extract_dataset(tmp_path, "depth")
    empty = tmp_path / "empty"
    empty.mkdir()
    with pytest.raises(CoralmeterError, match="transforms.json is missing"):
        extract_scene(empty)
    unmasked = tmp_path / "unmasked"
    shutil.copytree(blob_scene, unmasked)
    text = (unmasked / "transforms.json").read_text()
    (unmasked / "transforms.json").write_text(text.replace('"mask_path"', '"unused_mask"'))
    for extractor in ("depth", "carve"):
        with pytest.raises(CoralmeterError, match="no mask_path") as error:
            extract_scene(unmasked, extractor)
        assert "\n" not in str(error.value)
