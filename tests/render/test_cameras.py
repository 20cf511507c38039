"""Camera layouts: coverage of each layout, framing, look-at, determinism and bad input."""

from __future__ import annotations

import re

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.render import RenderConfig, bounding_sphere, look_at, make_cameras

CENTRE = np.array([0.1, -0.2, 0.3])
RADIUS = 0.7


def _directions(cameras) -> np.ndarray:
    offsets = np.array([camera.position for camera in cameras]) - CENTRE
    return offsets / np.linalg.norm(offsets, axis=1, keepdims=True)


def _azimuth_elevation(cameras) -> tuple[np.ndarray, np.ndarray]:
    directions = _directions(cameras)
    return np.degrees(np.arctan2(directions[:, 1], directions[:, 0])), np.degrees(np.arcsin(directions[:, 2]))


def test_ring_covers_full_circle_at_one_elevation():
    config = RenderConfig(width=64, height=48, aim_jitter=0.0, translation=0.0)
    cameras = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(0))
    assert len(cameras) == 30
    azimuth, elevation = _azimuth_elevation(cameras)
    gaps = np.diff(np.sort(np.r_[azimuth, azimuth.min() + 360.0]))
    np.testing.assert_allclose(gaps, 12.0, atol=1e-6)
    assert np.ptp(elevation) < 1e-6
    assert 15.0 <= elevation[0] <= 45.0


def test_ring_elevation_range_is_configurable():
    config = RenderConfig(width=64, height=48, views=5, elevation_range_deg=(60.0, 60.0))
    _, elevation = _azimuth_elevation(make_cameras(config, CENTRE, RADIUS, np.random.default_rng(1)))
    np.testing.assert_allclose(elevation, 60.0, atol=2.0)


def test_section80_stays_inside_an_80_degree_section():
    config = RenderConfig(width=64, height=48, layout="section80", aim_jitter=0.0, translation=0.0)
    cameras = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(2))
    assert len(cameras) == 16
    azimuth, elevation = _azimuth_elevation(cameras)
    azimuth = (azimuth - azimuth[0] + 180.0) % 360.0 - 180.0
    assert np.ptp(azimuth) == pytest.approx(80.0, abs=1e-6)
    assert np.ptp(elevation) == pytest.approx(80.0, abs=1e-6)
    assert len({tuple(np.round(d, 6)) for d in _directions(cameras)}) == 16


def test_sphere_layout_spreads_over_both_hemispheres():
    config = RenderConfig(width=64, height=48, layout="sphere", views=40, aim_jitter=0.0, translation=0.0)
    directions = _directions(make_cameras(config, CENTRE, RADIUS, np.random.default_rng(3)))
    assert abs(directions.mean(axis=0)).max() < 0.05
    cosines = directions @ directions.T - 2.0 * np.eye(len(directions))
    assert np.degrees(np.arccos(cosines.max())) > 20.0


@pytest.mark.parametrize("layout", ["ring", "section80", "sphere"])
def test_bounding_sphere_is_in_frame_for_every_view(layout):
    config = RenderConfig(width=80, height=40, layout=layout, views=12, aim_jitter=0.3, translation=0.3)
    cameras = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(4))
    rng = np.random.default_rng(5)
    surface = rng.normal(size=(5000, 3))
    surface = CENTRE + RADIUS * surface / np.linalg.norm(surface, axis=1, keepdims=True)
    fovs = set()
    for camera in cameras:
        pixels, depth = camera.project(surface)
        assert (depth > 0).all()
        assert (pixels[:, 0] > 0).all() and (pixels[:, 0] < camera.width).all()
        assert (pixels[:, 1] > 0).all() and (pixels[:, 1] < camera.height).all()
        assert 22.0 <= camera.fov_y_degrees <= 40.0
        fovs.add(round(camera.fov_y_degrees, 6))
    assert len(fovs) == len(cameras)


