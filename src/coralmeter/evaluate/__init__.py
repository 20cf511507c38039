"""Evaluation: metrics, calibration coverage and plots of a model on a dataset split."""

from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.evaluate.run import evaluate

__all__ = ["evaluate", "regression_metrics"]
