"""A compact PointMLP-style decoder (Ma et al. 2022): residual MLPs on geometric-affine kNN groups.

Each stage picks anchor points, groups the ``k`` nearest points of the previous level around
each anchor, normalises the group with PointMLP's geometric affine module, applies a
residual MLP per neighbour, max-pools the group and applies a residual MLP per anchor.
Anchors are every ``stride``-th point instead of farthest-point samples: the model input is
already a random subsample of the cloud, so this is a uniform random subset, and it needs
neither torch-cluster nor a sequential sampling loop. Layer norm replaces PointMLP's batch
norm, which is undefined at batch size 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from coralmeter.models.base import Backbone, BackboneConfig
from coralmeter.models.knn import knn


@dataclass
class PointMLPConfig(BackboneConfig):
    """Settings of the PointMLP-style decoder."""

    stem_dim: int = 32
    """Width of the per-point embedding before the first stage."""
    channels: tuple[int, ...] = (64, 128, 256, 256)
    """Output channels of the stages, in order."""
    stride: int = 2
    """Each stage keeps one anchor per ``stride`` points of the previous level."""


class ResidualMLP(nn.Module):
    """``act(x + LN(W2 act(LN(W1 x))))`` on the last dimension.

    Shape:
        - x: (..., C)
        - output: (..., C)
    """

    def __init__(self, channels: int, negative_slope: float = 0.2):
        super().__init__()
        self.fc1, self.fc2 = nn.Linear(channels, channels), nn.Linear(channels, channels)
        self.norm1, self.norm2 = nn.LayerNorm(channels), nn.LayerNorm(channels)
        self.negative_slope = negative_slope

    def forward(self, x: Tensor) -> Tensor:
        """Residual update of ``x``."""
        hidden = F.leaky_relu(self.norm1(self.fc1(x)), self.negative_slope)
        return F.leaky_relu(x + self.norm2(self.fc2(hidden)), self.negative_slope)


class GeometricAffine(nn.Module):
    """PointMLP's group normaliser: ``alpha * (f_ij - f_i) / sigma + beta``, then ``[·, f_i]``.

    ``sigma`` is the standard deviation of all offsets ``f_ij - f_i`` of one cloud.

    Shape:
        - grouped: (B, M, k, C), neighbour features of each anchor
        - anchor: (B, M, C)
        - output: (B, M, k, 2C)
    """

    def __init__(self, channels: int, eps: float = 1e-5):
        super().__init__()
        self.alpha = nn.Parameter(torch.ones(channels))
        self.beta = nn.Parameter(torch.zeros(channels))
        self.eps = eps

    def forward(self, grouped: Tensor, anchor: Tensor) -> Tensor:
        """Normalised group with the anchor's features appended."""
        offset = grouped - anchor.unsqueeze(2)
        sigma = offset.flatten(1).std(dim=1).view(-1, 1, 1, 1)
        normalised = self.alpha * offset / (sigma + self.eps) + self.beta
        return torch.cat([normalised, anchor.unsqueeze(2).expand_as(grouped)], dim=-1)


class PointMLPStage(nn.Module):
    """Group → geometric affine → per-neighbour residual MLP → max → per-anchor residual MLP.

    Shape:
        - xyz: (B, N, 3), features: (B, N, C_in)
        - output: anchor xyz (B, M, 3) and features (B, M, C_out), M = ceil(N / stride)
    """

    def __init__(self, in_channels: int, out_channels: int, k: int, stride: int, negative_slope: float,
                 knn_chunk_size: int | None):
        super().__init__()
        self.k, self.stride, self.knn_chunk_size = k, stride, knn_chunk_size
        grouped_channels = in_channels + 3  # features and xyz, as PointMLP's use_xyz
        self.affine = GeometricAffine(grouped_channels)
        self.transfer = nn.Linear(2 * grouped_channels, out_channels)
        self.pre = ResidualMLP(out_channels, negative_slope)
        self.pos = ResidualMLP(out_channels, negative_slope)
        self.negative_slope = negative_slope

    def forward(self, xyz: Tensor, features: Tensor) -> tuple[Tensor, Tensor]:
        """Anchor coordinates and their features."""
        anchor_xyz, anchor_features = xyz[:, ::self.stride], features[:, ::self.stride]
        idx = knn(anchor_xyz, xyz, k=min(self.k, xyz.shape[1]), chunk_size=self.knn_chunk_size)
        points = torch.cat([features, xyz], dim=-1)
        batch, n_anchors, k = idx.shape
        grouped = points.gather(1, idx.reshape(batch, -1, 1).expand(-1, -1, points.shape[-1]))
        grouped = grouped.view(batch, n_anchors, k, -1)
        anchor = torch.cat([anchor_features, anchor_xyz], dim=-1)
        hidden = F.leaky_relu(self.transfer(self.affine(grouped, anchor)), self.negative_slope)
        return anchor_xyz, self.pos(self.pre(hidden).amax(dim=2))


class PointMLP(Backbone):
    """PointMLP-style decoder: stem → stages → per-point embedding → max pooling.

    Args:
        config: architecture settings.

    Shape:
        - x: (B, N, C_in)
        - output: (B, embedding_dim)
    """

    config_class = PointMLPConfig

    def __init__(self, config: PointMLPConfig | None = None):
        config = config or PointMLPConfig()
        super().__init__(config)
        self.config: PointMLPConfig = config
        self.stem = nn.Linear(config.in_channels, config.stem_dim)
        widths = (config.stem_dim, *config.channels)
        self.stages = nn.ModuleList(
            PointMLPStage(a, b, config.k, config.stride, config.negative_slope, config.knn_chunk_size)
            for a, b in zip(widths[:-1], widths[1:])
        )
        self.embedding = nn.Linear(config.channels[-1], config.embedding_dim)
        self.out_dim = config.embedding_dim

    def forward(self, x: Tensor) -> Tensor:
        """Global feature of each cloud."""
        self._check_input(x)
        slope = self.config.negative_slope
        xyz, features = x[..., :3], F.leaky_relu(self.stem(x), slope)
        for stage in self.stages:
            xyz, features = stage(xyz, features)
        return F.leaky_relu(self.embedding(features), slope).amax(dim=1)
