"""The carve extractor: the visual hull bounds the volume and hugs a convex shape."""

from __future__ import annotations

import pytest
import trimesh

from coralmeter.extract import CarveOptions
from coralmeter.extract.carve import extract_carve


def test_hull_bounds_and_hugs_a_sphere(sphere_scene):
    mesh, scene = sphere_scene
    cloud = extract_carve(scene, CarveOptions(samples=5000, resolution=64))
    volume, area = cloud.meta["hull_volume"], cloud.meta["hull_area"]
    assert mesh.volume <= volume <= 1.08 * mesh.volume
    assert area == pytest.approx(mesh.area, rel=0.08)
    assert trimesh.proximity.closest_point(mesh, cloud.points[:2000])[1].mean() < 0.01
    assert cloud.scale == pytest.approx(1.0, rel=0.03)


def test_hull_contains_a_non_convex_blob(blob_mesh, blob_scene):
    cloud = extract_carve(blob_scene, CarveOptions(samples=4000, resolution=48, photo_consistency=True))
    assert cloud.meta["hull_volume"] >= blob_mesh.volume
    assert 0.0 < cloud.meta["photo_consistency"]["mean_score"] <= 1.0
    assert (cloud.confidence > 0).all() and cloud.confidence.max() <= 1.0
    assert len(cloud) == 4000
