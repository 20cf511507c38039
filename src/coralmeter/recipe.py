"""A model's input recipe: everything about its inputs that its numbers depend on.

A model trained on noisy depth clouds reads clean ones as a different, smaller coral; one
that reads silhouettes needs masks; one trained on 30 ring views at 512×384 may be off on an
80° section. The recipe records all of it — the extractor and every one of its options
(point selection included), the points per pass, the descriptor groups and their versions,
the capture kind and the render settings of the training scenes — in every checkpoint
(``train``), and ``evaluate`` and ``predict`` compare it with each cloud and scene they are
given, naming the fields that differ.
"""

from __future__ import annotations

import dataclasses
import logging
from dataclasses import dataclass, field
from typing import Any, Iterable

from coralmeter.errors import CoralmeterError
from coralmeter.extract import with_defaults
from coralmeter.extract.base import RUNTIME_OPTIONS, PointCloud
from coralmeter.io.scene import RENDER_KEY, Scene
from coralmeter.render.base import RenderConfig

log = logging.getLogger(__name__)

CAPTURES = ("rendered", "photos")
"""Capture kinds: scenes rendered from meshes (exact cameras, masks and depth), or photographs."""


SCENE_SPECIFIC_RENDER = frozenset({"coral_seed", "version", "seed", "marker_placement", "background_drawn"})
"""Render record entries that belong to one scene or run (seeds, version, marker place), not to the capture set-up."""

APPEARANCE_RENDER = frozenset({"lights", "light_elevation_range_deg", "light_intensity", "ambient", "diffuse",
                               "specular", "specular_power", "default_color", "anti_aliasing", "no_rgb",
                               "texture", "background", "marker"})
"""Render settings that change only the colour images: compared only for extractors that read them."""

LATER_RENDER = {name: RenderConfig.__dataclass_fields__[name].default for name in ("texture", "background", "marker")}
"""Render settings added after scenes were first recorded, with the value every earlier render had (its default)."""

IMAGE_EXTRACTORS = frozenset({"vggt"})
"""Extractors whose clouds come from the colour images."""


def capture_kind(scene: Scene) -> str:
    """"rendered" for a scene that ``coralmeter render`` wrote, else "photos"."""
    return "rendered" if RENDER_KEY in scene.meta else "photos"


def render_settings(scene: Scene) -> dict[str, Any]:
    """The capture set-up a rendered scene records ({} for photographs), with its actual number of views."""
    record = scene.meta.get(RENDER_KEY)
    if not record:
        return {}
    # A scene rendered before a setting existed was rendered as its default: it compares as that.
    record = {**LATER_RENDER, **record}
    return {**{k: v for k, v in record.items() if k not in SCENE_SPECIFIC_RENDER}, "views": len(scene.frames)}


