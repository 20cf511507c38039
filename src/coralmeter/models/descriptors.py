"""Global geometric descriptors of a whole normalised cloud, fed to the heads beside the
learned features.

A network that sees 1 024 of a cloud's points cannot resolve the fine surface detail that
dominates a coral's area, nor reliably tell closed from open space. These descriptors are
computed once from *all* of a cloud's points and carry that information as a few numbers:

* occupied-voxel counts at several grid sizes: ``count × h²`` is a box-counting estimate of
  the surface area at scale ``h``, and how it grows with ``1/h`` tells how rough the surface is;
* filled volume: the occupied voxels, closed morphologically (to bridge sampling gaps) and
  with their interior filled, at two coarse grid sizes (coarse, so that a sampled surface
  has no gaps to leak through): a volume estimate from the visible surface;
* the convex hull's volume and area (upper bounds of both targets);
* the three extents of the normalised cloud (the largest is 1).

All are logarithms, so that multiplicative errors are additive for the network.

Two more groups can be switched on: *local shape* (:func:`local_shape_descriptors`: how
thick the cloud's surface is at three neighbourhood sizes, which tells sheets and thin
branches from bulky parts) and the *silhouette* descriptors of
:mod:`coralmeter.models.silhouettes`. Both are stored in the cloud's meta once computed.
:func:`model_descriptors` assembles what a model's settings ask for.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.io.scene import Scene
from coralmeter.models.silhouettes import N_SILHOUETTE, silhouette_descriptors
from coralmeter.models.silhouettes import VERSION as SILHOUETTE_VERSION

GRIDS = (16, 32, 64, 128)
FILL_GRIDS = (16, 32)
N_DESCRIPTORS = len(GRIDS) + len(FILL_GRIDS) + 2 + 3
LOCAL_GRID = 128
"""The cloud is thinned to one point per cell of this grid first, which bounds the work."""
LOCAL_RADII = (0.015, 0.03, 0.05)
LOCAL_MAX_NEIGHBOURS = 384
LOCAL_QUERIES = 3000
THICKNESS_PERCENTILES = (10, 25, 50, 75, 90)
FLATNESS_PERCENTILES = (25, 50, 75)
N_LOCAL = len(LOCAL_RADII) * (len(THICKNESS_PERCENTILES) + len(FLATNESS_PERCENTILES))
LOCAL_VERSION = 2
META_KEY = "descriptors"
"""Key of the descriptor cache in a cloud's meta."""
_EPS = 1e-6
_PAD = 4


def _occupancy(points: np.ndarray, grid: int) -> np.ndarray:
    """Boolean voxel grid over the cube [-0.5, 0.5]³, padded so that closing cannot reach the border."""
    cells = np.clip(((points + 0.5) * grid).astype(np.int64), 0, grid - 1) + _PAD
    occupied = np.zeros((grid + 2 * _PAD,) * 3, dtype=bool)
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    return occupied


