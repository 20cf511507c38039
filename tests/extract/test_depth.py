"""The depth extractor: points on the mesh, confidence, and the noise model."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from coralmeter.extract import DepthNoise, DepthOptions
from coralmeter.errors import CoralmeterError
from coralmeter.extract.depth import apply_depth_noise, extract_depth, smooth_along_normals


def _distances(mesh, points, count=3000):
    chosen = points[np.random.default_rng(0).choice(len(points), min(count, len(points)), replace=False)]
    return trimesh.proximity.closest_point(mesh, chosen)[1]


def test_depth_cloud_lies_on_the_mesh(blob_mesh, blob_scene):
    cloud = extract_depth(blob_scene)
    assert _distances(blob_mesh, cloud.points).max() < 1e-4
    assert cloud.confidence.min() >= 0.05 and cloud.confidence.max() <= 1.0
    assert np.median(cloud.confidence) > 0.3


def test_noise_changes_points_is_seeded_and_lowers_confidence(blob_mesh, blob_scene):
    clean = extract_depth(blob_scene)
    noisy = extract_depth(blob_scene, DepthOptions(noise=True, seed=1))
    again = extract_depth(blob_scene, DepthOptions(noise=True, seed=1))
    other = extract_depth(blob_scene, DepthOptions(noise=True, seed=2))
    np.testing.assert_array_equal(noisy.points, again.points)
    assert not np.array_equal(noisy.points, other.points)
    assert _distances(blob_mesh, noisy.points).mean() > 10 * _distances(blob_mesh, clean.points).mean()
    assert noisy.confidence.mean() < clean.confidence.mean()
    assert noisy.meta["settings"]["noise_model"]["flying_fraction"] == DepthNoise().flying_fraction


def test_flying_pixels_sit_on_the_silhouette_with_low_confidence():
    depth = np.zeros((40, 40), dtype=np.float32)
    depth[10:30, 10:30] = 2.0
    mask = depth > 0
    noise = DepthNoise(scale_std=0.0, offset_std=0.0, relative_std=0.0, flying_fraction=1.0, edge_width=2)
    noisy, factor = apply_depth_noise(depth, mask, noise, np.random.default_rng(0))
    edge = mask & ~np.pad(np.ones((16, 16), bool), 12)
    assert (noisy[edge] >= 2.0).all() and (noisy[edge] > 2.0).mean() > 0.9
    assert (factor[edge] == pytest.approx(noise.flying_confidence))
    np.testing.assert_array_equal(noisy[~mask], 0.0)
    np.testing.assert_allclose(noisy[12:28, 12:28], 2.0)


def _noisy_plate(rng, count=6000, thickness=0.02, noise=0.004):
    """Two faces of a 1 × 1 plate ``thickness`` apart, each seen by a camera on its own side."""
    xy = rng.uniform(-0.5, 0.5, size=(count, 2))
    side = np.where(np.arange(count) % 2 == 0, 1.0, -1.0)
    points = np.c_[xy, side * thickness / 2 + rng.normal(0.0, noise, count)]
    viewers = np.c_[np.zeros((count, 2)), side * 3.0]
    return points, viewers, side


def test_smoothing_takes_the_noise_off_each_face_of_a_thin_plate_and_keeps_it_open():
    rng = np.random.default_rng(0)
    points, viewers, side = _noisy_plate(rng)
    strays = np.array([[0.0, 0.0, 0.3], [0.2, -0.1, -0.25]])
    smoothed, kept = smooth_along_normals(np.r_[points, strays], np.r_[viewers, [[0, 0, 3.0], [0, 0, -3.0]]], 0.05)
    assert not kept[-2:].any() and kept[:-2].mean() > 0.99
    face = smoothed[:-2][:, 2] * side
    before = points[:, 2] * side
    # each face's spread falls by more than half, and the faces stay a plate's thickness apart:
    # averaging across the two faces would have closed it
    assert np.std(face) < 0.5 * np.std(before)
    assert np.median(face) == pytest.approx(0.01, abs=0.002)


def test_smoothing_moves_a_clean_cloud_little(blob_mesh, blob_scene):
    clean = extract_depth(blob_scene)
    smoothed = extract_depth(blob_scene, DepthOptions(smooth_radius=0.03))
    assert _distances(blob_mesh, smoothed.points).max() < 0.01 * clean.scale
    assert smoothed.meta["settings"]["smooth_radius"] == 0.03
    assert 0 <= smoothed.meta["smoothing_dropped"] < 0.02 * len(clean)
    assert abs(smoothed.scale / clean.scale - 1) < 0.01


@pytest.mark.parametrize("radius", [-0.01, 0.5, float("nan")])
def test_a_smoothing_radius_out_of_range_is_refused(blob_scene, radius):
    with pytest.raises(CoralmeterError, match="smooth_radius must lie in"):
        extract_depth(blob_scene, DepthOptions(smooth_radius=radius))