def _flatten(values: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    flat: dict[str, Any] = {}
    for key, value in values.items():
        if isinstance(value, dict):
            flat.update(_flatten(value, f"{prefix}{key}."))
        else:
            flat[f"{prefix}{key}"] = list(value) if isinstance(value, tuple) else value
    return flat


def _differences(expected: dict[str, Any], found: dict[str, Any], prefix: str) -> list[str]:
    expected, found = _flatten(expected), _flatten(found)
    names = sorted((set(expected) | set(found)) - RUNTIME_OPTIONS)
    return [f"{prefix}{name}: model {expected.get(name, '(unset)')!r}, input {found.get(name, '(unset)')!r}"
            for name in names if expected.get(name) != found.get(name)]


@dataclass(frozen=True)
class InputRecipe:
    """What a model reads. Stored in every checkpoint; compared with every input."""

    extractor: str = "depth"
    """The extractor whose clouds the model learnt from."""
    extractor_options: dict[str, Any] = field(default_factory=dict)
    """Every option of that extractor (its options dataclass as a dict), point selection included."""
    n_points: int = 1024
    """Points drawn from the cloud per forward pass."""
    use_confidence: bool = True
    """Whether confidence is the 4th input feature."""
    descriptors: dict[str, int] = field(default_factory=dict)
    """Descriptor groups the heads read, name → version (``coralmeter.models.descriptors.GROUPS``)."""
    capture: str = "rendered"
    """Capture kind of the training scenes: rendered or photos."""
    render: dict[str, Any] = field(default_factory=dict)
    """Render settings shared by every training scene (``RenderConfig`` fields; those that varied are left out)."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "InputRecipe":
        known = {f.name for f in dataclasses.fields(cls)}
        unknown = sorted(set(data) - known)
        if unknown:
            raise CoralmeterError(f"the checkpoint's input recipe has unknown fields {unknown}: "
                                  "it was written by a newer coralmeter; upgrade coralmeter")
        return cls(**data)

    def cloud_differences(self, cloud: PointCloud | dict[str, Any]) -> list[str]:
        """Fields in which a cloud (or its meta) was made otherwise than the model's training clouds."""
        meta = cloud.meta if isinstance(cloud, PointCloud) else cloud
        extractor = meta.get("extractor")
        if extractor != self.extractor:
            return [f"extractor: model {self.extractor!r}, input {extractor!r}"]
        return _differences(with_defaults(extractor, self.extractor_options), with_defaults(extractor, meta.get("settings", {})),
                            "extractor_options.")

    def scene_differences(self, scene: Scene) -> list[str]:
        """Fields in which ``scene`` was captured otherwise than the model's training scenes."""
        kind = capture_kind(scene)
        if kind != self.capture:
            return [f"capture: model {self.capture!r}, input {kind!r}"]
        expected, found = _flatten(self.render), _flatten(render_settings(scene))
        ignored = set() if self.extractor in IMAGE_EXTRACTORS else APPEARANCE_RENDER
        return [f"render.{name}: model {value!r}, input {found.get(name, '(unset)')!r}"
                for name, value in sorted(expected.items()) if name not in ignored and found.get(name) != value]

    def check_cloud(self, cloud: PointCloud, where: str, force: bool = False) -> list[str]:
        """Raise a user error when ``cloud`` differs from the recipe (``force``: log a warning instead).

        Returns:
            the differences (empty when the cloud matches).
        """
        differences = self.cloud_differences(cloud)
        if differences and not force:
            raise CoralmeterError(
                f"{where} was not made the way the model's training clouds were ({'; '.join(differences)}): "
                "re-extract it with the model's settings, use a checkpoint trained on such clouds, or pass --force")
        if differences:
            log.warning("%s differs from the model's training clouds: %s", where, "; ".join(differences))
        return differences


def common_settings(records: Iterable[dict[str, Any]]) -> dict[str, Any]:
    """The entries shared (same value) by every record; entries that vary are left out."""
    records = [_flatten(record) for record in records]
    if not records:
        return {}
    first = records[0]
    shared = {k: v for k, v in first.items() if all(record.get(k, object()) == v for record in records[1:])}
    return _unflatten(shared)


def _unflatten(flat: dict[str, Any]) -> dict[str, Any]:
    nested: dict[str, Any] = {}
    for key, value in flat.items():
        *parents, leaf = key.split(".")
        node = nested
        for parent in parents:
            node = node.setdefault(parent, {})
        node[leaf] = value
    return nested


def training_recipe(clouds: Iterable[tuple[str, dict[str, Any]]], scenes: Iterable[Scene], n_points: int,
                    use_confidence: bool, descriptors: dict[str, int]) -> InputRecipe:
    """The recipe of a model trained on these clouds (their path and meta) and scenes.

    Every training cloud must come from one extractor with one set of options; the render
    settings kept are those all training scenes share.

    Raises:
        CoralmeterError: when the clouds were extracted with different extractors or options.
    """
    reference: str | None = None
    for name, meta in clouds:
        if reference is None:
            reference = name
            recipe = InputRecipe(extractor=str(meta.get("extractor")), extractor_options=dict(meta.get("settings", {})))
            continue
        differences = recipe.cloud_differences(meta)
        if differences:
            raise CoralmeterError(
                f"the training clouds {reference} and {name} were extracted differently ({'; '.join(differences)}): "
                "re-extract the dataset with one setting, or train on one kind of cloud")
    if reference is None:
        raise CoralmeterError("no training clouds: run 'coralmeter extract' first")
    scenes = list(scenes)
    kinds = sorted({capture_kind(scene) for scene in scenes})
    if len(kinds) > 1:
        raise CoralmeterError("the training scenes mix rendered scenes and photographs: train on one capture kind")
    return dataclasses.replace(recipe, n_points=n_points, use_confidence=use_confidence, descriptors=dict(descriptors),
                               capture=kinds[0] if kinds else "rendered",
                               render=common_settings(render_settings(scene) for scene in scenes))
