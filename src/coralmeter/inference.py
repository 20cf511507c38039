"""Model files and prediction: one loader for ``.pt`` weights and Lightning ``.ckpt`` files,
the weights exporter, and the calibrated prediction of one cloud.

Both file kinds carry the same record (:func:`model_record`): the model settings, the input
recipe (:class:`coralmeter.recipe.InputRecipe`), the target prior, the σ calibration and what
the model was trained on. Training code writes them; this module never imports it.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
import torch

from coralmeter.errors import CoralmeterError
from coralmeter.extract import make_options
from coralmeter.extract.base import PointCloud
from coralmeter.inputs import TARGETS, cloud_to_input, model_points, symmetry_transform
from coralmeter.io.atomic import atomic_path
from coralmeter.io.scene import Scene
from coralmeter.models.descriptors import DescriptorCache, descriptor_groups, model_descriptors
from coralmeter.models.settings import ModelSettings
from coralmeter.novelty import Novelty, disagreement, one_sidedness
from coralmeter.recipe import InputRecipe

log = logging.getLogger(__name__)

WEIGHTS_FORMAT = "coralmeter-weights/2"
"""Format of a weights-only file; the record sits at its top level."""
CHECKPOINT_KEY = "coralmeter"
"""Key of the record inside a Lightning checkpoint."""
_LEGACY_WEIGHTS_FORMAT = "coralmeter-weights/1"
DEFAULT_WEIGHTS = "default.pt"
SHIPPED_WEIGHTS = {"rendered": DEFAULT_WEIGHTS, "photos": "photos.pt"}
"""The shipped model for each capture kind: rendered depth, or scenes reconstructed from photos."""


def default_checkpoint(capture: str = "rendered") -> Path:
    """The small model shipped inside the package for scenes of this capture kind.

    A photo scene falls back to the rendered-depth model when no photo model is installed.
    """
    folder = resources.files("coralmeter") / "weights"
    path = Path(str(folder / SHIPPED_WEIGHTS.get(capture, DEFAULT_WEIGHTS)))
    return path if path.is_file() else Path(str(folder / DEFAULT_WEIGHTS))


@dataclass
class LoadedModel:
    """A network ready for inference, with what it reads and what it was trained on.

    Attributes:
        network: the regressor, in eval mode.
        settings: its model settings (backbone, size, descriptor groups).
        recipe: what its inputs must be made like.
        calibration: per-target factor applied to the predicted standard deviation.
        calibrated: whether ``calibration`` was fitted (False: the factors are 1).
        source: the checkpoint path.
        trained_on: a description of the training data.
        train_config: the resolved training config, as a dict.
        novelty: the reference set and σ widening for unlike inputs (``coralmeter calibrate``);
            None: σ is the network's times ``calibration``.
        second: the second model whose disagreement widens σ (:attr:`Novelty.second_opinion`), or None.
    """

    network: torch.nn.Module
    settings: ModelSettings
    recipe: InputRecipe
    calibration: dict[str, float] = field(default_factory=lambda: {t: 1.0 for t in TARGETS})
    calibrated: bool = False
    source: str = ""
    trained_on: dict[str, Any] = field(default_factory=dict)
    train_config: dict[str, Any] = field(default_factory=dict)
    novelty: Novelty | None = None
    second: LoadedModel | None = None


def model_record(settings: ModelSettings, recipe: InputRecipe, target_prior: dict[str, float],
                 calibration: dict[str, float] | None = None, trained_on: dict[str, Any] | None = None,
                 train_config: dict[str, Any] | None = None, novelty: Novelty | None = None) -> dict[str, Any]:
    """What every model file carries beside the weights (``calibration`` None = not yet fitted)."""
    record = {"model": dataclasses.asdict(settings), "recipe": recipe.to_dict(), "target_prior": dict(target_prior),
              "calibration": None if calibration is None else dict(calibration),
              "trained_on": dict(trained_on or {}), "train_config": dict(train_config or {})}
    if novelty is not None:
        record["novelty"] = novelty.to_dict()
    return record


def _legacy_record(data: dict[str, Any]) -> dict[str, Any]:
    """The record of a 0.3 weights file, whose config and ``trained_on`` hold the recipe's parts."""
    config, trained_on = data["config"], data.get("trained_on", {})
    settings = ModelSettings.from_dict(config["model"])
    extractor = config.get("extractor", "depth")
    options = dataclasses.asdict(make_options(extractor, trained_on.get("extractor_options", {})))
    sampling = config.get("sampling", {})
    recipe = InputRecipe(extractor=extractor, extractor_options=options, n_points=int(sampling.get("n_points", 1024)),
                         use_confidence=bool(sampling.get("use_confidence", True)),
                         descriptors=descriptor_groups(settings), capture="rendered")
    return model_record(settings, recipe, data["target_prior"], data.get("calibration"), trained_on, config)


