"""Geometric baselines: volume and surface area without learning, from the model's own inputs.

Each method reads what the model reads (a coral's ``points/<extractor>.npz`` cloud) and,
where it needs them, the scene's cameras, masks and depth maps. Methods measure in scene
units; :func:`estimate` divides by ``cloud.scale`` cubed and squared, so the answers are in
the normalised units of the ground truth (volume as a fraction of L³, area of L², L the
largest side of the cloud's inlier bounding box), exactly as the model's predictions are.

Methods (:data:`METHODS`):

* ``convex_hull``: the convex hull of the cloud's inlier points (an upper bound on volume).
* ``alpha_shape``: the Delaunay tetrahedra whose circumradius is below α (normalised units);
  volume = their total volume, area = the faces that belong to exactly one kept tetrahedron.
* ``poisson``: Poisson surface reconstruction in Kazhdan's (2005) FFT formulation: PCA
  normals oriented towards the cameras that see each point, splatted on a padded grid and
  smoothed; the indicator solved by FFT, iso-level = its mean at the samples, closed by
  marching cubes.
* ``visual_hull``: the ``carve`` extractor's visual hull of the masks (an upper bound).
* ``tsdf``: depth-aware space carving fused with a truncated signed distance: a voxel is
  free if some view sees it outside the silhouette or in front of the observed depth by more
  than the truncation; near observed surfaces the sign of the mean signed distance decides;
  voxels behind every surface or unseen are kept.

Baselines have no σ: their rows carry NaN standard deviations, for which
:func:`~coralmeter.evaluate.metrics.regression_metrics` reports no coverage.
"""

from __future__ import annotations

import inspect
import logging
import math
import time
from dataclasses import dataclass
from itertools import combinations
from pathlib import Path
from typing import Any, Callable

import numpy as np
import trimesh
from scipy import fft, ndimage
from scipy.spatial import ConvexHull, Delaunay, QhullError, cKDTree
from skimage.measure import marching_cubes

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.extract import extract_scene
from coralmeter.extract.base import PointCloud, downsample, robust_bounds
from coralmeter.inputs import TARGETS
from coralmeter.io.atomic import write_json
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import Camera, Scene, load_scene
from coralmeter.registry import Registry

logger = logging.getLogger(__name__)

ALPHA_GRID: tuple[float, ...] = tuple(float(a) for a in np.geomspace(0.01, 0.5, 12))
"""α values (normalised units) tried by :func:`fit_alpha`."""

SceneLike = Scene | str | Path | None


@dataclass(frozen=True)
class Baseline:
    """A geometric baseline.

    Attributes:
        function: ``function(cloud, scene, **options) -> (volume, area)`` in scene units
            (cubed, squared); its keyword-only parameters are the method's options.
        needs_scene: whether it reads the scene's cameras, masks or depth maps.
    """

    function: Callable[..., tuple[float, float]]
    needs_scene: bool


def inlier_points(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray]:
    """The cloud's points that count towards its scale (the inliers of ``robust_bounds``).

    Returns:
        (M, 3) float64 points in scene units and their (M,) confidences.
    """
    settings = cloud.meta.get("settings") if isinstance(cloud.meta, dict) else None
    seed = int(settings.get("seed", 0)) if isinstance(settings, dict) else 0
    _, _, inliers = robust_bounds(cloud.points, seed=seed, confidence=cloud.confidence)
    return cloud.points[inliers].astype(np.float64), cloud.confidence[inliers]


def _require_scene(scene: SceneLike, method: str) -> Scene:
    if scene is None:
        raise CoralmeterError(f"the {method} baseline needs the coral's scene folder (cameras, masks, depth maps)")
    return scene if isinstance(scene, Scene) else load_scene(scene)


def _closed_surface(field: np.ndarray, level: float, origin: np.ndarray, cell: float) -> tuple[float, float]:
    """Volume and area of the closed marching-cubes surface where ``field`` crosses ``level``.

    The grid is padded by one node below the level on every side, so the surface is closed
    even where the region above the level reaches the grid's edge.

    Args:
        field: node values, larger inside.
        level: the iso-level.
        origin: scene coordinates of node (0, 0, 0).
        cell: node spacing.

    Returns:
        volume and area in scene units.

    Raises:
        CoralmeterError: when no node lies above the level.
    """
    if not np.any(field > level):
        raise CoralmeterError("the reconstruction found no surface: check the cloud and the scene")
    padded = np.pad(field.astype(np.float32), 1, constant_values=min(float(field.min()), level) - 1.0)
    vertices, faces, _, _ = marching_cubes(padded, level=level, spacing=(cell, cell, cell))
    mesh = trimesh.Trimesh(vertices + np.asarray(origin) - cell, faces, process=True)
    return abs(float(mesh.volume)), float(mesh.area)


