"""Camera layouts around a coral: viewing directions, fields of view, jitter and distance.

World axes have +Z up; cameras are `coralmeter.io.scene.Camera` with OpenGL camera-to-world
matrices built by a look-at with +Z as the up hint.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING, Callable

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import Camera
from coralmeter.registry import Registry

if TYPE_CHECKING:
    from coralmeter.render.base import RenderConfig

_UP = np.array([0.0, 0.0, 1.0])


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray = _UP) -> np.ndarray:
    """Camera-to-world matrix (OpenGL axes) of a camera at ``eye`` looking at ``target``.

    When the view is (nearly) parallel to ``up``, +Y serves as the up hint instead.

    Shape:
        eye, target, up: (3,).
        returns: (4, 4).
    """
    eye = np.asarray(eye, dtype=np.float64)
    forward = np.asarray(target, dtype=np.float64) - eye
    norm = np.linalg.norm(forward)
    if norm == 0.0:
        raise CoralmeterError("camera eye and target coincide: the camera distance must be positive")
    forward /= norm
    right = np.cross(forward, up)
    if np.linalg.norm(right) < 1e-6:
        right = np.cross(forward, np.array([0.0, 1.0, 0.0]))
    right /= np.linalg.norm(right)
    true_up = np.cross(right, forward)
    matrix = np.eye(4)
    matrix[:3, 0] = right
    matrix[:3, 1] = true_up
    matrix[:3, 2] = -forward
    matrix[:3, 3] = eye
    return matrix


def _spherical(azimuth: np.ndarray, elevation: np.ndarray) -> np.ndarray:
    """Unit vectors from azimuth (about +Z, from +X) and elevation (above the XY plane), radians."""
    return np.stack(
        [np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)], axis=-1
    )


def ring_directions(config: RenderConfig, views: int, rng: np.random.Generator) -> np.ndarray:
    """Evenly spaced azimuths over 360° at one elevation drawn for the coral.

    Shape:
        returns: (views, 3) unit vectors from the coral's centre towards the cameras.
    """
    elevation = np.radians(rng.uniform(*config.elevation_range_deg))
    azimuth = rng.uniform(0.0, 2.0 * np.pi) + 2.0 * np.pi * np.arange(views) / views
    return _spherical(azimuth, np.full(views, elevation))


def section_directions(config: RenderConfig, views: int, rng: np.random.Generator) -> np.ndarray:
    """A near-square grid of directions inside a spherical section (default 80°x80°).

    The section is centred on a random azimuth at ``config.section_elevation_deg``; its
    edges are included, so the views span the whole section.

    Shape:
        returns: (views, 3) unit vectors.
    """
    rows = max(1, int(round(np.sqrt(views))))
    cols = int(np.ceil(views / rows))
    half_span = np.radians(config.section_span_deg) / 2.0
    centre_azimuth = rng.uniform(0.0, 2.0 * np.pi)
    centre_elevation = np.radians(config.section_elevation_deg)
    azimuths = centre_azimuth + (np.linspace(-half_span, half_span, cols) if cols > 1 else np.zeros(1))
    elevations = centre_elevation + (np.linspace(-half_span, half_span, rows) if rows > 1 else np.zeros(1))
    grid_elevation, grid_azimuth = np.meshgrid(elevations, azimuths, indexing="ij")
    return _spherical(grid_azimuth.ravel()[:views], grid_elevation.ravel()[:views])


def sphere_directions(config: RenderConfig, views: int, rng: np.random.Generator) -> np.ndarray:
    """A Fibonacci lattice over the whole sphere, randomly turned about +Z.

    Shape:
        returns: (views, 3) unit vectors.
    """
    index = np.arange(views) + 0.5
    z = 1.0 - 2.0 * index / views
    golden_angle = np.pi * (3.0 - np.sqrt(5.0))
    azimuth = rng.uniform(0.0, 2.0 * np.pi) + golden_angle * index
    return _spherical(azimuth, np.arcsin(z))


@dataclass(frozen=True)
class Layout:
    """A camera layout: its viewing directions and its default number of views."""

    directions: Callable[["RenderConfig", int, np.random.Generator], np.ndarray]
    """``directions(config, views, rng)`` → (views, 3) unit vectors from the colony to the cameras."""
    default_views: int


LAYOUTS: Registry[Layout] = Registry("layout", {
    "ring": Layout(ring_directions, 30),
    "section80": Layout(section_directions, 16),
    "sphere": Layout(sphere_directions, 30),
})
"""Layout name → its directions and default view count."""


def _perpendicular_offset(direction: np.ndarray, radius: float, rng: np.random.Generator) -> np.ndarray:
    """A random vector perpendicular to ``direction``, uniform in a disc of ``radius``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    second = np.cross(direction, first)
    angle = rng.uniform(0.0, 2.0 * np.pi)
    length = radius * np.sqrt(rng.uniform())
    return length * (np.cos(angle) * first + np.sin(angle) * second)


