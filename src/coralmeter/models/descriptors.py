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
:mod:`coralmeter.models.silhouettes`. :data:`GROUPS` names the three groups with their
versions; :func:`model_descriptors` assembles what a model's settings ask for, through a
:class:`DescriptorCache` file keyed by what the values were computed from.
"""

from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable

import numpy as np
from scipy import ndimage
from scipy.spatial import ConvexHull, QhullError, cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.io.atomic import write_json
from coralmeter.io.scene import Scene, load_scene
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
GLOBAL_VERSION = 1
LOCAL_VERSION = 2
_EPS = 1e-6
log = logging.getLogger(__name__)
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


def _compute_global(cloud: PointCloud, scene: Any) -> np.ndarray:
    return cloud_descriptors(cloud.normalized())


def _compute_local_shape(cloud: PointCloud, scene: Any) -> np.ndarray:
    return local_shape_descriptors(cloud.normalized())


def _compute_silhouettes(cloud: PointCloud, scene: Any) -> np.ndarray:
    if scene is None:
        raise CoralmeterError("this model reads the colony's silhouettes: give the scene its cloud came from")
    return silhouette_descriptors(scene, cloud)


@dataclass(frozen=True)
class DescriptorGroup:
    """One group of descriptors: its model-settings flag, its size, its version and how to compute it."""

    setting: str
    """The ``ModelSettings`` flag that switches the group on."""
    size: int
    version: int
    """Bumped whenever the group's definition changes, so that cached values are recomputed."""
    compute: Callable[[PointCloud, Any], np.ndarray]
    reads_scene: bool = False
    """Whether the values depend on the scene's masks and cameras, not only on the cloud."""


GROUPS: dict[str, DescriptorGroup] = {
    "global": DescriptorGroup("descriptors", N_DESCRIPTORS, GLOBAL_VERSION, _compute_global),
    "local_shape": DescriptorGroup("local_shape", N_LOCAL, LOCAL_VERSION, _compute_local_shape),
    "silhouettes": DescriptorGroup("silhouettes", N_SILHOUETTE, SILHOUETTE_VERSION, _compute_silhouettes,
                                   reads_scene=True),
}
"""Descriptor groups by name, in the order a model's descriptor vector concatenates them."""


def descriptor_groups(settings: Any) -> dict[str, int]:
    """The groups (name → version) that a model with these settings reads."""
    return {name: group.version for name, group in GROUPS.items() if getattr(settings, group.setting, False)}


def descriptor_count(settings: Any) -> int:
    """Length of the descriptor vector a model with these settings reads (0 = none)."""
    return sum(GROUPS[name].size for name in descriptor_groups(settings))


def descriptor_key(name: str, cloud: PointCloud, scene: Scene | str | Path | None = None) -> str:
    """What a group's values were computed from: a hash of the group's version, the cloud and
    (for groups that read the scene) the scene's cameras and masks."""
    group = GROUPS[name]
    digest = hashlib.sha256(f"{name}/{group.version}".encode())
    for array in (cloud.points, cloud.confidence, cloud.centre, np.float64(cloud.scale)):
        digest.update(np.ascontiguousarray(array).tobytes())
    if group.reads_scene and scene is not None:
        scene = scene if isinstance(scene, Scene) else load_scene(scene)
        digest.update(json.dumps([frame.camera.camera_to_world.tolist() for frame in scene.frames]).encode())
        for frame in scene.frames:
            digest.update(frame.camera.intrinsics.tobytes())
            if frame.mask_path is not None and frame.mask_path.is_file():
                digest.update(frame.mask_path.read_bytes())
    return digest.hexdigest()


class DescriptorCache:
    """Computed descriptor groups of one cloud, in a JSON file of their own.

    The file maps each group to ``{"key": descriptor_key(...), "values": [...]}``; a value is
    reused only when its key matches, so a changed cloud, scene or group definition is
    recomputed. The extractor's output is never rewritten. ``path=None`` caches nothing.
    """

    def __init__(self, path: str | Path | None):
        self.path = Path(path) if path is not None else None
        self._data: dict[str, Any] | None = None

    def _read(self) -> dict[str, Any]:
        if self._data is None:
            self._data = {}
            if self.path is not None and self.path.is_file():
                try:
                    self._data = json.loads(self.path.read_text())
                except (OSError, ValueError):
                    log.warning("descriptor cache %s is unreadable; recomputing", self.path)
        return self._data

    def get(self, name: str, key: str) -> np.ndarray | None:
        stored = self._read().get(name)
        if isinstance(stored, dict) and stored.get("key") == key and len(stored.get("values", ())) == GROUPS[name].size:
            return np.asarray(stored["values"], dtype=np.float32)
        return None

    def put(self, name: str, key: str, values: np.ndarray) -> None:
        data = self._read()
        data[name] = {"key": key, "values": [float(v) for v in values]}
        if self.path is not None:
            write_json(self.path, data)


def model_descriptors(settings: Any, cloud: PointCloud, scene: Scene | str | Path | None = None,
                      cache: DescriptorCache | None = None) -> np.ndarray | None:
    """The descriptor vector a model with these settings reads, or None when it reads none.

    Args:
        settings: the model settings (``descriptors``, ``local_shape``, ``silhouettes``).
        cloud: the coral's whole cloud, as the model is given it.
        scene: the coral's scene folder or scene (silhouettes: its masks and cameras).
        cache: where computed groups are kept and looked up (None: compute every time).

    Raises:
        CoralmeterError: when the settings ask for silhouettes and no scene is given.
    """
    cache = cache or DescriptorCache(None)
    parts = []
    for name in descriptor_groups(settings):
        group = GROUPS[name]
        if group.reads_scene and scene is None:
            raise CoralmeterError("this model reads the colony's silhouettes: give the scene its cloud came from")
        if group.reads_scene and not isinstance(scene, Scene):
            scene = load_scene(scene)
        key = descriptor_key(name, cloud, scene)
        values = cache.get(name, key)
        if values is None:
            values = np.asarray(group.compute(cloud, scene), dtype=np.float32)
            cache.put(name, key, values)
        parts.append(values)
    return np.concatenate(parts).astype(np.float32) if parts else None
