"""Silhouette-thickness descriptors: how thick a colony's parts are, read from its masks.

A cloud fused from learned point maps carries each view's depth errors as a shell around the
surface, about as thick as a branch or a leaf, so a network that sees the cloud cannot
measure how thick the thin parts are — and the volume of a branching, foliose or tabular
colony is its surface times that thickness. The masks carry it without that noise: in each
view, the distance transform of the silhouette is, at its ridge, the half width of the
part seen there, and its integral over the silhouette grows like the colony's volume
(for a tube seen side-on it is r²L against the volume πr²L).

Each view's pixel size comes from the cameras and the cloud: the median camera-space depth of
the cloud's points over the focal length, divided by the cloud's scale, so that every
length is in the normalised units of the ground truth (bbox max side = 1). The cloud must
therefore be in the scene's frame (depth and carve always; vggt with align_to_scene).

Per view: projected area A, V₁ = ∫ d dA and V₂ = ∫ d² dA (d the distance to the
silhouette's edge) and percentiles of d on the ridge; then over the views: mean, largest
and smallest of A and V₁, percentiles of the ridge widths (mean, smallest and median over
the views), and the ratios V₁/A, V₂/A. All logarithms, as the other descriptors.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
from scipy import ndimage

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.io.scene import Scene, load_scene

log = logging.getLogger(__name__)

VERSION = 1
"""Bumped whenever the descriptors' definition changes, so that cached values are recomputed."""
RIDGE_PERCENTILES = (10, 25, 50, 75, 90)
N_SILHOUETTE = 7 + 3 * len(RIDGE_PERCENTILES) + 4
_DEPTH_SAMPLE = 10_000
_MIN_PIXELS = 10
_EPS = 1e-6


def view_statistics(mask: np.ndarray, pixel_size: float) -> np.ndarray | None:
    """A, V₁, V₂ and the ridge-width percentiles of one silhouette, or None when it is (nearly) empty.

    Args:
        mask: (H, W) bool silhouette.
        pixel_size: side of one pixel at the colony, in normalised units.

    Returns:
        (3 + len(RIDGE_PERCENTILES),) float64.
    """
    if mask.sum() < _MIN_PIXELS:
        return None
    # pad with background, so that a colony cut by the image border still ends there
    distance = ndimage.distance_transform_edt(np.pad(mask, 1))[1:-1, 1:-1] * pixel_size
    inside = distance[mask]
    pixel_area = pixel_size * pixel_size
    ridge = mask & (distance >= ndimage.maximum_filter(distance, size=3)) & (distance > pixel_size)
    widths = np.percentile(distance[ridge], RIDGE_PERCENTILES) if ridge.any() else np.zeros(len(RIDGE_PERCENTILES))
    return np.r_[mask.sum() * pixel_area, inside.sum() * pixel_area, (inside * inside).sum() * pixel_area, widths]


def silhouette_descriptors(scene: Scene | str | Path, cloud: PointCloud, seed: int = 0) -> np.ndarray:
    """The silhouette descriptors of a scene's masks, in the units of ``cloud``'s normalisation.

    Raises:
        CoralmeterError: when the scene has no masks, no view sees the colony, or the cloud is
            not in the scene's frame.

    Shape:
        returns: (N_SILHOUETTE,) float32
    """
    frame = str(cloud.meta.get("frame", "scene"))
    if not frame.startswith("scene"):
        raise CoralmeterError(f"the cloud is in {frame}, not the scene's frame, and this model reads the colony's "
                              "silhouettes: extract it aligned to the scene's cameras (vggt: align_to_scene)")
    scene = scene if isinstance(scene, Scene) else load_scene(scene)
    if not len(cloud):
        raise CoralmeterError("the cloud is empty: silhouette descriptors need its depth along each view")
    points = cloud.points.astype(np.float64)
    if len(points) > _DEPTH_SAMPLE:
        points = points[np.random.default_rng(seed).choice(len(points), _DEPTH_SAMPLE, replace=False)]
    stats = []
    for index, frame in enumerate(scene.frames):
        if frame.mask_path is None:
            raise CoralmeterError(f"{scene.root}: frame {index} has no mask, and this model reads the colony's "
                                  "silhouettes: add masks (mask_path) to transforms.json")
        camera = frame.camera
        world_to_camera = camera.world_to_camera
        depth = -(points @ world_to_camera[:3, :3].T + world_to_camera[:3, 3])[:, 2]
        median = float(np.median(depth))
        if not median > 0:
            continue
        pixel_size = median / np.sqrt(camera.fl_x * camera.fl_y) / cloud.scale
        values = view_statistics(frame.load_mask(), pixel_size)
        if values is not None:
            stats.append(values)
    if not stats:
        raise CoralmeterError(f"{scene.root}: no view's mask shows the colony in front of the camera: "
                              "check the masks and that the cloud is in the scene's frame")
    stats = np.array(stats)
    area, first, second, widths = stats[:, 0], stats[:, 1], stats[:, 2], stats[:, 3:]
    values = np.r_[
        area.mean(), area.max(), area.min(), first.mean(), first.max(), first.min(), np.median(first / area),
        widths.mean(axis=0), widths.min(axis=0), np.median(widths, axis=0),
        second.mean(), second.min(), np.median(second / area), np.min(first / area),
    ]
    return np.log(np.maximum(values, _EPS)).astype(np.float32)
