"""Memory-efficient EdgeConv with instance norm, equal to the original formulation.

The original EdgeConv block builds edge features ``[x_j - x_i, x_i]`` for every point i and
neighbour j, applies a 1×1 convolution ``W = [W1 | W2]``, instance norm over all (i, j) of a
cloud, LeakyReLU and a max over j. That stores several (N × k × C) tensors per layer. Here:

1. The linear layer splits: ``W1 (x_j - x_i) + W2 x_i = P_j + Q_i`` with ``P = W1 x`` and
   ``Q = (W2 - W1) x``, so points are projected once (N × C) instead of per edge.
2. The instance-norm statistics of the edge values ``z_ij = P_j + Q_i`` are sums over edges
   that reduce to per-point terms: with ``deg_j`` the number of times j is a neighbour and
   ``S_i = sum_j P_j`` over i's neighbours, ``sum z = k sum Q + sum deg P`` and
   ``sum z² = k sum Q² + 2 sum Q·S + sum deg P²``.
3. Norm (affine with scale ``gamma / std``) and LeakyReLU are monotonic in ``z`` for every
   channel, increasing when ``gamma >= 0`` and decreasing otherwise, so the max over j of the
   activated edge value is the activation of ``Q_i + max_j P_j`` (``min_j`` when
   ``gamma < 0``). The arg-max neighbour is found without gradient in chunks; the gradient
   then flows through one ``gather`` per point and channel, exactly the edge the original's
   max would back-propagate through.

Nothing of size N × k × C is kept for the backward pass, and only a chunk of it ever exists.
"""

from __future__ import annotations

import math

import torch
import torch.nn.functional as F
from torch import Tensor, nn

DEFAULT_GATHER_ELEMENTS = 1 << 22
"""Gathered neighbour values per chunk (16 MiB in float32) in the arg-max search."""


def _flat_neighbours(idx: Tensor, n_points: int) -> Tensor:
    """Neighbour indices into the (B * N) rows of a flattened batch, one row per slot.

    Shape:
        - idx: (B, M, k)
        - output: (k, B * M)
    """
    offset = (torch.arange(idx.shape[0], device=idx.device) * n_points).view(-1, 1, 1)
    return (idx + offset).reshape(-1, idx.shape[-1]).t().contiguous()


