"""Training and test sets for the photo path: every rendered coral's photos through ``reconstruct``.

A rendered scene (with RGB images) is stripped to what a camera gives — photos with EXIF focal
lengths — and reconstructed exactly as a user's photos would be. Most corals keep their true
cameras (``--cameras``: the render's transforms.json); a share runs full structure from
motion, so a model trained on the set sees pose errors too. Masks and depth always come from
the photo path's own code. The output is a dataset folder of its own (same ids and ground
truth), resumable: corals with a scene are skipped, refused ones are listed in
``refused.json`` and not retried. Each coral's photos and SfM files go to a scratch folder
``corals/<id>/.reconstruct.<pid>.…`` beside its scene, never to the system's temporary folder:
one that a killed run left (SIGKILL skips every cleanup) is removed by the next run that
completes.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import tempfile
from dataclasses import asdict, replace
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import _clear_stale, write_json
from coralmeter.io.dataset import Dataset
from coralmeter.parallel import run_tasks
from coralmeter.reconstruct.pipeline import ReconstructOptions, reconstruct

logger = logging.getLogger(__name__)

REFUSED_FILE = "refused.json"
SCRATCH_PREFIX = ".reconstruct."
"""Scratch folders are ``{SCRATCH_PREFIX}{pid}.…`` in the coral's folder (``coralmeter.io.atomic``'s naming)."""


@contextlib.contextmanager
def _scratch(coral_dir: Path) -> Iterator[Path]:
    """A scratch folder of this process in ``coral_dir``, removed afterwards (``coral_dir`` too, if left empty)."""
    coral_dir.mkdir(parents=True, exist_ok=True)
    path = Path(tempfile.mkdtemp(prefix=f"{SCRATCH_PREFIX}{os.getpid()}.", dir=coral_dir))
    try:
        yield path
    finally:
        shutil.rmtree(path, ignore_errors=True)
        with contextlib.suppress(OSError):
            coral_dir.rmdir()


def _clear_scratch(coral_dir: Path) -> None:
    """Remove the scratch folders of runs no longer running from ``coral_dir`` (and ``coral_dir``, if left empty).

    Called once the run's own corals are done, for every coral (skipped ones too: a run killed
    between writing a scene and removing its scratch leaves the scratch of a finished coral).
    """
    if not coral_dir.is_dir():
        return
    _clear_stale(coral_dir, SCRATCH_PREFIX)
    with contextlib.suppress(OSError):
        coral_dir.rmdir()


def _reconstruct_task(task: tuple[str, str, ReconstructOptions, bool]) -> dict[str, Any]:
    """Worker: export one rendered scene's photos and reconstruct them; the outcome for the dataset's books."""
    from coralmeter.reconstruct.photos import export_photos

    source_scene, out_scene, options, true_cameras = task
    with _scratch(Path(out_scene).parent) as scratch:
        photos = scratch / "photos"
        export_photos(source_scene, photos)
        if true_cameras:
            options = replace(options, cameras=Path(source_scene) / "transforms.json")
        try:
            report = reconstruct(photos, out_scene, options, scratch=scratch)
        except CoralmeterError as error:
            return {"scene": out_scene, "refused": str(error)}
    return {"scene": out_scene, "used": report["used"], "photos": report["photos"],
            "cameras": "true" if true_cameras else report["cameras"]["mapper"]}


def reconstruct_dataset(source: str | Path, out: str | Path, options: ReconstructOptions | None = None,
                        sfm_share: float = 0.2, split: str = "all", limit: int = 0, seed: int = 0,
                        workers: int = 1, progress: bool = True) -> dict[str, int]:
    """Reconstruct the photos of every rendered coral of ``source`` into the dataset ``out``.

    Args:
        source: a dataset whose scenes were rendered with RGB images.
        out: the photo dataset (created; resumed when it exists).
        options: reconstruct settings (``cameras`` is set per coral for the true-camera share).
        sfm_share: fraction of corals whose cameras come from structure from motion, not the render.
        split: which corals of ``source`` (train, val, test or all).
        limit: at most this many corals (0 = all), the first by id.
        seed: draws which corals run structure from motion.
        workers: local processes.
        progress: show a progress bar.

    Returns:
        Counts: written now, skipped (already there), refused now, refused before.

    Raises:
        CoralmeterError: when ``source`` is not a dataset or its scenes have no RGB images.
    """
    options = (options or ReconstructOptions()).validate()
    if not 0.0 <= sfm_share <= 1.0:
        raise CoralmeterError(f"--sfm-share must lie in [0, 1], got {sfm_share}")
    source_set = Dataset(source).require()
    records = source_set.records(split)
    if limit:
        records = records[:limit]
    if not records:
        raise CoralmeterError(f"{source_set.root} has no corals in split {split!r}")
    target = Dataset(out)
    target.root.mkdir(parents=True, exist_ok=True)
    refused_path = target.root / REFUSED_FILE
    refused = json.loads(refused_path.read_text()) if refused_path.is_file() else {}
    draws = np.random.default_rng(seed).random(len(records))
    tasks, skipped = [], 0
    for record, draw in zip(records, draws):
        scene = source_set.scene_dir(record.id)
        if (target.scene_dir(record.id) / "transforms.json").is_file() or record.id in refused:
            skipped += 1
            continue
        if not (scene / "transforms.json").is_file():
            raise CoralmeterError(f"coral {record.id} has no rendered scene: run 'coralmeter render --dataset {source_set.root}'")
        tasks.append((str(scene), str(target.scene_dir(record.id)), options, bool(draw >= sfm_share)))
    target.write_records(records)
    target.write_info({"photos_of": str(source_set.root), "sfm_share": sfm_share, "seed": seed, "split": split,
                       "reconstruct": json.loads(json.dumps(asdict(options), default=str))})
    outcomes = run_tasks(_reconstruct_task, tasks, workers=workers, description="reconstruct", progress=progress)
    for record in records:
        _clear_scratch(target.coral_dir(record.id))
    newly_refused = {Path(o["scene"]).parent.name: o["refused"] for o in outcomes if "refused" in o}
    if newly_refused:
        refused.update(newly_refused)
        write_json(refused_path, refused)
    kept = [record for record in records if record.id not in refused]
    target.write_records(kept)
    counts = {"written": len(outcomes) - len(newly_refused), "skipped": skipped, "refused": len(newly_refused),
              "refused_before": len(refused) - len(newly_refused)}
    logger.info("photo dataset %s: %s", target.root, counts)
    return counts
