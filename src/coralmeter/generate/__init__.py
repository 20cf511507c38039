"""The generate stage: synthetic coral meshes with ground-truth volume and area.

Backends are chosen by name from :data:`GENERATORS`; :func:`generate_dataset` writes a
dataset folder (dataset.json, corals.csv, corals/<id>/mesh.ply), resuming what exists.
"""

from __future__ import annotations

import json
import logging
import time
from dataclasses import asdict
from pathlib import Path

import trimesh

from coralmeter.errors import CoralmeterError, RefusedCoral
from coralmeter.generate.base import Coral, GenerateConfig, Generator
from coralmeter.generate.dataset import CoralTask, coral_id, coral_record, coral_seed, coral_split
from coralmeter.generate.geometry import ground_truth, normalise, scanline_estimates
from coralmeter.io.atomic import atomic_path, write_json
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.parallel import LAUNCHERS, run_tasks
from coralmeter.registry import Registry

log = logging.getLogger(__name__)

GENERATORS: Registry[type[Generator]] = Registry("generator", {
    "procedural": "coralmeter.generate.procedural:ProceduralGenerator",
    "infinigen": "coralmeter.generate.infinigen:InfinigenGenerator",
})
"""Backend name → generator class (imported on first use)."""

__all__ = [
    "GENERATORS", "Coral", "GenerateConfig", "coral_record", "generate_coral", "generate_dataset",
    "ground_truth", "normalise", "scanline_estimates",
]


def _make(task: CoralTask) -> CoralRecord | dict[str, str]:
    """Generate, write (atomically) and describe one coral; an existing mesh is only read.

    A coral its backend refuses (an Infinigen mesh that no repair makes a trustworthy volume)
    comes back as ``{"id", "morphology", "reason"}`` instead of a record, one not started
    because the task's deadline has passed as ``{"id", "skipped": True}``.
    """
    if not task.mesh_path.is_file():
        if task.deadline is not None and time.time() >= task.deadline:
            return {"id": task.coral_id, "skipped": True}
        try:
            coral = GENERATORS[task.generator]().generate(task.seed, task.morphology, task.resolution)
        except RefusedCoral as error:
            return {"id": task.coral_id, "morphology": task.morphology, "reason": str(error)}
        if "repair" in coral.params:  # before the mesh, whose presence marks the coral done
            write_json(task.mesh_path.with_name("repair.json"), coral.params)
        with atomic_path(task.mesh_path) as tmp:
            coral.mesh.export(tmp)
    mesh = trimesh.load(task.mesh_path, process=False)
    return coral_record(mesh, task.coral_id, task.morphology, task.seed, task.split, task.generator)


def generate_dataset(out: Path, config: GenerateConfig, progress: bool = True) -> list[CoralRecord]:
    """Generate ``config.count`` corals into the dataset folder ``out``, resuming what exists.

    Corals whose mesh.ply exists are kept (their rows in corals.csv are reused, or
    recomputed from the mesh), missing ones are generated, and corals.csv is rewritten with
    every row. Rows that other stages added (imported meshes) are kept as they are. Corals a
    backend refuses are listed with the reason in ``refused.json`` and not tried again, unless
    ``config.retry_refused``: a retried coral that is made leaves the list, one refused again gets
    its new reason.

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
    deadline = None if config.max_minutes is None else time.time() + 60.0 * config.max_minutes
    morphologies = tuple(config.morphologies) or generator.morphologies
    dataset = Dataset(out)
    run_only = ("max_minutes", "retry_refused")  # how this run goes, not what the dataset is
    recorded = {k: v for k, v in asdict(config).items() if k not in run_only}
    info = {"generator": recorded | {"morphologies": list(morphologies)}}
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
        CoralTask(dataset.mesh_path(coral_id(index)), coral_id(index), coral_seed(config.seed, index),
              morphologies[index % len(morphologies)], coral_split(config.seed, index), config.generator,
              config.resolution, deadline)
        for index in range(count)
    ]
    dataset.write_info(info)
    refused_path = out / "refused.json"
    refused = {r["id"]: r for r in json.loads(refused_path.read_text())} if refused_path.is_file() else {}
    todo = [task for task in tasks
            if not (task.mesh_path.is_file() and task.coral_id in old_rows)
            and (config.retry_refused or task.coral_id not in refused)]
    if deadline is not None and time.time() >= deadline:  # --max-minutes 0: list the corals made, start no worker
        made = [{"id": task.coral_id, "skipped": True} for task in todo]
    else:
        made = run_tasks(_make, todo, workers=config.workers, launcher=config.launcher, description="generate",
                         log_dir=out / "submitit_logs", progress=progress,
                         fresh_workers=getattr(generator, "fresh_workers", False))
    refused.update({item["id"]: item for item in made if isinstance(item, dict) and "reason" in item})
    for record in made:
        if isinstance(record, CoralRecord):
            refused.pop(record.id, None)
    skipped = sum(1 for item in made if isinstance(item, dict) and item.get("skipped"))
    if skipped:
        log.warning("stopped after --max-minutes %g: %d of %d corals not made yet; run the same command again to "
                    "make them", config.max_minutes, skipped, count)
    if refused:
        write_json(refused_path, sorted(refused.values(), key=lambda item: item["id"]))
        log.warning("%d corals refused by the %s backend (see %s)", len(refused), config.generator, refused_path)
    elif refused_path.is_file():
        refused_path.unlink()  # every coral it listed was made on a retry
    records = {**old_rows, **{record.id: record for record in made if isinstance(record, CoralRecord)}}
    dataset.write_records(records.values())
    return [records[task.coral_id] for task in tasks if task.coral_id in records]


def generate_coral(seed: int, morphology: str, resolution: int = 128, generator: str = "procedural") -> Coral:
    """One coral from the named backend (see ``GENERATORS``)."""
    return _generator(generator).generate(seed, morphology, resolution)


def _generator(name: str) -> Generator:
    return GENERATORS[name]()


def _check(out: Path, config: GenerateConfig) -> Generator:
    """Validate ``config`` and ``out`` before any work; returns the backend."""
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder path (new or an existing dataset)")
    if config.count < 1:
        raise CoralmeterError(f"--count must be at least 1, got {config.count}")
    if config.resolution < 16:
        raise CoralmeterError(f"--resolution must be at least 16 cells, got {config.resolution}")
    if config.max_minutes is not None and not config.max_minutes >= 0:
        raise CoralmeterError(f"--max-minutes must be 0 or more (0: only list the corals made), got {config.max_minutes}")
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
