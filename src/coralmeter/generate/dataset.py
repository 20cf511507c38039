"""What a generated coral's place in a dataset decides: its id, seed and split, and its row.

Everything about a coral follows from the dataset seed and its index, so a run can be
interrupted and resumed, or extended to a larger count, and the same config always gives
the same bytes (``coralmeter.generate.generate_dataset``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh

from coralmeter.generate.geometry import ground_truth
from coralmeter.io.dataset import CoralRecord

SPLIT_FRACTIONS = (("train", 0.8), ("val", 0.1), ("test", 0.1))
_SEED_STREAM, _SPLIT_STREAM = 0, 1


def coral_id(index: int) -> str:
    """The id of the coral at ``index``: ``coral_000123``."""
    return f"coral_{index:06d}"


def coral_seed(dataset_seed: int, index: int) -> int:
    """The seed of the coral at ``index``, independent of how many corals the dataset has."""
    return int(np.random.SeedSequence(dataset_seed, spawn_key=(_SEED_STREAM, index)).generate_state(1)[0])


def coral_split(dataset_seed: int, index: int) -> str:
    """train / val / test (80 / 10 / 10) for the coral at ``index``, fixed by the dataset seed."""
    draw = np.random.default_rng(np.random.SeedSequence(dataset_seed, spawn_key=(_SPLIT_STREAM, index))).random()
    cumulative = 0.0
    for split, fraction in SPLIT_FRACTIONS:
        cumulative += fraction
        if draw < cumulative:
            return split
    return SPLIT_FRACTIONS[-1][0]


def coral_record(mesh: trimesh.Trimesh, coral_id: str, morphology: str, seed: int, split: str, source: str) -> CoralRecord:
    """The ``corals.csv`` row of a normalised watertight mesh (its ground truth volume and area)."""
    volume, area, extents = ground_truth(mesh)
    return CoralRecord(id=coral_id, morphology=morphology, seed=seed, volume=volume, surface_area=area,
                       extent_x=float(extents[0]), extent_y=float(extents[1]), extent_z=float(extents[2]),
                       source=source, split=split)


@dataclass(frozen=True)
class CoralTask:
    """One coral to make (picklable, for worker processes and submitit)."""

    mesh_path: Path
    coral_id: str
    seed: int
    morphology: str
    split: str
    generator: str
    resolution: int
    deadline: float | None = None
    """Wall-clock time (``time.time()``) after which the coral is not started."""
