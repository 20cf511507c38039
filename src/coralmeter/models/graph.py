"""PyTorch Geometric decoders of the paper's comparison: GCN, GIN, GraphSAGE, PointTransformer.

All run on one static kNN graph of the xyz coordinates (built in torch by
:func:`coralmeter.models.knn.knn`, so torch-cluster is not needed), with the same block
layout as DGCNN: graph convolution → instance norm → LeakyReLU per block, concatenation of all
block outputs, a per-point embedding and global max pooling.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import torch
import torch.nn.functional as F
from torch import Tensor, nn
from torch_geometric.nn import GCNConv, GINConv, PointTransformerConv, SAGEConv, global_max_pool
from torch_geometric.nn.norm import InstanceNorm

from coralmeter.models.base import Backbone, BackboneConfig
from coralmeter.models.knn import knn, knn_edge_index


@dataclass
class GraphConfig(BackboneConfig):
    """Settings of the PyG graph decoders."""

    channels: tuple[int, ...] = (64, 64, 128, 256, 256)
    """Output channels of the graph-convolution blocks, in order."""


def _gin(c_in: int, c_out: int) -> nn.Module:
    return GINConv(nn.Sequential(nn.Linear(c_in, c_out), nn.LeakyReLU(0.2), nn.Linear(c_out, c_out)), train_eps=True)


CONVOLUTIONS: dict[str, Callable[[int, int], nn.Module]] = {
    # The kNN graph already contains every point as its own neighbour.
    "gcn": lambda c_in, c_out: GCNConv(c_in, c_out, add_self_loops=False),
    "gin": _gin,
    "sage": lambda c_in, c_out: SAGEConv(c_in, c_out),
    "pointtransformer": lambda c_in, c_out: PointTransformerConv(c_in, c_out),
}
"""Graph convolution of each decoder name, built from (in, out) channels."""


class GraphBackbone(Backbone):
    """A stack of PyG graph convolutions on the xyz kNN graph.

    Args:
        convolution: key of :data:`CONVOLUTIONS`.
        config: architecture settings.

    Shape:
        - x: (B, N, C_in)
        - output: (B, embedding_dim)
    """

    config_class = GraphConfig

    def __init__(self, convolution: str, config: GraphConfig | None = None):
        config = config or GraphConfig()
        super().__init__(config)
        self.config: GraphConfig = config
        self.convolution = convolution
        widths = (config.in_channels, *config.channels)
        self.convs = nn.ModuleList(CONVOLUTIONS[convolution](a, b) for a, b in zip(widths[:-1], widths[1:]))
        self.norms = nn.ModuleList(InstanceNorm(c, affine=True) for c in config.channels)
        self.embedding = nn.Linear(sum(config.channels), config.embedding_dim, bias=False)
        self.embedding_norm = InstanceNorm(config.embedding_dim, affine=True)
        self.out_dim = config.embedding_dim

    def forward(self, x: Tensor) -> Tensor:
        """Global feature of each cloud."""
        self._check_input(x)
        batch_size, n_points, channels = x.shape
        slope = self.config.negative_slope
        edge_index = knn_edge_index(knn(x[..., :3], k=self.config.k, chunk_size=self.config.knn_chunk_size))
        batch = torch.arange(batch_size, device=x.device).repeat_interleave(n_points)
        pos = x[..., :3].reshape(-1, 3)
        features = x.reshape(-1, channels)
        outputs = []
        for conv, norm in zip(self.convs, self.norms):
            if self.convolution == "pointtransformer":
                features = conv(features, pos, edge_index)
            else:
                features = conv(features, edge_index)
            features = F.leaky_relu(norm(features, batch), slope)
            outputs.append(features)
        embedded = F.leaky_relu(self.embedding_norm(self.embedding(torch.cat(outputs, dim=-1)), batch), slope)
        return global_max_pool(embedded, batch, size=batch_size)


class GCN(GraphBackbone):
    """Graph convolutional network (Kipf & Welling) decoder."""

    def __init__(self, config: GraphConfig | None = None):
        super().__init__("gcn", config)


class GIN(GraphBackbone):
    """Graph isomorphism network (Xu et al.) decoder."""

    def __init__(self, config: GraphConfig | None = None):
        super().__init__("gin", config)


class GraphSAGE(GraphBackbone):
    """GraphSAGE (Hamilton et al.) decoder, mean aggregation."""

    def __init__(self, config: GraphConfig | None = None):
        super().__init__("sage", config)


class PointTransformer(GraphBackbone):
    """Point Transformer (Zhao et al.) layers on the kNN graph."""

    def __init__(self, config: GraphConfig | None = None):
        super().__init__("pointtransformer", config)
