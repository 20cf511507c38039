"""render_scene end to end: files, cameras vs masks and depth, VTK vs raycast, atomicity, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest
import trimesh
from PIL import Image
from scipy.ndimage import binary_dilation

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import load_scene
from coralmeter.render import RENDER_KEY, RenderConfig, render_scene
from coralmeter.render import pipeline

SMALL = dict(width=64, height=48, views=6)


@pytest.fixture(scope="module")
def rgb_scene(tmp_path_factory, coloured_blob):
    root = tmp_path_factory.mktemp("rgb") / "scene"
    render_scene(coloured_blob, root, RenderConfig(**SMALL), seed=11)
    return load_scene(root)


def test_scene_folder_layout(rgb_scene):
    root = rgb_scene.root
    assert sorted(p.name for p in (root / "images").iterdir()) == [f"{i:03d}.png" for i in range(6)]
    assert len(list((root / "masks").iterdir())) == 6 and len(list((root / "depth").iterdir())) == 6
    data = json.loads((root / "transforms.json").read_text())
    assert "scale" not in data and rgb_scene.unit_cm is None
    assert data[RENDER_KEY]["width"] == 64 and data[RENDER_KEY]["coral_seed"] == 11
    assert RenderConfig.from_dict({k: v for k, v in data[RENDER_KEY].items() if k not in ("coral_seed", "version")})
    frame = data["frames"][0]
    assert (frame["file_path"], frame["mask_path"], frame["depth_file_path"]) == ("images/000.png", "masks/000.png", "depth/000.npy")
    assert not [p for p in root.parent.iterdir() if p.name.startswith(".")]


def test_images_masks_depth_agree(rgb_scene):
    for frame in rgb_scene.frames:
        image, mask, depth = frame.load_image(), frame.load_mask(), np.load(frame.depth_path)
        assert image.shape == (48, 64, 3) and image.dtype == np.uint8 and depth.dtype == np.float32
        assert set(np.unique(np.asarray(Image.open(frame.mask_path)))) <= {0, 255}
        assert (image[~mask] == 0).all()
        np.testing.assert_array_equal(mask, depth > 0)
        # Red vertex colours under white lights stay red.
        coral = image[mask].astype(float)
        assert coral[:, 0].mean() > 2.0 * coral[:, 1].mean()


def test_vertices_project_inside_masks(rgb_scene, coloured_blob):
    for frame in rgb_scene.frames:
        mask = binary_dilation(frame.load_mask(), iterations=1)
        pixels, depth = frame.camera.project(coloured_blob.vertices)
        assert (depth > 0).all()
        column, row = np.floor(pixels).astype(int).T
        inside = (column >= 0) & (column < mask.shape[1]) & (row >= 0) & (row < mask.shape[0])
        assert inside.all()
        assert mask[row, column].mean() > 0.99


def test_unprojected_depth_lies_on_the_mesh(rgb_scene, coloured_blob):
    points = np.concatenate([frame.camera.unproject(frame.load_depth()) for frame in rgb_scene.frames])
    assert len(points) > 1000
    _, distance, _ = trimesh.proximity.closest_point(coloured_blob, points[::3])
    assert distance.mean() < 0.002 * coloured_blob.extents.max()


def test_vtk_depth_agrees_with_raycast(tmp_path, blob):
    config = RenderConfig(width=128, height=96, views=3, no_rgb=True)
    render_scene(blob, tmp_path / "ray", config, seed=5)
    config.depth_backend = "vtk"
    render_scene(blob, tmp_path / "vtk", config, seed=5)
    for ray, vtk in zip(load_scene(tmp_path / "ray").frames, load_scene(tmp_path / "vtk").frames):
        np.testing.assert_array_equal(ray.camera.camera_to_world, vtk.camera.camera_to_world)
        ray_depth, vtk_depth = ray.load_depth(), vtk.load_depth()
        ray_mask, vtk_mask = ray_depth > 0, vtk_depth > 0
        assert (ray_mask & vtk_mask).sum() / (ray_mask | vtk_mask).sum() > 0.98
        both = ray_mask & vtk_mask
        assert np.median(np.abs(ray_depth[both] - vtk_depth[both]) / ray_depth[both]) < 1e-4


def test_no_rgb_writes_no_images_and_keeps_the_cameras(tmp_path, coloured_blob, rgb_scene):
    render_scene(coloured_blob, tmp_path / "scene", RenderConfig(**SMALL, no_rgb=True), seed=11)
    assert not (tmp_path / "scene" / "images").exists()
    scene = load_scene(tmp_path / "scene")
    assert all(frame.image_path is None for frame in scene.frames)
    for frame, reference in zip(scene.frames, rgb_scene.frames):
        np.testing.assert_array_equal(frame.camera.camera_to_world, reference.camera.camera_to_world)
        np.testing.assert_array_equal(frame.load_mask(), reference.load_mask())


def test_mesh_file_with_vertex_colours(tmp_path, coloured_blob):
    path = tmp_path / "mesh.ply"
    coloured_blob.export(path)
    render_scene(path, tmp_path / "scene", RenderConfig(width=32, height=24, views=2), seed=0)
    frame = load_scene(tmp_path / "scene").frames[0]
    coral = frame.load_image()[frame.load_mask()].astype(float)
    assert coral[:, 0].mean() > 2.0 * coral[:, 2].mean()


def test_failed_render_leaves_no_scene_folder(tmp_path, blob, monkeypatch):
    calls = []

    def failing_save_npy(path, array):
        calls.append(path)
        if len(calls) == 3:
            raise OSError("disk full")
        path.parent.mkdir(parents=True, exist_ok=True)
        np.save(path, array)

    monkeypatch.setattr(pipeline, "save_npy", failing_save_npy)
    with pytest.raises(OSError, match="disk full"):
        render_scene(blob, tmp_path / "scene", RenderConfig(**SMALL, no_rgb=True), seed=0)
    assert list(tmp_path.iterdir()) == []


def test_rerender_replaces_the_scene(tmp_path, blob):
    render_scene(blob, tmp_path / "scene", RenderConfig(**SMALL, no_rgb=True), seed=0)
    render_scene(blob, tmp_path / "scene", RenderConfig(width=32, height=24, views=2, no_rgb=True), seed=0)
    assert len(load_scene(tmp_path / "scene").frames) == 2
    assert len(list((tmp_path / "scene" / "depth").iterdir())) == 2


@pytest.mark.parametrize("mesh, config, message", [
    ("missing.ply", RenderConfig(**SMALL), "does not exist"),
    (trimesh.Trimesh(), RenderConfig(**SMALL), "has no triangles"),
    (None, RenderConfig(width=32, height=24, views=0), "--views must be at least 1"),
    (None, RenderConfig(width=32, height=24, layout="helix"), "unknown layout 'helix'"),
])
def test_bad_input_raises_user_errors(tmp_path, blob, mesh, config, message):
    mesh = blob if mesh is None else (tmp_path / mesh if isinstance(mesh, str) else mesh)
    with pytest.raises(CoralmeterError, match=message) as error:
        render_scene(mesh, tmp_path / "scene", config, seed=0)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "scene").exists()
