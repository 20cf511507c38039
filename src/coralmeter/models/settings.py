"""The settings of a coral regressor: which backbone, how large, which descriptor groups."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass
class ModelSettings:
    """Which network and how large."""

    backbone: str = "dgcnn"
    """Decoder architecture: dgcnn (paper), gcn, gin, sage, pointtransformer, pointmlp."""
    k: int = 30
    """Neighbours per point in the kNN graph."""
    channels: tuple[int, ...] = (64, 64, 128, 256, 256)
    """Output channels of the graph blocks."""
    embedding: int = 1024
    """Channels of the per-point embedding before global max pooling."""
    hidden: tuple[int, ...] = (512, 128)
    """Hidden sizes of the regression MLP."""
    dropout: float = 0.3
    """Dropout in the regression MLP."""
    shared_backbone: bool = False
    """One backbone with two heads instead of two separate networks (the paper's choice)."""
    descriptors: bool = False
    """Also feed global geometric descriptors of the whole cloud to the heads (not in the paper)."""
    local_shape: bool = False
    """Also feed local surface thickness and flatness of the whole cloud to the heads (not in the paper).
    The values depend on the extractor's noise as much as on the coral: a model that reads them
    must see clouds with its training clouds' noise (predict repeats it) and is wrong on clean ones."""
    silhouettes: bool = False
    """Also feed silhouette-thickness descriptors of the scene's masks to the heads (not in the paper;
    needs masks at prediction time)."""

    @classmethod
    def from_dict(cls, data: dict) -> "ModelSettings":
        """Settings from their ``dataclasses.asdict`` form (lists back to tuples)."""
        return cls(**{k: tuple(v) if isinstance(v, list) else v for k, v in data.items()})