def _read(path: Path) -> tuple[dict[str, Any], dict[str, torch.Tensor]]:
    """(record, state dict) of a weights file or a Lightning checkpoint."""
    not_ours = f"{path} is not a coralmeter checkpoint: pass a .pt or .ckpt from 'coralmeter train'"
    try:
        data = torch.load(path, map_location="cpu", weights_only=False)
    except Exception as error:  # torch raises many types for a corrupt or truncated file
        raise CoralmeterError(f"{not_ours} (it cannot be read: {type(error).__name__})") from error
    if not isinstance(data, dict):
        raise CoralmeterError(not_ours)
    if data.get("format") == WEIGHTS_FORMAT:
        return data, data["state_dict"]
    if data.get("format") == _LEGACY_WEIGHTS_FORMAT:
        return _legacy_record(data), data["state_dict"]
    if isinstance(data.get(CHECKPOINT_KEY), dict) and "state_dict" in data:
        state = {k.removeprefix("model."): v for k, v in data["state_dict"].items() if k.startswith("model.")}
        return data[CHECKPOINT_KEY], state
    if "state_dict" in data and "hyper_parameters" in data:
        raise CoralmeterError(f"{path} is a Lightning checkpoint without coralmeter's input recipe (written before "
                              "coralmeter 0.4): use the run's weights.pt, or retrain")
    raise CoralmeterError(not_ours)


def second_opinion_path(model_path: str | Path, name: str) -> Path:
    """Where a model's second model ``name`` lies: beside the model's file, else among the shipped weights.

    Raises:
        CoralmeterError: when it is in neither place.
    """
    for folder in (Path(model_path).parent, default_checkpoint().parent):
        if (folder / name).is_file():
            return folder / name
    raise CoralmeterError(f"{model_path} widens σ by the disagreement of a second model, {name}, which is neither "
                          f"beside it nor among the shipped weights: put {name} beside it, or recalibrate it without "
                          "--second-opinion")


def load_model(path: str | Path | None = None, second: bool = True) -> LoadedModel:
    """Load exported weights (``.pt``) or a Lightning checkpoint (``.ckpt``); None = the shipped model.

    Args:
        second: also load the second model its σ widening reads (:attr:`Novelty.second_opinion`).

    Raises:
        CoralmeterError: for a missing, corrupt or foreign file, a recipe this version cannot
            honour (descriptor groups of another version), or weights of another architecture;
            or a second model that cannot be found.
    """
    path = Path(path) if path is not None else default_checkpoint()
    if not path.is_file():
        hint = "reinstall coralmeter" if path.parent == default_checkpoint().parent else "train one with 'coralmeter train' or omit --checkpoint"
        raise CoralmeterError(f"checkpoint {path} does not exist: {hint}")
    record, state = _read(path)
    try:
        settings = ModelSettings.from_dict(record["model"])
        recipe = InputRecipe.from_dict(record["recipe"])
        prior = record["target_prior"]
    except (KeyError, TypeError) as error:
        raise CoralmeterError(f"{path} has an incomplete coralmeter record ({error}): re-export it with 'coralmeter train'") from error
    current = descriptor_groups(settings)
    if recipe.descriptors != current:
        raise CoralmeterError(f"{path} reads descriptor groups {recipe.descriptors}, but this coralmeter computes "
                              f"{current}: retrain the model with this version")
    from coralmeter.models.regressor import build_regressor

    network = build_regressor(settings)
    network.set_target_prior(**prior)
    try:
        network.load_state_dict(state)
    except RuntimeError as error:
        raise CoralmeterError(f"{path}: its weights do not fit the architecture it records "
                              f"({str(error).splitlines()[0]}): the file is damaged or was edited") from error
    network.eval()
    calibration = record.get("calibration")
    if calibration is None:
        log.warning("%s has no σ calibration (training did not finish): σ is the network's own", path)
    novelty = Novelty.from_dict(record["novelty"]) if isinstance(record.get("novelty"), dict) else None
    if isinstance(record.get("novelty"), dict) and novelty is None:
        log.warning("%s has a σ widening of another version: σ is not widened for unlike inputs (rerun 'coralmeter "
                    "calibrate')", path)
    other = None
    if second and novelty is not None and novelty.second_opinion:
        other = load_model(second_opinion_path(path, novelty.second_opinion), second=False)
    return LoadedModel(network=network, settings=settings, recipe=recipe,
                       calibration={t: float((calibration or {}).get(t, 1.0)) for t in TARGETS},
                       calibrated=calibration is not None, source=str(path),
                       trained_on=dict(record.get("trained_on", {})), train_config=dict(record.get("train_config", {})),
                       novelty=novelty, second=other)


