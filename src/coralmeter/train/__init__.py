"""Training: presets, data, the Lightning module and the run."""

from coralmeter.train.config import PRESETS, ModelSettings, TrainConfig, preset
from coralmeter.train.run import TrainResult, train

__all__ = ["PRESETS", "ModelSettings", "TrainConfig", "TrainResult", "preset", "train"]
