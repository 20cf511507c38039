"""DGCNN decoder backbone (supplement, "Decoder Model Architecture").

Five EdgeConv blocks (64, 64, 128, 256, 256 channels, k = 30), each with instance norm and
LeakyReLU(0.2), on a graph rebuilt from each block's input features (the "dynamic" graph).
The paper only says "blocks, then adaptive max pooling"; as in the original DGCNN
(Wang et al. 2019) the outputs of all blocks are concatenated, a 1×1 convolution with
instance norm and LeakyReLU maps them to a per-point embedding, and the embedding is
max-pooled over the points. The head (512 → 128, dropout 0.3, → 2) lives in
:class:`coralmeter.models.base.RegressionHead`.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from coralmeter.models.base import Backbone, BackboneConfig
from coralmeter.models.edgeconv import EdgeConv
from coralmeter.models.knn import knn


@dataclass
class DGCNNConfig(BackboneConfig):
    """DGCNN settings; the defaults are the paper's."""

    channels: tuple[int, ...] = (64, 64, 128, 256, 256)
    """Output channels of the EdgeConv blocks, in order."""
    first_graph_on_xyz: bool = True
    """Build the first block's graph from xyz only, so confidence does not bend distances."""
    norm_eps: float = 1e-5
    """Instance-norm epsilon."""


class DGCNN(Backbone):
    """Dynamic graph CNN: EdgeConv blocks → concat → 1×1 conv → instance norm → max pool.

    Args:
        config: architecture settings.

    Shape:
        - x: (B, N, C_in), normalised xyz then confidence when C_in = 4
        - output: (B, embedding_dim)
    """

    config_class = DGCNNConfig

    def __init__(self, config: DGCNNConfig | None = None):
        config = config or DGCNNConfig()
        super().__init__(config)
        self.config: DGCNNConfig = config
        widths = (config.in_channels, *config.channels)
        self.blocks = nn.ModuleList(
            EdgeConv(c_in, c_out, config.negative_slope, config.norm_eps)
            for c_in, c_out in zip(widths[:-1], widths[1:])
        )
        self.embedding = nn.Linear(sum(config.channels), config.embedding_dim, bias=False)
        self.embedding_norm = nn.InstanceNorm1d(config.embedding_dim, eps=config.norm_eps, affine=True)
        self.out_dim = config.embedding_dim

    def forward(self, x: Tensor) -> Tensor:
        """Global feature of each cloud."""
        self._check_input(x)
        config = self.config
        features, block_outputs = x, []
        for number, block in enumerate(self.blocks):
            graph_source = x[..., :3] if number == 0 and config.first_graph_on_xyz else features
            idx = knn(graph_source, k=config.k, chunk_size=config.knn_chunk_size)
            features = block(features, idx)
            block_outputs.append(features)
        embedded = self.embedding(torch.cat(block_outputs, dim=-1)).transpose(1, 2)  # (B, E, N)
        embedded = F.leaky_relu(self.embedding_norm(embedded), config.negative_slope)
        return embedded.amax(dim=2)