def convex_hull(cloud: PointCloud, scene: SceneLike = None) -> tuple[float, float]:
    """Volume and area of the convex hull of the cloud's inlier points, scene units.

    Raises:
        CoralmeterError: for fewer than four points or a flat cloud.
    """
    points, _ = inlier_points(cloud)
    if len(points) < 4:
        raise CoralmeterError(f"a convex hull needs at least 4 points, the cloud has {len(points)}")
    try:
        hull = ConvexHull(points)
    except QhullError as error:
        raise CoralmeterError(f"the cloud is flat: no convex hull ({str(error).splitlines()[0]})") from error
    return float(hull.volume), float(hull.area)


class AlphaComplex:
    """The Delaunay tetrahedra of a cloud with their circumradii, for alpha shapes at any α.

    Built once, measured at many α (as :func:`fit_alpha` does).

    Args:
        points: (N, 3) points.
        max_points: larger clouds are thinned to this many points first (one per voxel of an
            adaptive grid, the most confident), as Delaunay's cost grows with the count.
        confidence: (N,) confidences for the thinning (uniform when None).
        seed: seed of the thinning.

    Raises:
        CoralmeterError: for fewer than four points or a flat cloud.
    """

    def __init__(self, points: np.ndarray, max_points: int = 20_000, confidence: np.ndarray | None = None,
                 seed: int = 0):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        confidence = np.ones(len(points), np.float32) if confidence is None else np.asarray(confidence, np.float32)
        points = points[downsample(points.astype(np.float32), confidence, max_points, "voxel", seed)]
        if len(points) < 4:
            raise CoralmeterError(f"an alpha shape needs at least 4 points, the cloud has {len(points)}")
        try:
            simplices = Delaunay(points).simplices
        except QhullError as error:
            raise CoralmeterError(f"the cloud is flat: no tetrahedra ({str(error).splitlines()[0]})") from error
        a, b, c, d = (points[simplices[:, i]] for i in range(4))
        u, v, w = b - a, c - a, d - a
        determinant = np.einsum("ij,ij->i", u, np.cross(v, w))
        numerator = (np.einsum("ij,ij->i", u, u)[:, None] * np.cross(v, w)
                     + np.einsum("ij,ij->i", v, v)[:, None] * np.cross(w, u)
                     + np.einsum("ij,ij->i", w, w)[:, None] * np.cross(u, v))
        with np.errstate(divide="ignore", invalid="ignore"):
            radius = np.linalg.norm(numerator, axis=1) / (2.0 * np.abs(determinant))
        self.points = points
        self.volumes = np.abs(determinant) / 6.0
        self.radii = np.where(np.isfinite(radius), radius, np.inf)
        corners = np.sort(simplices[:, list(combinations(range(4), 3))], axis=2).reshape(-1, 3).astype(np.int64)
        count = len(points)
        keys = (corners[:, 0] * count + corners[:, 1]) * count + corners[:, 2]
        _, first, inverse = np.unique(keys, return_index=True, return_inverse=True)
        self.face_ids = inverse.reshape(-1, 4)
        triangles = points[corners[first]]
        self.face_areas = 0.5 * np.linalg.norm(np.cross(triangles[:, 1] - triangles[:, 0],
                                                        triangles[:, 2] - triangles[:, 0]), axis=1)

    def measure(self, alpha: float) -> tuple[float, float]:
        """Volume and area of the alpha shape: tetrahedra with circumradius below ``alpha``.

        Args:
            alpha: the radius limit, in the units of the points.

        Returns:
            the kept tetrahedra's total volume and the total area of the faces that belong
            to exactly one kept tetrahedron.
        """
        kept = self.radii < alpha
        counts = np.bincount(self.face_ids[kept].ravel(), minlength=len(self.face_areas))
        return float(self.volumes[kept].sum()), float(self.face_areas[counts == 1].sum())


