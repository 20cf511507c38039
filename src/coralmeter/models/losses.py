"""The paper's hybrid loss (section 3.5) and its six weight presets (table "Loss configurations").

For predictions ``mu`` (linear mean) and ``log_var`` (linear log variance) of targets ``y``:

- ``NLL_linear = ½ (log_var + (y - mu)² / exp(log_var))``;
- ``NLL_log`` is the same on log-transformed data: ``log y`` against ``log mu`` with the
  log-space log variance ``s = log_var - 2 log mu`` (the head's own output, see
  :mod:`coralmeter.models.regressor`);
- ``L_prob = alpha NLL_linear + (1 - alpha) NLL_log``;
- ``L_det = delta MAE + beta log(MAE) + (1 - delta - beta) RelErr``, ``RelErr = |y - mu| / y``;
- ``L_total = gamma L_prob + (0.5 - gamma) L_det``.

NLL and RelErr are batch means; MAE is the batch mean absolute error and ``log(MAE)`` its log,
guarded by ``eps``. Log variances are hard-clamped to ``[-30, 30]`` inside the loss (beyond the
regressor's own soft range), so extreme inputs give finite values and gradients.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor, nn


@dataclass(frozen=True)
class LossWeights:
    """Weights of the hybrid loss terms."""

    alpha: float
    """Share of NLL_linear in L_prob (the rest is NLL_log)."""
    beta: float
    """Weight of log(MAE) in L_det."""
    delta: float
    """Weight of MAE in L_det (RelErr gets 1 - delta - beta)."""
    gamma: float
    """Weight of L_prob in L_total (L_det gets 0.5 - gamma)."""


LOSS_PRESETS: dict[str, LossWeights] = {
    "loss1": LossWeights(alpha=0.50, beta=0.35, delta=0.20, gamma=0.10),
    "loss2": LossWeights(alpha=0.50, beta=0.15, delta=0.00, gamma=0.10),
    "loss3": LossWeights(alpha=0.50, beta=0.15, delta=0.20, gamma=0.10),
    "loss4": LossWeights(alpha=0.50, beta=0.35, delta=0.00, gamma=0.10),
    "loss5": LossWeights(alpha=0.30, beta=0.35, delta=0.20, gamma=0.10),
    "loss6": LossWeights(alpha=0.30, beta=0.00, delta=0.00, gamma=0.10),
}
"""The paper's loss configurations; loss5 is its best for volume, loss6 for surface area."""
DEFAULT_PRESETS = {"volume": "loss5", "surface_area": "loss6"}
"""The paper's choice of preset per target."""
LOG_VARIANCE_LIMIT = 30.0
"""Hard bound on |log variance| inside the loss, so that exp(±log_var) stays finite."""


def gaussian_nll(target: Tensor, mean: Tensor, log_var: Tensor) -> Tensor:
    """Elementwise Gaussian NLL without the constant: ``½ (log_var + (target - mean)² e^-log_var)``.

    Shape:
        - target, mean, log_var: (B,)
        - output: (B,)
    """
    log_var = log_var.clamp(-LOG_VARIANCE_LIMIT, LOG_VARIANCE_LIMIT)
    return 0.5 * (log_var + (target - mean).square() * torch.exp(-log_var))


class HybridLoss(nn.Module):
    """The hybrid probabilistic + deterministic loss of one target.

    Args:
        weights: a preset name (``"loss1"`` … ``"loss6"``) or explicit :class:`LossWeights`.
        eps: added to MAE before its log, and the floor of ``mu`` before ``log mu``.

    Shape:
        - mu: (B,), predicted linear-space mean, > 0
        - log_var: (B,), predicted linear-space log variance
        - target: (B,), ground truth, > 0
        - output: scalar total, and a dict of scalar terms for logging
    """

    def __init__(self, weights: str | LossWeights = "loss5", eps: float = 1e-8):
        super().__init__()
        if isinstance(weights, str):
            if weights not in LOSS_PRESETS:
                raise ValueError(f"unknown loss preset {weights!r}: choose one of {', '.join(LOSS_PRESETS)}")
            weights = LOSS_PRESETS[weights]
        self.weights, self.eps = weights, eps

    def forward(self, mu: Tensor, log_var: Tensor, target: Tensor) -> tuple[Tensor, dict[str, Tensor]]:
        """Total loss and its terms."""
        if not mu.shape == log_var.shape == target.shape:
            raise ValueError(f"mu {tuple(mu.shape)}, log_var {tuple(log_var.shape)} and target "
                             f"{tuple(target.shape)} must have the same shape")
        if bool((target <= 0).any()):
            raise ValueError("targets must be positive: volumes and areas of real corals")
        w = self.weights
        log_mu = torch.log(mu.clamp_min(self.eps))
        nll_linear = gaussian_nll(target, mu, log_var).mean()
        nll_log = gaussian_nll(torch.log(target), log_mu, log_var - 2.0 * log_mu).mean()
        error = (target - mu).abs()
        mae = error.mean()
        log_mae = torch.log(mae + self.eps)
        relative_error = (error / target).mean()
        probabilistic = w.alpha * nll_linear + (1.0 - w.alpha) * nll_log
        deterministic = w.delta * mae + w.beta * log_mae + (1.0 - w.delta - w.beta) * relative_error
        total = w.gamma * probabilistic + (0.5 - w.gamma) * deterministic
        terms = {"nll_linear": nll_linear, "nll_log": nll_log, "mae": mae, "log_mae": log_mae,
                 "relative_error": relative_error, "probabilistic": probabilistic,
                 "deterministic": deterministic, "total": total}
        return total, {name: value.detach() for name, value in terms.items()}


class CoralLoss(nn.Module):
    """Sum of one :class:`HybridLoss` per target, on a :class:`CoralRegressor` output.

    Args:
        volume: the volume loss preset or weights (paper: loss5).
        surface_area: the surface-area loss preset or weights (paper: loss6).

    Shape:
        - outputs: {"volume": (mu, log_var), "surface_area": (mu, log_var)}, each (B,)
        - targets: {"volume": (B,), "surface_area": (B,)}
        - output: scalar, and terms named ``<target>/<term>``
    """

    def __init__(self, volume: str | LossWeights = DEFAULT_PRESETS["volume"],
                 surface_area: str | LossWeights = DEFAULT_PRESETS["surface_area"]):
        super().__init__()
        self.losses = nn.ModuleDict({"volume": HybridLoss(volume), "surface_area": HybridLoss(surface_area)})

    def forward(self, outputs: dict[str, tuple[Tensor, Tensor]],
                targets: dict[str, Tensor]) -> tuple[Tensor, dict[str, Tensor]]:
        """Summed loss and every term of each target."""
        total, terms = 0.0, {}
        for name, loss in self.losses.items():
            value, parts = loss(*outputs[name], targets[name])
            total = total + value
            terms.update({f"{name}/{part}": v for part, v in parts.items()})
        return total, terms
