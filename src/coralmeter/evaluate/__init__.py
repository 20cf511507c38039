"""Evaluation: metrics, calibration coverage and plots of a model on a dataset split."""

from coralmeter.evaluate.metrics import MAGNITUDE_THRESHOLDS, regression_metrics


def evaluate(*args, **kwargs):
    """See :func:`coralmeter.evaluate.run.evaluate` (imported lazily: it pulls in matplotlib)."""
    from coralmeter.evaluate.run import evaluate as run

    return run(*args, **kwargs)


__all__ = ["MAGNITUDE_THRESHOLDS", "evaluate", "regression_metrics"]