def neighbour_argmax(values: Tensor, idx: Tensor, chunk_size: int | None = None) -> Tensor:
    """For every point and channel, the neighbour whose value is largest (no gradient).

    Args:
        values: per-point values.
        idx: neighbour indices into the points of the same cloud.
        chunk_size: points per chunk; by default the gathered chunk stays under
            ``DEFAULT_GATHER_ELEMENTS`` elements.

    Returns:
        Point indices ``a`` with ``values[b, a[b, i, c], c] = max_j values[b, idx[b, i, j], c]``.

    Shape:
        - values: (B, N, C)
        - idx: (B, M, k)
        - output: (B, M, C), int64
    """
    batch, n_points, channels = values.shape
    k = idx.shape[-1]
    if chunk_size is None:
        chunk_size = max(1, DEFAULT_GATHER_ELEMENTS // (batch * channels))
    flat = values.detach().reshape(batch * n_points, channels)
    offset = (torch.arange(batch, device=idx.device) * n_points).view(-1, 1, 1)
    slot_dtype = torch.uint8 if k <= 256 else torch.int64
    chunks = []
    with torch.no_grad():
        for start in range(0, idx.shape[1], chunk_size):
            ids = idx[:, start:start + chunk_size]
            rows = (ids + offset).reshape(-1, k)  # (B * m, k)
            # A running maximum over the k slots: torch's arg-max over the k axis of a
            # (B, m, k, C) gather is several times slower on CPU.
            best_value = flat.index_select(0, rows[:, 0])
            best_slot = torch.zeros(best_value.shape, dtype=slot_dtype, device=values.device)
            for slot in range(1, k):
                value = flat.index_select(0, rows[:, slot])
                larger = value > best_value  # strict: ties keep the first neighbour, as argmax does
                best_value = torch.maximum(best_value, value)
                best_slot.masked_fill_(larger, slot)
            chunks.append(ids.reshape(-1, k).gather(1, best_slot.long()).view(batch, -1, channels))
    return torch.cat(chunks, dim=1)


class EdgeConv(nn.Module):
    """EdgeConv block: edge MLP on ``[x_j - x_i, x_i]``, instance norm, LeakyReLU, max over j.

    Numerically the same as ``Conv2d(2C, C_out, 1, bias=False)`` on the (B, 2C, N, k) edge
    tensor, then ``InstanceNorm2d(C_out, affine=True)``, ``LeakyReLU`` and a max over the k
    neighbours; ``weight`` is that convolution's weight and ``norm_weight``/``norm_bias`` the
    norm's affine parameters (see the module docstring for how it avoids the edge tensor).

    Args:
        in_channels: input features per point (C).
        out_channels: output features per point (C_out).
        negative_slope: LeakyReLU slope.
        eps: instance-norm epsilon, added to the variance.
        chunk_size: points per chunk in the arg-max search; None bounds memory automatically.

    Shape:
        - x: (B, N, C)
        - idx: (B, N, k), neighbours of each point (itself included, as a kNN graph gives)
        - output: (B, N, C_out)
    """

    def __init__(self, in_channels: int, out_channels: int, negative_slope: float = 0.2,
                 eps: float = 1e-5, chunk_size: int | None = None):
        super().__init__()
        self.in_channels, self.out_channels = in_channels, out_channels
        self.negative_slope, self.eps, self.chunk_size = negative_slope, eps, chunk_size
        self.weight = nn.Parameter(torch.empty(out_channels, 2 * in_channels))
        self.norm_weight = nn.Parameter(torch.ones(out_channels))
        self.norm_bias = nn.Parameter(torch.zeros(out_channels))
        # The initialisation of the equivalent Conv2d.
        nn.init.kaiming_uniform_(self.weight, a=math.sqrt(5))

    def forward(self, x: Tensor, idx: Tensor) -> Tensor:
        """Edge-convolved features of every point."""
        batch, n_points, channels = x.shape
        k = idx.shape[-1]
        w_neighbour = self.weight[:, :channels]
        w_centre = self.weight[:, channels:] - w_neighbour
        neighbour, centre = (x @ torch.cat([w_neighbour, w_centre]).t()).split(self.out_channels, dim=-1)
        # Instance norm is shift-invariant; centring with detached means keeps the value and the
        # gradient unchanged and avoids cancellation in E[z²] - E[z]².
        neighbour = neighbour - neighbour.mean(1, keepdim=True).detach()
        centre = centre - centre.mean(1, keepdim=True).detach()

        slots = _flat_neighbours(idx, n_points)
        neighbour_flat = neighbour.reshape(batch * n_points, self.out_channels)
        neighbour_sum = neighbour_flat.index_select(0, slots[0])
        for slot in slots[1:]:
            neighbour_sum = neighbour_sum + neighbour_flat.index_select(0, slot)
        neighbour_sum = neighbour_sum.view(batch, n_points, self.out_channels)
        degree = torch.zeros(batch * n_points, dtype=x.dtype, device=x.device)
        degree.index_add_(0, slots.reshape(-1), torch.ones(slots.numel(), dtype=x.dtype, device=x.device))
        degree = degree.view(batch, n_points, 1)

        n_edges = n_points * k
        mean = (k * centre.sum(1) + (degree * neighbour).sum(1)) / n_edges
        mean_sq = (k * centre.square().sum(1) + 2.0 * (centre * neighbour_sum).sum(1)
                   + (degree * neighbour.square()).sum(1)) / n_edges
        variance = (mean_sq - mean.square()).clamp_min(0.0)
        scale = self.norm_weight / torch.sqrt(variance + self.eps)  # (B, C_out)

        with torch.no_grad():
            direction = torch.where(self.norm_weight >= 0, 1.0, -1.0).to(x.dtype)
            best = neighbour_argmax(neighbour * direction, idx, self.chunk_size)
        edge = centre + neighbour.gather(1, best) - mean.unsqueeze(1)
        return F.leaky_relu(edge * scale.unsqueeze(1) + self.norm_bias, self.negative_slope)
