"""Training: presets, data, the Lightning module and the run."""

from coralmeter.train.config import PRESETS, ModelSettings, TrainConfig, preset


def train(*args, **kwargs):
    """See :func:`coralmeter.train.run.train` (imported lazily: it pulls in Lightning)."""
    from coralmeter.train.run import train as run

    return run(*args, **kwargs)


__all__ = ["PRESETS", "ModelSettings", "TrainConfig", "preset", "train"]