def alpha_shape(cloud: PointCloud, scene: SceneLike = None, *, alpha: float = 0.1,
                max_points: int = 20_000) -> tuple[float, float]:
    """Volume and area of the alpha shape of the cloud's inlier points, scene units.

    Args:
        cloud: the coral's cloud.
        scene: unused.
        alpha: circumradius limit in normalised units (the cloud scaled to largest extent 1).
        max_points: the cloud is thinned to this many points before Delaunay.

    Raises:
        CoralmeterError: for α or ``max_points`` not positive, or a degenerate cloud.
    """
    if not (alpha > 0 and math.isfinite(alpha)):
        raise CoralmeterError(f"alpha must be a positive number (normalised units), got {alpha}")
    if max_points < 4:
        raise CoralmeterError(f"max_points must be at least 4, got {max_points}")
    points, confidence = inlier_points(cloud)
    return AlphaComplex(points, max_points, confidence).measure(alpha * cloud.scale)


def pca_normals(points: np.ndarray, neighbours: int = 16) -> tuple[np.ndarray, np.ndarray]:
    """Unoriented unit normals: the least-variance direction of each point's nearest neighbours.

    Shape:
        points: (N, 3); returns normals (N, 3) and neighbour indices (N, k).
    """
    neighbours = min(neighbours, len(points))
    _, index = cKDTree(points).query(points, k=neighbours, workers=-1)
    index = index.reshape(len(points), -1)
    local = points[index] - points[index].mean(axis=1, keepdims=True)
    covariance = np.einsum("nki,nkj->nij", local, local)
    _, vectors = np.linalg.eigh(covariance)
    return vectors[:, :, 0], index


def orient_normals(points: np.ndarray, normals: np.ndarray, neighbours: np.ndarray, cameras: list[Camera],
                   depths: list[np.ndarray | None], masks: list[np.ndarray | None],
                   tolerance: float = 0.01) -> np.ndarray:
    """Flip each normal towards the cameras that see its point.

    A view sees a point when the point projects into its frame at a depth within
    ``tolerance`` (relative) of the view's depth map there (without a depth map: into its
    mask). Each seeing view votes with the cosine between the normal and the direction to
    the camera, weighted by a Gaussian of the relative depth difference (standard deviation
    a quarter of the tolerance), so that the view a point came from outvotes a view that
    sees the other side of a thin plate nearby. Points no view sees take the orientation of
    their seen neighbours, or point away from the cloud's centroid when none is seen.

    Shape:
        points, normals: (N, 3); neighbours: (N, k) indices; returns (N, 3).
    """
    votes = np.zeros(len(points))
    seen = np.zeros(len(points), dtype=bool)
    for camera, depth, mask in zip(cameras, depths, masks):
        pixels, z = camera.project(points)
        with np.errstate(invalid="ignore"):
            u, v = np.floor(pixels[:, 0]), np.floor(pixels[:, 1])
            inside = (z > 0) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        rows, cols = v[inside].astype(int), u[inside].astype(int)
        visible = np.zeros(len(points), dtype=bool)
        weight = np.ones(len(points))
        if depth is not None:
            observed = depth[rows, cols]
            difference = np.abs(z[inside] - observed) / np.where(observed > 0, observed, np.inf)
            visible[inside] = (observed > 0) & (difference <= tolerance)
            weight[inside] = np.exp(-0.5 * (difference / (0.25 * tolerance)) ** 2)
        else:
            visible[inside] = mask[rows, cols]
        towards = camera.position - points[visible]
        towards /= np.linalg.norm(towards, axis=1, keepdims=True)
        votes[visible] += weight[visible] * np.einsum("ij,ij->i", normals[visible], towards)
        seen |= visible
    oriented = normals * np.where(votes < 0, -1.0, 1.0)[:, None]
    unseen = np.flatnonzero(~seen)
    if len(unseen):
        support = (oriented[neighbours[unseen]] * seen[neighbours[unseen]][..., None]).sum(axis=1)
        outward = points[unseen] - points.mean(axis=0)
        reference = np.where(np.linalg.norm(support, axis=1, keepdims=True) > 0, support, outward)
        flip = np.einsum("ij,ij->i", oriented[unseen], reference) < 0
        oriented[unseen[flip]] *= -1.0
    return oriented


