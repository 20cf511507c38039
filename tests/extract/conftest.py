"""Test scenes for the extractors: small meshes seen by rings of cameras, depth by ray casting."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import trimesh
from trimesh.ray.ray_pyembree import RayMeshIntersector

from coralmeter.io.scene import Camera, save_npy, save_png, write_transforms
from coralmeter.render.cameras import look_at
from shapes import lobed_blob


LIGHT = np.array([0.3, 0.2, 0.93]) / np.linalg.norm([0.3, 0.2, 0.93])
"""Fixed light direction, so a surface point has the same colour in every view."""


def normalise(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The dataset convention: bbox max side = 1, bbox centred at the origin."""
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / mesh.extents.max())
    return mesh


def bumpy_blob(seed: int = 0) -> trimesh.Trimesh:
    """A star-shaped blob with lobes and dents (non-convex), watertight."""
    return lobed_blob(seed)


def ring_cameras(views: int, width: int, height: int, distance: float = 2.6,
                 elevations: tuple[float, ...] = (25.0, -20.0), fov_y: float = 35.0) -> list[Camera]:
    """Cameras on rings around the origin, alternating between the given elevations (degrees)."""
    focal = height / (2.0 * np.tan(np.radians(fov_y) / 2.0))
    cameras = []
    for index in range(views):
        azimuth = 2.0 * np.pi * index / views
        elevation = np.radians(elevations[index % len(elevations)])
        position = distance * np.array([np.cos(azimuth) * np.cos(elevation), np.sin(azimuth) * np.cos(elevation), np.sin(elevation)])
        cameras.append(Camera(width=width, height=height, fl_x=focal, fl_y=focal, cx=width / 2.0, cy=height / 2.0,
                              camera_to_world=look_at(position, np.zeros(3))))
    return cameras


def render_scene(mesh: trimesh.Trimesh, root: Path, cameras: list[Camera], depth: bool = True, masks: bool = True) -> Path:
    """Write a scene folder: shaded RGB on black, masks, z-depth, ``transforms.json``."""
    intersector = RayMeshIntersector(mesh)
    rng = np.random.default_rng(0)
    albedo = rng.uniform(0.3, 1.0, size=(len(mesh.faces), 3))
    entries = []
    for index, camera in enumerate(cameras):
        origins, directions = camera.pixel_rays()
        triangles = intersector.intersects_first(origins, directions)
        hit = triangles >= 0
        locations, rays, _ = intersector.intersects_location(origins[hit], directions[hit], multiple_hits=False)
        z = np.zeros(len(origins))
        hit_index = np.flatnonzero(hit)[rays]
        z[hit_index] = (locations - origins[hit_index]) @ camera.forward
        shape = (camera.height, camera.width)
        shading = np.zeros((len(origins), 3))
        face = triangles[hit_index]
        lambert = np.abs(mesh.face_normals[face] @ LIGHT)
        shading[hit_index] = albedo[face] * (0.25 + 0.75 * lambert[:, None])
        name = f"{index:03d}"
        entry = {"file_path": f"images/{name}.png"}
        save_png(root / entry["file_path"], (shading.reshape(*shape, 3) * 255).astype(np.uint8))
        if masks:
            entry["mask_path"] = f"masks/{name}.png"
            save_png(root / entry["mask_path"], np.where(z > 0, 255, 0).astype(np.uint8).reshape(shape))
        if depth:
            entry["depth_file_path"] = f"depth/{name}.npy"
            save_npy(root / entry["depth_file_path"], z.reshape(shape).astype(np.float32))
        entries.append(entry)
    write_transforms(root, entries, cameras)
    return root


@pytest.fixture(scope="session")
def blob_mesh() -> trimesh.Trimesh:
    return bumpy_blob()


@pytest.fixture(scope="session")
def blob_scene(tmp_path_factory, blob_mesh) -> Path:
    """The bumpy blob, 12 views at 96x72."""
    return render_scene(blob_mesh, tmp_path_factory.mktemp("blob"), ring_cameras(12, 96, 72))


@pytest.fixture(scope="session")
def box_scene(tmp_path_factory) -> tuple[trimesh.Trimesh, Path]:
    """A normalised box (1 x 0.7 x 0.5), 10 views at 96x72."""
    mesh = normalise(trimesh.creation.box(extents=(1.0, 0.7, 0.5)))
    return mesh, render_scene(mesh, tmp_path_factory.mktemp("box"), ring_cameras(10, 96, 72))


@pytest.fixture(scope="session")
def sphere_scene(tmp_path_factory) -> tuple[trimesh.Trimesh, Path]:
    """A unit-diameter icosphere, 24 views on three rings at 160x120 (for the carve bound)."""
    mesh = normalise(trimesh.creation.icosphere(subdivisions=4))
    cameras = ring_cameras(24, 160, 120, elevations=(40.0, 0.0, -40.0))
    return mesh, render_scene(mesh, tmp_path_factory.mktemp("sphere"), cameras)
