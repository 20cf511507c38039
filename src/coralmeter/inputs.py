"""What a model reads, shared by training, evaluation and prediction: the target names, how a
point cloud becomes a fixed-size input, and the symmetries that keep the ground truth.

Point selection (all points or the most confident quarter) is the extractor's job
(``ExtractOptions.selection``); a model reads every point of the cloud it is given.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud

TARGETS = ("volume", "surface_area")
"""Regressed quantities, in output order."""

Z_90 = 1.6448536269514722
"""μ ± Z_90·σ is the central 90 % interval of a Gaussian."""


@dataclass
class PointSampling:
    """How a cloud becomes a fixed-size model input."""

    n_points: int = 1024
    """Points drawn per coral per step (a fresh random subset every epoch, as in the paper)."""
    use_confidence: bool = True
    """Feed confidence as the 4th input feature (else a constant 1)."""
    max_stored_points: int = 60_000
    """Points kept in memory per coral during training (a fixed random subset of the cloud); bounds RAM."""


def model_points(cloud: PointCloud) -> tuple[np.ndarray, np.ndarray]:
    """Normalised points and confidences in (0, 1] of a cloud, as every model reads them.

    Shape:
        returns: (N, 3) float32, (N,) float32.
    """
    if len(cloud) == 0:
        raise CoralmeterError("the point cloud is empty: check the masks and the extractor's output")
    return cloud.normalized(), normalise_confidence(cloud.confidence)


def normalise_confidence(confidence: np.ndarray) -> np.ndarray:
    """Map confidences of any extractor to (0, 1] by dividing by their 99th percentile.

    Extractors differ in range (VGGT's start at 1 and are unbounded; ``depth`` and ``carve``
    lie in (0, 1]); a per-cloud rank-preserving rescale keeps the feature comparable.
    """
    top = float(np.quantile(confidence, 0.99)) if len(confidence) else 1.0
    return np.clip(confidence / max(top, 1e-12), 0.0, 1.0).astype(np.float32)


def cloud_to_input(points: np.ndarray, confidence: np.ndarray, n_points: int, rng: np.random.Generator,
                   use_confidence: bool = True) -> np.ndarray:
    """Draw ``n_points`` (with replacement only when the cloud is smaller) into a (n, 4) array.

    Shape:
        points: (N, 3); confidence: (N,); returns: (n_points, 4) float32.
    """
    if len(points) == 0:
        raise CoralmeterError("the point cloud is empty: check the masks and the extractor's output")
    index = rng.choice(len(points), size=n_points, replace=len(points) < n_points)
    features = np.empty((n_points, 4), dtype=np.float32)
    features[:, :3] = points[index]
    features[:, 3] = confidence[index] if use_confidence else 1.0
    return features


def symmetry_transform(features: np.ndarray, code: int) -> np.ndarray:
    """Apply one of the 8 transforms (4 quarter turns about z × mirror in x) that keep the bbox.

    These change neither volume, area nor the axis-aligned bounding box, so the normalised
    ground truth is unchanged: a safe augmentation, and the test-time passes of ``predict``.

    Shape:
        features: (N, C ≥ 3); returns: the same shape.
    """
    out = features.copy()
    turns, mirror = code % 4, code // 4
    x, y = out[:, 0].copy(), out[:, 1].copy()
    for _ in range(turns):
        x, y = -y, x
    if mirror:
        x = -x
    out[:, 0], out[:, 1] = x, y
    return out
