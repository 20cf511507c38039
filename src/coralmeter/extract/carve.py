"""The ``carve`` extractor: the visual hull of the masks, from masks and cameras alone.

The hull is the zero level of a field sampled on a grid: for each view, the signed distance
of a point's projection to the silhouette's boundary (pixels, positive inside), turned into
scene units at the point's depth; the field is the minimum over the views. Views a point
projects outside of (or behind) abstain, so a partial view carves only what it sees; a
point seen by fewer than ``min_views`` views is carved. The grid is refined coarse to fine:
each level re-evaluates only the nodes near the surface of the level before and
interpolates the rest, like an octree. Marching cubes turns the field into a closed mesh
whose volume and area are an upper bound and a geometric baseline for the true ones; its
surface samples are the cloud.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy import ndimage
from skimage.measure import marching_cubes

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import CONFIDENCE_FLOOR, ExtractOptions, PointCloud, finish_cloud
from coralmeter.io.scene import Camera, Frame, load_scene

logger = logging.getLogger(__name__)



@dataclass
class CarveOptions(ExtractOptions):
    """Settings of the ``carve`` extractor."""

    resolution: int = 128
    """Grid cells along the longest side of the hull's bounding box at the finest level."""
    coarse_resolution: int = 32
    """Grid cells at the first level (the finest level is reached by doubling)."""
    min_views: int = 2
    """A point must project inside the frame of at least this many views, or it is carved."""
    silhouette_margin_px: float = 0.5
    """Silhouettes are grown by this many pixels so the hull contains the object despite
    pixelised masks (the true edge lies anywhere between an inside and an outside pixel)."""
    samples: int = 100_000
    """Points sampled on the hull's surface (before the cap of ``max_points``)."""
    rim_tolerance_px: float = 1.5
    """A view supports a hull point when the point projects within this many pixels of that
    view's silhouette boundary (the hull touches the object along such rims)."""
    photo_consistency: bool = False
    """Weigh confidence by colour agreement among the views that see each point (needs RGB)."""
    photo_sigma: float = 0.1
    """Colour standard deviation (RGB in [0, 1]) at which photo-consistency falls to 1/e."""
    photo_min_score: float = 0.0
    """Drop points whose photo-consistency score is below this (0 keeps all)."""

    def validate(self) -> None:
        super().validate()
        if self.coarse_resolution < 4 or self.resolution < self.coarse_resolution:
            raise CoralmeterError(
                f"carve resolution must be at least coarse_resolution >= 4, got {self.resolution} and {self.coarse_resolution}"
            )
        if self.min_views < 1:
            raise CoralmeterError(f"min_views must be at least 1, got {self.min_views}")


def extract_carve(scene_dir: str | Path, options: CarveOptions | None = None) -> PointCloud:
    """Surface samples of a scene's visual hull, with the hull's volume and area in ``meta``.

    Args:
        scene_dir: a scene folder with masks (images too for ``photo_consistency``).
        options: settings; defaults when None.

    Returns:
        the cloud in scene coordinates; ``meta["hull_volume"]`` and ``meta["hull_area"]``
        are in scene units (cubed, squared).

    Raises:
        CoralmeterError: when masks are missing or the silhouettes do not intersect.
    """
    options = options or CarveOptions()
    options.validate()
    started = time.perf_counter()
    scene = load_scene(scene_dir)
    hull = VisualHull([frame.camera for frame in scene.frames], [_load_mask(frame, i) for i, frame in enumerate(scene.frames)],
                      options.silhouette_margin_px, options.min_views)
    mesh = hull.mesh(options.coarse_resolution, options.resolution)
    points, faces = trimesh.sample.sample_surface(mesh, options.samples, seed=options.seed)
    rims, seeing = hull.rim_support(points, options.rim_tolerance_px)
    confidence = CONFIDENCE_FLOOR + (1.0 - CONFIDENCE_FLOOR) * (1.0 - np.exp(-rims / 2.0))
    meta = {
        "extractor": "carve", "settings": asdict(options), "views_used": len(scene.frames),
        "hull_volume": float(mesh.volume), "hull_area": float(mesh.area), "frame": "scene",
        "mean_views_seeing": float(seeing.mean()),
    }
    if options.photo_consistency:
        score = photo_consistency(mesh, points, scene.frames, options.photo_sigma)
        confidence = CONFIDENCE_FLOOR + (confidence - CONFIDENCE_FLOOR) * score
        keep = score >= options.photo_min_score
        meta["photo_consistency"] = {"mean_score": float(score.mean()), "dropped": int((~keep).sum())}
        points, confidence = points[keep], confidence[keep]
    cloud = finish_cloud(points, confidence, options, meta)
    cloud.meta["seconds"] = time.perf_counter() - started
    logger.info("carve: hull volume %.4g, area %.4g, %d points in %.2f s", mesh.volume, mesh.area, len(cloud), cloud.meta["seconds"])
    return cloud


