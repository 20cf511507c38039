"""``coralmeter train``: fit, keep the best checkpoint, calibrate σ, export weights."""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import torch
from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.predictions import calibration_factors, predict_split, write_predictions
from coralmeter.inference import CHECKPOINT_KEY, export_weights, load_model
from coralmeter.inputs import TARGETS
from coralmeter.io.atomic import atomic_path, write_json, write_text
from coralmeter.models.descriptors import descriptor_groups
from coralmeter.recipe import training_recipe
from coralmeter.train.config import TrainConfig
from coralmeter.train.data import CoralPointDataset
from coralmeter.train.module import CoralModule, seed_everything

log = logging.getLogger(__name__)

MONITORS = ("val_loss", "val_mape")
"""What early stopping and the best checkpoint may watch (:attr:`TrainConfig.monitor`)."""


@dataclass
class TrainResult:
    """Where a run put its outputs."""

    run_dir: Path
    best_checkpoint: Path
    weights: Path
    calibration: dict[str, float]
    seconds: float


def collate(items: list[dict[str, Any]]) -> dict[str, Any]:
    batch = {
        "points": torch.stack([i["points"] for i in items]),
        **{t: torch.stack([i[t] for i in items]) for t in TARGETS},
        "id": [i["id"] for i in items],
    }
    if "descriptors" in items[0]:
        batch["descriptors"] = torch.stack([i["descriptors"] for i in items])
    return batch


