"""Loading trained models and predicting volume and area, with calibrated uncertainty."""

from __future__ import annotations

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.io.scene import Scene
from coralmeter.models.descriptors import model_descriptors
from coralmeter.train.config import TrainConfig
from coralmeter.train.data import TARGETS, cloud_to_input, normalise_confidence, select_points, symmetry_transform

WEIGHTS_FORMAT = "coralmeter-weights/1"
DEFAULT_WEIGHTS = "default.pt"


def default_checkpoint() -> Path:
    """The small model shipped inside the package."""
    return Path(str(resources.files("coralmeter") / "weights" / DEFAULT_WEIGHTS))


@dataclass
class LoadedModel:
    """A network ready for inference, with what it was trained on.

    Attributes:
        network: the regressor, in eval mode.
        config: the training config (extractor, point sampling, ...).
        calibration: per-target factor applied to the predicted standard deviation.
        source: the checkpoint path.
        trained_on: a description of the training data.
    """

    network: torch.nn.Module
    config: TrainConfig
    calibration: dict[str, float] = field(default_factory=lambda: {t: 1.0 for t in TARGETS})
    source: str = ""
    trained_on: dict[str, Any] = field(default_factory=dict)


def load_model(path: str | Path | None = None) -> LoadedModel:
    """Load a Lightning checkpoint (``.ckpt``) or exported weights (``.pt``); None = shipped model."""
    from coralmeter.train.module import build_regressor

    path = Path(path) if path is not None else default_checkpoint()
    if not path.is_file():
        hint = "reinstall coralmeter" if path == default_checkpoint() else "train one with 'coralmeter train' or omit --checkpoint"
        raise CoralmeterError(f"checkpoint {path} does not exist: {hint}")
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # torch raises many types for a corrupt file
        raise CoralmeterError(f"{path} is not a coralmeter checkpoint ({type(error).__name__}): pass a .ckpt or .pt from 'coralmeter train'")
    if isinstance(data, dict) and data.get("format") == WEIGHTS_FORMAT:
        config = TrainConfig.from_dict(data["config"])
        state, prior = data["state_dict"], data["target_prior"]
        calibration, trained_on = data.get("calibration", {}), data.get("trained_on", {})
    elif isinstance(data, dict) and "state_dict" in data and "hyper_parameters" in data:
        config = TrainConfig.from_dict(data["hyper_parameters"]["config"])
        prior = data["hyper_parameters"]["target_prior"]
        state = {k.removeprefix("model."): v for k, v in data["state_dict"].items() if k.startswith("model.")}
        calibration, trained_on = data.get("coralmeter_calibration", {}), data.get("coralmeter_trained_on", {})
    else:
        raise CoralmeterError(f"{path} is not a coralmeter checkpoint: pass a .ckpt or .pt from 'coralmeter train'")
    network = build_regressor(config.model)
    network.set_target_prior(**prior)
    network.load_state_dict(state)
    network.eval()
    full_calibration = {t: float(calibration.get(t, 1.0)) for t in TARGETS}
    return LoadedModel(network=network, config=config, calibration=full_calibration, source=str(path), trained_on=trained_on)


def export_weights(model: LoadedModel, path: str | Path, trained_on: dict[str, Any] | None = None) -> None:
    """Write a weights-only file (a few MB) that ``load_model`` reads."""
    from coralmeter.io.atomic import atomic_path

    payload = {
        "format": WEIGHTS_FORMAT,
        "config": model.config.to_dict(),
        "state_dict": {k: v for k, v in model.network.state_dict().items()},
        "target_prior": model.network.target_prior(),
        "calibration": model.calibration,
        "trained_on": trained_on if trained_on is not None else model.trained_on,
    }
    with atomic_path(path) as tmp:
        torch.save(payload, tmp)


@dataclass
class Prediction:
    """Normalised volume and area (bbox max side = 1) with standard deviations."""

    volume: float
    volume_std: float
    surface_area: float
    surface_area_std: float
    n_points: int


@torch.no_grad()
def predict_cloud(model: LoadedModel, cloud: PointCloud, passes: int = 8, seed: int = 0,
                  calibrated: bool = True, scene: Scene | str | Path | None = None) -> Prediction:
    """Predict one coral, averaging ``passes`` random point subsets and symmetries.

    ``scene`` (the scene the cloud came from) is needed by models that read silhouettes.

    The spread of the passes adds to the network's own variance, then the calibration factor
    (fit on the validation split) scales the standard deviation.
    """
    sampling = model.config.sampling
    points, confidence = select_points(cloud, sampling.selection)
    confidence = normalise_confidence(confidence)
    rng = np.random.default_rng(seed)
    batch = np.stack([
        symmetry_transform(cloud_to_input(points, confidence, sampling.n_points, rng, sampling.use_confidence), code % 8)
        for code in range(passes)
    ])
    descriptors = model_descriptors(model.config.model, points, cloud, scene)
    if descriptors is not None:
        descriptors = torch.from_numpy(np.repeat(descriptors[None], passes, axis=0))
    outputs = model.network(torch.from_numpy(batch), descriptors)
    values: dict[str, float] = {}
    for target in TARGETS:
        mu, log_var = (t.double().numpy() for t in outputs[target])
        mean = float(mu.mean())
        variance = float(np.exp(log_var).mean() + mu.var())
        factor = model.calibration[target] if calibrated else 1.0
        values[target] = mean
        values[f"{target}_std"] = float(np.sqrt(variance)) * factor
    return Prediction(n_points=len(cloud), **values)
