"""``coralmeter evaluate``: metrics.json, predictions.csv and plots for one split."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.metrics import MAGNITUDE_THRESHOLDS, regression_metrics
from coralmeter.evaluate.plots import plot_all
from coralmeter.evaluate.predictions import predict_split, warning_counts, write_predictions
from coralmeter.inference import load_model
from coralmeter.inputs import TARGETS
from coralmeter.io.atomic import write_json
from coralmeter.io.dataset import Dataset


def evaluate(dataset_root: str | Path, out: str | Path, checkpoint: str | Path | None = None, split: str = "test",
             extractor: str | None = None, thresholds: dict[str, float] | None = None, plots: bool = True,
             force: bool = False, progress: bool = True) -> dict[str, Any]:
    """Evaluate a checkpoint (default: the shipped model) on a split; return the metrics dict.

    Every cloud is checked against the model's input recipe first.

    Args:
        thresholds: ground-truth magnitudes that split the error histograms (default
            :data:`~coralmeter.evaluate.plots.MAGNITUDE_THRESHOLDS`, the paper's supplement's).
        force: evaluate clouds made otherwise than the model's training clouds (another
            extractor or other options), with a warning.

    Raises:
        CoralmeterError: for a missing dataset or checkpoint, clouds that differ from the
            recipe (without ``force``), or a split without clouds.
    """
    Dataset(dataset_root).require()
    model = load_model(checkpoint)
    extractor = extractor or model.recipe.extractor
    if extractor != model.recipe.extractor and not force:
        raise CoralmeterError(
            f"the model was trained on {model.recipe.extractor!r} clouds, not {extractor!r}: "
            f"pass --force to evaluate anyway"
        )
    rows = predict_split(model, dataset_root, split, extractor=extractor, force=force, progress=progress)
    if not rows:
        which = "corals" if split == "all" else f"{split} corals"
        raise CoralmeterError(f"no {which} in {dataset_root} have {extractor} points: run 'coralmeter extract' first")
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder for the metrics, predictions and plots")
    out.mkdir(parents=True, exist_ok=True)
    metrics: dict[str, Any] = {}
    for target in TARGETS:
        truth = np.array([r[target] for r in rows])
        metrics[target] = regression_metrics(truth, np.array([r[f"{target}_pred"] for r in rows]),
                                             np.array([r[f"{target}_std"] for r in rows]))
    metrics.update(checkpoint=model.source, dataset=str(dataset_root), split=split, extractor=extractor,
                   warnings=warning_counts(rows))
    write_json(out / "metrics.json", metrics)
    write_predictions(out / "predictions.csv", rows)
    if plots:
        plot_all(rows, out, thresholds or MAGNITUDE_THRESHOLDS)
    return metrics
