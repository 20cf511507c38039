"""Point clouds from scenes: the interface every extractor backend implements."""

from __future__ import annotations

import json
import logging
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable, Literal

import numpy as np
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import json_default, save_npz


@dataclass
class PointCloud:
    """A merged point cloud in the scene's own coordinates.

    Attributes:
        points: (N, 3) float32, scene coordinates.
        confidence: (N,) float32, larger = more trusted.
        centre: (3,) float64; ``(points - centre) / scale`` is the normalised cloud
            (bbox max side = 1, centred), the convention of the ground truth.
        scale: robust largest bbox side of the cloud, scene units.
        meta: extractor name, settings, views used, timing, and backend-specific values.
    """

    points: np.ndarray
    confidence: np.ndarray
    centre: np.ndarray
    scale: float
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float32).reshape(-1, 3)
        self.confidence = np.asarray(self.confidence, dtype=np.float32).reshape(-1)
        self.centre = np.asarray(self.centre, dtype=np.float64).reshape(3)
        self.scale = float(self.scale)
        if len(self.points) != len(self.confidence):
            raise ValueError(f"{len(self.points)} points but {len(self.confidence)} confidences")

    def __len__(self) -> int:
        return len(self.points)

    def normalized(self) -> np.ndarray:
        """(N, 3) float32 points in the ground truth's convention."""
        return ((self.points - self.centre) / self.scale).astype(np.float32)

    def features(self) -> np.ndarray:
        """(N, 4) float32 model input: normalised xyz and confidence."""
        return np.c_[self.normalized(), self.confidence].astype(np.float32)

    def save(self, path: str | Path) -> None:
        """Write the ``points/<extractor>.npz`` file (atomically)."""
        save_npz(
            path, points=self.points, confidence=self.confidence, centre=self.centre,
            scale=np.float64(self.scale), meta=np.array(json.dumps(self.meta, default=json_default)),
        )

    @classmethod
    def load(cls, path: str | Path) -> "PointCloud":
        path = Path(path)
        if not path.is_file():
            raise CoralmeterError(f"no point cloud at {path}: run 'coralmeter extract' first")
        redo = "delete it and run 'coralmeter extract' again"
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["meta"])) if "meta" in data else {}
                cloud = cls(points=data["points"], confidence=data["confidence"], centre=data["centre"],
                            scale=float(data["scale"]), meta=meta)
        except KeyError as error:
            raise CoralmeterError(f"{path} lacks {error} of a point cloud: {redo}") from error
        except (OSError, ValueError, EOFError, zipfile.BadZipFile) as error:
            raise CoralmeterError(f"{path} is not a readable point cloud ({type(error).__name__}): {redo}") from error
        if not (np.isfinite(cloud.points).all() and np.isfinite(cloud.confidence).all()
                and np.isfinite(cloud.centre).all() and np.isfinite(cloud.scale) and cloud.scale > 0):
            raise CoralmeterError(f"{path} holds NaN or infinite points, or a scale that is not positive: {redo}")
        return cloud


Extractor = Callable[..., PointCloud]
"""An extractor: ``extractor(scene_dir, options) -> PointCloud`` (options: its dataclass)."""

logger = logging.getLogger(__name__)

SELECTIONS = ("all", "top25")
CONFIDENCE_FLOOR = 0.05
"""Lowest confidence a geometric extractor (depth, carve) gives a point, so that every confidence is positive."""
DOWNSAMPLERS = ("voxel", "random")
RUNTIME_OPTIONS = frozenset({"weights", "repo_id", "device", "chunk_size"})
"""Extractor options that say how an extractor runs, not what it produces: never compared."""


