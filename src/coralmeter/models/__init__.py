"""Decoders: point cloud (B, N, 4) → volume and surface area with uncertainty.

``BACKBONES`` maps each decoder name of the paper's comparison to its class and config;
adding one is a module and a line here.
"""

from __future__ import annotations

from coralmeter.models.base import Backbone, BackboneConfig, RegressionHead
from coralmeter.models.dgcnn import DGCNN, DGCNNConfig
from coralmeter.models.graph import GCN, GIN, GraphConfig, GraphSAGE, PointTransformer
from coralmeter.models.pointmlp import PointMLP, PointMLPConfig

BACKBONES: dict[str, tuple[type[Backbone], type[BackboneConfig]]] = {
    "dgcnn": (DGCNN, DGCNNConfig),
    "gcn": (GCN, GraphConfig),
    "gin": (GIN, GraphConfig),
    "sage": (GraphSAGE, GraphConfig),
    "pointtransformer": (PointTransformer, GraphConfig),
    "pointmlp": (PointMLP, PointMLPConfig),
}
"""Decoder name → (backbone class, its config dataclass)."""

__all__ = ["BACKBONES", "Backbone", "BackboneConfig", "RegressionHead", "DGCNN", "DGCNNConfig", "GCN", "GIN",
           "GraphSAGE", "PointTransformer", "GraphConfig", "PointMLP", "PointMLPConfig"]