def _splat(points: np.ndarray, values: np.ndarray, origin: np.ndarray, cell: float, shape: tuple[int, ...]) -> np.ndarray:
    """Trilinear splat of per-point vectors onto a node grid.

    Shape:
        points: (N, 3); values: (N, C); returns (C, *shape).
    """
    position = (points - origin) / cell
    base = np.floor(position).astype(np.int64)
    fraction = position - base
    grid = np.zeros((values.shape[1], int(np.prod(shape))))
    for corner in np.ndindex(2, 2, 2):
        offset = np.array(corner)
        weight = np.prod(np.where(offset, fraction, 1.0 - fraction), axis=1)
        flat = np.ravel_multi_index((base + offset).T, shape, mode="clip")
        for channel in range(values.shape[1]):
            grid[channel] += np.bincount(flat, weights=weight * values[:, channel], minlength=grid.shape[1])
    return grid.reshape(values.shape[1], *shape)


def solve_indicator(gradient: np.ndarray, cell: float, sigma: float) -> np.ndarray:
    """The function whose gradient best matches a (Gaussian-smoothed) vector field, by FFT.

    Solves the Poisson equation Δχ = ∇·(G_σ * V) on a periodic grid in the Fourier domain
    (χ̂ = -i k·V̂ Ĝ / |k|²), with zero mean.

    Args:
        gradient: (3, X, Y, Z) vector field on the nodes.
        cell: node spacing.
        sigma: standard deviation of the Gaussian smoothing, same units.

    Returns:
        (X, Y, Z) χ.
    """
    shape = gradient.shape[1:]
    frequencies = [2.0 * np.pi * fft.fftfreq(n, d=cell) for n in shape[:-1]] + [2.0 * np.pi * fft.rfftfreq(shape[-1], d=cell)]
    kx, ky, kz = np.meshgrid(*frequencies, indexing="ij", sparse=True)
    squared = kx**2 + ky**2 + kz**2
    divergence = sum(1j * k * fft.rfftn(gradient[axis], workers=-1) for axis, k in enumerate((kx, ky, kz)))
    with np.errstate(divide="ignore", invalid="ignore"):
        spectrum = np.where(squared > 0, -divergence * np.exp(-0.5 * sigma**2 * squared) / squared, 0.0)
    return fft.irfftn(spectrum, s=shape, workers=-1)


