"""Training data: point clouds of a dataset's corals with their ground truth."""

from __future__ import annotations

import copy
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.data import Dataset as TorchDataset

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.models.descriptors import META_KEY, model_descriptors

log = logging.getLogger(__name__)

TARGETS = ("volume", "surface_area")


@dataclass
class PointSampling:
    """How a cloud becomes a fixed-size model input."""

    n_points: int = 1024
    """Points drawn per coral per step (a fresh random subset every epoch, as in the paper)."""
    selection: str = "all"
    """"all" points, or "top25": the 25 % with the highest confidence (the paper's ablation)."""
    use_confidence: bool = True
    """Feed confidence as the 4th input feature (else a constant 1)."""
    max_stored_points: int = 60_000
    """Points kept in memory per coral (a fixed random subset of the cloud); bounds RAM."""


def select_points(cloud: PointCloud, selection: str) -> tuple[np.ndarray, np.ndarray]:
    """Normalised points (N, 3) and confidences (N,) after the selection rule."""
    points, confidence = cloud.normalized(), cloud.confidence
    if selection == "top25":
        keep = confidence >= np.quantile(confidence, 0.75)
        points, confidence = points[keep], confidence[keep]
    elif selection != "all":
        raise CoralmeterError(f"unknown point selection {selection!r}: use all or top25")
    return points, confidence


def normalise_confidence(confidence: np.ndarray) -> np.ndarray:
    """Map confidences of any extractor to (0, 1] by dividing by their 99th percentile.

    Extractors differ in range (VGGT's start at 1 and are unbounded; ``depth`` and ``carve``
    lie in (0, 1]); a per-cloud rank-preserving rescale keeps the feature comparable.
    """
    top = float(np.quantile(confidence, 0.99)) if len(confidence) else 1.0
    return np.clip(confidence / max(top, 1e-12), 0.0, 1.0).astype(np.float32)


def cloud_to_input(points: np.ndarray, confidence: np.ndarray, n_points: int, rng: np.random.Generator,
                   use_confidence: bool = True) -> np.ndarray:
    """Draw ``n_points`` (with replacement only when the cloud is smaller) into a (n, 4) array."""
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
    ground truth is unchanged: a safe augmentation.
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


class CoralPointDataset(TorchDataset):
    """Corals of one split with their clouds held in memory.

    Each item is a fresh random subset of the coral's points (and, when ``augment``, a random
    bbox-preserving symmetry), with the normalised ground truth and the descriptors that
    ``model`` asks for (:func:`coralmeter.models.descriptors.model_descriptors`). Silhouette
    descriptors computed here are stored in the cloud's file, so that it happens once.
    """

    def __init__(self, root: str | Path, split: str, extractor: str, sampling: PointSampling,
                 augment: bool = False, seed: int = 0, ids: list[str] | None = None, model: Any = None,
                 progress: bool = False):
        from tqdm.auto import tqdm

        self.dataset = Dataset(root).require()
        records = self.dataset.records(split)
        if ids is not None:
            wanted = set(ids)
            records = [r for r in records if r.id in wanted]
        self.sampling, self.augment, self.seed, self.extractor = sampling, augment, seed, extractor
        self.records: list[CoralRecord] = []
        self.points: list[np.ndarray] = []
        self.confidence: list[np.ndarray] = []
        self.descriptors: list[np.ndarray] = []
        missing = 0
        rng = np.random.default_rng(seed)
        for record in tqdm(records, desc=f"load {split}", unit="coral", disable=not progress):
            path = self.dataset.points_path(record.id, extractor)
            if not path.is_file():
                missing += 1
                continue
            cloud = PointCloud.load(path)
            points, confidence = select_points(cloud, sampling.selection)
            cached = copy.deepcopy(cloud.meta.get(META_KEY))
            values = model_descriptors(model, points, cloud, self.dataset.scene_dir(record.id))
            if values is not None:
                self.descriptors.append(values)
            if cloud.meta.get(META_KEY) != cached:
                cloud.save(path)
            if len(points) > sampling.max_stored_points:
                keep = rng.choice(len(points), sampling.max_stored_points, replace=False)
                points, confidence = points[keep], confidence[keep]
            self.records.append(record)
            self.points.append(points)
            self.confidence.append(normalise_confidence(confidence))
        if missing:
            log.warning("%d corals of split %s have no %s points; skipped", missing, split, extractor)
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.records)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __getitem__(self, index: int) -> dict[str, torch.Tensor | str]:
        rng = np.random.default_rng([self.seed, self.epoch, index])
        features = cloud_to_input(self.points[index], self.confidence[index], self.sampling.n_points, rng,
                                  self.sampling.use_confidence)
        if self.augment:
            features = symmetry_transform(features, int(rng.integers(8)))
        record = self.records[index]
        item = {
            "points": torch.from_numpy(features),
            "volume": torch.tensor(record.volume, dtype=torch.float32),
            "surface_area": torch.tensor(record.surface_area, dtype=torch.float32),
            "id": record.id,
        }
        if self.descriptors:
            item["descriptors"] = torch.from_numpy(self.descriptors[index])
        return item

    def descriptor_stats(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Mean and standard deviation of the descriptors over this split."""
        if not self.descriptors:
            return None
        stacked = np.stack(self.descriptors)
        return stacked.mean(axis=0), stacked.std(axis=0)

    def target_medians(self) -> dict[str, float]:
        """Median of each target: the model's log-space prior."""
        if not self.records:
            raise CoralmeterError("no training corals with points: run generate, render and extract first")
        return {
            "volume": float(np.median([r.volume for r in self.records])),
            "surface_area": float(np.median([r.surface_area for r in self.records])),
        }
