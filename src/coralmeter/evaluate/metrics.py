"""Regression metrics as in the README's data formats (MAPE in percent) plus IQR and σ coverage."""

from __future__ import annotations

import numpy as np

from coralmeter.inputs import Z_90

MAGNITUDE_THRESHOLDS = {"volume": 0.02, "surface_area": 2.0}
"""Ground-truth magnitudes that split the error histograms (the paper's supplement's)."""


def regression_metrics(truth: np.ndarray, predicted: np.ndarray, std: np.ndarray | None = None) -> dict[str, float | None]:
    """MAE, MAPE (mean, median, IQR; %), RMSE, n, and with ``std`` the coverage of μ ± σ and μ ± 1.645σ.

    A ``std`` with NaN or infinite values (a method without σ, such as a geometric baseline)
    gives None for the coverage and the mean σ.

    Shape:
        truth, predicted, std: (n,)
    """
    truth, predicted = np.asarray(truth, float), np.asarray(predicted, float)
    error = predicted - truth
    percent = 100.0 * np.abs(error) / truth
    metrics = {
        "mae": float(np.mean(np.abs(error))),
        "mape_mean": float(np.mean(percent)),
        "mape_median": float(np.median(percent)),
        "mape_iqr": float(np.subtract(*np.percentile(percent, [75, 25]))),
        "rmse": float(np.sqrt(np.mean(error**2))),
        "n": int(len(truth)),
    }
    if std is not None and not np.isfinite(np.asarray(std, float)).all():
        metrics.update(coverage_1sigma=None, coverage_90=None, mean_std_percent=None)
    elif std is not None:
        z = np.abs(error) / np.maximum(np.asarray(std, float), 1e-12)
        metrics["coverage_1sigma"] = float(np.mean(z <= 1.0))
        metrics["coverage_90"] = float(np.mean(z <= Z_90))
        metrics["mean_std_percent"] = float(np.mean(100.0 * np.asarray(std, float) / truth))
    return metrics
