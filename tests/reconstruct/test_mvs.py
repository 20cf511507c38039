"""Plane-sweep stereo on a textured sphere rendered analytically, so the true depth is known."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import Camera
from coralmeter.reconstruct.mvs import (
    MVS_PRESETS,
    MvsOptions,
    consistency_counts,
    depth_range,
    select_neighbours,
    stereo_depths,
)
from coralmeter.render.cameras import look_at

RADIUS = 0.5
WIDTH, HEIGHT = 128, 96


def ring(views: int = 6, step_deg: float = 12.0) -> list[Camera]:
    """Views on an arc around the sphere, 20 degrees up, with a different focal length each."""
    cameras = []
    for index in range(views):
        azimuth, elevation = math.radians(step_deg * index), math.radians(20.0)
        position = 2.0 * np.array([math.cos(azimuth) * math.cos(elevation), math.sin(azimuth) * math.cos(elevation),
                                   math.sin(elevation)])
        focal = 150.0 + 8.0 * (index % 3)
        cameras.append(Camera(WIDTH, HEIGHT, focal, focal, WIDTH / 2 + index % 2, HEIGHT / 2,
                              look_at(position, np.array([0.02, -0.01, 0.0]))))
    return cameras


def texture(points: np.ndarray, flat_cap: bool) -> np.ndarray:
    """A view-independent grey texture on the sphere: a sum of 3D sinusoids, optionally flat on top."""
    rng = np.random.default_rng(7)
    directions = rng.normal(size=(6, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    frequencies = rng.uniform(25.0, 60.0, size=6)
    phases = rng.uniform(0, 2 * np.pi, size=6)
    value = 0.5 + 0.07 * np.sin(points @ (directions * frequencies[:, None]).T + phases).sum(axis=1)
    if flat_cap:
        value = np.where(points[:, 2] > 0.15, 0.6, value)
    return np.clip(value, 0.0, 1.0)


def render(camera: Camera, flat_cap: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """RGB (2x2 supersampled), mask and true z-depth of the sphere seen by the camera.

    Shape:
        returns: (H, W, 3) uint8, (H, W) bool, (H, W) float32.
    """
    def hits(offset_u: float, offset_v: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        v, u = np.mgrid[0:camera.height, 0:camera.width]
        x = (u.ravel() + offset_u - camera.cx) / camera.fl_x
        y = -(v.ravel() + offset_v - camera.cy) / camera.fl_y
        rays = np.c_[x, y, -np.ones_like(x)] @ camera.camera_to_world[:3, :3].T
        origin = camera.position
        # |origin + t ray|^2 = R^2 with rays of unit z-depth, so t is the z-depth itself.
        a = (rays * rays).sum(axis=1)
        b = 2.0 * rays @ origin
        c = origin @ origin - RADIUS**2
        disc = b * b - 4 * a * c
        hit = disc > 0
        t = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0.0))) / (2 * a), 0.0)
        return hit, t, origin + t[:, None] * rays

    shade = np.zeros(camera.height * camera.width)
    for du in (0.25, 0.75):
        for dv in (0.25, 0.75):
            hit, _, points = hits(du, dv)
            shade += np.where(hit, texture(points, flat_cap), 0.0) / 4
    hit, depth, _ = hits(0.5, 0.5)
    rgb = (shade[:, None] * np.array([255.0, 230.0, 205.0])).round().astype(np.uint8)
    shape = (camera.height, camera.width)
    return rgb.reshape(*shape, 3), hit.reshape(shape), np.where(hit, depth, 0.0).astype(np.float32).reshape(shape)


@pytest.fixture(scope="module")
def scene():
    cameras = ring()
    images, masks, depths = zip(*(render(camera) for camera in cameras))
    return cameras, list(images), list(masks), list(depths)


@pytest.fixture(scope="module")
def default_result(scene):
    cameras, images, masks, _ = scene
    return stereo_depths(cameras, images, masks, MVS_PRESETS["default"])


def relative_errors(result, truths) -> tuple[np.ndarray, float]:
    """|error| / depth on the pixels that kept a depth, and the share of masked pixels that did."""
    errors, kept, masked = [], 0, 0
    for (depth, _), truth in zip(result, truths):
        keep = depth > 0
        errors.append(np.abs(depth[keep] - truth[keep]) / truth[keep])
        kept += keep.sum()
        masked += (truth > 0).sum()
    return np.concatenate(errors), kept / masked


def test_default_preset_recovers_the_sphere(scene, default_result):
    _, _, _, truths = scene
    errors, completeness = relative_errors(default_result, truths)
    assert completeness > 0.55
    assert np.median(errors) < 0.004
    assert np.percentile(errors, 90) < 0.015


def test_fast_preset_is_coarser_but_close(scene):
    cameras, images, masks, truths = scene
    errors, completeness = relative_errors(stereo_depths(cameras, images, masks, MVS_PRESETS["fast"]), truths)
    assert completeness > 0.5
    assert np.median(errors) < 0.01


@pytest.mark.parametrize("preset", ["default", "fast"])
def test_maps_have_the_camera_shape_and_stay_in_the_mask(scene, default_result, preset):
    cameras, images, masks, _ = scene
    result = default_result if preset == "default" else stereo_depths(cameras, images, masks, MVS_PRESETS[preset])
    assert len(result) == len(cameras)
    for (depth, confidence), mask in zip(result, masks):
        assert depth.shape == confidence.shape == mask.shape
        assert depth.dtype == confidence.dtype == np.float32
        assert np.all(depth[~mask] == 0)
        assert np.all(confidence[depth == 0] == 0)
        assert confidence.min() >= 0 and confidence.max() <= 1
        assert confidence[depth > 0].mean() > 0.1


def test_flat_texture_gets_no_confident_depth():
    cameras = ring()
    images, masks, truths = zip(*(render(camera, flat_cap=True) for camera in cameras))
    result = stereo_depths(cameras, list(images), list(masks))
    flat, textured = [], []
    for camera, (_, confidence), truth in zip(cameras, result, truths):
        height = camera.unproject(truth)[:, 2]  # in the row-major order of confidence[truth > 0]
        flat.append(confidence[truth > 0][height > 0.2])
        textured.append(confidence[truth > 0][height < 0.1])
    flat, textured = np.concatenate(flat), np.concatenate(textured)
    assert len(flat) > 500
    assert flat.mean() < 0.25 * textured.mean()


def test_consistency_rejects_a_wrong_depth_map(scene):
    cameras, _, _, truths = scene
    depths = [truth.copy() for truth in truths]
    depths[2] = depths[2] * 1.05
    everyone = [[other for other in range(len(cameras)) if other != index] for index in range(len(cameras))]
    counts = consistency_counts(cameras, depths, everyone, MvsOptions())
    wrong_count, _ = counts[2]
    # Only at the silhouette, where the pushed-back point nears the sphere's far side, do views agree.
    assert np.mean(wrong_count[depths[2] > 0] >= 2) < 0.02
    for index in (0, 1, 3, 4, 5):
        count, fused = counts[index]
        valid = truths[index] > 0
        assert np.mean(count[valid] >= 2) > 0.8
        assert np.all(count[~valid] == 0) and np.all(fused[~valid] == 0)
        agreed = count >= 2
        fusion_error = np.abs(fused[agreed] - truths[index][agreed]) / truths[index][agreed]
        assert np.median(fusion_error) < 5e-4 and np.percentile(fusion_error, 99) < 0.01


def test_depth_range_bounds_the_truth(scene):
    cameras, _, masks, truths = scene
    for near_far, truth in zip(depth_range(cameras, masks), truths):
        assert near_far[0] <= truth[truth > 0].min() and near_far[1] >= truth.max()
    points = np.concatenate([camera.unproject(truth) for camera, truth in zip(cameras, truths)])
    for (near, far), truth, camera in zip(depth_range(cameras, masks, points), truths, cameras):
        assert near <= truth[truth > 0].min() and far >= truth.max()
        # The points of the far side (hidden from this view) also fall on its mask.
        distance = np.linalg.norm(camera.position)
        assert near > 0.9 * (distance - RADIUS) and far < 1.1 * (distance + RADIUS)


def test_neighbours_are_the_nearest_views_on_the_ring(scene):
    cameras, _, masks, _ = scene
    neighbours = select_neighbours(cameras, depth_range(cameras, masks), 4)
    assert set(neighbours[2]) == {0, 1, 3, 4}
    assert all(index not in views for index, views in enumerate(neighbours))


@pytest.mark.parametrize("change, named", [
    ({"window": 4}, "window"),
    ({"coarse_window": 1}, "coarse_window"),
    ({"planes": 2}, "planes"),
    ({"neighbours": 0}, "neighbours"),
    ({"best_sources": 7}, "best_sources"),
    ({"min_consistent": 9}, "min_consistent"),
    ({"consistency_tolerance": 0.0}, "consistency_tolerance"),
    ({"min_score": 1.0}, "min_score"),
    ({"downscale": 0}, "downscale"),
    ({"mask_margin": -1.0}, "mask_margin"),
])
def test_bad_options_are_named(change, named):
    with pytest.raises(CoralmeterError, match=named) as caught:
        replace(MvsOptions(), **change).validate()
    assert "\n" not in str(caught.value)


def test_presets_are_valid():
    assert {"default", "fast"} <= set(MVS_PRESETS)
    for options in MVS_PRESETS.values():
        assert options.validate() is options


def test_bad_inputs_raise_one_line_errors(scene):
    cameras, images, masks, _ = scene
    with pytest.raises(CoralmeterError, match="at least 2 views"):
        stereo_depths(cameras[:1], images[:1], masks[:1])
    with pytest.raises(CoralmeterError, match="masks"):
        stereo_depths(cameras, images, masks[:-1])
    with pytest.raises(CoralmeterError, match="image of view 0"):
        stereo_depths(cameras, [images[0].astype(np.float32)] + images[1:], masks)
    with pytest.raises(CoralmeterError, match="depth range of view 1"):
        stereo_depths(cameras, images, masks, ranges=[(1.0, 2.0), (2.0, 1.0)] + [(1.0, 2.0)] * 4)