def cloud_descriptors(points: np.ndarray, max_points: int = 200_000, seed: int = 0) -> np.ndarray:
    """Descriptors of a normalised cloud (centred, bbox max side ≈ 1).

    Shape:
        points: (N, 3)
        returns: (N_DESCRIPTORS,) float32
    """
    points = np.asarray(points, dtype=np.float64)
    if len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, replace=False)]
    values = []
    for grid in GRIDS:
        h = 1.0 / grid
        values.append(np.log(_occupancy(points, grid).sum() * h * h + _EPS))
    # 26-connected closing: a sampled surface is only closed across voxel diagonals
    structure = ndimage.generate_binary_structure(3, 3)
    for grid in FILL_GRIDS:
        closed = ndimage.binary_closing(_occupancy(points, grid), structure=structure, iterations=2)
        filled = ndimage.binary_fill_holes(closed)
        values.append(np.log(filled.sum() / grid**3 + _EPS))
    try:
        hull = ConvexHull(points[:: max(1, len(points) // 20_000)])
        values += [np.log(hull.volume + _EPS), np.log(hull.area + _EPS)]
    except (QhullError, ValueError):
        values += [np.log(_EPS), np.log(_EPS)]
    extents = np.ptp(points, axis=0) if len(points) else np.zeros(3)
    values += list(np.log(np.maximum(extents, 1e-3)))
    return np.asarray(values, dtype=np.float32)


def local_shape_descriptors(points: np.ndarray, seed: int = 0) -> np.ndarray:
    """How thick and how flat a normalised cloud's surface is locally.

    The cloud is thinned to one point per cell of a ``LOCAL_GRID`` grid; within balls of each
    radius of ``LOCAL_RADII`` around ``LOCAL_QUERIES`` random points, the covariance of the
    points gives the surface's local thickness (the square root of its smallest eigenvalue:
    the spread across the surface, which a thin leaf's two sides and the extractor's noise
    both widen) and flatness (smallest over largest); percentiles of both, at each radius.
    Balls, not k nearest neighbours, so that the values do not depend on how densely the
    capture sampled the surface.

    Shape:
        points: (N, 3)
        returns: (N_LOCAL,) float32
    """
    points = np.asarray(points, dtype=np.float64)
    _, first = np.unique(np.floor(points * LOCAL_GRID).astype(np.int64), axis=0, return_index=True)
    points = points[np.sort(first)]
    if len(points) < 4:
        return np.full(N_LOCAL, np.log(_EPS), dtype=np.float32)
    rng = np.random.default_rng(seed)
    queries = points[rng.choice(len(points), min(LOCAL_QUERIES, len(points)), replace=False)]
    distance, index = cKDTree(points).query(queries, min(LOCAL_MAX_NEIGHBOURS, len(points)))
    values = []
    for radius in LOCAL_RADII:
        weight = (distance <= radius).astype(np.float64)[..., None]
        count = weight.sum(axis=1)
        mean = (points[index] * weight).sum(axis=1) / count
        offset = (points[index] - mean[:, None]) * weight
        eigen = np.linalg.eigvalsh(np.einsum("nki,nkj->nij", offset, offset) / count[..., None])
        enough = count[:, 0] >= 4
        thickness = np.sqrt(np.maximum(eigen[enough, 0], 0.0))
        flatness = thickness / np.sqrt(np.maximum(eigen[enough, 2], _EPS * _EPS))
        if not enough.any():
            thickness = flatness = np.zeros(1)
        values += list(np.percentile(thickness, THICKNESS_PERCENTILES)) + list(np.percentile(flatness, FLATNESS_PERCENTILES))
    return np.log(np.maximum(values, _EPS)).astype(np.float32)


def cached_descriptor(cloud: PointCloud, name: str, version: int, size: int,
                      compute: Callable[[], np.ndarray]) -> np.ndarray:
    """A descriptor group of a cloud: from ``cloud.meta["descriptors"][name]`` when stored there
    at this version, else ``compute()``, then stored there (save the cloud to keep it)."""
    cache = cloud.meta.setdefault(META_KEY, {})
    stored = cache.get(name)
    if isinstance(stored, dict) and stored.get("version") == version and len(stored.get("values", ())) == size:
        return np.asarray(stored["values"], dtype=np.float32)
    values = np.asarray(compute(), dtype=np.float32)
    cache[name] = {"version": version, "values": [float(v) for v in values]}
    return values


def descriptor_count(settings: Any) -> int:
    """Length of the descriptor vector a model with these settings reads (0 = none)."""
    count = N_DESCRIPTORS if getattr(settings, "descriptors", False) else 0
    count += N_LOCAL if getattr(settings, "local_shape", False) else 0
    return count + (N_SILHOUETTE if getattr(settings, "silhouettes", False) else 0)


def model_descriptors(settings: Any, points: np.ndarray, cloud: PointCloud | None = None,
                      scene: Scene | str | Path | None = None) -> np.ndarray | None:
    """The descriptor vector a model with these settings reads, or None when it reads none.

    Args:
        settings: the model settings (``descriptors``, ``local_shape``, ``silhouettes``).
        points: the normalised points the model is given (after its point selection).
        cloud: the coral's cloud (local shape: all its points; silhouettes: the colony's
            depth along each view); computed groups are cached in its meta.
        scene: the coral's scene folder or scene (silhouettes: its masks and cameras).

    Raises:
        CoralmeterError: when the settings ask for silhouettes and no scene is given.
    """
    parts = []
    if getattr(settings, "descriptors", False):
        parts.append(cloud_descriptors(points))
    if getattr(settings, "local_shape", False):
        if cloud is None:
            raise CoralmeterError("this model reads the cloud's local shape: give the whole cloud")
        parts.append(cached_descriptor(cloud, "local_shape", LOCAL_VERSION, N_LOCAL,
                                       lambda: local_shape_descriptors(cloud.normalized())))
    if getattr(settings, "silhouettes", False):
        if cloud is None or scene is None:
            raise CoralmeterError("this model reads the colony's silhouettes: give the scene its cloud came from")
        parts.append(cached_descriptor(cloud, "silhouettes", SILHOUETTE_VERSION, N_SILHOUETTE,
                                       lambda: silhouette_descriptors(scene, cloud)))
    return np.concatenate(parts).astype(np.float32) if parts else None