@dataclass
class ExtractOptions:
    """Settings every extractor shares: point selection and the per-scene point cap."""

    selection: Literal["all", "top25"] = "all"
    """Keep all points, or only the 25 % with the highest confidence (the paper's ablation)."""
    max_points: int = 200_000
    """Cap on the points written per scene, to keep files small (0 = no cap). Fixed-count
    subsampling for the model is done at training time, not here."""
    downsample: Literal["voxel", "random"] = "voxel"
    """How the cap is applied: one point (the most confident) per voxel of an adaptive grid,
    which keeps the cloud's extent and evens out its density, or a uniform random subset."""
    seed: int = 0
    """Seed for every random choice of the extractor."""

    def validate(self) -> None:
        """Raise a user error for settings out of range."""
        if self.selection not in SELECTIONS:
            raise CoralmeterError(f"unknown selection {self.selection!r}: choose one of {', '.join(SELECTIONS)}")
        if self.downsample not in DOWNSAMPLERS:
            raise CoralmeterError(f"unknown downsample {self.downsample!r}: choose one of {', '.join(DOWNSAMPLERS)}")
        if self.max_points < 0:
            raise CoralmeterError(f"max_points must be 0 (no cap) or positive, got {self.max_points}")


def robust_bounds(points: np.ndarray, k: int = 8, factor: float = 3.0,
                  sample: int = 100_000, seed: int = 0,
                  confidence: np.ndarray | None = None,
                  min_relative_confidence: float = 0.25) -> tuple[np.ndarray, float, np.ndarray]:
    """Centre and scale of a cloud from the bounding box of its inliers.

    A point is an outlier when the distance to its ``k``-th nearest neighbour exceeds
    ``factor`` times the median of that distance over the cloud: surface samples sit at
    roughly the sampling spacing from their neighbours, while stray points (flying pixels,
    background leaks, far-flung noise) are isolated. The bbox of the inliers is exact
    (min/max, no quantile trim), so clean clouds keep their true extent and a few strays
    cannot stretch it. Neighbours are searched among at most ``sample`` random points, and
    every point is tested against them, so the cost is bounded for large clouds.

    Args:
        points: the cloud.
        k: which neighbour's distance is tested.
        factor: outlier threshold, in multiples of the median k-th neighbour distance.
        sample: size of the reference subset for the neighbour search.
        seed: seed for that subset.
        confidence: per-point confidence; points below ``min_relative_confidence`` times
            the median confidence (an extractor's own flag of an unreliable point, such as a
            flying pixel at a silhouette) do not count towards the box either.
        min_relative_confidence: that threshold.

    Returns:
        centre (3,) float64 (the inlier bbox's midpoint), scale (its largest side) and the
        inlier mask (N,) bool.

    Shape:
        points: (N, 3).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if len(points) == 0:
        raise CoralmeterError("the extracted point cloud is empty: check the scene's masks and depth maps")
    inliers = np.ones(len(points), dtype=bool)
    if len(points) > k + 1:
        rng = np.random.default_rng(seed)
        reference = points if len(points) <= sample else points[rng.choice(len(points), sample, replace=False)]
        # a point of the reference set finds itself first, hence k + 1 neighbours; a sparser
        # reference set spaces all neighbours out alike, which the ratio test does not mind
        distance, _ = cKDTree(reference).query(points, k=k + 1, workers=-1)
        kth = distance[:, -1]
        inliers = kth <= factor * float(np.median(kth))
        if confidence is not None:
            confidence = np.asarray(confidence, dtype=np.float64).reshape(-1)
            inliers &= confidence >= min_relative_confidence * float(np.median(confidence))
        logger.debug("robust bounds: %d of %d points are outliers", (~inliers).sum(), len(points))
        if not inliers.any():
            inliers[:] = True
    lower = points[inliers].min(axis=0)
    upper = points[inliers].max(axis=0)
    scale = float((upper - lower).max())
    if scale <= 0:
        raise CoralmeterError("the extracted point cloud has zero extent: check the scene's cameras and masks")
    return (lower + upper) / 2.0, scale, inliers


def select_points(confidence: np.ndarray, selection: str) -> np.ndarray:
    """Indices of the points kept by ``selection`` ("all", or "top25": the most confident quarter).

    Shape:
        confidence: (N,).
        returns: (M,) int64 indices, M = N or ceil(N / 4).
    """
    if selection not in SELECTIONS:
        raise CoralmeterError(f"unknown selection {selection!r}: choose one of {', '.join(SELECTIONS)}")
    count = len(confidence)
    if selection == "all":
        return np.arange(count)
    keep = int(np.ceil(count / 4))
    return np.sort(np.argsort(-np.asarray(confidence), kind="stable")[:keep])


def downsample(points: np.ndarray, confidence: np.ndarray, max_points: int,
               method: str = "voxel", seed: int = 0) -> np.ndarray:
    """Indices of at most ``max_points`` points (all of them when already under the cap).

    "voxel" keeps the most confident point of each occupied voxel of a grid whose size is
    adapted (a few passes, as occupancy of a surface grows like 1/size²) until the count
    fits; "random" draws a uniform subset.

    Shape:
        points: (N, 3); confidence: (N,); returns: (M,) int64 indices, M <= max_points.
    """
    count = len(points)
    if max_points <= 0 or count <= max_points:
        return np.arange(count)
    rng = np.random.default_rng(seed)
    if method == "random":
        return np.sort(rng.choice(count, max_points, replace=False))
    if method != "voxel":
        raise CoralmeterError(f"unknown downsample {method!r}: choose one of {', '.join(DOWNSAMPLERS)}")
    order = np.argsort(-confidence, kind="stable")
    ordered = points[order].astype(np.float64)
    lower = np.quantile(ordered, 0.001, axis=0)
    upper = np.quantile(ordered, 0.999, axis=0)
    extent = float((upper - lower).max()) or 1.0
    size = extent / np.sqrt(max_points / 6.0)
    # occupancy ~ size**-p with p near 2 for a surface; p is re-estimated after each pass
    exponent = 2.0
    best = None
    previous: tuple[float, int] | None = None
    for _ in range(8):
        cells = np.floor((ordered - ordered.min(axis=0)) / size).astype(np.int64)
        span = cells.max(axis=0) + 1
        keys = (cells[:, 0] * span[1] + cells[:, 1]) * span[2] + cells[:, 2]
        _, first = np.unique(keys, return_index=True)
        if len(first) <= max_points:
            best = first
            if len(first) >= 0.9 * max_points:
                break
        if previous is not None and previous[1] != len(first) and previous[0] != size:
            exponent = float(np.clip(-np.log(previous[1] / len(first)) / np.log(previous[0] / size), 0.5, 3.0))
        previous = (size, len(first))
        size *= (len(first) / (0.95 * max_points)) ** (1.0 / exponent)
    if best is None:
        best = first[np.sort(rng.choice(len(first), max_points, replace=False))]
    return np.sort(order[best])


def finish_cloud(points: np.ndarray, confidence: np.ndarray, options: ExtractOptions,
                 meta: dict[str, Any]) -> PointCloud:
    """Cap, normalise and select: the steps every extractor ends with.

    The robust centre and scale are computed after the cap but before the selection, so
    "top25" clouds share the normalisation of the full cloud.

    Shape:
        points: (N, 3); confidence: (N,).
    """
    points = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    confidence = np.asarray(confidence, dtype=np.float32).reshape(-1)
    if len(points) == 0:
        raise CoralmeterError(f"{meta.get('extractor', 'the extractor')} produced no points: check the scene's masks and depth maps")
    kept = downsample(points, confidence, options.max_points, options.downsample, options.seed)
    points, confidence = points[kept], confidence[kept]
    centre, scale, inliers = robust_bounds(points, seed=options.seed, confidence=confidence)
    chosen = select_points(confidence, options.selection)
    meta = {**meta, "n_points": int(len(chosen)), "n_before_selection": int(len(points)),
            "n_outliers_for_scale": int((~inliers).sum()), "normalization": "inlier bbox (k=8 neighbour ratio test, factor 3; confidence >= 0.25 median)"}
    return PointCloud(points=points[chosen], confidence=confidence[chosen], centre=centre, scale=scale, meta=meta)