def poisson(cloud: PointCloud, scene: SceneLike = None, *, resolution: int = 128, max_points: int = 30_000,
            neighbours: int = 16, smoothing: float = 1.0) -> tuple[float, float]:
    """Volume and area of a Poisson surface reconstruction of the cloud, scene units.

    The solid is confined to the cloud's inlier bounding box (grown by two cells): where the
    cloud leaves a side unsampled (the underside of a plate no camera sees) the indicator of
    an open surface has no clean inside, and its level set would otherwise grow beyond the
    colony; a warning is logged when the indicator far from the cloud lies above the level.

    Args:
        cloud: the coral's cloud.
        scene: its scene (cameras and depth maps orient the normals).
        resolution: grid cells along the cloud's longest side.
        max_points: the cloud is thinned to this many points (one per voxel), which evens out
            the sampling density.
        neighbours: points per PCA normal.
        smoothing: standard deviation of the Gaussian applied to the normal field, in cells.

    Raises:
        CoralmeterError: for settings out of range, a missing scene, or no surface found.
    """
    if resolution < 8 or max_points < 16 or neighbours < 3 or smoothing < 0:
        raise CoralmeterError(f"poisson needs resolution >= 8, max_points >= 16, neighbours >= 3 and smoothing >= 0, "
                              f"got {resolution}, {max_points}, {neighbours}, {smoothing}")
    scene = _require_scene(scene, "poisson")
    points, confidence = inlier_points(cloud)
    lower, upper = points.min(axis=0), points.max(axis=0)
    points = points[downsample(points.astype(np.float32), confidence, max_points, "voxel")]
    if len(points) < neighbours:
        raise CoralmeterError(f"poisson needs at least {neighbours} points, the cloud has {len(points)}")
    normals, index = pca_normals(points, neighbours)
    frames = scene.frames
    depths = [frame.load_depth() if frame.depth_path is not None else None for frame in frames]
    masks = [frame.load_mask() if depth is None else None for frame, depth in zip(frames, depths)]
    normals = orient_normals(points, normals, index, [frame.camera for frame in frames], depths, masks)
    cell = float((upper - lower).max()) / resolution
    pad = max(8, resolution // 4) * cell
    shape = tuple(fft.next_fast_len(int(n)) for n in np.ceil((upper - lower + 2 * pad) / cell).astype(int) + 1)
    origin = (lower + upper) / 2.0 - (np.array(shape) - 1) * cell / 2.0
    field = _splat(points, -normals, origin, cell, shape)
    indicator = solve_indicator(field, cell, smoothing * cell)
    level = float(ndimage.map_coordinates(indicator, ((points - origin) / cell).T, order=1).mean())
    if float(np.median(indicator[[0, -1]])) > level:
        logger.warning("poisson: the indicator far from the cloud lies above the level at the samples; the cloud is "
                       "probably open (sides no camera sees), so the solid is its bounding box's share above the level")
    inside_box = np.ones(shape, dtype=bool)
    for axis in range(3):
        nodes = origin[axis] + cell * np.arange(shape[axis])
        keep = (nodes >= lower[axis] - 2 * cell) & (nodes <= upper[axis] + 2 * cell)
        inside_box &= keep.reshape([-1 if i == axis else 1 for i in range(3)])
    indicator = np.where(inside_box, indicator, min(float(indicator.min()), level) - 1.0)
    return _closed_surface(indicator, level, origin, cell)


def visual_hull(cloud: PointCloud, scene: SceneLike = None, *, resolution: int = 128) -> tuple[float, float]:
    """Volume and area of the masks' visual hull (the ``carve`` extractor's), scene units.

    Args:
        cloud: the coral's cloud (only its scale is used, by :func:`estimate`).
        scene: its scene.
        resolution: carve's finest grid cells along the hull's longest side.

    Raises:
        CoralmeterError: for a missing scene or masks, or silhouettes that do not intersect.
    """
    scene = _require_scene(scene, "visual_hull")
    hull = extract_scene(scene.root, "carve", resolution=resolution, coarse_resolution=min(32, resolution),
                         samples=2_000)
    return float(hull.meta["hull_volume"]), float(hull.meta["hull_area"])


def tsdf(cloud: PointCloud, scene: SceneLike = None, *, resolution: int = 128, truncation: float = 2.0,
         box_margin: float = 0.05, smoothing: float = 0.5) -> tuple[float, float]:
    """Volume and area of the fused depth maps: space carving with a truncated signed distance.

    The grid spans the cloud's inlier bounding box grown by ``box_margin`` of its largest
    side (and two cells). Per view, a node that projects into the frame is free when it falls
    outside the silhouette (grown by one pixel) or lies in front of the observed depth (the
    nearest of the 3x3 pixels around it) by more than the truncation; within the truncation
    of the observed depth it adds the signed distance ``depth - z`` to its mean. Free nodes are
    outside, nodes with a mean are inside when it is negative (behind the surfaces), and the
    rest (behind every surface, or unseen) are kept. The lightly smoothed field is closed by
    marching cubes; volume and area are that surface's, placed within a cell wherever the
    signed distance is known rather than at whole voxels.

    Args:
        cloud: the coral's (depth) cloud: it sets the grid.
        scene: its scene (masks; depth maps where it has them).
        resolution: grid cells along the longest side of the box.
        truncation: the truncation distance, in cells.
        box_margin: growth of the box, fraction of its largest side.
        smoothing: standard deviation of the Gaussian on the field, in cells (0 = none).

    Raises:
        CoralmeterError: for settings out of range, a missing scene, masks or depth maps of
            the wrong size, or no surface left.
    """
    if resolution < 8 or truncation <= 0 or box_margin < 0 or smoothing < 0:
        raise CoralmeterError(f"tsdf needs resolution >= 8, truncation > 0, box_margin >= 0 and smoothing >= 0, "
                              f"got {resolution}, {truncation}, {box_margin}, {smoothing}")
    scene = _require_scene(scene, "tsdf")
    points, _ = inlier_points(cloud)
    lower, upper = points.min(axis=0), points.max(axis=0)
    side = float((upper - lower).max())
    cell = side / resolution
    pad = box_margin * side + 2.0 * cell
    shape = tuple(int(n) + 1 for n in np.ceil((upper - lower + 2.0 * pad) / cell))
    origin = (lower + upper) / 2.0 - (np.array(shape) - 1) * cell / 2.0
    axes = [(origin[i] + cell * np.arange(shape[i])).astype(np.float32) for i in range(3)]
    nodes = np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1).reshape(-1, 3)
    band = np.float32(truncation * cell)
    alive = np.arange(len(nodes))
    total = np.zeros(len(nodes), np.float32)
    weight = np.zeros(len(nodes), np.float32)
    for frame in scene.frames:
        camera = frame.camera
        silhouette = ndimage.binary_dilation(frame.load_mask(), iterations=1)
        depth = frame.load_depth() if frame.depth_path is not None else None
        pixels, z = camera.project(nodes[alive])
        with np.errstate(invalid="ignore"):
            u, v = np.floor(pixels[:, 0]), np.floor(pixels[:, 1])
            inside = (z > 0) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        rows, cols, z, seen = v[inside].astype(np.intp), u[inside].astype(np.intp), z[inside], alive[inside]
        free = ~silhouette[rows, cols]
        if depth is not None:
            nearest = ndimage.minimum_filter(np.where(depth > 0, depth, np.inf), size=3)[rows, cols]
            observed = depth[rows, cols]
            free |= np.isfinite(nearest) & (z < nearest - band)
            near = ~free & (observed > 0) & (np.abs(observed - z) <= band)
            total[seen[near]] += observed[near] - z[near]
            weight[seen[near]] += 1.0
        carved = np.zeros(len(alive), dtype=bool)
        carved[np.flatnonzero(inside)[free]] = True
        alive = alive[~carved]
    field = np.full(len(nodes), -1.0, np.float32)
    field[alive] = 1.0
    measured = alive[weight[alive] > 0]
    field[measured] = np.clip(-total[measured] / weight[measured] / band, -1.0, 1.0)
    field = field.reshape(shape)
    if smoothing > 0:
        field = ndimage.gaussian_filter(field, smoothing, mode="constant", cval=-1.0)
    return _closed_surface(field, 0.0, origin, cell)


