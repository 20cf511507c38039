"""``coralmeter train``: fit, keep the best checkpoint, calibrate σ, export weights."""

from __future__ import annotations

import csv
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import lightning as L
import numpy as np
import torch
from lightning.pytorch.callbacks import EarlyStopping, ModelCheckpoint
from lightning.pytorch.loggers import CSVLogger
from torch.utils.data import DataLoader

from coralmeter.errors import CoralmeterError
from coralmeter.inference import LoadedModel, export_weights, predict_cloud
from coralmeter.io.atomic import write_json, write_text
from coralmeter.io.dataset import Dataset
from coralmeter.extract.base import PointCloud
from coralmeter.train.config import TrainConfig
from coralmeter.train.data import TARGETS, CoralPointDataset
from coralmeter.train.module import CoralModule, seed_everything

log = logging.getLogger(__name__)

Z_90 = 1.6448536269514722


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
          progress: bool = True, train_ids: list[str] | None = None) -> TrainResult:
    """Train on the ``train`` split, early-stop on ``val``, calibrate σ on ``val``.

    Args:
        dataset_root: a dataset folder whose corals have ``points/<extractor>.npz``.
        out: the run folder (config.json, checkpoints/, metrics.csv, predictions_val.csv, weights.pt).
        config: the resolved training config.
        resume: a Lightning checkpoint to continue from.
        progress: show Lightning's progress bar.
        train_ids: restrict training to these coral ids (learning curves, filtered splits).
    """
    started = time.time()
    # Lightning's start-up banners (accelerator, tips) are noise beside the progress bar.
    for name in ("lightning.pytorch", "lightning.fabric"):
        logging.getLogger(name).setLevel(logging.WARNING)
    out = Path(out)
    if out.exists() and not out.is_dir():
        raise CoralmeterError(f"--out {out} is a file: give a folder for the run")
    out.mkdir(parents=True, exist_ok=True)
    write_json(out / "config.json", {"dataset": str(dataset_root), **config.to_dict()})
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
    stats = train_set.descriptor_stats()
    module = CoralModule(config.to_dict(), train_set.target_medians(),
                         None if stats is None else [stats[0].tolist(), stats[1].tolist()])
    train_loader = DataLoader(train_set, batch_size=config.batch_size, shuffle=True, collate_fn=collate,
                              num_workers=config.num_workers, drop_last=len(train_set) > config.batch_size)
    val_loader = DataLoader(val_set, batch_size=config.batch_size, collate_fn=collate, num_workers=config.num_workers)
    checkpoint = ModelCheckpoint(dirpath=out / "checkpoints", filename="best", monitor="val_loss", mode="min",
                                 save_last=True, save_top_k=1)
    callbacks = [checkpoint, EarlyStopping(monitor="val_loss", mode="min", patience=config.patience)]
    trainer = L.Trainer(
        default_root_dir=out, max_epochs=config.max_epochs, accelerator=config.accelerator, devices=config.devices,
        num_nodes=config.num_nodes, strategy=config.strategy, callbacks=callbacks,
        logger=CSVLogger(out, name="logs", version=""), enable_progress_bar=progress, enable_model_summary=False,
        log_every_n_steps=1, limit_train_batches=config.limit_train_batches, deterministic=False,
        max_time={"minutes": config.max_time_minutes} if config.max_time_minutes else None,
    )
    trainer.fit(module, train_loader, val_loader, ckpt_path=str(resume) if resume else None)
    best = Path(checkpoint.best_model_path or checkpoint.last_model_path)
    result = TrainResult(run_dir=out, best_checkpoint=best, weights=out / "weights.pt", calibration={},
                         seconds=time.time() - started)
    if not trainer.is_global_zero:
        return result
    _copy_metrics(out)
    model = _loaded_from(best, config)
    rows = predict_split(model, dataset_root, "val", calibrated=False)
    model.calibration = calibration_factors(rows)
    write_predictions(out / "predictions_val.csv", rows, model.calibration)
    trained_on = {"dataset": str(dataset_root), "train_corals": len(train_set), "val_corals": len(val_set),
                  "extractor": config.extractor, "extractor_options": _extractor_options(dataset_root, train_set),
                  "preset": config.preset, "epochs": trainer.current_epoch}
    export_weights(model, result.weights, trained_on)
    result.calibration = model.calibration
    result.seconds = time.time() - started
    write_json(out / "summary.json", {"best_checkpoint": str(best), "weights": str(result.weights),
                                       "calibration": model.calibration, "seconds": result.seconds, **trained_on})
    return result


