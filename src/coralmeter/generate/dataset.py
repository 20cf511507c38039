"""Writing a dataset of generated corals: dataset.json, corals.csv and corals/<id>/mesh.ply.

Everything about a coral follows from the dataset seed and its index (its seed, morphology
and split), so a run can be interrupted and resumed, or extended to a larger count, and the
same config always gives the same bytes. Meshes are written atomically: a mesh.ply that
exists is complete, and is kept on the next run.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.generate.base import GENERATORS, Coral, GenerateConfig, Generator
from coralmeter.generate.geometry import ground_truth
from coralmeter.io.atomic import atomic_path
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.parallel import LAUNCHERS, run_tasks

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
class _Task:
    """One coral to make (picklable, for worker processes and submitit)."""

    mesh_path: Path
    coral_id: str
    seed: int
    morphology: str
    split: str
    generator: str
    resolution: int


def _make(task: _Task) -> CoralRecord:
    """Generate, write (atomically) and describe one coral; an existing mesh is only read."""
    if not task.mesh_path.is_file():
        coral = GENERATORS[task.generator]().generate(task.seed, task.morphology, task.resolution)
        with atomic_path(task.mesh_path) as tmp:
            coral.mesh.export(tmp)
    mesh = trimesh.load(task.mesh_path, process=False)
    return coral_record(mesh, task.coral_id, task.morphology, task.seed, task.split, task.generator)


def generate_dataset(out: Path, config: GenerateConfig, progress: bool = True) -> list[CoralRecord]:
    """Generate ``config.count`` corals into the dataset folder ``out``, resuming what exists.

    Corals whose mesh.ply exists are kept (their rows in corals.csv are reused, or
    recomputed from the mesh), missing ones are generated, and corals.csv is rewritten with
    every row. Rows that other stages added (imported meshes) are kept as they are.

    Args:
        out: the dataset folder (created if missing).
        config: what to generate; an existing dataset must have the same seed, generator,
            morphologies and resolution.
        progress: show a progress bar.

    Returns:
        the records of the generated corals, by id.

    Raises:
        CoralmeterError: for a bad config, an ``out`` that is a file, or a config that
            disagrees with the dataset already in ``out``.
    """
    out = Path(out)
    generator = _check(out, config)
    morphologies = tuple(config.morphologies) or generator.morphologies
    dataset = Dataset(out)
    info = {"generator": asdict(config) | {"morphologies": list(morphologies)}}
    previous = dataset.read_info().get("generator")
    count = config.count
    if previous is not None:
        for key in ("seed", "generator", "morphologies", "resolution"):
            if previous.get(key) != info["generator"][key]:
                raise CoralmeterError(
                    f"{out} was generated with {key}={previous.get(key)!r}, not {info['generator'][key]!r}: "
                    f"use the same {key} to resume or extend it, or a new --out folder")
        count = max(count, int(previous["count"]))
        info["generator"]["count"] = count
    old_rows = {r.id: r for r in dataset.records()} if dataset.exists() else {}
    tasks = [
        _Task(dataset.mesh_path(coral_id(index)), coral_id(index), coral_seed(config.seed, index),
              morphologies[index % len(morphologies)], coral_split(config.seed, index), config.generator,
              config.resolution)
        for index in range(count)
    ]
    dataset.write_info(info)
    todo = [task for task in tasks if not (task.mesh_path.is_file() and task.coral_id in old_rows)]
    made = run_tasks(_make, todo, workers=config.workers, launcher=config.launcher, description="generate",
                     log_dir=out / "submitit_logs", progress=progress)
    records = {**old_rows, **{record.id: record for record in made}}
    dataset.write_records(records.values())
    return [records[task.coral_id] for task in tasks]


def generate_coral(seed: int, morphology: str, resolution: int = 128, generator: str = "procedural") -> Coral:
    """One coral from the named backend (see ``GENERATORS``)."""
    return _generator(generator).generate(seed, morphology, resolution)


def _generator(name: str) -> Generator:
    if name not in GENERATORS:
        raise CoralmeterError(f"unknown generator {name!r}: choose one of {', '.join(GENERATORS)}")
    return GENERATORS[name]()


def _check(out: Path, config: GenerateConfig) -> Generator:
    """Validate ``config`` and ``out`` before any work; returns the backend."""
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder path (new or an existing dataset)")
    if config.count < 1:
        raise CoralmeterError(f"--count must be at least 1, got {config.count}")
    if config.resolution < 16:
        raise CoralmeterError(f"--resolution must be at least 16 cells, got {config.resolution}")
    if config.workers < 1:
        raise CoralmeterError(f"--workers must be at least 1, got {config.workers}")
    if config.launcher not in LAUNCHERS:
        raise CoralmeterError(f"unknown launcher {config.launcher!r}: choose one of {', '.join(LAUNCHERS)}")
    generator = _generator(config.generator)
    unknown = [m for m in config.morphologies if m not in generator.morphologies]
    if unknown:
        raise CoralmeterError(
            f"unknown morphology {unknown[0]!r} for generator {config.generator}: choose from {', '.join(generator.morphologies)}")
    return generator