def _angle(first: np.ndarray, second: np.ndarray) -> float:
    cosine = np.dot(first, second) / (np.linalg.norm(first) * np.linalg.norm(second))
    return float(np.arccos(np.clip(cosine, -1.0, 1.0)))


def checked(config: RenderConfig) -> RenderConfig:
    """``config`` after its own checks and a check of its layout's name (the layouts live here).

    Raises:
        CoralmeterError: naming the first bad value and the valid choices.
    """
    LAYOUTS.check(config.layout)
    return config.validate()


def make_cameras(config: RenderConfig, centre: np.ndarray, radius: float, rng: np.random.Generator) -> list[Camera]:
    """Cameras of ``config.layout`` around a bounding sphere, each with the whole sphere in frame
    (for ``config.margin`` >= 1; below it, a close-up, only the sphere shrunk by the margin).

    For each view: a field of view is drawn, the aim point is jittered and the camera
    translated sideways (both perpendicular to the viewing direction), then the distance
    is chosen so that the bounding sphere times ``config.margin`` fits the narrower half
    field of view around the optical axis, allowing for the off-axis centre.

    Args:
        config: the render settings (validated here).
        centre: (3,) bounding sphere centre.
        radius: bounding sphere radius (> 0).
        rng: the coral's random generator.

    Returns:
        One camera per view, principal point at the image centre, square pixels.
    """
    checked(config)
    if not radius > 0:
        raise CoralmeterError(f"the mesh has no extent (bounding radius {radius}): check the mesh file")
    views = config.views if config.views is not None else LAYOUTS[config.layout].default_views
    centre = np.asarray(centre, dtype=np.float64)
    directions = LAYOUTS[config.layout].directions(config, views, rng)
    if config.fov_per == "coral":
        fovs = np.full(views, rng.uniform(*config.fov_range_deg))
    else:
        fovs = rng.uniform(*config.fov_range_deg, size=views)
    aspect = config.width / config.height
    cameras = []
    for direction, fov in zip(directions, fovs):
        half_vertical = np.radians(fov) / 2.0
        half_horizontal = np.arctan(np.tan(half_vertical) * aspect)
        half_fov = min(half_vertical, half_horizontal)
        aim = _perpendicular_offset(direction, config.aim_jitter * radius, rng)
        shift = _perpendicular_offset(direction, config.translation * radius, rng)
        covered = radius * config.margin
        # The off-axis angle shrinks with distance, so the one at the fitting distance without
        # jitter bounds it; the distance found with that bound keeps the sphere in frame.
        distance = covered / np.sin(half_fov)
        off_axis = _angle(aim - distance * direction, -distance * direction - shift)
        distance = covered / np.sin(half_fov - off_axis)
        eye = centre + distance * direction + shift
        matrix = look_at(eye, centre + aim + shift)
        focal = (config.height / 2.0) / np.tan(half_vertical)
        cameras.append(Camera(
            width=config.width, height=config.height, fl_x=float(focal), fl_y=float(focal),
            cx=config.width / 2.0, cy=config.height / 2.0, camera_to_world=matrix,
        ))
    return cameras


def bounding_sphere(vertices: np.ndarray) -> tuple[np.ndarray, float]:
    """A bounding sphere: the bounding box centre and the largest vertex distance from it.

    Shape:
        vertices: (N, 3).
        returns: centre (3,) and radius.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    centre = (vertices.min(axis=0) + vertices.max(axis=0)) / 2.0
    return centre, float(np.sqrt(((vertices - centre) ** 2).sum(axis=1).max()))
