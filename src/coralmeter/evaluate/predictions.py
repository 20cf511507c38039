"""Predictions of a model on a dataset split, their σ calibration and ``predictions.csv``."""

from __future__ import annotations

import csv
import io
import logging
from pathlib import Path
from typing import Any

import numpy as np

from coralmeter.extract.base import PointCloud
from coralmeter.inference import LoadedModel, Prediction, predict_cloud
from coralmeter.inputs import TARGETS, Z_90
from coralmeter.io.atomic import write_text
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import load_scene
from coralmeter.models.descriptors import DescriptorCache
from coralmeter.trust import capture_warnings, result_warnings

log = logging.getLogger(__name__)

PREDICTION_COLUMNS = (["id", "morphology"] + [f"{t}{suffix}" for t in TARGETS for suffix in ("", "_pred", "_std", "_rel_error")]
                      + ["novelty", "shape_novelty", "warnings"])
"""Columns of ``predictions.csv``."""


def prediction_row(record: CoralRecord, prediction: Prediction, warnings: list[dict[str, str]] = (),
                   truth_scale: float = 1.0) -> dict[str, Any]:
    """One coral's ground truth beside its prediction, with the relative errors, the novelty (the
    descriptor distance to the training corals; empty for a model without a σ widening), the
    shape novelty (the embedding distance; empty for a model without an embedding reference) and
    the warning codes.

    Args:
        truth_scale: length of the record's unit in the prediction's units (e.g. cm per
            normalised unit when the prediction is in cm); the truth is scaled by its cube
            (volume) and square (area).
    """
    novelty = prediction.novelty or {}
    distance, seen = novelty.get("descriptor_distance"), novelty.get("embedding_distance")
    row: dict[str, Any] = {"id": record.id, "morphology": record.morphology,
                           "novelty": "" if distance is None else round(distance, 4),
                           "shape_novelty": "" if seen is None else round(seen, 4),
                           "warnings": " ".join(w["code"] for w in warnings)}
    powers = {"volume": 3, "surface_area": 2}
    for target in TARGETS:
        truth = getattr(record, target) * truth_scale ** powers[target]
        predicted = getattr(prediction, target)
        row.update({target: truth, f"{target}_pred": predicted, f"{target}_std": getattr(prediction, f"{target}_std"),
                    f"{target}_rel_error": abs(predicted - truth) / truth})
    return row


def predict_split(model: LoadedModel, dataset_root: str | Path, split: str, calibrated: bool = True,
                  extractor: str | None = None, force: bool = False, progress: bool = False) -> list[dict[str, Any]]:
    """Predict every coral of a split that has points; one :func:`prediction_row` per coral.

    Each cloud is checked against the model's recipe (a user error naming the differing
    fields, or with ``force`` a warning); each row's ``warnings`` holds the codes ``predict``
    would give (:mod:`coralmeter.trust`), and scenes captured otherwise than the training
    scenes are logged. Descriptors are cached in ``corals/<id>/descriptors/``.
    """
    from tqdm.auto import tqdm

    dataset = Dataset(dataset_root).require()
    extractor = extractor or model.recipe.extractor
    rows, shifted, missing = [], [], []
    for record in tqdm(dataset.records(split), desc=f"predict {split}", disable=not progress, unit="coral"):
        path = dataset.points_path(record.id, extractor)
        if not path.is_file():
            missing.append(record.id)
            continue
        cloud = PointCloud.load(path)
        model.recipe.check_cloud(cloud, str(path), force=force)
        scene = load_scene(dataset.scene_dir(record.id))
        differences = model.recipe.scene_differences(scene)
        if differences:
            shifted.append(f"{record.id} ({'; '.join(differences)})")
        warnings = capture_warnings(scene, model.recipe, needs_masks=True)
        prediction = predict_cloud(model, cloud, calibrated=calibrated, scene=scene,
                                   cache=DescriptorCache(dataset.descriptors_path(record.id, extractor)))
        warnings += result_warnings(model.recipe, scene, cloud, prediction, model.calibrated or not calibrated)
        rows.append(prediction_row(record, prediction, warnings))
    if missing and rows:
        log.warning("%d %s corals of %s have no %s points and were skipped, e.g. %s: run 'coralmeter extract' for them",
                    len(missing), split, dataset_root, extractor, missing[0])
    if shifted:
        log.warning("%d of %d scenes were captured otherwise than the model's training scenes, e.g. %s",
                    len(shifted), len(rows), shifted[0])
    return rows


def warning_counts(rows: list[dict[str, Any]]) -> dict[str, int]:
    """How many rows carry each warning code."""
    counts: dict[str, int] = {}
    for row in rows:
        for code in str(row.get("warnings", "")).split():
            counts[code] = counts.get(code, 0) + 1
    return dict(sorted(counts.items()))


def calibration_factors(rows: list[dict[str, Any]]) -> dict[str, float]:
    """One temperature per target: scales σ so that 90 % of validation truths fall in μ ± 1.645σ."""
    factors = {}
    for target in TARGETS:
        z = np.array([abs(r[f"{target}_pred"] - r[target]) / max(r[f"{target}_std"], 1e-12) for r in rows])
        factors[target] = float(np.quantile(z, 0.9) / Z_90) if len(z) else 1.0
    return factors


def write_predictions(path: Path, rows: list[dict[str, Any]], calibration: dict[str, float] | None = None) -> None:
    """predictions.csv (:data:`PREDICTION_COLUMNS`), written atomically; ``calibration`` scales σ."""
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=PREDICTION_COLUMNS, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        out = dict(row)
        if calibration:
            for t in TARGETS:
                out[f"{t}_std"] = row[f"{t}_std"] * calibration[t]
        writer.writerow(out)
    write_text(path, buffer.getvalue())