METHODS: Registry[Baseline] = Registry("method", {
    "convex_hull": Baseline(convex_hull, needs_scene=False),
    "alpha_shape": Baseline(alpha_shape, needs_scene=False),
    "poisson": Baseline(poisson, needs_scene=True),
    "visual_hull": Baseline(visual_hull, needs_scene=True),
    "tsdf": Baseline(tsdf, needs_scene=True),
})
"""Baselines by name."""


def method_options(method: str) -> dict[str, Any]:
    """A method's options and their defaults.

    Raises:
        CoralmeterError: for an unknown method.
    """
    parameters = inspect.signature(METHODS[method].function).parameters.values()
    return {p.name: p.default for p in parameters if p.kind is inspect.Parameter.KEYWORD_ONLY}


def resolve_options(method: str, options: dict[str, Any] | None = None) -> dict[str, Any]:
    """Every option of ``method``: the defaults updated by ``options``.

    Raises:
        CoralmeterError: for an unknown method or an option it does not take.
    """
    defaults = method_options(method)
    unknown = sorted(set(options or {}) - set(defaults))
    if unknown:
        choices = ", ".join(defaults) or "none"
        raise CoralmeterError(f"the {method} baseline takes no option {', '.join(unknown)}: its options are {choices}")
    return {**defaults, **(options or {})}


def estimate(method: str, cloud: PointCloud, scene: SceneLike = None, **options: Any) -> tuple[float, float]:
    """One coral's volume and area by a baseline, in normalised units (L³ and L², L = ``cloud.scale``).

    Args:
        method: a name in :data:`METHODS`.
        cloud: the coral's cloud.
        scene: its scene (or scene folder); needed by poisson, visual_hull and tsdf.
        **options: the method's options (see :func:`method_options`).

    Returns:
        (volume, area), normalised.

    Raises:
        CoralmeterError: for an unknown method or option, a missing scene, or a cloud the
            method cannot measure.
    """
    baseline = METHODS[method]
    resolved = resolve_options(method, options)
    if baseline.needs_scene:
        scene = _require_scene(scene, method)
    volume, area = baseline.function(cloud, scene, **resolved)
    return volume / cloud.scale**3, area / cloud.scale**2


