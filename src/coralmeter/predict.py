"""``coralmeter predict``: volume and surface area of one captured colony."""

from __future__ import annotations

import re
import time
from dataclasses import asdict, dataclass
from pathlib import Path

from coralmeter.errors import CoralmeterError
from coralmeter.inference import LoadedModel, load_model, predict_cloud

_UNITS_CM = {"mm": 0.1, "cm": 1.0, "m": 100.0, "in": 2.54}


def parse_length_cm(text: str) -> float:
    """'12.5cm', '125 mm', '0.125m', '5in' or a bare number (cm) -> centimetres."""
    match = re.fullmatch(r"\s*([0-9]*\.?[0-9]+(?:[eE][-+]?[0-9]+)?)\s*([a-zA-Z]*)\s*", str(text))
    unit = match.group(2).lower() if match else ""
    if not match or (unit and unit not in _UNITS_CM):
        raise CoralmeterError(f"cannot read the length {text!r}: write a number with mm, cm, m or in, e.g. 12.5cm")
    value = float(match.group(1)) * _UNITS_CM.get(unit, 1.0)
    if value <= 0:
        raise CoralmeterError(f"--max-dimension must be positive, got {text!r}")
    return value


@dataclass
class ScenePrediction:
    """The JSON contract of ``coralmeter predict --json`` (DESIGN.md)."""

    volume: float
    volume_std: float
    surface_area: float
    surface_area_std: float
    units: str
    extractor: str
    n_points: int
    checkpoint: str

    def to_dict(self) -> dict:
        return asdict(self)


def predict_scene(scene: str | Path, checkpoint: str | Path | None = None, extractor: str | None = None,
                  max_dimension: str | float | None = None, force: bool = False,
                  model: LoadedModel | None = None, extractor_options: dict | None = None) -> tuple[ScenePrediction, dict]:
    """Extract a cloud from ``scene`` and predict; absolute units when a scale is known.

    The scale comes from ``max_dimension`` (the colony's real largest extent) or, failing
    that, from a metric scene (``"scale": {"unit_cm": ...}`` in transforms.json). The
    extractor runs with the settings the model was trained on (e.g. the depth noise model),
    which ``extractor_options`` can override.

    Returns:
        The prediction and timing details (seconds per stage).
    """
    from coralmeter.extract import extract_scene
    from coralmeter.io.scene import load_scene

    scene_info = load_scene(scene)
    model = model or load_model(checkpoint)
    trained_on = model.config.extractor
    extractor = extractor or trained_on
    if extractor != trained_on and not force:
        raise CoralmeterError(
            f"this model was trained on {trained_on!r} clouds; {extractor!r} clouds would give wrong numbers: "
            f"use --extractor {trained_on}, a checkpoint trained on {extractor}, or --force"
        )
    length_cm = parse_length_cm(max_dimension) if max_dimension is not None else None
    started = time.perf_counter()
    options = dict(model.trained_on.get("extractor_options", {})) if extractor == trained_on else {}
    options.update(extractor_options or {})
    cloud = extract_scene(scene, extractor, **options)
    extracted = time.perf_counter()
    normalised = predict_cloud(model, cloud, scene=scene_info)
    predicted = time.perf_counter()
    if length_cm is None and scene_info.unit_cm is not None:
        length_cm = cloud.scale * scene_info.unit_cm
    factor_volume = length_cm**3 if length_cm else 1.0
    factor_area = length_cm**2 if length_cm else 1.0
    result = ScenePrediction(
        volume=normalised.volume * factor_volume, volume_std=normalised.volume_std * factor_volume,
        surface_area=normalised.surface_area * factor_area,
        surface_area_std=normalised.surface_area_std * factor_area,
        units="cm" if length_cm else "normalized", extractor=extractor, n_points=len(cloud),
        checkpoint=model.source,
    )
    return result, {"extract_s": extracted - started, "predict_s": predicted - extracted, "length_cm": length_cm}


def format_table(prediction: ScenePrediction) -> str:
    """A human-readable summary."""
    volume_unit, area_unit = ("cm³", "cm²") if prediction.units == "cm" else ("(bbox max side = 1)", "(bbox max side = 1)")
    lines = [
        f"volume        {prediction.volume:12.5g} ± {prediction.volume_std:.3g} {volume_unit}",
        f"surface area  {prediction.surface_area:12.5g} ± {prediction.surface_area_std:.3g} {area_unit}",
        f"({prediction.n_points} points from the {prediction.extractor} extractor; ± is one σ; model {prediction.checkpoint})",
    ]
    if prediction.units != "cm":
        lines.append("pass --max-dimension (e.g. 12.5cm), the colony's largest extent, for cm³ and cm²")
    return "\n".join(lines)
