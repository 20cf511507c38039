"""Plain DGCNN in the style of the original code (Wang et al.), the reference for tests and
benchmarks: full N × N kNN, the (B, 2C, N, k) edge tensor, Conv2d, InstanceNorm2d,
LeakyReLU, max over neighbours."""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from coralmeter.models.dgcnn import DGCNN, DGCNNConfig


def knn(x: Tensor, k: int) -> Tensor:
    """Shape: x (B, C, N) → (B, N, k)."""
    inner = -2 * torch.matmul(x.transpose(2, 1), x)
    xx = torch.sum(x ** 2, dim=1, keepdim=True)
    pairwise_distance = -xx - inner - xx.transpose(2, 1)
    return pairwise_distance.topk(k=k, dim=-1)[1]


def get_graph_feature(x: Tensor, k: int, idx: Tensor | None = None, graph_source: Tensor | None = None) -> Tensor:
    """Edge features [x_j - x_i, x_i]. Shape: x (B, C, N) → (B, 2C, N, k)."""
    batch, channels, n_points = x.shape
    if idx is None:
        idx = knn(x if graph_source is None else graph_source, k)
    idx_base = torch.arange(0, batch, device=x.device).view(-1, 1, 1) * n_points
    idx = (idx + idx_base).view(-1)
    x = x.transpose(2, 1).contiguous()
    feature = x.view(batch * n_points, -1)[idx, :].view(batch, n_points, k, channels)
    x = x.view(batch, n_points, 1, channels).repeat(1, 1, k, 1)
    return torch.cat((feature - x, x), dim=3).permute(0, 3, 1, 2).contiguous()


class ReferenceEdgeConv(nn.Module):
    """Conv2d → InstanceNorm2d → LeakyReLU → max over k. Shape: (B, C, N) → (B, C_out, N)."""

    def __init__(self, in_channels: int, out_channels: int, negative_slope: float = 0.2, eps: float = 1e-5):
        super().__init__()
        self.conv = nn.Conv2d(2 * in_channels, out_channels, kernel_size=1, bias=False)
        self.norm = nn.InstanceNorm2d(out_channels, eps=eps, affine=True)
        self.negative_slope = negative_slope

    def forward(self, x: Tensor, k: int, idx: Tensor | None = None, graph_source: Tensor | None = None) -> Tensor:
        edge = get_graph_feature(x, k, idx, graph_source)
        edge = F.leaky_relu(self.norm(self.conv(edge)), self.negative_slope)
        return edge.max(dim=-1)[0]


class ReferenceDGCNN(nn.Module):
    """The DGCNN backbone, original style. Shape: (B, N, C_in) → (B, embedding_dim)."""

    def __init__(self, config: DGCNNConfig | None = None):
        super().__init__()
        self.config = config = config or DGCNNConfig()
        widths = (config.in_channels, *config.channels)
        self.blocks = nn.ModuleList(
            ReferenceEdgeConv(a, b, config.negative_slope, config.norm_eps) for a, b in zip(widths[:-1], widths[1:])
        )
        self.embedding = nn.Conv1d(sum(config.channels), config.embedding_dim, kernel_size=1, bias=False)
        self.embedding_norm = nn.InstanceNorm1d(config.embedding_dim, eps=config.norm_eps, affine=True)

    def forward(self, x: Tensor) -> Tensor:
        x = x.transpose(1, 2)
        features, outputs = x, []
        for number, block in enumerate(self.blocks):
            source = x[:, :3] if number == 0 and self.config.first_graph_on_xyz else None
            features = block(features, self.config.k, graph_source=source)
            outputs.append(features)
        embedded = F.leaky_relu(self.embedding_norm(self.embedding(torch.cat(outputs, dim=1))),
                                self.config.negative_slope)
        return F.adaptive_max_pool1d(embedded, 1).view(x.shape[0], -1)


def copy_reference_weights(reference: ReferenceDGCNN, model: DGCNN) -> None:
    """Load the reference's parameters into the efficient model (same function afterwards)."""
    with torch.no_grad():
        for ref_block, block in zip(reference.blocks, model.blocks):
            block.weight.copy_(ref_block.conv.weight.view_as(block.weight))
            block.norm_weight.copy_(ref_block.norm.weight)
            block.norm_bias.copy_(ref_block.norm.bias)
        model.embedding.weight.copy_(reference.embedding.weight.view_as(model.embedding.weight))
        model.embedding_norm.weight.copy_(reference.embedding_norm.weight)
        model.embedding_norm.bias.copy_(reference.embedding_norm.bias)