def train(dataset_root: str | Path, out: str | Path, config: TrainConfig, resume: str | Path | None = None,
          progress: bool = True, train_ids: list[str] | None = None,
          init_weights: str | Path | None = None, restandardise: bool = False) -> TrainResult:
    """Train on the ``train`` split, early-stop on ``val``, calibrate σ on ``val``.

    The input recipe is read off the training and validation clouds and scenes (which must
    all come from one extractor with one set of options) and stored in every checkpoint; the
    σ calibration is added to ``best.ckpt`` and ``weights.pt`` once fitted.

    Args:
        dataset_root: a dataset folder whose corals have ``points/<extractor>.npz``.
        out: the run folder (config.json, checkpoints/, metrics.csv, predictions_val.csv,
            weights.pt, summary.json).
        config: the resolved training config.
        resume: a Lightning checkpoint to continue from.
        progress: show Lightning's progress bar.
        train_ids: restrict training to these coral ids (learning curves, filtered splits).
        init_weights: start from this model's weights (.pt or .ckpt of the same architecture),
            e.g. to fine-tune the rendered-depth model on a smaller photo-path set; its
            descriptor normalisation and target prior come with it.
        restandardise: with ``init_weights``, standardise the descriptors on this training set instead, the
            starting model's first descriptor layers changed to match (``CoralRegressor.restandardise``): its
            function is kept for every input that neither standardisation clamps.
    """
    started = time.time()
    # Lightning's start-up banners (accelerator, tips) are noise beside the progress bar.
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    out = Path(out)
    if config.monitor not in MONITORS:
        raise CoralmeterError(f"--monitor {config.monitor}: choose one of {', '.join(MONITORS)}")
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder for the run")
    out.mkdir(parents=True, exist_ok=True)
    if restandardise and init_weights is None:
        raise CoralmeterError("--restandardise changes the standardisation of --init-weights' model: give "
                              "--init-weights (a model trained from scratch standardises on its own training set)")
    write_json(out / "config.json", {"dataset": str(dataset_root), **config.to_dict(),
                                     **({"init_weights": str(init_weights), "restandardise": restandardise}
                                        if init_weights is not None else {})})
    seed_everything(config.seed)
    train_set = CoralPointDataset(dataset_root, "train", config.extractor, config.sampling, augment=config.augment,
                                  seed=config.seed, ids=train_ids, model=config.model, progress=progress)
    val_set = CoralPointDataset(dataset_root, "val", config.extractor, config.sampling, seed=config.seed + 1,
                                model=config.model, progress=progress)
    if len(train_set) == 0 or len(val_set) == 0:
        raise CoralmeterError(
            f"{dataset_root}: {len(train_set)} train and {len(val_set)} val corals have {config.extractor} points: "
            f"run 'coralmeter extract --dataset {dataset_root} --extractor {config.extractor}' first"
        )
    recipe = training_recipe(train_set.cloud_meta + val_set.cloud_meta, train_set.scenes + val_set.scenes,
                             config.sampling.n_points, config.sampling.use_confidence, descriptor_groups(config.model))
    stats = train_set.descriptor_stats()
    module = CoralModule(config.to_dict(), train_set.target_medians(), recipe.to_dict(),
                         None if stats is None else [stats[0].tolist(), stats[1].tolist()])
    if init_weights is not None:
        _load_initial_weights(module, init_weights, config)
        if restandardise:
            if stats is None:
                raise CoralmeterError(f"--restandardise: the model of --init-weights {init_weights} reads no descriptors")
            module.model.restandardise(torch.as_tensor(stats[0]), torch.as_tensor(stats[1]))
            log.info("descriptors standardised on %s's train split", dataset_root)
    train_loader = DataLoader(train_set, batch_size=config.batch_size, shuffle=True, collate_fn=collate,
                              num_workers=config.num_workers, drop_last=len(train_set) > config.batch_size)
    val_loader = DataLoader(val_set, batch_size=config.batch_size, collate_fn=collate, num_workers=config.num_workers)
    checkpoint = ModelCheckpoint(dirpath=out / "checkpoints", filename="best", monitor=config.monitor, mode="min",
                                 save_top_k=1)
    # Lightning's own save_last rewrites last.ckpt only when the best one improves; a resume must start from the
    # epoch that ended last, so a second callback without a monitor rewrites it after every epoch.
    latest = ModelCheckpoint(dirpath=out / "checkpoints", filename="last", save_top_k=1, enable_version_counter=False)
    callbacks = [checkpoint, latest, EarlyStopping(monitor=config.monitor, mode="min", patience=config.patience)]
    trainer = L.Trainer(
        default_root_dir=out, max_epochs=config.max_epochs, accelerator=config.accelerator, devices=config.devices,
        num_nodes=config.num_nodes, strategy=config.strategy, callbacks=callbacks,
        logger=CSVLogger(out, name="logs", version=""), enable_progress_bar=progress, enable_model_summary=False,
        log_every_n_steps=1, limit_train_batches=config.limit_train_batches, deterministic=False,
        max_time={"minutes": config.max_time_minutes} if config.max_time_minutes else None,
    )
    trainer.fit(module, train_loader, val_loader, ckpt_path=str(resume) if resume else None)
    best = Path(checkpoint.best_model_path or latest.best_model_path)
    result = TrainResult(run_dir=out, best_checkpoint=best, weights=out / "weights.pt", calibration={},
                         seconds=time.time() - started)
    if not trainer.is_global_zero:
        return result
    _copy_metrics(out)
    model = load_model(best)
    rows = predict_split(model, dataset_root, "val", calibrated=False)
    model.calibration, model.calibrated = calibration_factors(rows), True
    write_predictions(out / "predictions_val.csv", rows, model.calibration)
    model.trained_on = {"dataset": str(dataset_root), "train_corals": len(train_set.records), "val_corals": len(val_set),
                        "preset": config.preset, "epochs": trainer.current_epoch}
    _add_calibration(best, model.calibration, model.trained_on)
    export_weights(model, result.weights)
    result.calibration = model.calibration
    result.seconds = time.time() - started
    write_json(out / "summary.json", {"best_checkpoint": str(best), "weights": str(result.weights),
                                       "calibration": model.calibration, "seconds": result.seconds,
                                       "recipe": recipe.to_dict(), **model.trained_on})
    return result


def _load_initial_weights(module: CoralModule, path: str | Path, config: TrainConfig) -> None:
    """The starting point of fine-tuning: another model's weights, which must be of this architecture."""
    start = load_model(path)
    if start.settings != config.model:
        raise CoralmeterError(f"--init-weights {path} is a {start.settings.backbone} of other settings than this "
                              "preset's model: fine-tune with the preset it was trained with")
    module.model.load_state_dict(start.network.state_dict())
    log.info("starting from the weights of %s", path)


def _add_calibration(checkpoint: Path, calibration: dict[str, float], trained_on: dict[str, Any]) -> None:
    """Write the fitted σ calibration into a Lightning checkpoint's model record (atomically)."""
    data = torch.load(checkpoint, map_location="cpu", weights_only=False)
    data[CHECKPOINT_KEY].update(calibration=dict(calibration), trained_on=dict(trained_on))
    with atomic_path(checkpoint) as tmp:
        torch.save(data, tmp)


def _copy_metrics(out: Path) -> None:
    logged = out / "logs" / "metrics.csv"
    if logged.is_file():
        write_text(out / "metrics.csv", logged.read_text())
