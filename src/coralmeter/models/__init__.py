"""Decoders: point cloud (B, N, 4) → volume and surface area with uncertainty.

``BACKBONES`` maps each decoder name of the paper's comparison to its class (whose
``config_class`` is its config dataclass); adding one is a module and a line here. Entries
are imported on first use, so PyTorch Geometric loads only when a PyG backbone is chosen.
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from coralmeter.registry import Registry

if TYPE_CHECKING:
    from coralmeter.models.base import Backbone

BACKBONES: Registry[type["Backbone"]] = Registry("backbone", {
    "dgcnn": "coralmeter.models.dgcnn:DGCNN",
    "gcn": "coralmeter.models.graph:GCN",
    "gin": "coralmeter.models.graph:GIN",
    "sage": "coralmeter.models.graph:GraphSAGE",
    "pointtransformer": "coralmeter.models.graph:PointTransformer",
    "pointmlp": "coralmeter.models.pointmlp:PointMLP",
})
"""Decoder name → backbone class."""

__all__ = ["BACKBONES"]
