"""Point clouds from scenes: the interface every extractor backend implements."""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import save_npz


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
            scale=np.float64(self.scale), meta=np.array(json.dumps(self.meta, default=_json_default)),
        )

    @classmethod
    def load(cls, path: str | Path) -> "PointCloud":
        path = Path(path)
        if not path.is_file():
            raise CoralmeterError(f"no point cloud at {path}: run 'coralmeter extract' first")
        with np.load(path, allow_pickle=False) as data:
            meta = json.loads(str(data["meta"])) if "meta" in data else {}
            return cls(points=data["points"], confidence=data["confidence"], centre=data["centre"],
                       scale=float(data["scale"]), meta=meta)


def _json_default(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    return str(value)


Extractor = Callable[..., PointCloud]
"""An extractor: ``extractor(scene_dir, **options) -> PointCloud``."""