def export_weights(model: LoadedModel, path: str | Path) -> None:
    """Write a weights-only file (a few MB) that ``load_model`` reads, atomically."""
    payload = {
        "format": WEIGHTS_FORMAT,
        **model_record(model.settings, model.recipe, model.network.target_prior(),
                       model.calibration if model.calibrated else None, model.trained_on, model.train_config,
                       model.novelty),
        "state_dict": dict(model.network.state_dict()),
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
    descriptors_out_of_range: int = 0
    """How many of the cloud's descriptors lie beyond the training range (`descriptors_out_of_range`)."""
    n_descriptors: int = 0
    novelty: dict[str, Any] | None = None
    """With a σ widening: ``{"descriptor_distance", "embedding_distance", "views", "one_sided", "extractor_forced", "widening": {target: factor},
    "beyond_calibration": [feature, ...], "unfamiliar_shape", "shape_alarm", "alarm_widening": {target: factor} | None,
    "second_opinion": {"checkpoint", target: μ} | None, "texture_scale", "blur_widening": {target: factor} | None,
    "cut_share", "cut_widening": {target: factor} | None}``
    (the distance in units of a typical training coral's; the scene's views and one-sidedness,
    None without a scene, when they count as the training scenes'; the factor by which σ was
    widened in all, and the parts of it the shape alarm, blurred photos and a frame cutting the colony gave; the
    second model's normalised answers; the pixels the finest texture of the scene's photos spans and the share of
    its views cut by the frame, None when not measured)."""
    network_std: dict[str, float] | None = None
    """Per target, the network's σ (its variance plus the passes' spread) before any calibration."""
    embedding: np.ndarray | None = field(default=None, repr=False, compare=False)
    """What the network made of the cloud: its heads' inputs, averaged over the passes, end to end."""


def standardised_descriptors(model: LoadedModel, descriptors: np.ndarray) -> np.ndarray:
    """Descriptors in training standard deviations (as the heads see them, before clamping)."""
    network = model.network
    return ((torch.as_tensor(descriptors) - network.descriptor_mean) / network.descriptor_std).numpy()


def descriptors_out_of_range(model: LoadedModel, descriptors: np.ndarray) -> int:
    """How many of a cloud's descriptors lie beyond the model's training range: beyond the range its reference
    corals span (its own training corals, :meth:`Novelty.out_of_range`) where it carries them, else beyond the
    ±``DESCRIPTOR_CLAMP`` training σ at which its heads clamp them.

    A fine-tuned model keeps the standardisation of the model it started from, so its own training corals may lie
    many σ out (a quarter of the photo model's do): only the reference tells what it learnt from.
    """
    if model.novelty is not None and model.novelty.reference.shape[-1] == descriptors.shape[-1]:
        return model.novelty.out_of_range(standardised_descriptors(model, descriptors))
    return model.network.descriptors_out_of_range(torch.from_numpy(descriptors))


def scene_texture_scale(scene: Scene | None) -> float | None:
    """How many pixels the finest texture of a photo-path scene's photos spans (None for no scene, or one of
    another kind: ``reconstruct.pipeline.photo_texture_scale``)."""
    if scene is None:
        return None
    from coralmeter.reconstruct.pipeline import photo_texture_scale

    return photo_texture_scale(scene)


def scene_cut_share(scene: Scene | None) -> float | None:
    """Share of a scene's views in which the frame cuts the colony (``reconstruct.pipeline.cut_share`` of its masks;
    None for no scene, or one without masks)."""
    if scene is None or any(frame.mask_path is None for frame in scene.frames):
        return None
    from coralmeter.reconstruct.pipeline import cut_share

    return cut_share([frame.load_mask() for frame in scene.frames])


def capture_geometry(scene: Scene | str | Path | None, centre: np.ndarray) -> tuple[int | None, float | None]:
    """(views, one-sidedness about ``centre``) of a scene; (None, None) when no scene is given."""
    if scene is None:
        return None, None
    if not isinstance(scene, Scene):
        from coralmeter.io.scene import load_scene

        scene = load_scene(scene)
    positions = np.array([frame.camera.position for frame in scene.frames])
    return len(scene.frames), one_sidedness(positions, centre)


@torch.no_grad()
def predict_cloud(model: LoadedModel, cloud: PointCloud, passes: int = 8, seed: int = 0,
                  calibrated: bool = True, scene: Scene | str | Path | None = None,
                  cache: DescriptorCache | None = None) -> Prediction:
    """Predict one coral, averaging ``passes`` random point subsets and symmetries.

    Args:
        model: a loaded model.
        cloud: the coral's cloud, made as the model's recipe says.
        passes: forward passes (each a random subset of the points and one of the 8 symmetries).
        seed: seed of the subsets.
        calibrated: scale σ by the model's calibration factors.
        scene: the scene the cloud came from (needed by models that read silhouettes).
        cache: where the cloud's descriptors are kept (None: computed afresh).

    The spread of the passes adds to the network's own variance, then the calibration factor
    (fit on the validation split) scales the standard deviation — or, for a model with a σ
    widening (:mod:`coralmeter.novelty`), σ grows with how unlike the training set the input is.
    """
    points, confidence = model_points(cloud)
    rng = np.random.default_rng(seed)
    recipe = model.recipe
    batch = np.stack([
        symmetry_transform(cloud_to_input(points, confidence, recipe.n_points, rng, recipe.use_confidence), code % 8)
        for code in range(passes)
    ])
    descriptors = model_descriptors(model.settings, cloud, scene, cache)
    outside = 0
    if descriptors is not None:
        outside = descriptors_out_of_range(model, descriptors)
        descriptors = torch.from_numpy(np.repeat(descriptors[None], passes, axis=0))
    outputs, head_inputs = model.network(torch.from_numpy(batch), descriptors, with_features=True)
    embedding = np.concatenate([head_inputs[t].double().mean(dim=0).numpy() for t in TARGETS])
    values: dict[str, float] = {}
    network_std: dict[str, float] = {}
    for target in TARGETS:
        mu, log_var = (t.double().numpy() for t in outputs[target])
        network_std[target] = float(np.sqrt(np.exp(log_var).mean() + mu.var()))
        values[target] = float(mu.mean())
        values[f"{target}_std"] = network_std[target] * (model.calibration[target] if calibrated else 1.0)
    novelty = None
    if model.novelty is not None and calibrated:
        if scene is not None and not isinstance(scene, Scene):
            from coralmeter.io.scene import load_scene

            scene = load_scene(scene)
        views, one_sided = capture_geometry(scene, cloud.centre)
        texture = scene_texture_scale(scene) if model.novelty.blur_widening is not None else None
        cut = scene_cut_share(scene) if model.novelty.cut_widening is not None else None
        forced = cloud.meta.get("extractor") != recipe.extractor
        standard = None if descriptors is None else standardised_descriptors(model, descriptors[0].numpy())
        second = second_answer(model, cloud, passes, seed, scene, cache)
        features = model.novelty.features(standard, model.novelty.trained_views if views is None else views, one_sided,
                                          forced=forced, embedding=embedding,
                                          disagreement=None if second is None else disagreement(values, second))
        unfamiliar = model.novelty.unfamiliar_shape(features, cut)
        widening = {}
        for target in TARGETS:
            relative = model.novelty.relative_std(target, network_std[target] / values[target], features,
                                                  texture_scale=texture, cut_share=cut)
            std = relative * values[target]
            widening[target] = std / max(values[f"{target}_std"], 1e-300)
            values[f"{target}_std"] = std
        novelty = {"descriptor_distance": None if standard is None else model.novelty.descriptor_distance(standard),
                   "embedding_distance": model.novelty.embedding_distance(embedding),
                   "views": views, "one_sided": one_sided, "extractor_forced": forced, "widening": widening,
                   "beyond_calibration": model.novelty.beyond_calibration(features, texture, cut),
                   "unfamiliar_shape": unfamiliar, "shape_alarm": model.novelty.alarm_for(cut),
                   "alarm_widening": dict(model.novelty.alarm_widening) if unfamiliar and model.novelty.alarm_widening
                   else None,
                   "second_opinion": None if second is None else {"checkpoint": model.second.source, **second},
                   "texture_scale": texture,
                   "blur_widening": dict(model.novelty.blur_widening) if model.novelty.blurred(texture) else None,
                   "cut_share": cut,
                   "cut_widening": dict(model.novelty.cut_widening) if model.novelty.cut(cut) else None}
    return Prediction(n_points=len(cloud), descriptors_out_of_range=outside,
                      n_descriptors=0 if descriptors is None else int(descriptors.shape[-1]), novelty=novelty,
                      network_std=network_std, embedding=embedding, **values)


def second_answer(model: LoadedModel, cloud: PointCloud, passes: int = 8, seed: int = 0,
                  scene: Scene | str | Path | None = None, cache: DescriptorCache | None = None) -> dict[str, float] | None:
    """The normalised μ of each target that ``model``'s second model gives the same cloud (None without one).

    The second model reads the cloud as it is, made by the first model's recipe: its answer is a
    check on the first one's, not a measurement of its own.
    """
    if model.second is None:
        return None
    other = predict_cloud(model.second, cloud, passes=passes, seed=seed, calibrated=False, scene=scene, cache=cache)
    return {target: float(getattr(other, target)) for target in TARGETS}
