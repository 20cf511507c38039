"""Training configuration and its named presets (``paper``, ``cpu``, ``tiny``)."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

from coralmeter.inputs import PointSampling
from coralmeter.models.settings import ModelSettings
from coralmeter.registry import Registry


@dataclass
class TrainConfig:
    """Everything that decides a training run; written beside its outputs as config.json."""

    preset: str = "cpu"
    """Name of the preset these values started from."""
    extractor: str = "depth"
    """Which points/<extractor>.npz the model learns from."""
    model: ModelSettings = field(default_factory=ModelSettings)
    sampling: PointSampling = field(default_factory=PointSampling)
    volume_loss: str = "loss5"
    """Hybrid loss preset for volume (the paper's best)."""
    area_loss: str = "loss6"
    """Hybrid loss preset for surface area (the paper's best)."""
    batch_size: int = 1
    """Corals per step."""
    lr: float = 1.6e-4
    """AdamW learning rate."""
    weight_decay: float = 1e-4
    """AdamW weight decay."""
    t_max: int = 60
    """Cosine annealing period, epochs."""
    eta_min: float = 2e-6
    """Cosine annealing floor."""
    max_epochs: int = 650
    """Upper bound on epochs."""
    patience: int = 35
    """Early stopping: epochs without validation improvement."""
    monitor: str = "val_loss"
    """What early stopping and the best checkpoint watch: val_loss (the paper's) or val_mape (the sum
    of the volume and area validation MAPEs; for fine-tunes, where the loss can fall while the error grows)."""
    augment: bool = True
    """Random bbox-preserving symmetries (quarter turns about z, mirror) during training."""
    seed: int = 0
    """Seed of weights and point subsets."""
    num_workers: int = 0
    """DataLoader worker processes."""
    devices: int = 1
    """Processes (CPU) or GPUs; > 1 trains with DDP."""
    num_nodes: int = 1
    """Machines for multi-node DDP."""
    accelerator: str = "auto"
    """Lightning accelerator: auto, cpu or gpu."""
    strategy: str = "auto"
    """Lightning strategy; "ddp" (or "ddp_spawn") for several devices, gloo on CPU."""
    max_time_minutes: float | None = None
    """Stop after this wall time (the best checkpoint so far is kept)."""
    limit_train_batches: int | float = 1.0
    """Lightning's limit on training batches per epoch (tests)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrainConfig":
        data = dict(data)
        model = ModelSettings.from_dict(data.pop("model", {}))
        # 0.3 configs had a second point selection here; selection is the extractor's alone now
        sampling_fields = {f.name for f in dataclasses.fields(PointSampling)}
        sampling = PointSampling(**{k: v for k, v in data.pop("sampling", {}).items() if k in sampling_fields})
        known = {f.name for f in dataclasses.fields(cls)}
        return cls(model=model, sampling=sampling, **{k: v for k, v in data.items() if k in known})


def _paper() -> TrainConfig:
    return TrainConfig(preset="paper", sampling=PointSampling(n_points=40_000, max_stored_points=200_000))


def _cpu() -> TrainConfig:
    # Shrunk so that about 1 000 corals train in under an hour on 2 CPU cores: 512 points,
    # 16 neighbours, half the channels, batches of 16 with a larger learning rate, a 30-epoch
    # cosine schedule, the global descriptors to make up for the sparse point sample, and the
    # local-shape and silhouette descriptors for the thickness of thin parts.
    return TrainConfig(
        preset="cpu",
        model=ModelSettings(k=16, channels=(32, 32, 64, 64, 128), embedding=256, hidden=(256, 64), dropout=0.3,
                            descriptors=True, local_shape=True, silhouettes=True),
        sampling=PointSampling(n_points=512, max_stored_points=40_000),
        batch_size=16, lr=2e-3, weight_decay=1e-4, t_max=30, eta_min=2e-5, max_epochs=30, patience=10,
        max_time_minutes=55.0,
    )


def _tiny() -> TrainConfig:
    return TrainConfig(
        preset="tiny",
        model=ModelSettings(k=8, channels=(8, 8, 16), embedding=32, hidden=(16,), dropout=0.0, descriptors=True,
                            local_shape=True, silhouettes=True),
        sampling=PointSampling(n_points=128, max_stored_points=2_000),
        batch_size=2, lr=1e-3, t_max=2, eta_min=1e-5, max_epochs=2, patience=2,
    )


PRESETS: Registry = Registry("preset", {"paper": _paper, "cpu": _cpu, "tiny": _tiny})
"""Preset name → a function returning a fresh config."""


def preset(name: str) -> TrainConfig:
    """A fresh config for a named preset."""
    return PRESETS[name]()