def _extractor_options(dataset_root: str | Path, train_set: CoralPointDataset) -> dict[str, Any]:
    """The extractor settings of the training clouds that predict must repeat (the noise model).

    A model trained on noisy depth clouds reads clean ones as a different, smaller coral, so
    the checkpoint records the setting and ``predict`` applies it by default.
    """
    record = train_set.records[0]
    return repeatable_options(PointCloud.load(Dataset(dataset_root).points_path(record.id, train_set.extractor)))


def repeatable_options(cloud: PointCloud) -> dict[str, Any]:
    """The extractor settings of ``cloud`` that a model's inputs depend on: ``{"noise": True}`` or ``{}``."""
    return {"noise": True} if cloud.meta.get("settings", {}).get("noise") else {}


def _loaded_from(checkpoint: Path, config: TrainConfig) -> LoadedModel:
    data = torch.load(checkpoint, map_location="cpu", weights_only=False)
    hyper = data["hyper_parameters"]
    module = CoralModule(hyper["config"], hyper["target_prior"], hyper.get("descriptor_stats"))
    module.load_state_dict(data["state_dict"])
    module.model.eval()
    return LoadedModel(network=module.model, config=config, source=str(checkpoint))


def _copy_metrics(out: Path) -> None:
    logged = out / "logs" / "metrics.csv"
    if logged.is_file():
        write_text(out / "metrics.csv", logged.read_text())


def predict_split(model: LoadedModel, dataset_root: str | Path, split: str, calibrated: bool = True,
                  extractor: str | None = None, progress: bool = False) -> list[dict[str, Any]]:
    """Predict every coral of a split that has points; one dict per coral."""
    from tqdm.auto import tqdm

    dataset = Dataset(dataset_root).require()
    extractor = extractor or model.config.extractor
    rows = []
    for record in tqdm(dataset.records(split), desc=f"predict {split}", disable=not progress, unit="coral"):
        path = dataset.points_path(record.id, extractor)
        if not path.is_file():
            continue
        prediction = predict_cloud(model, PointCloud.load(path), calibrated=calibrated,
                                   scene=dataset.scene_dir(record.id))
        rows.append({
            "id": record.id, "morphology": record.morphology,
            "volume": record.volume, "volume_pred": prediction.volume, "volume_std": prediction.volume_std,
            "surface_area": record.surface_area, "surface_area_pred": prediction.surface_area,
            "surface_area_std": prediction.surface_area_std,
        })
    for row in rows:
        for target in TARGETS:
            row[f"{target}_rel_error"] = abs(row[f"{target}_pred"] - row[target]) / row[target]
    return rows


def calibration_factors(rows: list[dict[str, Any]]) -> dict[str, float]:
    """One temperature per target: scales σ so that 90 % of validation truths fall in μ ± 1.645σ."""
    factors = {}
    for target in TARGETS:
        z = np.array([abs(r[f"{target}_pred"] - r[target]) / max(r[f"{target}_std"], 1e-12) for r in rows])
        factors[target] = float(np.quantile(z, 0.9) / Z_90) if len(z) else 1.0
    return factors


def write_predictions(path: Path, rows: list[dict[str, Any]], calibration: dict[str, float] | None = None) -> None:
    """predictions.csv: id, ground truth, prediction, std, relative error per target."""
    import io

    columns = ["id", "morphology"] + [
        f"{t}{suffix}" for t in TARGETS for suffix in ("", "_pred", "_std", "_rel_error")
    ]
    buffer = io.StringIO()
    writer = csv.DictWriter(buffer, fieldnames=columns, lineterminator="\n", extrasaction="ignore")
    writer.writeheader()
    for row in rows:
        out = dict(row)
        if calibration:
            for t in TARGETS:
                out[f"{t}_std"] = row[f"{t}_std"] * calibration[t]
        writer.writerow(out)
    write_text(path, buffer.getvalue())
