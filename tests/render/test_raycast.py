"""The Embree raycaster against plain references: Camera.pixel_rays, trimesh's ray backend, a sphere."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from coralmeter.render import RenderConfig, bounding_sphere, look_at, make_cameras
from coralmeter.render.raycast import RaycastRenderer, camera_rays
from coralmeter.io.scene import Camera


def _cameras(mesh: trimesh.Trimesh, views: int = 4, seed: int = 0) -> list[Camera]:
    centre, radius = bounding_sphere(mesh.vertices)
    config = RenderConfig(width=64, height=48, views=views)
    return make_cameras(config, centre, radius, np.random.default_rng(seed))


def test_camera_rays_match_pixel_rays(blob):
    camera = _cameras(blob)[1]
    origin, directions = camera_rays(camera)
    reference_origins, reference_directions = camera.pixel_rays()
    np.testing.assert_allclose(np.broadcast_to(origin, directions.shape), reference_origins, atol=1e-6)
    unit = directions / np.linalg.norm(directions, axis=1, keepdims=True)
    np.testing.assert_allclose(unit, reference_directions, atol=1e-6)
    np.testing.assert_allclose(directions @ camera.forward, 1.0, atol=1e-6)


def test_window_rays_are_the_matching_block_of_the_full_image(blob):
    camera = _cameras(blob)[0]
    _, full = camera_rays(camera)
    _, block = camera_rays(camera, window=(5, 20, 7, 30))
    np.testing.assert_array_equal(block.reshape(15, 23, 3), full.reshape(48, 64, 3)[5:20, 7:30])


def test_depth_and_mask_match_trimesh_reference(blob):
    caster = RaycastRenderer(blob)
    reference = RayMeshIntersector(blob)
    for camera in _cameras(blob):
        depth, mask = caster.render_view(camera)
        origins, directions = camera.pixel_rays()
        locations, rays, _ = reference.intersects_location(origins, directions, multiple_hits=False)
        expected = np.zeros(camera.width * camera.height)
        expected[rays] = (locations - origins[rays]) @ camera.forward
        expected = expected.reshape(depth.shape)
        assert depth.dtype == np.float32
        assert (mask == (expected > 0)).mean() > 0.999
        both = mask & (expected > 0)
        assert np.abs(depth[both] - expected[both]).max() < 1e-4
        assert mask.any() and not mask[0].any() and not mask[-1].any()


def test_sphere_depth_is_analytic():
    sphere = trimesh.creation.icosphere(subdivisions=6, radius=0.5)
    camera = Camera(width=65, height=49, fl_x=80.0, fl_y=80.0, cx=32.5, cy=24.5,
                    camera_to_world=look_at(np.array([3.0, 0.0, 0.0]), np.zeros(3)))
    depth, mask = RaycastRenderer(sphere).render_view(camera)
    assert depth[24, 32] == pytest.approx(2.5, abs=1e-3)
    assert depth[0, 0] == 0.0 and not mask[0, 0]
    points = camera.unproject(depth)
    np.testing.assert_allclose(np.linalg.norm(points, axis=1), 0.5, atol=2e-3)


def test_mesh_out_of_view_gives_empty_maps(blob):
    camera = Camera(width=32, height=24, fl_x=40.0, fl_y=40.0, cx=16.0, cy=12.0,
                    camera_to_world=look_at(np.array([5.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0])))
    depth, mask = RaycastRenderer(blob).render_view(camera)
    assert not mask.any() and not depth.any()
