"""The coral regressor: decoders for volume and surface area, each with an uncertainty.

Parametrisation (so one network trains stably on targets spanning orders of magnitude):

- a head's raw outputs are ``m`` (log-space mean) and ``s`` (log-space log variance);
- ``mu = exp(m + log_prior)``, with ``log_prior`` a per-target buffer holding the log of a
  typical target value (:meth:`CoralRegressor.set_target_prior`, e.g. the training median),
  so an untrained head already predicts the right order of magnitude;
- ``log_var = s + 2 log mu``: the delta method, ``Var[y] ≈ mu² Var[log y]``, turns the
  log-space variance into the linear-space one;
- ``m`` is soft-clamped to ``[-10, 10]`` around the prior and ``s`` to ``[-12, 8]``
  (:func:`soft_clamp`), which keeps ``exp`` finite without stopping gradients near the range.

Optionally (``n_descriptors > 0``) each head also reads global geometric descriptors of the
whole cloud (:mod:`coralmeter.models.descriptors`), standardised with statistics of the
training set and passed through a small MLP, concatenated to the pooled feature.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from coralmeter.inputs import TARGETS
from coralmeter.models import BACKBONES
from coralmeter.models.base import BackboneConfig, RegressionHead
from coralmeter.models.settings import ModelSettings
from coralmeter.models.descriptors import descriptor_count

DESCRIPTOR_CLAMP = 5.0
"""Standardised descriptors are clamped to ± this many training standard deviations."""

LOG_MEAN_RANGE = (-10.0, 10.0)
"""Soft range of the head's log-space mean offset from the prior."""
LOG_VARIANCE_RANGE = (-12.0, 8.0)
"""Soft range of the head's log-space log variance."""


def soft_clamp(x: Tensor, low: float, high: float) -> Tensor:
    """Smooth clamp ``low + softplus(x - low) - softplus(x - high)``, inside (low, high).

    Close to the identity well inside the range, with a gradient that never vanishes abruptly.

    Shape:
        - x: any
        - output: same as x
    """
    # softplus turns linear above its threshold; at the default (20) that step is exp(-20), a
    # visible jump in float64 gradient checks, at 50 it is below float64 resolution
    return low + F.softplus(x - low, threshold=50.0) - F.softplus(x - high, threshold=50.0)


