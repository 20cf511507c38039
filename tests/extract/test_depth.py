"""The depth extractor: points on the mesh, confidence, and the noise model."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from coralmeter.extract import DepthNoise, DepthOptions
from coralmeter.extract.depth import apply_depth_noise, extract_depth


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
