"""The generate stage: synthetic coral meshes with ground-truth volume and area."""

from coralmeter.generate.base import GENERATORS, Coral, GenerateConfig
from coralmeter.generate.dataset import coral_record, generate_coral, generate_dataset
from coralmeter.generate.geometry import ground_truth, normalise, scanline_estimates

__all__ = [
    "GENERATORS", "Coral", "GenerateConfig", "coral_record", "generate_coral", "generate_dataset",
    "ground_truth", "normalise", "scanline_estimates",
]