class CoralRegressor(nn.Module):
    """Volume and surface-area regressor with per-target uncertainty.

    Args:
        backbone: decoder name, a key of :data:`coralmeter.models.BACKBONES`.
        config: the backbone's config; its defaults when None. ``config.in_channels`` picks
            the input features: 4 = xyz + confidence, 3 = xyz only (a 4-column input then has
            its confidence column ignored).
        shared_backbone: one backbone with one head per target; by default each target has
            its own backbone and head (the paper's choice).

    Shape:
        - x: (B, N, 3 or 4), normalised xyz (bbox max side 1, centred) then confidence
        - output: {"volume": (mu, log_var), "surface_area": (mu, log_var)}, each (B,):
          ``mu > 0`` the linear-space mean and ``log_var`` the linear-space log variance
    """

    def __init__(self, backbone: str = "dgcnn", config: BackboneConfig | None = None, shared_backbone: bool = False,
                 n_descriptors: int = 0, descriptor_dim: int = 64):
        super().__init__()
        backbone_class = BACKBONES[backbone]
        config = config or backbone_class.config_class()
        self.backbone_name, self.config, self.shared_backbone = backbone, config, shared_backbone
        if shared_backbone:
            self.backbone = backbone_class(config)
            feature_dim = self.backbone.out_dim
        else:
            self.backbones = nn.ModuleDict({target: backbone_class(config) for target in TARGETS})
            feature_dim = self.backbones[TARGETS[0]].out_dim
        self.n_descriptors = n_descriptors
        if n_descriptors:
            self.descriptor_mlps = nn.ModuleDict({
                target: nn.Sequential(nn.Linear(n_descriptors, descriptor_dim), nn.LeakyReLU(config.negative_slope),
                                      nn.Linear(descriptor_dim, descriptor_dim), nn.LeakyReLU(config.negative_slope))
                for target in TARGETS
            })
            feature_dim += descriptor_dim
            self.register_buffer("descriptor_mean", torch.zeros(n_descriptors))
            self.register_buffer("descriptor_std", torch.ones(n_descriptors))
        self.heads = nn.ModuleDict({
            target: RegressionHead(feature_dim, config.head_hidden, config.dropout, config.negative_slope)
            for target in TARGETS
        })
        with torch.no_grad():
            # Small last layers: an untrained regressor predicts close to the prior.
            for head in self.heads.values():
                head.mlp[-1].weight.mul_(0.1)
                head.mlp[-1].bias.zero_()
        self.register_buffer("log_prior", torch.zeros(len(TARGETS)))

    def set_target_prior(self, volume: float, surface_area: float) -> None:
        """Set the typical target values (e.g. training medians) that ``mu`` is relative to."""
        for name, value in (("volume", volume), ("surface_area", surface_area)):
            if not value > 0 or not math.isfinite(value):
                raise ValueError(f"the {name} prior must be a positive number, got {value}")
        self.log_prior.copy_(torch.tensor([math.log(volume), math.log(surface_area)]))

    def target_prior(self) -> dict[str, float]:
        """The typical target values, as given to :meth:`set_target_prior`."""
        return {target: math.exp(float(value)) for target, value in zip(TARGETS, self.log_prior)}

    def set_descriptor_stats(self, mean: Tensor, std: Tensor) -> None:
        """Standardise descriptors with these statistics (of the training set)."""
        self.descriptor_mean.copy_(torch.as_tensor(mean, dtype=torch.float32))
        self.descriptor_std.copy_(torch.as_tensor(std, dtype=torch.float32).clamp_min(1e-3))

    @torch.no_grad()
    def restandardise(self, mean: Tensor, std: Tensor) -> None:
        """Standardise descriptors with new statistics, the first layer of every descriptor MLP changed to match.

        A descriptor that lies within ±``DESCRIPTOR_CLAMP`` of the old statistics and of the new gives the same
        output as before; one that the old statistics clamped now reaches the network as it is (up to the clamp of
        the new). So a model fine-tuned on other inputs can standardise them on its own training set without
        starting from another function.
        """
        new_mean = torch.as_tensor(mean, dtype=torch.float32)
        new_std = torch.as_tensor(std, dtype=torch.float32).clamp_min(1e-3)
        # (x - m) / s = a (x - m') / s' + b with a = s' / s, b = (m' - m) / s
        scale = new_std / self.descriptor_std
        shift = (new_mean - self.descriptor_mean) / self.descriptor_std
        for mlp in self.descriptor_mlps.values():
            first = mlp[0]
            first.bias.add_(first.weight @ shift)
            first.weight.mul_(scale[None, :])
        self.set_descriptor_stats(new_mean, new_std)

    def descriptors_out_of_range(self, descriptors: Tensor) -> int:
        """How many descriptor values lie beyond ±``DESCRIPTOR_CLAMP`` training σ (where they are clamped).

        Shape:
            - descriptors: (n_descriptors,) or (B, n_descriptors)
        """
        standard = (descriptors - self.descriptor_mean) / self.descriptor_std
        return int((standard.abs() > DESCRIPTOR_CLAMP).sum())

    def forward(self, x: Tensor, descriptors: Tensor | None = None,
                with_features: bool = False) -> Any:
        """Mean and log variance of each target, in linear space.

        With ``with_features``, also each head's input (the backbone's global feature and the
        descriptor embedding): what the network makes of the cloud, for telling unfamiliar
        inputs (:mod:`coralmeter.novelty`); returned as ``(outputs, {target: (B, F)})``.

        Shape:
            - x: (B, N, 3 or 4)
            - descriptors: (B, n_descriptors), required when the model was built with them
        """
        if x.dim() == 3 and x.shape[-1] == 4 and self.config.in_channels == 3:
            x = x[..., :3]
        if self.n_descriptors and (descriptors is None or descriptors.shape[-1] != self.n_descriptors):
            raise ValueError(f"this regressor needs (B, {self.n_descriptors}) descriptors of each cloud")
        shared = self.backbone(x) if self.shared_backbone else None
        outputs, features = {}, {}
        for number, target in enumerate(TARGETS):
            feature = shared if shared is not None else self.backbones[target](x)
            if self.n_descriptors:
                # clamped, so that a capture unlike the training set's cannot throw the head far off
                standard = ((descriptors - self.descriptor_mean) / self.descriptor_std).clamp(-DESCRIPTOR_CLAMP,
                                                                                               DESCRIPTOR_CLAMP)
                feature = torch.cat([feature, self.descriptor_mlps[target](standard)], dim=-1)
            features[target] = feature
            raw = self.heads[target](feature)
            log_mean = soft_clamp(raw[:, 0], *LOG_MEAN_RANGE) + self.log_prior[number]
            log_space_log_var = soft_clamp(raw[:, 1], *LOG_VARIANCE_RANGE)
            outputs[target] = (torch.exp(log_mean), log_space_log_var + 2.0 * log_mean)
        return (outputs, features) if with_features else outputs


def build_regressor(settings: ModelSettings, in_channels: int = 4) -> CoralRegressor:
    """A :class:`CoralRegressor` from flat model settings (the training config's ``model``).

    Args:
        settings: the backbone, its size, and the descriptor groups the heads read.
        in_channels: 4 = xyz + confidence, 3 = xyz only.
    """
    config_class = BACKBONES[settings.backbone].config_class
    fields = {field.name for field in dataclasses.fields(config_class)}
    values = {"in_channels": in_channels, "k": settings.k, "embedding_dim": settings.embedding,
              "head_hidden": tuple(settings.hidden), "dropout": settings.dropout}
    if "channels" in fields:
        values["channels"] = tuple(settings.channels)
    n_descriptors = descriptor_count(settings)
    return CoralRegressor(settings.backbone, config_class(**values), shared_backbone=settings.shared_backbone,
                          n_descriptors=n_descriptors)
