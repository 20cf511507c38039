"""The ``extract`` stage: scene folder -> confidence-weighted point cloud.

Backends are chosen by name from :data:`EXTRACTORS`; each has a typed options dataclass in
:data:`EXTRACTOR_OPTIONS` (one docstring line per field, for the CLI).
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import RUNTIME_OPTIONS, ExtractOptions, Extractor, PointCloud
from coralmeter.extract.carve import CarveOptions, extract_carve
from coralmeter.extract.depth import DepthNoise, DepthOptions, extract_depth
from coralmeter.extract.vggt import VGGTOptions, extract_vggt
from coralmeter.io.dataset import Dataset
from coralmeter.parallel import run_tasks
from coralmeter.registry import Registry

logger = logging.getLogger(__name__)

EXTRACTORS: Registry[Extractor] = Registry("extractor", {"depth": extract_depth, "carve": extract_carve,
                                                         "vggt": extract_vggt})
"""Extractor functions by name: ``function(scene_dir, options) -> PointCloud``."""

EXTRACTOR_OPTIONS: Registry[type[ExtractOptions]] = Registry("extractor", {"depth": DepthOptions, "carve": CarveOptions,
                                                                          "vggt": VGGTOptions})
"""Each extractor's options dataclass."""

__all__ = [
    "EXTRACTORS", "EXTRACTOR_OPTIONS", "CarveOptions", "DepthNoise", "DepthOptions", "ExtractOptions", "PointCloud",
    "VGGTOptions", "extract_dataset", "extract_scene", "make_options", "with_defaults",
]


def make_options(extractor: str, options: ExtractOptions | dict[str, Any] | None = None) -> ExtractOptions:
    """The options dataclass of ``extractor`` from an instance, a dict of field values, or None.

    Raises:
        CoralmeterError: for an unknown extractor or option name.
    """
    kind = EXTRACTOR_OPTIONS[EXTRACTORS.check(extractor)]
    if options is None:
        return kind()
    if isinstance(options, kind):
        return options
    if isinstance(options, ExtractOptions):
        raise CoralmeterError(f"{type(options).__name__} given for extractor {extractor!r}: pass {kind.__name__}")
    names = {f.name for f in dataclasses.fields(kind)}
    unknown = sorted(set(options) - names)
    if unknown:
        raise CoralmeterError(f"unknown option(s) {', '.join(unknown)} for extractor {extractor!r}: choose from {', '.join(sorted(names))}")
    values = dict(options)
    if extractor == "depth" and isinstance(values.get("noise_model"), dict):
        values["noise_model"] = DepthNoise(**values["noise_model"])
    return kind(**values)


def extract_scene(scene_dir: str | Path, extractor: str = "depth", **options: Any) -> PointCloud:
    """Extract one scene's point cloud (used by ``predict``).

    Args:
        scene_dir: the scene folder.
        extractor: a name in :data:`EXTRACTORS`.
        **options: fields of the extractor's options dataclass, or ``options=`` an instance.

    Raises:
        CoralmeterError: for a missing or malformed scene, or an unknown extractor/option.
    """
    if not Path(scene_dir).is_dir():
        raise CoralmeterError(f"scene folder {scene_dir} does not exist")
    resolved = make_options(extractor, options.pop("options") if "options" in options else options)
    return EXTRACTORS[extractor](scene_dir, resolved)


def with_defaults(extractor: str, options: dict[str, Any]) -> dict[str, Any]:
    """An extractor's recorded options with those added since they were recorded at their
    defaults (what the extractor did before the option existed); unchanged when they are not
    options of a known extractor."""
    try:
        return dataclasses.asdict(make_options(extractor, options))
    except (CoralmeterError, TypeError):
        return dict(options)


def _settings_differences(path: Path, extractor: str, options: ExtractOptions) -> list[str]:
    """How the settings recorded in an extracted cloud differ from ``options`` ("name: old → new")."""
    recorded = with_defaults(extractor, PointCloud.load(path).meta.get("settings", {}))
    wanted = dataclasses.asdict(options)
    return [f"{name}: {recorded.get(name)!r} → {wanted.get(name)!r}" for name in sorted(set(recorded) | set(wanted))
            if name not in RUNTIME_OPTIONS and recorded.get(name) != wanted.get(name)]


@dataclass
class _Task:
    scene_dir: Path
    out_path: Path
    extractor: str
    options: dict[str, Any]


def _run_task(task: _Task) -> str:
    cloud = extract_scene(task.scene_dir, task.extractor, options=make_options(task.extractor, task.options))
    cloud.save(task.out_path)
    return str(task.out_path)


def extract_dataset(dataset_root: str | Path, extractor: str, workers: int = 1, launcher: str = "local",
                    options: ExtractOptions | dict[str, Any] | None = None, progress: bool = True) -> dict[str, int]:
    """Write ``corals/<id>/points/<extractor>.npz`` for every coral that lacks it.

    Corals that already have the file are skipped; each file is written atomically, so an
    interrupted run leaves only complete files and can simply be run again. A file made with
    other settings is not skipped silently: the run stops and says which settings differ.

    Args:
        dataset_root: the dataset folder.
        extractor: a name in :data:`EXTRACTORS`.
        workers: processes for the local launcher.
        launcher: "local", "slurm" or "submitit-local" (see :func:`coralmeter.parallel.run_tasks`).
        options: the extractor's options (instance or dict of fields); defaults when None.
        progress: show a progress bar.

    Returns:
        ``{"written": n, "skipped": m}``.

    Raises:
        CoralmeterError: for a missing dataset, a coral without a scene, bad options, or clouds
            already there that were made with other settings.
    """
    dataset = Dataset(dataset_root).require()
    resolved = make_options(extractor, options)
    tasks, skipped = [], 0
    for record in dataset.records():
        out_path = dataset.points_path(record.id, extractor)
        if out_path.is_file():
            differences = _settings_differences(out_path, extractor, resolved)
            if differences:
                raise CoralmeterError(
                    f"{out_path} was extracted with other settings ({'; '.join(differences)}): delete the dataset's "
                    f"points/{extractor}.npz files to extract again, or extract into another dataset "
                    f"(benchmarks/subset_dataset.py --link-scenes links the scenes)")
            skipped += 1
            continue
        scene_dir = dataset.scene_dir(record.id)
        if not (scene_dir / "transforms.json").is_file():
            raise CoralmeterError(f"coral {record.id} has no scene at {scene_dir}: run 'coralmeter render --dataset {dataset_root}' first")
        tasks.append(_Task(scene_dir, out_path, extractor, dataclasses.asdict(resolved)))
    logger.info("extract %s: %d corals to do, %d already done", extractor, len(tasks), skipped)
    run_tasks(_run_task, tasks, workers=workers, launcher=launcher, description=f"extract {extractor}", progress=progress)
    return {"written": len(tasks), "skipped": skipped}