def baseline_scene(scene_dir: str | Path, method: str, cloud: PointCloud | None = None,
                   **options: Any) -> tuple[float, float]:
    """A baseline on one scene folder, in normalised units.

    Args:
        scene_dir: the scene folder.
        method: a name in :data:`METHODS`.
        cloud: the scene's cloud; when None the ``depth`` extractor makes it.
        **options: the method's options.

    Returns:
        (volume, area), normalised by the cloud's scale.

    Raises:
        CoralmeterError: for a missing or malformed scene, or as :func:`estimate`.
    """
    METHODS.check(method)
    resolve_options(method, options)
    if cloud is None:
        cloud = extract_scene(scene_dir, "depth")
    return estimate(method, cloud, load_scene(scene_dir), **options)


def _no_clouds(dataset_root: str | Path, split: str, extractor: str) -> CoralmeterError:
    which = "corals" if split == "all" else f"{split} corals"
    return CoralmeterError(f"no {which} in {dataset_root} have {extractor} points: run 'coralmeter extract' first")


def baseline_split(dataset_root: str | Path, split: str, method: str, options: dict[str, Any] | None = None,
                   extractor: str = "depth", progress: bool = True) -> list[dict[str, Any]]:
    """A baseline on every coral of a split that has a cloud; one prediction row per coral.

    Args:
        dataset_root: the dataset folder.
        split: train, val, test or all.
        method: a name in :data:`METHODS`.
        options: the method's options.
        extractor: which clouds (``points/<extractor>.npz``).
        progress: show a progress bar.

    Returns:
        rows of :func:`~coralmeter.evaluate.predictions.prediction_row`, σ columns NaN.

    Raises:
        CoralmeterError: for a missing dataset, an unknown method or option, a split without
            clouds, or a coral the method cannot measure (named).
    """
    from tqdm.auto import tqdm

    from coralmeter.evaluate.predictions import prediction_row
    from coralmeter.inference import Prediction

    dataset = Dataset(dataset_root).require()
    baseline = METHODS[method]
    resolved = resolve_options(method, options)
    records = dataset.records(split)
    present = [record for record in records if dataset.points_path(record.id, extractor).is_file()]
    if not present:
        raise _no_clouds(dataset_root, split, extractor)
    if len(present) < len(records):
        kept = {record.id for record in present}
        missing = [record.id for record in records if record.id not in kept]
        logger.warning("%d %s corals of %s have no %s points and are skipped, e.g. %s: run 'coralmeter extract' for them",
                       len(missing), split, dataset_root, extractor, missing[0])
    rows = []
    for record in tqdm(present, desc=f"{method} {split}", disable=not progress, unit="coral"):
        cloud = PointCloud.load(dataset.points_path(record.id, extractor))
        try:
            volume, area = estimate(method, cloud, dataset.scene_dir(record.id) if baseline.needs_scene else None,
                                    **resolved)
        except CoralmeterError as error:
            raise CoralmeterError(f"coral {record.id}: {error}") from error
        prediction = Prediction(volume=volume, volume_std=math.nan, surface_area=area, surface_area_std=math.nan,
                                n_points=len(cloud))
        rows.append(prediction_row(record, prediction))
    return rows


