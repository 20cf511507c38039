"""The Lightning module: two regressors, the paper's hybrid losses, AdamW + cosine annealing."""

from __future__ import annotations

from typing import Any

import lightning as L
import numpy as np
import torch

from coralmeter.inference import CHECKPOINT_KEY, model_record
from coralmeter.inputs import TARGETS
from coralmeter.models.losses import HybridLoss
from coralmeter.models.regressor import build_regressor
from coralmeter.recipe import InputRecipe
from coralmeter.train.config import TrainConfig


class CoralModule(L.LightningModule):
    """Trains a volume regressor and an area regressor together.

    Every checkpoint it saves carries the model record of :func:`coralmeter.inference.model_record`
    (settings, input recipe, target prior), so ``load_model`` reads ``.ckpt`` files as it reads
    exported weights.
    """

    def __init__(self, config: dict[str, Any], target_prior: dict[str, float], recipe: dict[str, Any],
                 descriptor_stats: list[list[float]] | None = None):
        super().__init__()
        self.save_hyperparameters()
        self.config = TrainConfig.from_dict(config)
        self.recipe = InputRecipe.from_dict(recipe)
        self.target_prior = dict(target_prior)
        self.model = build_regressor(self.config.model)
        self.model.set_target_prior(**target_prior)
        if descriptor_stats is not None:
            self.model.set_descriptor_stats(torch.tensor(descriptor_stats[0]), torch.tensor(descriptor_stats[1]))
        self.losses = torch.nn.ModuleDict({
            "volume": HybridLoss(self.config.volume_loss),
            "surface_area": HybridLoss(self.config.area_loss),
        })
        self._val_outputs: list[dict[str, torch.Tensor]] = []

    def forward(self, points: torch.Tensor, descriptors: torch.Tensor | None = None) -> dict[str, tuple[torch.Tensor, torch.Tensor]]:
        return self.model(points, descriptors)

    def _step(self, batch: dict[str, Any], stage: str) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
        outputs = self.model(batch["points"], batch.get("descriptors"))
        total = torch.zeros((), device=batch["points"].device)
        for target in TARGETS:
            mu, log_var = outputs[target]
            loss, _ = self.losses[target](mu, log_var, batch[target])
            self.log(f"{stage}_loss_{target}", loss, batch_size=len(mu), sync_dist=stage != "train")
            total = total + loss
        self.log(f"{stage}_loss", total, prog_bar=True, batch_size=len(batch["points"]), sync_dist=stage != "train")
        return total, outputs

    def on_train_epoch_start(self) -> None:
        loader = self.trainer.train_dataloader
        if loader is not None and hasattr(loader.dataset, "set_epoch"):
            loader.dataset.set_epoch(self.current_epoch)

    def training_step(self, batch: dict[str, Any], batch_index: int) -> torch.Tensor:
        total, _ = self._step(batch, "train")
        return total

    def validation_step(self, batch: dict[str, Any], batch_index: int) -> None:
        _, outputs = self._step(batch, "val")
        self._val_outputs.append({
            **{f"{t}_mu": outputs[t][0].detach() for t in TARGETS},
            **{t: batch[t] for t in TARGETS},
        })

    def on_validation_epoch_end(self) -> None:
        if not self._val_outputs:
            return
        total = 0.0
        for target in TARGETS:
            mu = torch.cat([o[f"{target}_mu"] for o in self._val_outputs])
            truth = torch.cat([o[target] for o in self._val_outputs])
            mape = (100.0 * (mu - truth).abs() / truth).mean()
            self.log(f"val_mape_{target}", mape, prog_bar=True, sync_dist=True)
            total = total + mape
        self.log("val_mape", total, sync_dist=True)
        self._val_outputs.clear()

    def on_save_checkpoint(self, checkpoint: dict[str, Any]) -> None:
        checkpoint[CHECKPOINT_KEY] = model_record(self.config.model, self.recipe, self.target_prior,
                                                  train_config=self.config.to_dict())

    def configure_optimizers(self) -> dict[str, Any]:
        optimizer = torch.optim.AdamW(self.parameters(), lr=self.config.lr, weight_decay=self.config.weight_decay)
        scheduler = torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, T_max=self.config.t_max, eta_min=self.config.eta_min)
        return {"optimizer": optimizer, "lr_scheduler": {"scheduler": scheduler, "interval": "epoch"}}


def seed_everything(seed: int) -> None:
    L.seed_everything(seed, workers=True, verbose=False)
    np.random.seed(seed)
