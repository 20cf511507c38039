"""``coralmeter predict``: volume and surface area of one captured colony."""

from __future__ import annotations

import hashlib
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

from coralmeter.errors import CoralmeterError
from coralmeter.inference import LoadedModel, default_checkpoint, load_model, predict_cloud
from coralmeter.models.descriptors import DescriptorCache
from coralmeter.trust import capture_warnings, result_warnings, warning
from coralmeter.units import parse_length_cm

SCALE_CONFLICT_SHARE = 0.02
"""``max_dimension`` and a metric scene's own length differing by more than this share of the scene's give
``scale_conflict``."""


@dataclass
class ScenePrediction:
    """The JSON contract of ``coralmeter predict --json`` (README, "Data formats")."""

    volume: float
    volume_std: float
    surface_area: float
    surface_area_std: float
    units: str
    extractor: str
    n_points: int
    checkpoint: str
    warnings: list[dict[str, str]] = field(default_factory=list)
    """``{"code", "message"}`` for each reason to doubt the numbers; empty when there is none."""
    steps: list[str] = field(default_factory=lambda: ["extract", "predict"])
    """What ran: "reconstruct" (photos → scene) first when predict was given photos."""
    photos: dict | None = None
    """For photos: ``{"found", "used", "scene", "colony_pixels"}`` (photos in the folder, photos registered, the scene
    written, the pixels the colony spans in them as read) and ``"first_pass"`` when they were read again at another
    size (``{"max_image_size", "colony_pixels", "asked", "mask_area", "seconds"}``, with ``"read_again"``, the other
    reading's ``{"max_image_size", "colony_pixels", "mask_area"}``, when its masks disagreed and the photos were read
    at the first pass's size after all)."""
    novelty: dict | None = None
    """With a model calibrated for unlike inputs: ``{"descriptor_distance", "views", "widening"}``
    (how far the input lies from the training corals, and the factor σ was widened by)."""

    def to_dict(self) -> dict:
        return asdict(self)


def _cache_for(cache_dir: str | Path | None, scene: Path, extractor: str) -> DescriptorCache:
    if cache_dir is None:
        return DescriptorCache(None)
    name = hashlib.sha256(f"{scene.resolve()}|{extractor}".encode()).hexdigest()[:24]
    return DescriptorCache(Path(cache_dir) / f"{name}.json")


def predict_scene(scene: str | Path, checkpoint: str | Path | None = None, extractor: str | None = None,
                  max_dimension: str | float | None = None, force: bool = False,
                  model: LoadedModel | None = None, extractor_options: dict | None = None,
                  cache_dir: str | Path | None = None) -> tuple[ScenePrediction, dict]:
    """Extract a cloud from ``scene`` and predict; absolute units when a scale is known.

    The scale comes from ``max_dimension`` (the colony's real largest extent) or, failing
    that, from a metric scene (``"scale": {"unit_cm": ...}`` in transforms.json); given both,
    ``max_dimension`` is used, with a ``scale_conflict`` warning when the scene's own length
    differs from it by more than :data:`SCALE_CONFLICT_SHARE`. The
    extractor runs with every option of the model's input recipe (e.g. the depth noise model),
    which ``extractor_options`` can override; the cloud is then checked against the recipe.
    The arguments and the scene are checked before the model is loaded.

    Args:
        cache_dir: where descriptor values are kept between runs (None: not kept).

    Returns:
        The prediction and timing details (seconds per stage).

    Raises:
        CoralmeterError: for a bad scene, length or extractor, or an input that differs from
            the model's recipe (another extractor or options) without ``force``.
    """
    from coralmeter.extract import EXTRACTORS, extract_scene
    from coralmeter.io.scene import load_scene

    length_cm = parse_length_cm(max_dimension) if max_dimension is not None else None
    if extractor is not None:
        EXTRACTORS.check(extractor)
    scene_info = load_scene(scene)
    if model is None:
        from coralmeter.recipe import capture_kind

        model = load_model(checkpoint if checkpoint is not None else default_checkpoint(capture_kind(scene_info)))
    recipe = model.recipe
    extractor = extractor or recipe.extractor
    if extractor != recipe.extractor and not force:
        raise CoralmeterError(
            f"this model was trained on {recipe.extractor!r} clouds; {extractor!r} clouds would give wrong numbers: "
            f"use --extractor {recipe.extractor}, a checkpoint trained on {extractor}, or --force")
    warnings = capture_warnings(scene_info, recipe, needs_masks=True)
    started = time.perf_counter()
    options = dict(recipe.extractor_options) if extractor == recipe.extractor else {}
    options.update(extractor_options or {})
    cloud = extract_scene(scene, extractor, **options)
    extracted = time.perf_counter()
    if extractor == recipe.extractor:
        recipe.check_cloud(cloud, f"the cloud of {scene}", force=force)
    normalised = predict_cloud(model, cloud, scene=scene_info, cache=_cache_for(cache_dir, Path(scene), extractor))
    predicted = time.perf_counter()
    warnings += result_warnings(recipe, scene_info, cloud, normalised, model.calibrated)
    scene_length_cm = cloud.scale * scene_info.unit_cm if scene_info.unit_cm is not None else None
    if length_cm is None:
        length_cm = scene_length_cm
    elif scene_length_cm is not None and abs(length_cm - scene_length_cm) > SCALE_CONFLICT_SHARE * scene_length_cm:
        warnings.append(warning("scale_conflict", f"--max-dimension {length_cm:g} cm disagrees with the scene's own "
                                                  f"scale (colony {scene_length_cm:.3g} cm across): the numbers use "
                                                  "--max-dimension"))
    if length_cm is None:
        warnings.append(warning("scale_unknown", "no length given: the numbers are for the colony scaled to a largest "
                                                 "extent of 1; pass --max-dimension (e.g. 12.5cm) for cm³ and cm²"))
    factor_volume = length_cm**3 if length_cm else 1.0
    factor_area = length_cm**2 if length_cm else 1.0
    result = ScenePrediction(
        volume=normalised.volume * factor_volume, volume_std=normalised.volume_std * factor_volume,
        surface_area=normalised.surface_area * factor_area,
        surface_area_std=normalised.surface_area_std * factor_area,
        units="cm" if length_cm else "normalized", extractor=extractor, n_points=len(cloud),
        checkpoint=model.source, warnings=warnings, novelty=normalised.novelty,
    )
    return result, {"extract_s": extracted - started, "predict_s": predicted - extracted, "length_cm": length_cm}