def fit_alpha(dataset_root: str | Path, split: str = "val", grid: tuple[float, ...] = ALPHA_GRID,
              extractor: str = "depth", max_points: int = 20_000, progress: bool = True) -> dict[str, Any]:
    """Choose the alpha shape's α on a split: the grid value with the lowest mean of volume and area MAPE.

    Each coral's tetrahedra are built once and measured at every α.

    Args:
        dataset_root: the dataset folder.
        split: the split to fit on.
        grid: α values, normalised units.
        extractor: which clouds.
        max_points: the clouds are thinned to this many points before Delaunay.
        progress: show a progress bar.

    Returns:
        ``{"split", "n", "grid", "volume_mape", "surface_area_mape", "score", "alpha"}``; the
        MAPE lists are in percent, one per grid value, and ``score`` is their mean.

    Raises:
        CoralmeterError: for a missing dataset, an empty grid or a split without clouds.
    """
    from tqdm.auto import tqdm

    dataset = Dataset(dataset_root).require()
    grid = tuple(float(a) for a in grid)
    if not grid or not all(a > 0 and math.isfinite(a) for a in grid):
        raise CoralmeterError(f"the alpha grid must hold positive numbers, got {grid}")
    present = [record for record in dataset.records(split) if dataset.points_path(record.id, extractor).is_file()]
    if not present:
        raise _no_clouds(dataset_root, split, extractor)
    errors: dict[str, list[np.ndarray]] = {target: [] for target in TARGETS}
    for record in tqdm(present, desc=f"fit alpha on {split}", disable=not progress, unit="coral"):
        cloud = PointCloud.load(dataset.points_path(record.id, extractor))
        points, confidence = inlier_points(cloud)
        try:
            complex_ = AlphaComplex(points, max_points, confidence)
        except CoralmeterError as error:
            raise CoralmeterError(f"coral {record.id}: {error}") from error
        measured = np.array([complex_.measure(alpha * cloud.scale) for alpha in grid])
        truth = np.array([record.volume, record.surface_area])
        powers = np.array([3.0, 2.0])
        percent = 100.0 * np.abs(measured / cloud.scale**powers - truth) / truth
        for column, target in enumerate(TARGETS):
            errors[target].append(percent[:, column])
    mape = {target: np.mean(errors[target], axis=0) for target in TARGETS}
    score = np.mean([mape[target] for target in TARGETS], axis=0)
    best = int(np.argmin(score))
    return {"split": split, "n": len(errors[TARGETS[0]]), "grid": list(grid),
            **{f"{target}_mape": mape[target].tolist() for target in TARGETS},
            "score": score.tolist(), "alpha": grid[best]}


def run_baseline(dataset_root: str | Path, out: str | Path, method: str, split: str = "test",
                 extractor: str = "depth", options: dict[str, Any] | None = None, fit_on: str | None = None,
                 progress: bool = True) -> dict[str, Any]:
    """``coralmeter baseline``: a baseline on a split, with ``metrics.json`` and ``predictions.csv`` in ``out``.

    The metrics have the layout of ``evaluate``'s (coverage None: baselines have no σ), plus
    the method, its options, the seconds per coral and, with ``fit_on``, the α fit.

    Args:
        dataset_root: the dataset folder.
        out: the output folder.
        method: a name in :data:`METHODS`.
        split: the split to evaluate.
        extractor: which clouds.
        options: the method's options.
        fit_on: alpha_shape only: choose α on this split first (:func:`fit_alpha`).
        progress: show progress bars.

    Returns:
        the metrics dict.

    Raises:
        CoralmeterError: for a missing dataset, an unknown method or option, ``fit_on`` with
            another method or with ``alpha``, ``out`` being a file, or a split without clouds.
    """
    from coralmeter.evaluate.predictions import warning_counts, write_predictions

    Dataset(dataset_root).require()
    METHODS.check(method)
    options = dict(options or {})
    resolve_options(method, options)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder for the metrics and predictions")
    fit = None
    if fit_on is not None:
        if method != "alpha_shape":
            raise CoralmeterError(f"--fit-on chooses the alpha of alpha_shape: it does not apply to {method}")
        if "alpha" in options:
            raise CoralmeterError("give --alpha or --fit-on, not both")
        if fit_on == split:
            logger.warning("alpha is fitted on the evaluated split %s: its errors are optimistic", split)
        fit = fit_alpha(dataset_root, fit_on, extractor=extractor,
                        max_points=options.get("max_points", method_options(method)["max_points"]), progress=progress)
        options["alpha"] = fit["alpha"]
    resolved = resolve_options(method, options)
    started = time.perf_counter()
    rows = baseline_split(dataset_root, split, method, resolved, extractor=extractor, progress=progress)
    seconds = time.perf_counter() - started
    metrics: dict[str, Any] = {}
    for target in TARGETS:
        metrics[target] = regression_metrics(np.array([r[target] for r in rows]), np.array([r[f"{target}_pred"] for r in rows]),
                                             np.array([r[f"{target}_std"] for r in rows]))
    metrics.update(checkpoint=None, dataset=str(dataset_root), split=split, extractor=extractor,
                   warnings=warning_counts(rows), method=method, options=resolved,
                   seconds_per_coral=seconds / len(rows))
    if fit is not None:
        metrics["alpha_fit"] = fit
    out.mkdir(parents=True, exist_ok=True)
    write_predictions(out / "predictions.csv", rows)
    write_json(out / "metrics.json", metrics)
    return metrics
