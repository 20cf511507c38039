"""``coralmeter evaluate``: metrics.json, predictions.csv and plots for one split."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.evaluate.plots import plot_all
from coralmeter.inference import load_model
from coralmeter.io.atomic import write_json
from coralmeter.train.data import TARGETS
from coralmeter.train.run import predict_split, repeatable_options, write_predictions

log = logging.getLogger(__name__)


def _warn_on_setting_mismatch(model, dataset_root, split: str, extractor: str) -> None:
    """Warn when the clouds were extracted with other settings (noise) than the model's training clouds."""
    from coralmeter.extract.base import PointCloud
    from coralmeter.io.dataset import Dataset

    dataset = Dataset(dataset_root)
    expected = bool(model.trained_on.get("extractor_options", {}).get("noise", False))
    for record in dataset.records(split):
        path = dataset.points_path(record.id, extractor)
        if path.is_file():
            found = bool(repeatable_options(PointCloud.load(path)).get("noise", False))
            if found != expected:
                log.warning("the model was trained on %s clouds but %s's are %s: expect biased numbers",
                            "noisy" if expected else "clean", dataset_root, "noisy" if found else "clean")
            return


def evaluate(dataset_root: str | Path, out: str | Path, checkpoint: str | Path | None = None, split: str = "test",
             extractor: str | None = None, thresholds: dict[str, float] | None = None, plots: bool = True,
             force: bool = False, progress: bool = True) -> dict[str, Any]:
    """Evaluate a checkpoint (default: the shipped model) on a split; return the metrics dict.

    Args:
        thresholds: ground-truth magnitudes that split the error histograms (the paper's
            supplement uses 0.02 for volume and 2 for area).
        force: evaluate on another extractor's clouds than the model was trained on.
    """
    from coralmeter.io.dataset import Dataset

    Dataset(dataset_root).require()
    model = load_model(checkpoint)
    extractor = extractor or model.config.extractor
    if extractor != model.config.extractor and not force:
        raise CoralmeterError(
            f"the model was trained on {model.config.extractor!r} clouds, not {extractor!r}: "
            f"pass --force to evaluate anyway"
        )
    _warn_on_setting_mismatch(model, dataset_root, split, extractor)
    rows = predict_split(model, dataset_root, split, extractor=extractor, progress=progress)
    if not rows:
        raise CoralmeterError(f"no {split} corals in {dataset_root} have {extractor} points: run 'coralmeter extract' first")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, Any] = {}
    for target in TARGETS:
        truth = np.array([r[target] for r in rows])
        metrics[target] = regression_metrics(truth, np.array([r[f"{target}_pred"] for r in rows]),
                                             np.array([r[f"{target}_std"] for r in rows]))
    metrics.update(checkpoint=model.source, dataset=str(dataset_root), split=split, extractor=extractor)
    write_json(out / "metrics.json", metrics)
    write_predictions(out / "predictions.csv", rows)
    if plots:
        plot_all(rows, out, thresholds or {"volume": 0.02, "surface_area": 2.0})
    return metrics
