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
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError

GRIDS = (16, 32, 64, 128)
FILL_GRIDS = (16, 32)
N_DESCRIPTORS = len(GRIDS) + len(FILL_GRIDS) + 2 + 3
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
