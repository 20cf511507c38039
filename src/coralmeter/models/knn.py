"""k-nearest-neighbour graphs in plain torch, chunked over query points.

The full (N × N) distance matrix of a 40 000-point cloud is 6.4 GB in float32, so the
distances are computed for ``chunk_size`` query points at a time and reduced to their
``k`` smallest with ``torch.topk`` before the next chunk is formed.
"""

from __future__ import annotations

import torch
from torch import Tensor

DEFAULT_CHUNK_ELEMENTS = 1 << 24
"""Distance-matrix elements per chunk (64 MiB in float32) when no chunk size is given."""


def knn(query: Tensor, database: Tensor | None = None, k: int = 30, chunk_size: int | None = None) -> Tensor:
    """Indices of the ``k`` nearest database points of every query point (Euclidean).

    A point that is in both sets is its own nearest neighbour, as in the original DGCNN.
    Runs without gradient: the indices are discrete.

    Args:
        query: query points or features.
        database: points searched; ``query`` itself when None.
        k: neighbours per query point; at most the number of database points.
        chunk_size: query points per distance block; by default as many as keep the
            block under ``DEFAULT_CHUNK_ELEMENTS`` elements.

    Returns:
        Neighbour indices into the database, nearest first.

    Shape:
        - query: (B, M, C)
        - database: (B, N, C)
        - output: (B, M, k), int64
    """
    database = query if database is None else database
    if query.dim() != 3 or database.dim() != 3 or query.shape[0] != database.shape[0] \
            or query.shape[2] != database.shape[2]:
        raise ValueError(f"knn needs (B, M, C) and (B, N, C) tensors, got {tuple(query.shape)} "
                         f"and {tuple(database.shape)}")
    n_database = database.shape[1]
    if not 0 < k <= n_database:
        raise ValueError(f"k = {k} neighbours requested from {n_database} points")
    if chunk_size is None:
        chunk_size = max(1, DEFAULT_CHUNK_ELEMENTS // max(1, n_database * query.shape[0]))
    with torch.no_grad():
        query, database = query.detach(), database.detach()
        database_sq = database.square().sum(-1).unsqueeze(1)  # (B, 1, N)
        chunks = []
        for start in range(0, query.shape[1], chunk_size):
            q = query[:, start:start + chunk_size]
            # |q|² is constant per row, so it does not change the ranking and is left out.
            distance = torch.baddbmm(database_sq, q, database.transpose(1, 2), alpha=-2.0)
            chunks.append(distance.topk(k, dim=-1, largest=False, sorted=True).indices)
        return torch.cat(chunks, dim=1)


def knn_edge_index(idx: Tensor) -> Tensor:
    """PyG ``edge_index`` (source = neighbour, target = query) of a batch of kNN graphs.

    The B graphs become one disconnected graph whose node ``b * N + i`` is point i of cloud b.

    Args:
        idx: neighbour indices from :func:`knn` with query = database.

    Returns:
        Edges flowing from each neighbour to its query point.

    Shape:
        - idx: (B, N, k)
        - output: (2, B * N * k), int64
    """
    batch, n_points, k = idx.shape
    offset = (torch.arange(batch, device=idx.device) * n_points).view(batch, 1, 1)
    source = (idx + offset).reshape(-1)
    target = torch.arange(batch * n_points, device=idx.device).repeat_interleave(k)
    return torch.stack([source, target])
