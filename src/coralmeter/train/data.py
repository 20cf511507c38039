"""Training data: point clouds of a dataset's corals with their ground truth."""

from __future__ import annotations

import logging
from collections import Counter
from pathlib import Path

import numpy as np
import torch
from torch.utils.data import Dataset as TorchDataset

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inputs import TARGETS, PointSampling, cloud_to_input, model_points, symmetry_transform
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import Scene, load_scene
from coralmeter.models.descriptors import DescriptorCache, model_descriptors
from coralmeter.models.settings import ModelSettings

log = logging.getLogger(__name__)


class CoralPointDataset(TorchDataset):
    """Corals of one split with their clouds held in memory.

    Each item is a fresh random subset of the coral's points (and, when ``augment``, a random
    bbox-preserving symmetry), with the normalised ground truth and the descriptors that
    ``model`` asks for (:func:`coralmeter.models.descriptors.model_descriptors`), cached in
    ``corals/<id>/descriptors/`` so that they are computed once; the clouds are only read.
    ``cloud_meta`` (path, meta) and ``scenes`` keep what the input recipe is made from.
    """

    def __init__(self, root: str | Path, split: str, extractor: str, sampling: PointSampling,
                 augment: bool = False, seed: int = 0, ids: list[str] | None = None,
                 model: ModelSettings | None = None, progress: bool = False):
        from tqdm.auto import tqdm

        self.dataset = Dataset(root).require()
        records = self.dataset.records(split)
        if ids is not None:
            wanted = Counter(ids)
            records = [r for r in records if r.id in wanted]
        self.sampling, self.augment, self.seed, self.extractor = sampling, augment, seed, extractor
        self.records: list[CoralRecord] = []
        self.points: list[np.ndarray] = []
        self.confidence: list[np.ndarray] = []
        self.descriptors: list[np.ndarray] = []
        self.cloud_meta: list[tuple[str, dict]] = []
        self.scenes: list[Scene] = []
        missing = 0
        rng = np.random.default_rng(seed)
        for record in tqdm(records, desc=f"load {split}", unit="coral", disable=not progress):
            path = self.dataset.points_path(record.id, extractor)
            if not path.is_file():
                missing += 1
                continue
            cloud = PointCloud.load(path)
            scene = load_scene(self.dataset.scene_dir(record.id))
            points, confidence = model_points(cloud)
            if model is not None:
                cache = DescriptorCache(self.dataset.descriptors_path(record.id, extractor))
                values = model_descriptors(model, cloud, scene, cache)
                if values is not None:
                    self.descriptors.append(values)
            if len(points) > sampling.max_stored_points:
                keep = rng.choice(len(points), sampling.max_stored_points, replace=False)
                points, confidence = points[keep], confidence[keep]
            self.records.append(record)
            self.points.append(points)
            self.confidence.append(confidence)
            self.cloud_meta.append((str(path), cloud.meta))
            self.scenes.append(scene)
        if missing:
            log.warning("%d corals of split %s have no %s points; skipped", missing, split, extractor)
        # An id listed n times is drawn n times an epoch (each time with its own points): oversampling.
        self.order = [k for k, r in enumerate(self.records) for _ in range(wanted[r.id] if ids is not None else 1)]
        self.epoch = 0

    def __len__(self) -> int:
        return len(self.order)

    def set_epoch(self, epoch: int) -> None:
        self.epoch = epoch

    def __getitem__(self, index: int) -> dict[str, torch.Tensor | str]:
        rng = np.random.default_rng([self.seed, self.epoch, index])
        index = self.order[index]
        features = cloud_to_input(self.points[index], self.confidence[index], self.sampling.n_points, rng,
                                  self.sampling.use_confidence)
        if self.augment:
            features = symmetry_transform(features, int(rng.integers(8)))
        record = self.records[index]
        item = {
            "points": torch.from_numpy(features),
            **{target: torch.tensor(getattr(record, target), dtype=torch.float32) for target in TARGETS},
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
        return {target: float(np.median([getattr(r, target) for r in self.records])) for target in TARGETS}