def predict_photos(photos: str | Path, scene_out: str | Path | None = None, options=None, progress: bool = False,
                   **predict_options) -> tuple[ScenePrediction, dict]:
    """Reconstruct a folder of photos into a scene (beside the photos by default), then `predict_scene` it.

    Args:
        photos: the photo folder.
        scene_out: the scene folder to write (default: ``<photos>_scene`` beside the photos).
        options: `coralmeter.reconstruct.pipeline.ReconstructOptions`.
        predict_options: passed to `predict_scene`.
    """
    from coralmeter.reconstruct.pipeline import default_scene_dir, reconstruct

    started = time.perf_counter()
    scene_out = Path(scene_out) if scene_out is not None else default_scene_dir(photos)
    report = reconstruct(photos, scene_out, options, progress=progress)
    reconstructed = time.perf_counter() - started
    result, timings = predict_scene(scene_out, **predict_options)
    result.steps = ["reconstruct", *result.steps]
    scale = report.get("photo_scale", {})
    result.photos = {"found": report["photos"], "used": report["used"], "scene": str(scene_out),
                     "colony_pixels": scale.get("colony_pixels"),
                     **({"first_pass": scale["first_pass"]} if "first_pass" in scale else {})}
    return result, {**timings, "reconstruct_s": reconstructed, "reconstruct": report}


def format_table(prediction: ScenePrediction) -> str:
    """A human-readable summary."""
    volume_unit, area_unit = ("cm³", "cm²") if prediction.units == "cm" else ("(bbox max side = 1)", "(bbox max side = 1)")
    lines = [
        f"volume        {prediction.volume:12.5g} ± {prediction.volume_std:.3g} {volume_unit}",
        f"surface area  {prediction.surface_area:12.5g} ± {prediction.surface_area_std:.3g} {area_unit}",
        f"({prediction.n_points} points from the {prediction.extractor} extractor; ± is one σ; model {prediction.checkpoint})",
    ]
    if prediction.photos:
        photos, first = prediction.photos, prediction.photos.get("first_pass")
        spans = "" if photos.get("colony_pixels") is None else f"; the colony spans {photos['colony_pixels']:.0f} pixels in them"
        again = "" if not first else (f", read again after a first pass at up to {first['max_image_size']} pixels, "
                                      f"where it spanned {first['colony_pixels']:.0f}")
        if first and "read_again" in first:
            other = first["read_again"]
            again = (f", read at the first pass's size after all: read at up to {other['max_image_size']} pixels, "
                     f"their masks covered {other['mask_area']:.0%} of each photo against {first['mask_area']:.0%}")
        lines.append(f"(reconstructed from {photos['used']} of {photos['found']} photos into {photos['scene']}{spans}{again})")
    lines += [f"warning ({w['code']}): {w['message']}" for w in prediction.warnings]
    return "\n".join(lines)
