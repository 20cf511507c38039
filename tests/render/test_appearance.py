"""Photo-like renders: surface detail, plain and reef backgrounds, the ArUco marker, and their settings."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from scipy.ndimage import binary_dilation, binary_erosion

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import load_scene
from coralmeter.render import RENDER_KEY, RenderConfig, render_scene
from coralmeter.render import appearance
from coralmeter.render.base import BACKGROUNDS
from coralmeter.render.cameras import bounding_sphere
from coralmeter.render.pipeline import MARKER_KEY

SMALL = dict(width=128, height=96, views=4)


def _render(mesh, root, seed=7, **settings):
    render_scene(mesh, root, RenderConfig(**{**SMALL, **settings}), seed=seed)
    return load_scene(root)


@pytest.fixture(scope="module")
def scenes(tmp_path_factory, blob):
    """The same coral rendered plain, textured, on a reef floor, on a plain backdrop, and with a marker."""
    root = tmp_path_factory.mktemp("appearance")
    return {
        "plain": _render(blob, root / "plain"),
        "texture": _render(blob, root / "texture", texture=1.0),
        "reef": _render(blob, root / "reef", background="reef"),
        "uniform": _render(blob, root / "uniform", background="uniform"),
        "marker": _render(blob, root / "marker", marker=0.2),
    }


def _interior(frame, iterations=2):
    return binary_erosion(frame.load_mask(), iterations=iterations)


@pytest.mark.parametrize("name", ["texture", "reef", "uniform", "marker"])
def test_masks_depth_and_cameras_are_the_plain_renders(scenes, name):
    for frame, plain in zip(scenes[name].frames, scenes["plain"].frames):
        np.testing.assert_array_equal(frame.camera.camera_to_world, plain.camera.camera_to_world)
        np.testing.assert_array_equal(frame.load_mask(), plain.load_mask())
        np.testing.assert_array_equal(frame.load_depth(), plain.load_depth())


def test_default_renders_the_mesh_as_it_is(scenes, blob):
    """texture 0, black, no marker: the mesh itself under the lights seeded as before these settings existed."""
    from coralmeter.render.pipeline import _seed_sequence
    from coralmeter.render.rasterise import VtkRenderer

    config = RenderConfig(**SMALL)
    centre, radius = bounding_sphere(blob.vertices)
    _, light_seed = _seed_sequence(config.seed, 7).spawn(2)
    with VtkRenderer(blob, config, np.random.default_rng(light_seed), centre, radius) as renderer:
        for frame in scenes["plain"].frames:
            image = renderer.rgb(frame.camera)
            image[~frame.load_mask()] = 0
            np.testing.assert_array_equal(image, frame.load_image())
    record = scenes["plain"].meta[RENDER_KEY]
    assert (record["texture"], record["background"], record["marker"]) == (0.0, "black", 0.0)
    assert MARKER_KEY not in record


def test_texture_changes_only_the_coral_and_adds_fine_detail(scenes):
    for frame, plain in zip(scenes["texture"].frames, scenes["plain"].frames):
        image, reference = frame.load_image().astype(float), plain.load_image().astype(float)
        inside = _interior(frame)
        assert (image[~frame.load_mask()] == 0).all()
        assert np.abs(image - reference)[inside].mean() > 3.0
        # Detail is pixel-scale contrast: neighbouring pixels differ more than on the plain coral.
        def roughness(picture):
            grey = picture.mean(axis=2)
            both = inside[:, 1:] & inside[:, :-1]
            return np.abs(np.diff(grey, axis=1))[both].mean()
        assert roughness(image) > 1.2 * roughness(reference)


def test_texture_is_reproducible(tmp_path, scenes, blob):
    again = _render(blob, tmp_path / "again", texture=1.0)
    for frame, first in zip(again.frames, scenes["texture"].frames):
        np.testing.assert_array_equal(frame.load_image(), first.load_image())


def test_reef_fills_the_background(scenes):
    for frame in scenes["reef"].frames:
        image, mask = frame.load_image().astype(int), frame.load_mask()
        background = image[~mask]
        assert (background.sum(axis=1) > 0).mean() > 0.99
        # Textured floor and water: the background varies, unlike a plain colour.
        assert background.std(axis=0).mean() > 5.0


def test_uniform_background_is_one_plain_colour(scenes):
    colours = []
    for frame in scenes["uniform"].frames:
        image = frame.load_image().astype(int)
        away = ~binary_dilation(frame.load_mask(), iterations=2)
        background = image[away]
        assert background.std(axis=0).max() < 1.0
        colours.append(tuple(np.median(background, axis=0)))
    assert len(set(colours)) == 1 and sum(colours[0]) > 0


def test_marker_lies_beside_the_colony_and_is_seen(scenes, blob):
    scene = scenes["marker"]
    record = scene.meta[RENDER_KEY][MARKER_KEY]
    assert record["dictionary"] == "DICT_4X4_50" and record["id"] == 0 and record["side"] == 0.2
    corners = np.array(record["corners"])
    side = np.linalg.norm(np.diff(np.vstack([corners, corners[:1]]), axis=0), axis=1)
    np.testing.assert_allclose(side, 0.2, rtol=1e-9)
    centre = np.array(record["centre"])
    np.testing.assert_allclose(corners.mean(axis=0), centre, atol=1e-12)
    assert (corners[:, 2] < blob.vertices[:, 2].min()).all()
    # Not under the colony: no vertex lies above the paper.
    marker = appearance.Marker(centre=centre, side=0.2, right=np.r_[(corners[1] - corners[0])[:2] / 0.2, 0.0],
                               up=np.r_[(corners[0] - corners[3])[:2] / 0.2, 0.0])
    offsets = blob.vertices - centre
    half = 0.2 * appearance.MARKER_PAPER / 2
    assert not ((np.abs(offsets @ marker.right) <= half) & (np.abs(offsets @ marker.up) <= half)).any()
    assert record["visible_views"]
    for index in record["visible_views"]:
        frame = scene.frames[index]
        paper = appearance.marker_pixels(frame.camera, marker)
        image = frame.load_image().astype(int)
        # Black background, yet the marker's paper and ink are drawn.
        assert paper.sum() > 10
        grey = image[paper & ~frame.load_mask()].mean(axis=1)
        assert grey.max() > 150 and grey.min() < 60


def test_marker_gives_the_scale(tmp_path, coloured_blob):
    pytest.importorskip("cv2")
    from coralmeter.reconstruct.scale import TargetSpec, marker_scale

    scene = _render(coloured_blob, tmp_path / "scene", width=320, height=240, views=12, marker=0.2,
                    background="reef", texture=1.0)
    assert len(scene.meta[RENDER_KEY][MARKER_KEY]["visible_views"]) >= 3
    estimate = marker_scale([frame.load_image() for frame in scene.frames], [frame.camera for frame in scene.frames],
                            TargetSpec("4x4", side_cm=4.0))
    assert estimate.views >= 3
    assert estimate.side_units == pytest.approx(0.2, rel=0.01)
    assert estimate.unit_cm == pytest.approx(20.0, rel=0.01)


def test_vtk_depth_never_sees_the_ground(tmp_path, blob):
    plain = _render(blob, tmp_path / "plain", depth_backend="vtk")
    reef = _render(blob, tmp_path / "reef", depth_backend="vtk", background="reef", marker=0.2)
    for frame, reference in zip(reef.frames, plain.frames):
        np.testing.assert_array_equal(frame.load_depth(), reference.load_depth())


def test_no_rgb_places_the_marker_the_same_way(tmp_path, scenes, blob):
    geometry = _render(blob, tmp_path / "scene", marker=0.2, no_rgb=True)
    assert geometry.meta[RENDER_KEY][MARKER_KEY] == scenes["marker"].meta[RENDER_KEY][MARKER_KEY]


def test_a_ground_refuses_views_from_below(tmp_path, blob):
    with pytest.raises(CoralmeterError, match="view .* looks from below") as error:
        render_scene(blob, tmp_path / "scene", RenderConfig(**SMALL, layout="sphere", background="reef"), seed=0)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "scene").exists()


@pytest.mark.parametrize("settings, message", [
    ({"background": "sky"}, "unknown background 'sky': choose one of black, uniform, reef"),  # and any added later
    ({"texture": -1.0}, "texture must be a number >= 0"),
    ({"texture": float("nan")}, "texture must be a number >= 0"),
    ({"marker": -0.1}, "marker must be a number >= 0"),
    ({"marker": "big"}, "marker must be a number >= 0"),
])
def test_bad_settings_are_one_line_errors(settings, message):
    with pytest.raises(CoralmeterError, match=message) as error:
        RenderConfig(**settings).validate()
    assert "\n" not in str(error.value)


def test_settings_round_trip_and_backgrounds_are_listed():
    config = RenderConfig(texture=0.5, background="reef", marker=0.1)
    assert RenderConfig.from_dict(json.loads(json.dumps(config.to_dict()))) == config
    assert {"black", "uniform", "reef"} <= set(BACKGROUNDS)


def test_subdivision_keeps_the_surface(blob):
    vertices, faces, (colours,) = appearance.subdivide(blob.vertices, blob.faces, [np.ones((len(blob.vertices), 3))])
    split = trimesh.Trimesh(vertices, faces, process=False)
    assert len(faces) == 4 * len(blob.faces) and split.is_watertight
    assert split.area == pytest.approx(blob.area, rel=1e-12)
    assert split.volume == pytest.approx(blob.volume, rel=1e-12)
    np.testing.assert_array_equal(colours, 1.0)


def test_detail_levels_follow_the_pixel_size(blob):
    edge = np.median(blob.edges_unique_length)
    assert appearance.detail_levels(blob.vertices, blob.faces, edge) == 0
    assert appearance.detail_levels(blob.vertices, blob.faces, edge / 5) == 2


def test_grid_noise_is_value_noise_on_a_grid():
    xs, ys = np.linspace(-1, 1, 17), np.linspace(2, -2, 9)
    grid_x, grid_y = np.meshgrid(xs, ys)
    scattered = appearance.value_noise(np.c_[grid_x.ravel(), grid_y.ravel()], 0.3, 5).reshape(9, 17)
    np.testing.assert_allclose(appearance.grid_noise(xs, ys, 0.3, 5), scattered, atol=1e-6)
    assert np.abs(scattered).max() <= 1.0