class VisualHull:
    """The silhouette field of a set of calibrated masks.

    Args:
        cameras: one per mask.
        masks: (H, W) bool silhouettes.
        margin_px: silhouettes grow by this many pixels.
        min_views: points seen by fewer views are outside.
    """

    def __init__(self, cameras: list[Camera], masks: list[np.ndarray], margin_px: float = 0.5, min_views: int = 2):
        self.cameras = cameras
        self.min_views = min_views
        self.signed = [_signed_distance(mask) + margin_px for mask in masks]
        self.focal = [0.5 * (camera.fl_x + camera.fl_y) for camera in cameras]
        self.centre, self.half_side = _capture_region(cameras)

    def field(self, points: np.ndarray) -> np.ndarray:
        """Signed distance-like field, scene units: > 0 inside the hull.

        Shape:
            points: (N, 3); returns (N,).
        """
        field = np.full(len(points), np.inf)
        seeing = np.zeros(len(points), dtype=int)
        for camera, signed, focal in zip(self.cameras, self.signed, self.focal):
            sampled, z, inside = self._sample(camera, signed, points)
            field[inside] = np.minimum(field[inside], sampled[inside] * z[inside] / focal)
            seeing += inside
        return np.where(seeing >= self.min_views, field, -2.0 * self.half_side)

    def rim_support(self, points: np.ndarray, tolerance_px: float) -> tuple[np.ndarray, np.ndarray]:
        """Per point: views whose silhouette boundary passes within ``tolerance_px``, and views seeing it.

        Shape:
            points: (N, 3); returns two (N,) int arrays.
        """
        rims = np.zeros(len(points), dtype=int)
        seeing = np.zeros(len(points), dtype=int)
        for camera, signed in zip(self.cameras, self.signed):
            sampled, _, inside = self._sample(camera, signed, points)
            rims += inside & (np.abs(sampled) <= tolerance_px)
            seeing += inside
        return rims, seeing

    def mesh(self, coarse_resolution: int, resolution: int) -> trimesh.Trimesh:
        """Marching-cubes mesh of the hull, closed, outward normals, scene units."""
        lower, upper = self.centre - self.half_side, self.centre + self.half_side
        field, origin, cell = self._refine(lower, upper, coarse_resolution, coarse_resolution)
        inside = np.argwhere(field > -cell)
        if not len(inside):
            raise CoralmeterError("the silhouettes do not intersect: check the scene's cameras and masks")
        lower = origin + (inside.min(axis=0) - 2) * cell
        upper = origin + (inside.max(axis=0) + 2) * cell
        field, origin, cell = self._refine(lower, upper, coarse_resolution, resolution)
        padded = np.pad(field, 1, constant_values=-cell)
        vertices, faces, _, _ = marching_cubes(padded, level=0.0, spacing=(cell, cell, cell))
        mesh = trimesh.Trimesh(vertices + origin - cell, faces, process=True)
        if mesh.volume < 0:
            mesh.invert()
        return mesh

    def _refine(self, lower: np.ndarray, upper: np.ndarray, coarse: int, finest: int) -> tuple[np.ndarray, np.ndarray, float]:
        """Field on a node grid over [lower, upper], coarse to fine; returns field, origin, cell size."""
        side = float((upper - lower).max())
        cells = coarse
        cell = side / cells
        counts = np.maximum(np.ceil((upper - lower) / cell).astype(int), 1)
        origin = (lower + upper) / 2.0 - counts * cell / 2.0
        field = self._evaluate_grid(origin, cell, counts + 1)
        while cells < finest:
            cells *= 2
            cell /= 2.0
            counts = counts * 2
            upsampled = ndimage.zoom(field, [(n + 1) / (n // 2 + 1) for n in counts], order=1, grid_mode=False)
            # only nodes near the coarse surface can change sign; the rest keep interpolated values
            band = np.abs(upsampled) < 2.0 * np.sqrt(3.0) * 2.0 * cell
            nodes = np.argwhere(band)
            upsampled[band] = self.field(origin + nodes * cell)
            field = upsampled
        return field, origin, cell

    def _evaluate_grid(self, origin: np.ndarray, cell: float, shape: np.ndarray) -> np.ndarray:
        axes = [origin[i] + cell * np.arange(shape[i]) for i in range(3)]
        grid = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
        return self.field(grid).reshape(tuple(shape))

    @staticmethod
    def _sample(camera: Camera, signed: np.ndarray, points: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        pixels, z = camera.project(points)
        with np.errstate(invalid="ignore"):
            inside = (z > 0) & (pixels[:, 0] >= 0) & (pixels[:, 1] >= 0) & (pixels[:, 0] <= camera.width) & (pixels[:, 1] <= camera.height)
        sampled = np.zeros(len(points))
        # pixel centres sit at +0.5: map_coordinates indexes them at integers
        coordinates = np.stack([pixels[inside, 1] - 0.5, pixels[inside, 0] - 0.5])
        sampled[inside] = ndimage.map_coordinates(signed, coordinates, order=1, mode="nearest")
        return sampled, z, inside


def photo_consistency(mesh: trimesh.Trimesh, points: np.ndarray, frames: list[Frame], sigma: float) -> np.ndarray:
    """Colour agreement of each hull point among the views that see it, in (0, 1].

    A view sees a point when the first hit of the ray from its camera towards the point
    is the point itself (the hull occludes the rest). Score = exp(-(std / sigma)^2) of
    the RGB values (in [0, 1], std averaged over channels); points seen by fewer than two
    views score 1.

    Shape:
        points: (N, 3); returns (N,).
    """
    intersector = trimesh.ray.ray_pyembree.RayMeshIntersector(mesh)
    total = np.zeros((len(points), 3))
    squares = np.zeros((len(points), 3))
    count = np.zeros(len(points))
    tolerance = 1e-3 * float(mesh.extents.max())
    for frame in frames:
        image = frame.load_image().astype(np.float64) / 255.0
        camera = frame.camera
        origin = camera.position
        offsets = points - origin
        distance = np.linalg.norm(offsets, axis=1)
        directions = offsets / distance[:, None]
        locations, rays, _ = intersector.intersects_location(np.broadcast_to(origin, points.shape), directions, multiple_hits=False)
        first = np.full(len(points), np.inf)
        first[rays] = np.linalg.norm(locations - origin, axis=1)
        pixels, _ = camera.project(points)
        u = np.floor(pixels[:, 0]).astype(int)
        v = np.floor(pixels[:, 1]).astype(int)
        visible = (first >= distance - tolerance) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        colour = image[v[visible], u[visible]]
        total[visible] += colour
        squares[visible] += colour**2
        count += visible
    enough = count >= 2
    score = np.ones(len(points))
    mean = total[enough] / count[enough, None]
    variance = np.maximum(squares[enough] / count[enough, None] - mean**2, 0.0)
    score[enough] = np.exp(-(np.sqrt(variance).mean(axis=1) / sigma) ** 2)
    return score


def _load_mask(frame: Frame, index: int) -> np.ndarray:
    mask = frame.load_mask()
    if mask.shape != (frame.camera.height, frame.camera.width):
        raise CoralmeterError(f"frame {index}: mask {mask.shape} does not match the camera's {(frame.camera.height, frame.camera.width)} (h, w)")
    return mask


def _signed_distance(mask: np.ndarray) -> np.ndarray:
    """Pixels to the silhouette edge (midway between inside and outside pixel centres), > 0 inside."""
    if not mask.any():
        return np.full(mask.shape, -float(max(mask.shape)))
    inside = ndimage.distance_transform_edt(mask)
    outside = ndimage.distance_transform_edt(~mask)
    return np.where(mask, inside - 0.5, 0.5 - outside)


def _capture_region(cameras: list[Camera]) -> tuple[np.ndarray, float]:
    """Centre and half side of a cube that holds what the cameras frame.

    The centre is the point nearest to all optical axes (least squares); the half side is
    the radius of the sphere that the median camera's narrowest field of view covers there.
    """
    system = np.zeros((3, 3))
    rhs = np.zeros(3)
    for camera in cameras:
        projector = np.eye(3) - np.outer(camera.forward, camera.forward)
        system += projector
        rhs += projector @ camera.position
    if len(cameras) >= 2 and np.linalg.matrix_rank(system) == 3:
        centre = np.linalg.solve(system, rhs)
    else:
        distance = np.median([np.linalg.norm(camera.position) for camera in cameras])
        centre = cameras[0].position + cameras[0].forward * distance
    radii = []
    for camera in cameras:
        half_angle = min(np.arctan(camera.width / (2 * camera.fl_x)), np.arctan(camera.height / (2 * camera.fl_y)))
        radii.append(np.linalg.norm(camera.position - centre) * np.sin(half_angle))
    return centre, 1.1 * float(np.median(radii))
