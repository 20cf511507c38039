"""Decoder interface: a backbone maps a point cloud to one global feature, a head regresses.

Every backbone takes the model input ``(B, N, C_in)`` with ``C_in`` = 4 (normalised xyz with
bbox max side 1 and centred, then per-point confidence) or 3 (xyz only) and returns a
``(B, embedding_dim)`` global feature. :class:`RegressionHead` turns it into two raw numbers
per cloud, which :class:`coralmeter.models.regressor.CoralRegressor` reads as a log-space mean
and a log-space log variance. Backbones are chosen by name from
``coralmeter.models.BACKBONES``; each class names its config dataclass as ``config_class``.
"""

from __future__ import annotations

from dataclasses import dataclass

from torch import Tensor, nn


@dataclass
class BackboneConfig:
    """Settings shared by every decoder: input, neighbourhood, global feature and head."""

    in_channels: int = 4
    """Input features per point: 4 = xyz + confidence, 3 = xyz only."""
    k: int = 30
    """Neighbours per point in the kNN graph."""
    embedding_dim: int = 1024
    """Size of the per-point embedding that is max-pooled into the global feature."""
    head_hidden: tuple[int, ...] = (512, 128)
    """Hidden widths of the regression MLP after pooling."""
    dropout: float = 0.3
    """Dropout probability after each hidden layer of the regression MLP."""
    negative_slope: float = 0.2
    """Slope of every LeakyReLU for negative inputs."""
    knn_chunk_size: int | None = None
    """Query points per kNN distance block; None picks a size that bounds memory."""

    def __post_init__(self) -> None:
        if self.in_channels not in (3, 4):
            raise ValueError(f"in_channels must be 3 (xyz) or 4 (xyz + confidence), got {self.in_channels}")
        if self.k < 1:
            raise ValueError(f"k must be at least 1, got {self.k}")
        if not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")


class Backbone(nn.Module):
    """A point-cloud encoder with a fixed-size global output.

    Subclasses set ``out_dim`` and implement ``forward``.

    Shape:
        - input: (B, N, C_in)
        - output: (B, out_dim)
    """

    out_dim: int
    config_class: type[BackboneConfig] = BackboneConfig
    """The dataclass of this backbone's settings."""

    def __init__(self, config: BackboneConfig):
        super().__init__()
        self.config = config

    def _check_input(self, x: Tensor) -> None:
        if x.dim() != 3 or x.shape[-1] != self.config.in_channels:
            raise ValueError(f"expected a (B, N, {self.config.in_channels}) point batch, got {tuple(x.shape)}")
        if x.shape[1] < self.config.k:
            raise ValueError(f"a cloud of {x.shape[1]} points is smaller than k = {self.config.k}")


class RegressionHead(nn.Module):
    """MLP from a global feature to raw outputs: (Linear → LeakyReLU → Dropout)* → Linear.

    No normalisation layer: training runs at batch size 1, where batch norm is undefined.

    Args:
        in_dim: size of the global feature.
        hidden: hidden layer widths.
        dropout: dropout probability after each hidden layer.
        negative_slope: LeakyReLU slope.
        out_dim: raw outputs; 2 = (log-space mean, log-space log variance).

    Shape:
        - input: (B, in_dim)
        - output: (B, out_dim)
    """

    def __init__(self, in_dim: int, hidden: tuple[int, ...] = (512, 128), dropout: float = 0.3,
                 negative_slope: float = 0.2, out_dim: int = 2):
        super().__init__()
        layers: list[nn.Module] = []
        width = in_dim
        for size in hidden:
            layers += [nn.Linear(width, size), nn.LeakyReLU(negative_slope), nn.Dropout(dropout)]
            width = size
        layers.append(nn.Linear(width, out_dim))
        self.mlp = nn.Sequential(*layers)

    def forward(self, feature: Tensor) -> Tensor:
        """Raw outputs of the global feature."""
        return self.mlp(feature)