def test_a_close_up_frames_the_shrunk_sphere_and_overflows_the_whole():
    config = RenderConfig(width=80, height=60, views=12, margin=0.6)
    rng = np.random.default_rng(5)
    directions = rng.normal(size=(5000, 3))
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for camera in make_cameras(config, CENTRE, RADIUS, np.random.default_rng(4)):
        assert np.linalg.norm(camera.position - CENTRE) > RADIUS
        pixels, depth = camera.project(CENTRE + 0.6 * RADIUS * directions)
        assert (depth > 0).all()
        assert ((pixels >= 0) & (pixels <= [camera.width, camera.height])).all()
        pixels, depth = camera.project(CENTRE + RADIUS * directions)
        assert ((pixels < 0) | (pixels > [camera.width, camera.height])).any()


def test_fov_per_coral_is_shared_by_all_views():
    config = RenderConfig(width=64, height=48, views=6, fov_per="coral")
    cameras = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(6))
    assert len({round(camera.fov_y_degrees, 9) for camera in cameras}) == 1


def test_jitter_moves_the_aim_off_centre():
    config = RenderConfig(width=64, height=48, views=10)
    for camera in make_cameras(config, CENTRE, RADIUS, np.random.default_rng(7)):
        to_centre = CENTRE - camera.position
        angle = np.degrees(np.arccos(to_centre @ camera.forward / np.linalg.norm(to_centre)))
        assert 0.0 < angle < 11.0


def test_same_seed_same_cameras():
    config = RenderConfig(width=64, height=48, views=4)
    first = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(8))
    second = make_cameras(config, CENTRE, RADIUS, np.random.default_rng(8))
    for a, b in zip(first, second):
        np.testing.assert_array_equal(a.camera_to_world, b.camera_to_world)


def test_look_at_is_a_right_handed_rotation_with_z_up():
    matrix = look_at(np.array([2.0, 1.0, 1.0]), np.zeros(3))
    rotation = matrix[:3, :3]
    np.testing.assert_allclose(rotation.T @ rotation, np.eye(3), atol=1e-12)
    assert np.linalg.det(rotation) == pytest.approx(1.0)
    np.testing.assert_allclose(-rotation[:, 2], -np.array([2.0, 1.0, 1.0]) / np.sqrt(6.0))
    assert rotation[2, 1] > 0 and abs(rotation[2, 0]) < 1e-12
    straight_down = look_at(np.array([0.0, 0.0, 3.0]), np.zeros(3))
    assert np.isfinite(straight_down).all()
    np.testing.assert_allclose(straight_down[:3, 2], [0.0, 0.0, 1.0])


def test_bounding_sphere_contains_vertices():
    vertices = np.random.default_rng(9).uniform(-1, 2, size=(100, 3))
    centre, radius = bounding_sphere(vertices)
    assert (np.linalg.norm(vertices - centre, axis=1) <= radius + 1e-12).all()


@pytest.mark.parametrize("settings, message", [
    ({"layout": "spiral"}, "unknown layout 'spiral': choose one of ring, section80, sphere"),
    ({"views": 0}, "--views must be at least 1, got 0"),
    ({"depth_backend": "zbuffer"}, "unknown depth backend 'zbuffer'"),
    ({"fov_range_deg": (40.0, 22.0)}, "fov_range_deg must satisfy"),
    ({"aim_jitter": 0.6, "translation": 0.6}, "aim_jitter + translation must be below 1"),
    ({"margin": 0.4}, "margin must be at least 0.5 (below 1 the colony overflows the frame), got 0.4"),
    ({"margin": 0.6, "fov_range_deg": (22.0, 90.0)}, "margin 0.6 with a field of view up to 90.0° puts the camera inside"),
])
def test_bad_settings_raise_one_line_errors(settings, message):
    with pytest.raises(CoralmeterError, match=re.escape(message)) as error:
        make_cameras(RenderConfig(**settings), CENTRE, RADIUS, np.random.default_rng(0))
    assert "\n" not in str(error.value)


def test_config_round_trips_through_dict():
    config = RenderConfig(width=64, height=48, layout="sphere", views=7)
    assert RenderConfig.from_dict(config.to_dict()) == config
    with pytest.raises(CoralmeterError, match="unknown render settings"):
        RenderConfig.from_dict({"colour": 1})
