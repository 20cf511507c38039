"""``coralmeter reconstruct``: a folder of photos becomes a scene folder.

Steps: read the photos (EXIF focal lengths), masks (given, plain backdrop, or GrabCut seeded
from the colony's SfM points), cameras (COLMAP, an existing COLMAP model or transforms.json),
depth maps (plane-sweep stereo), scale (ArUco marker, a known largest dimension, or two points a
known distance apart marked in the photos). The scene
folder is written atomically; its ``transforms.json`` records every step under
``"coralmeter_reconstruct"``.
"""

from __future__ import annotations

import json
import logging
import tempfile
import time
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_dir
from coralmeter.io.scene import Camera, Scene, load_scene, save_npy, save_png, write_transforms
from coralmeter.reconstruct.sfm import (
    Intrinsics, SfmOptions, SfmResult, align_to_scene, read_colmap_model, run_sfm,
)

logger = logging.getLogger(__name__)

RECONSTRUCT_KEY = "coralmeter_reconstruct"
"""Top-level transforms.json key recording how a scene was reconstructed from photos."""

STEREO_PRESETS: tuple[str, ...] = ("default", "fast")
COLONY_PIXELS = 282.0
"""How many pixels the colony spans in the shipped photo model's training photos (:func:`colony_span`; the median
over its 448 colonies, 512×384 photos)."""
CUT_EDGE_SHARE = 0.02
"""A mask covering more than this share of its image's edge pixels shows a colony cut by the frame."""
WHOLE_IMAGE_SHARE = 0.99
"""A mask covering more than this share of its image is not a colony the frame cuts but a wrong mask."""
CUT_VIEWS_SHARE = 0.1
"""A capture with at least this share of its views cut by the frame (:func:`cut_share`) is a close-up: ``predict``
warns ``colony_cut``, and a model with a cut widening widens σ."""
MIN_WHOLE_VIEWS = 3
"""Fewest views showing the colony whole that :func:`colony_span` measures it from."""
TRAINED_SPAN = (244.0, 321.0)
"""The same, 5th to 95th percentile (``benchmarks/photo_resolution.py --spans``)."""
RESCALE_BAND = (0.8, 1.25)
"""A first pass whose colony spans within these factors of ``colony_pixels`` is kept; beyond, the photos are read
again at the size that brings it to ``colony_pixels``."""
PASSES_MASK_RATIO = 2.0
"""The masks of photos read again at another size cover within this factor of the first pass's (the median share of
a photo); beyond, that reading lost the colony and the photos are read at the first pass's size: a tabular colony
that fills the frame, read smaller, leaves too little of the ground past its rim to be told from its top."""

GROUND_SHARE_FOR_MASKS = 0.2
"""On a natural background, at least this share of SfM's points must lie on a ground plane..."""
COLONY_SHARE_FOR_MASKS = 0.02
"""...and at least this share above it, on the colony; else SIFT runs again on photos doubled in size. Smooth sand
gives the photos as they are few features, and then a plane through a few of the colony's points, or a tabular
colony's top (1 % of the points above it on one such colony; 7 % at the fewest among 140 colonies whose ground was
found), passes for the ground."""

ASPECT_TOLERANCE = 0.01
"""Given cameras (--colmap-model, --cameras) whose width/height differs from their photo's by more than this
relative share are refused: they were made from other photos."""


@dataclass
class ReconstructOptions:
    """How photos become a scene."""

    focal_px: float | None = None
    """Focal length of every photo in pixels (at the photos' full size); overrides EXIF."""
    intrinsics: Path | None = None
    """JSON file of intrinsics: fl_x, fl_y, cx, cy (and k1, k2, p1, p2) for all photos, or per photo under "photos"."""
    masks: Path | None = None
    """Folder of colony masks (PNG, white = colony), one per photo with the photo's name stem; else masks are made."""
    colmap_model: Path | None = None
    """An existing COLMAP model folder (cameras, images, points3D) of these photos, used instead of running SfM
    (its cameras rescaled to the photos' size; a camera of another aspect ratio is refused)."""
    cameras: Path | None = None
    """An existing transforms.json (nerfstudio, Metashape export) of these photos, used instead of running SfM
    (its cameras rescaled to the photos' size; a camera of another aspect ratio is refused)."""
    target: str | None = None
    """Scale target seen in the photos, e.g. aruco:4x4:5cm (dictionary and marker side)."""
    max_dimension: str | None = None
    """The colony's real largest extent (e.g. 12.5cm), recorded as the scene's scale."""
    scale_points: str | None = None
    """JSON file of two points a known distance apart marked in 2+ photos: {"distance": "10cm", "a": {PHOTO: [u, v],
    ...}, "b": {...}} (full-size pixels from the top-left corner), or {"pairs": [...]} of several; see README."""
    stereo: str = "fast"
    """Multi-view stereo preset: fast (half resolution; what the shipped photo model was trained on) or default
    (full resolution: depth maps about 1.6x as accurate, 4x slower)."""
    max_image_size: int = 512
    """Photos larger than this (long side, pixels) are scaled down first (the photo model's training photos were 512×384)."""
    colony_pixels: float = COLONY_PIXELS
    """Photos are scaled so that the colony spans about this many pixels, as in the photo model's training photos
    (244-321): every step works in pixels, and the model reads a colony photographed finer as smaller. Measured on the
    first pass's masks; beyond 226-353 the photos are read again at the size that gives this (never above their own
    size). 0 = --max-image-size alone."""
    sfm: SfmOptions = field(default_factory=SfmOptions)
    """Structure-from-motion settings."""

    def validate(self) -> "ReconstructOptions":
        """Check the values and return self.

        Raises:
            CoralmeterError: naming the first bad value.
        """
        if self.focal_px is not None and not (np.isfinite(self.focal_px) and self.focal_px > 0):
            raise CoralmeterError(f"--focal-px must be a positive number of pixels, got {self.focal_px}")
        if self.stereo not in STEREO_PRESETS:
            raise CoralmeterError(f"--stereo {self.stereo!r} is unknown: choose one of {', '.join(STEREO_PRESETS)}")
        if not (np.isfinite(self.colony_pixels) and (self.colony_pixels == 0 or self.colony_pixels >= 32)):
            raise CoralmeterError(f"--colony-pixels must be 0 (--max-image-size alone) or at least 32 pixels, got "
                                  f"{self.colony_pixels}")
        if self.max_image_size < 64:
            raise CoralmeterError(f"--max-image-size must be at least 64 pixels, got {self.max_image_size}")
        if self.colmap_model is not None and self.cameras is not None:
            raise CoralmeterError("give --colmap-model or --cameras, not both")
        for name in ("intrinsics", "cameras"):
            path = getattr(self, name)
            if path is not None and not Path(path).is_file():
                raise CoralmeterError(f"--{name} {path} does not exist: give the JSON file")
        for name in ("masks", "colmap_model"):
            path = getattr(self, name)
            if path is not None and not Path(path).is_dir():
                raise CoralmeterError(f"--{name.replace('_', '-')} {path} is not a folder")
        scales = [flag for flag, value in (("--target", self.target), ("--max-dimension", self.max_dimension),
                                           ("--scale-points", self.scale_points)) if value is not None]
        if len(scales) > 1:
            raise CoralmeterError(f"give one scale, not {' and '.join(scales)}: --target (a marker), "
                                  "--max-dimension (the colony's size) or --scale-points (two marked points)")
        if self.scale_points is not None:
            from coralmeter.reconstruct.scale import read_scale_points

            read_scale_points(self.scale_points)
        if self.target is not None:
            from coralmeter.reconstruct.scale import parse_target

            parse_target(self.target)
        if self.max_dimension is not None:
            from coralmeter.units import parse_length_cm

            parse_length_cm(self.max_dimension)
        self.sfm.validate()
        return self


def is_photo_folder(folder: str | Path) -> bool:
    """True for a folder of photos that is not a scene folder (no transforms.json)."""
    from coralmeter.reconstruct.photos import PHOTO_SUFFIXES

    folder = Path(folder)
    return (folder.is_dir() and not (folder / "transforms.json").exists()
            and any(path.suffix.lower() in PHOTO_SUFFIXES for path in folder.iterdir()))


def default_scene_dir(photos: str | Path) -> Path:
    """Where ``predict PHOTOS`` puts the scene: a new folder beside the photos, never inside them."""
    photos = Path(photos).resolve()
    return photos.with_name(f"{photos.name}_scene")


@dataclass
class Registration:
    """Photos with their cameras: what every later step of the photo path starts from.

    Attributes:
        names: the photos' file names.
        images: (H, W, 3) uint8 photos, scaled to at most ``max_image_size``.
        masks: given or backdrop masks per photo, or None (a natural background: made after SfM).
        mask_report: how the masks were made.
        result: cameras per photo (None = not registered) and sparse points, in COLMAP's world.
        seconds: per step.
        photo_sizes: each photo's full size (width, height), as shown.
        scale_points: the marked pairs of ``--scale-points``, checked against the photos; None without.
    """

    names: list[str]
    images: list[np.ndarray]
    masks: list[np.ndarray] | None
    mask_report: dict[str, Any]
    result: SfmResult
    seconds: dict[str, float]
    photo_sizes: list[tuple[int, int]] = field(default_factory=list)
    scale_points: list[Any] | None = None


def register_photos(photos: str | Path, options: ReconstructOptions | None = None,
                    scratch: str | Path | None = None) -> Registration:
    """Read a photo folder, make the masks a plain backdrop allows, and find the cameras.

    Args:
        photos: the photo folder.
        options: reconstruct settings.
        scratch: folder for SfM's temporary files (its database and models); None = the system's temporary folder.

    Raises:
        CoralmeterError: for a bad folder or options, or photos that do not register.
    """
    from coralmeter.reconstruct.photos import read_photos

    options = (options or ReconstructOptions()).validate()
    photos_dir = Path(photos)
    started = time.perf_counter()
    listed = read_photos(photos_dir)
    names = [photo.path.name for photo in listed]
    photo_sizes = [(photo.width, photo.height) for photo in listed]
    scale_points = None
    if options.scale_points is not None:
        # Checked against the photos now, before the long steps.
        from coralmeter.reconstruct.scale import read_scale_points

        scale_points = read_scale_points(options.scale_points, dict(zip(names, photo_sizes)), folder=photos_dir)
    images, intrinsics = _load_photos(listed, options)
    if options.target is not None:
        # Looked for now: a capture that framed the marker out is refused before SfM and stereo, not after.
        from coralmeter.reconstruct.scale import parse_target, require_marker

        shrunk = any(max(image.shape[:2]) < max(size) for image, size in zip(images, photo_sizes))
        require_marker(images, parse_target(options.target), (lambda index: listed[index].load()) if shrunk else None)
    seconds = {"read": time.perf_counter() - started}
    mark = time.perf_counter()
    masks, mask_report = _given_or_backdrop_masks(photos_dir, listed, images, options)
    seconds["masks"] = time.perf_counter() - mark
    mark = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="coralmeter-sfm-", dir=scratch) as work:
        result = _cameras(Path(work), names, images, intrinsics, masks, options, photo_sizes)
    seconds["cameras"] = time.perf_counter() - mark
    return Registration(names, images, masks, mask_report, result, seconds, photo_sizes, scale_points)


def reconstruct(photos: str | Path, out: str | Path, options: ReconstructOptions | None = None,
                progress: bool = False, scratch: str | Path | None = None) -> dict[str, Any]:
    """Turn a folder of photos into a scene folder at ``out`` (written atomically).

    Writes ``images/NNN.png`` (the registered photos, scaled and undistorted to the pinhole
    cameras), ``masks/NNN.png``, ``depth/NNN.npy`` (z-depth, 0 = none),
    ``depth/NNN_confidence.npy`` (per-pixel stereo confidence in [0, 1]) and
    ``transforms.json`` with the cameras, ``scale.unit_cm`` when a scale is known, and the
    report under ``"coralmeter_reconstruct"``. Only photos that registered become frames.

    Args:
        photos: the photo folder.
        out: the scene folder to write (an existing one is replaced).
        options: reconstruct settings.
        progress: show progress bars.
        scratch: folder for temporary files (SfM's database and models); None = the system's temporary folder.

    Returns:
        The report: steps run, photos found and used, registration, masks, stereo, scale, seconds.

    Raises:
        CoralmeterError: for a bad folder or options, photos that do not register, or masks
            that find no colony.
    """
    return _reconstruct(Path(photos), Path(out), (options or ReconstructOptions()).validate(), progress, scratch)


def _reconstruct(photos_dir: Path, out: Path, options: ReconstructOptions, progress: bool, scratch: str | Path | None,
                 first_pass: dict[str, Any] | None = None) -> dict[str, Any]:
    """:func:`reconstruct` once at ``options.max_image_size``, and again at another size when the colony spans too
    few or too many pixels there (``first_pass`` records the first one's size, span and seconds)."""
    if out.resolve() == photos_dir.resolve() or photos_dir.resolve() in out.resolve().parents:
        raise CoralmeterError(f"the scene folder {out} lies inside the photo folder {photos_dir}: write it elsewhere")
    started = time.perf_counter()
    from tqdm.auto import tqdm

    # Stereo has its own bar; this one says which step the long ones (SfM, GrabCut) are at.
    steps = tqdm(total=4, desc="reconstruct: cameras", disable=not progress, unit="step", leave=False)
    registration = register_photos(photos_dir, options, scratch)
    steps.update()
    steps.set_description("reconstruct: masks")
    names, images, masks, mask_report, result = (registration.names, registration.images, registration.masks,
                                                 registration.mask_report, registration.result)
    seconds = dict(registration.seconds)
    report: dict[str, Any] = {"photos": len(names), "steps": ["read", "cameras"], "cameras": result.report}
    keep = [i for i, camera in enumerate(result.cameras) if camera is not None]
    cameras, points, similarity = align_to_scene([result.cameras[i] for i in keep], result.points)
    # Marked points need only the cameras: measured now, a bad mark is refused before the long steps.
    marked = _points_scale(registration, keep, cameras) if registration.scale_points is not None else None
    images = [_undistort(images[i], result.cameras[i], result.distortion[i]) for i in keep]

    mark = time.perf_counter()
    if masks is None or (mask_report["method"][0] == "backdrop" and len(points)):
        # Made (again) with the colony's SfM points: they catch a smooth natural background taken for a backdrop.
        from coralmeter.reconstruct.masks import auto_masks

        cards = None
        if options.target is not None:
            from coralmeter.reconstruct.scale import marker_regions, parse_target

            cards = marker_regions(images, parse_target(options.target))
        masks, mask_report = auto_masks(images, cameras, points, exclude=cards)
        if cards is not None:
            mask_report["marker_photos"] = sum(card is not None for card in cards)
    else:
        masks = [_undistort(masks[i], result.cameras[i], result.distortion[i], nearest=True) for i in keep]
    seconds["masks"] += time.perf_counter() - mark
    _check_masks(masks, [names[i] for i in keep])
    span = colony_span(masks)
    mask_area = float(np.median([mask.mean() for mask in masks]))
    size = _rescaled_size(options, span, max(max(image.shape[:2]) for image in images),
                          max(max(photo) for photo in registration.photo_sizes))
    if size is not None:
        steps.close()
        logger.info("the colony spans %.0f pixels in the photos read at up to %d: reading them again at %d so that it spans "
                    "about %.0f (--colony-pixels)", span, options.max_image_size, size, options.colony_pixels)
        first = {"max_image_size": options.max_image_size, "colony_pixels": span, "asked": options.colony_pixels,
                 "mask_area": mask_area, "seconds": time.perf_counter() - started}
        return _reconstruct(photos_dir, out, replace(options, max_image_size=size, colony_pixels=0), progress, scratch,
                            first_pass=first)
    if first_pass is not None and "read_again" not in first_pass and not (
            1 / PASSES_MASK_RATIO <= mask_area / max(first_pass["mask_area"], 1e-9) <= PASSES_MASK_RATIO):
        steps.close()
        logger.warning("read at up to %d pixels, the photos' masks cover %.0f %% of each (median), read at up to %d "
                       "%.0f %%: one reading lost the colony or took in the ground round it, so they are read at %d, "
                       "the first pass's size, after all", options.max_image_size, 100 * mask_area,
                       first_pass["max_image_size"], 100 * first_pass["mask_area"], first_pass["max_image_size"])
        again = {"max_image_size": options.max_image_size, "colony_pixels": span, "mask_area": mask_area}
        first = {**first_pass, "read_again": again, "seconds": time.perf_counter() - started + first_pass["seconds"]}
        return _reconstruct(photos_dir, out, replace(options, max_image_size=first_pass["max_image_size"]), progress,
                            scratch, first_pass=first)
    report["photo_scale"] = {"colony_pixels": span, **({"first_pass": first_pass} if first_pass else {})}
    report["steps"].append("masks")
    steps.update()
    steps.set_description("reconstruct: stereo")
    report["masks"] = mask_report

    mark = time.perf_counter()
    depths = _stereo(cameras, images, masks, points, options, progress)
    _check_depths(depths, masks, [names[i] for i in keep])
    seconds["stereo"] = time.perf_counter() - mark
    report["steps"].append("stereo")
    steps.update()
    steps.set_description("reconstruct: scale and files")
    report["stereo"] = {"preset": options.stereo,
                        "coverage": [float((d > 0).sum() / max(1, m.sum())) for (d, _), m in zip(depths, masks)]}

    mark = time.perf_counter()
    unit_cm, scale_report = _scale(options, images, cameras, depths, masks, marked)
    given_unit_cm = result.report.get("unit_cm")
    if unit_cm is None and given_unit_cm:
        # A metric camera file: its unit, through the alignment's change of scale.
        unit_cm = given_unit_cm / float(np.linalg.norm(similarity[:3, 0]))
        scale_report = {"source": "cameras", "unit_cm": unit_cm}
    seconds["scale"] = time.perf_counter() - mark
    if scale_report:
        report["steps"].append("scale")
        report["scale"] = scale_report
    report["used"] = len(keep)
    report["used_photos"] = [names[i] for i in keep]
    report["options"] = _jsonable(asdict(options))

    steps.update()
    steps.close()
    with atomic_dir(out) as folder:
        frames = []
        for index, (image, mask, (depth, confidence)) in enumerate(zip(images, masks, depths)):
            name = f"{index:03d}"
            save_png(folder / "images" / f"{name}.png", image)
            save_png(folder / "masks" / f"{name}.png", mask.astype(np.uint8) * np.uint8(255))
            save_npy(folder / "depth" / f"{name}.npy", depth.astype(np.float32))
            save_npy(folder / "depth" / f"{name}_confidence.npy", confidence.astype(np.float32))
            frames.append({"file_path": f"images/{name}.png", "mask_path": f"masks/{name}.png",
                           "depth_file_path": f"depth/{name}.npy",
                           "depth_confidence_path": f"depth/{name}_confidence.npy",
                           "original_file": names[keep[index]]})
        seconds["total"] = time.perf_counter() - started + (first_pass["seconds"] if first_pass else 0.0)
        report["seconds"] = seconds
        write_transforms(folder, frames, cameras, unit_cm=unit_cm, extra={RECONSTRUCT_KEY: _jsonable(report)})
    logger.info("reconstructed %d of %d photos into %s in %.1f s", len(keep), len(names), out, seconds["total"])
    return report


def edge_share(mask: np.ndarray) -> float:
    """Share of an image's edge pixels (its outermost rows and columns) that its mask covers."""
    edge = int(mask[0].sum()) + int(mask[-1].sum()) + int(mask[1:-1, 0].sum()) + int(mask[1:-1, -1].sum())
    height, width = mask.shape
    return edge / (2 * (height + width) - 4)


def frame_cuts(mask: np.ndarray) -> bool:
    """Whether the frame cuts the colony in a view: its mask covers more than :data:`CUT_EDGE_SHARE` of the image's
    edge (a mask covering the whole image, or none of it, counts as uncut)."""
    return CUT_EDGE_SHARE < edge_share(mask) and mask.mean() <= WHOLE_IMAGE_SHARE


def cut_share(masks: list[np.ndarray]) -> float:
    """Share of the views in which the frame cuts the colony (:func:`frame_cuts`)."""
    if not masks:
        return 0.0
    return sum(frame_cuts(mask) for mask in masks) / len(masks)


def colony_span(masks: list[np.ndarray]) -> float:
    """How many pixels the colony spans in its photos: the median over the views of the longer side of its mask's
    bounding box (0 when no mask shows it). Views in which the frame cuts the colony (:func:`edge_share` above
    :data:`CUT_EDGE_SHARE`) are left out while :data:`MIN_WHOLE_VIEWS` others show it whole: the frame, not the
    colony, bounds their masks."""
    whole = [mask for mask in masks if edge_share(mask) <= CUT_EDGE_SHARE]
    spans = []
    for mask in whole if len(whole) >= MIN_WHOLE_VIEWS else masks:
        rows, columns = np.nonzero(np.any(mask, axis=1))[0], np.nonzero(np.any(mask, axis=0))[0]
        if len(rows):
            spans.append(max(rows[-1] - rows[0], columns[-1] - columns[0]) + 1)
    return float(np.median(spans)) if spans else 0.0


def photo_texture_scale(scene: Scene) -> float | None:
    """How blurred the photos of a scene that ``reconstruct`` made are (``masks.capture_texture_scale`` of its
    images); None for a scene of another kind, one whose images are not all there, or without OpenCV."""
    from coralmeter.errors import MissingExtraError
    from coralmeter.reconstruct.masks import capture_texture_scale

    if RECONSTRUCT_KEY not in scene.meta or any(frame.image_path is None for frame in scene.frames):
        return None
    try:
        return capture_texture_scale([frame.load_image() for frame in scene.frames])
    except MissingExtraError:
        return None


def _rescaled_size(options: ReconstructOptions, span: float, size: int, largest: int) -> int | None:
    """The long side to read the photos at again so that the colony spans ``options.colony_pixels``, or None to
    keep ``size`` (the span is close enough, or the photos are too small to give it)."""
    if not options.colony_pixels or not span:
        return None
    if RESCALE_BAND[0] <= span / options.colony_pixels <= RESCALE_BAND[1]:
        return None
    wanted = min(largest, max(64, round(size * options.colony_pixels / span)))
    return wanted if abs(wanted - size) > 0.05 * size else None


def _jsonable(value: Any) -> Any:
    return json.loads(json.dumps(value, default=lambda item: str(item) if isinstance(item, Path) else float(item)))


def _load_photos(listed: list, options: ReconstructOptions) -> tuple[list[np.ndarray], list[Intrinsics | None]]:
    """Photos as RGB arrays no larger than ``max_image_size``, and their intrinsics at that size."""
    given = _read_intrinsics(options.intrinsics) if options.intrinsics else None
    images, intrinsics = [], []
    for photo in listed:
        image = photo.load()
        height, width = image.shape[:2]
        known = None
        if given is not None:
            entry = given.get(photo.path.name, given.get(photo.path.stem, given.get("*")))
            if entry is None:
                raise CoralmeterError(f"{options.intrinsics} has no intrinsics for {photo.path.name}: "
                                      "give them for every photo, or globally")
            known = Intrinsics(width, height, entry["fl_x"], entry["fl_y"], entry["cx"], entry["cy"],
                               tuple(float(entry.get(k, 0.0)) for k in ("k1", "k2", "p1", "p2")))
        elif options.focal_px is not None:
            known = Intrinsics.from_focal(width, height, options.focal_px)
        elif photo.focal_px is not None:
            known = Intrinsics.from_focal(width, height, photo.focal_px)
        factor = min(1.0, options.max_image_size / max(width, height))
        if factor < 1.0:
            size = (max(1, round(width * factor)), max(1, round(height * factor)))
            image = np.asarray(Image.fromarray(image).resize(size, Image.Resampling.LANCZOS))
            if known is not None:
                sx, sy = size[0] / width, size[1] / height
                known = Intrinsics(size[0], size[1], known.fl_x * sx, known.fl_y * sy, known.cx * sx, known.cy * sy,
                                   known.distortion)
        images.append(image)
        intrinsics.append(known)
    return images, intrinsics


def _read_intrinsics(path: Path) -> dict[str, dict[str, float]]:
    """``{"fl_x", "fl_y", "cx", "cy"}`` for every photo ("*") or per photo under ``"photos"``."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, json.JSONDecodeError, UnicodeDecodeError) as error:
        raise CoralmeterError(f"--intrinsics {path} is not readable JSON ({error}): see README, 'Photos'") from error
    entries = dict(data.get("photos", {})) if isinstance(data, dict) else {}
    if isinstance(data, dict) and "fl_x" in data:
        entries["*"] = data
    if not entries:
        raise CoralmeterError(f"--intrinsics {path} holds neither fl_x, fl_y, cx, cy nor per-photo entries under 'photos'")
    for name, entry in entries.items():
        try:
            values = [float(entry[key]) for key in ("fl_x", "fl_y", "cx", "cy")]
        except (KeyError, TypeError, ValueError) as error:
            raise CoralmeterError(f"--intrinsics {path}: {name!r} lacks a number for {error}: give fl_x, fl_y, cx, cy") from error
        if not all(np.isfinite(values)) or values[0] <= 0 or values[1] <= 0:
            raise CoralmeterError(f"--intrinsics {path}: {name!r} has a focal length that is not a positive number")
    return entries


def _given_or_backdrop_masks(photos_dir: Path, listed: list, images: list[np.ndarray],
                             options: ReconstructOptions) -> tuple[list[np.ndarray] | None, dict[str, Any]]:
    """User masks, or backdrop masks when every photo has a plain backdrop; None for natural backgrounds."""
    if options.masks is not None:
        masks = []
        for photo, image in zip(listed, images):
            candidates = [options.masks / f"{photo.path.stem}.png", options.masks / f"{photo.path.name}.png",
                          options.masks / photo.path.name]
            path = next((c for c in candidates if c.is_file()), None)
            if path is None:
                raise CoralmeterError(f"--masks {options.masks} has no mask for {photo.path.name} "
                                      f"(looked for {photo.path.stem}.png): give one mask per photo")
            mask = Image.open(path).convert("L")
            if mask.size != (image.shape[1], image.shape[0]):
                mask = mask.resize((image.shape[1], image.shape[0]), Image.Resampling.NEAREST)
            masks.append(np.asarray(mask) >= 128)
        return masks, {"method": ["given"] * len(masks), "area_fraction": [float(m.mean()) for m in masks]}
    from coralmeter.reconstruct.masks import backdrop_mask

    found = [backdrop_mask(image) for image in images]
    if all(item is not None for item in found):
        masks = [item[0] for item in found]
        return masks, {"method": ["backdrop"] * len(masks), "area_fraction": [float(m.mean()) for m in masks]}
    return None, {}


def _cameras(scratch: Path, names: list[str], images: list[np.ndarray], intrinsics: list[Intrinsics | None],
             masks: list[np.ndarray] | None, options: ReconstructOptions,
             photo_sizes: list[tuple[int, int]]) -> SfmResult:
    if options.colmap_model is not None:
        given = read_colmap_model(options.colmap_model, names)
        given.cameras = _fit_to_photos(given.cameras, names, photo_sizes, images,
                                       f"--colmap-model {options.colmap_model}")
        return given
    if options.cameras is not None:
        given = _transforms_cameras(options.cameras, names, images, photo_sizes)
        if masks is None:
            # A natural background: GrabCut needs the colony's sparse points, which SfM finds.
            _with_sparse_points(given, _run_sfm(scratch, names, images, intrinsics, masks, options))
        return given
    return _run_sfm(scratch, names, images, intrinsics, masks, options)


def _with_sparse_points(given: SfmResult, found: SfmResult) -> None:
    """Put SfM's sparse points into the given cameras' world (a similarity fitted on the camera centres)."""
    from coralmeter.reconstruct.sfm import similarity_between

    both = [i for i, (a, b) in enumerate(zip(found.cameras, given.cameras)) if a is not None and b is not None]
    if len(both) < 3:
        raise CoralmeterError("too few photos registered to find the colony's sparse points for its masks: "
                              "give masks with --masks")
    scale, rotation, shift, _ = similarity_between([found.cameras[i] for i in both], [given.cameras[i] for i in both])
    given.points = scale * found.points @ rotation.T + shift
    given.report["sparse_points"] = {"points": len(found.points), "registered": len(both)}


def _run_sfm(scratch: Path, names: list[str], images: list[np.ndarray], intrinsics: list[Intrinsics | None],
             masks: list[np.ndarray] | None, options: ReconstructOptions) -> SfmResult:
    """Structure from motion; on a natural background (no masks yet), again on photos doubled when the points of
    SIFT on the photos as they are do not tell the ground from the colony (``_has_ground``): smooth sand gives it
    few points, and the masks need the ground's."""
    image_dir = scratch / "images"
    image_dir.mkdir()
    for name, image in zip(names, images):
        Image.fromarray(image).save(image_dir / name, format="PNG", compress_level=0)  # read once, then deleted
    mask_dir = None
    if masks is not None:
        mask_dir = scratch / "masks"
        mask_dir.mkdir()
        for name, mask in zip(names, masks):
            Image.fromarray(mask.astype(np.uint8) * np.uint8(255)).save(mask_dir / f"{name}.png")
    result = run_sfm(image_dir, names, intrinsics, scratch / "colmap", options.sfm, mask_dir=mask_dir)
    if masks is not None or options.sfm.upsample != "auto" or result.report.get("first_octave") != 0 \
            or _has_ground(result):
        return result
    logger.info("the %d sparse points of SIFT on the photos as they are do not tell the ground from the colony: "
                "again on photos doubled in size", len(result.points))
    try:
        doubled = run_sfm(image_dir, names, intrinsics, scratch / "colmap_doubled",
                          replace(options.sfm, upsample="always"))
    except CoralmeterError as error:
        logger.info("SIFT on photos doubled registered no usable model (%s): the first model is kept", error)
        return result
    if doubled.registered < result.registered:
        return result
    doubled.report["models_tried"] = result.report["models_tried"] + doubled.report["models_tried"]
    doubled.report["doubled_for_ground"] = True
    for step, seconds in result.report["seconds"].items():
        doubled.report["seconds"][step] += seconds
    return doubled


def _has_ground(result: SfmResult) -> bool:
    """Whether a registration's sparse points tell the ground from the colony, as the masks see them (scene axes):
    at least ``GROUND_SHARE_FOR_MASKS`` of them on a ground plane (a plane through a few of the colony's points is no
    ground) and at least ``COLONY_SHARE_FOR_MASKS`` above it (else the plane is a tabular colony's top)."""
    from coralmeter.reconstruct.masks import colony_points, ground_plane

    keep = [camera for camera in result.cameras if camera is not None]
    if len(keep) < 2 or not len(result.points):
        return False
    cameras, points, _ = align_to_scene(keep, result.points)
    try:
        ground = ground_plane(points, cameras)
    except CoralmeterError:  # the optical axes are parallel: there is no ground to find either
        return False
    if ground is None:
        return False
    normal, offset, margin = ground
    on_ground = np.abs(points @ normal - offset) <= margin
    if float(on_ground.mean()) < GROUND_SHARE_FOR_MASKS:
        return False
    return float(colony_points(points, cameras).mean()) >= COLONY_SHARE_FOR_MASKS


def _transforms_cameras(path: Path, names: list[str], images: list[np.ndarray],
                        photo_sizes: list[tuple[int, int]]) -> SfmResult:
    """Cameras of an existing transforms.json, matched to the photos by file name, at the photos' size as used."""
    scene = load_scene(Path(path).parent) if Path(path).name == "transforms.json" else None
    if scene is None:
        raise CoralmeterError(f"--cameras {path} must be a file named transforms.json")
    by_name = {frame.image_path.name: frame.camera for frame in scene.frames if frame.image_path is not None}
    by_stem = {Path(name).stem: camera for name, camera in by_name.items()}
    cameras = _fit_to_photos([by_name.get(name) or by_stem.get(Path(name).stem) for name in names], names,
                             photo_sizes, images, f"--cameras {path}")
    if not any(camera is not None for camera in cameras):
        raise CoralmeterError(f"--cameras {path} names none of the photos: its frames' file_path must end in the photos' names")
    report = {"mapper": "transforms.json", "registered": sum(c is not None for c in cameras), "photos": len(names),
              "missing_photos": [n for n, c in zip(names, cameras) if c is None], "unit_cm": scene.unit_cm}
    return SfmResult(cameras=cameras, distortion=[(0.0, 0.0, 0.0, 0.0)] * len(names), points=np.zeros((0, 3)),
                     report=report)


def _fit_to_photos(cameras: list[Camera | None], names: list[str], photo_sizes: list[tuple[int, int]],
                   images: list[np.ndarray], source: str) -> list[Camera | None]:
    """Given cameras rescaled from their own image size to the photos' size as used (after ``max_image_size``).

    Focal length and principal point scale with the width along x and the height along y (both
    conventions put pixel 0 at the image's edge); lens distortion, in normalised coordinates,
    does not change.

    Args:
        photo_sizes: each photo's full size (width, height), which the camera's shape must match.
        source: the option the cameras come from, for errors.

    Raises:
        CoralmeterError: for a camera whose aspect ratio differs from its photo's by more than
            :data:`ASPECT_TOLERANCE`: it was made from other (or cropped) photos.
    """
    fitted: list[Camera | None] = []
    for camera, name, (photo_width, photo_height), image in zip(cameras, names, photo_sizes, images):
        if camera is None:
            fitted.append(None)
            continue
        if abs((camera.width / camera.height) / (photo_width / photo_height) - 1.0) > ASPECT_TOLERANCE:
            raise CoralmeterError(f"{source}: the camera of {name} is {camera.width}x{camera.height} pixels but the "
                                  f"photo is {photo_width}x{photo_height}, another aspect ratio (cameras of other or "
                                  "cropped photos): give cameras made from these photos")
        height, width = image.shape[:2]
        fitted.append(camera.resized(width, height))
    return fitted


def _undistort(image: np.ndarray, camera: Camera, distortion: tuple[float, ...], nearest: bool = False) -> np.ndarray:
    """The photo through an ideal pinhole of the same intrinsics (a no-op without distortion)."""
    if not any(distortion):
        return image
    import cv2

    coefficients = np.asarray(distortion, dtype=np.float64)
    K = camera.intrinsics
    # OpenCV's pixel centres are at integer coordinates; ours at +0.5.
    K_cv = K.copy()
    K_cv[0, 2] -= 0.5
    K_cv[1, 2] -= 0.5
    map_x, map_y = cv2.initUndistortRectifyMap(K_cv, coefficients, None, K_cv, (camera.width, camera.height), cv2.CV_32FC1)
    interpolation = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    source = image.astype(np.uint8) if image.dtype == bool else image
    warped = cv2.remap(source, map_x, map_y, interpolation)
    return warped.astype(bool) if image.dtype == bool else warped


def _check_masks(masks: list[np.ndarray], names: list[str]) -> None:
    empty = [name for name, mask in zip(names, masks) if not mask.any()]
    if len(empty) == len(masks):
        raise CoralmeterError("no photo's mask finds the colony: give masks with --masks (white = colony)")
    if empty:
        logger.warning("the masks of %d photos find no colony: %s", len(empty), ", ".join(empty))


def _check_depths(depths: list[tuple[np.ndarray, np.ndarray]], masks: list[np.ndarray], names: list[str]) -> None:
    """Refuse a scene in which stereo found no depth on the colony: nothing could be measured from it."""
    found = [bool(((depth > 0) & mask).any()) for (depth, _), mask in zip(depths, masks)]
    if any(found):
        if not all(found):
            logger.warning("stereo found no depth on the colony in %d photos: %s", found.count(False),
                           ", ".join(name for name, ok in zip(names, found) if not ok))
        return
    shares = [100.0 * float(mask.mean()) for mask in masks]
    raise CoralmeterError(
        f"stereo found no depth on the colony in any of the {len(names)} registered photos (their masks cover "
        f"{min(shares):.1f}-{max(shares):.1f} % of the image): too few photos, or too far apart, for stereo: take 20 "
        f"or more overlapping photos all around the colony (at most ~15° apart), or give masks with --masks")


def _stereo(cameras: list[Camera], images: list[np.ndarray], masks: list[np.ndarray], points: np.ndarray,
            options: ReconstructOptions, progress: bool) -> list[tuple[np.ndarray, np.ndarray]]:
    from coralmeter.reconstruct.mvs import MVS_PRESETS, depth_range, stereo_depths

    colony = points
    if len(points):
        from coralmeter.reconstruct.masks import colony_points

        inside = colony_points(points, cameras)
        colony = points[inside] if inside.sum() >= 20 else None
    ranges = depth_range(cameras, masks, points=colony if colony is not None and len(colony) else None)
    depths = stereo_depths(cameras, images, masks, MVS_PRESETS[options.stereo], ranges=ranges, progress=progress)
    return _without_ground(depths, cameras, points)


def _without_ground(depths: list[tuple[np.ndarray, np.ndarray]], cameras: list[Camera],
                    points: np.ndarray) -> list[tuple[np.ndarray, np.ndarray]]:
    """Depths that lie on (or under) the ground plane removed: mask edges at the colony's foot
    take in a little ground, whose depth stereo finds as well as the coral's."""
    if not len(points):
        return depths
    from coralmeter.reconstruct.masks import ground_plane

    ground = ground_plane(points, cameras)
    if ground is None:
        return depths
    normal, offset, margin = ground
    cleaned = []
    for camera, (depth, confidence) in zip(cameras, depths):
        rows, cols = np.nonzero(depth > 0)
        world = camera.unproject(depth)
        on_ground = world @ normal - offset < margin
        depth, confidence = depth.copy(), confidence.copy()
        depth[rows[on_ground], cols[on_ground]] = 0.0
        confidence[rows[on_ground], cols[on_ground]] = 0.0
        cleaned.append((depth, confidence))
    return cleaned


def _points_scale(registration: Registration, keep: list[int], cameras: list[Camera]):
    """`points_scale` of the registration's marked pairs, on the registered photos' scene cameras."""
    from coralmeter.reconstruct.scale import points_scale

    names = [registration.names[i] for i in keep]
    return points_scale(registration.scale_points, dict(zip(names, cameras)),
                        photo_sizes={name: registration.photo_sizes[i] for name, i in zip(names, keep)},
                        distortion={name: registration.result.distortion[i] for name, i in zip(names, keep)})


def _scale(options: ReconstructOptions, images: list[np.ndarray], cameras: list[Camera],
           depths: list[tuple[np.ndarray, np.ndarray]], masks: list[np.ndarray],
           marked: Any = None) -> tuple[float | None, dict[str, Any]]:
    """The length of one scene unit in cm, from the target, the known largest dimension or the marked points
    (``marked``: their `PointsScaleEstimate`, measured already)."""
    if marked is not None:
        return marked.unit_cm, {"source": "points", "scale_points": options.scale_points, **_jsonable(asdict(marked))}
    if options.target is not None:
        from coralmeter.reconstruct.scale import marker_scale, parse_target

        estimate = marker_scale(images, cameras, parse_target(options.target))
        return estimate.unit_cm, {"source": "target", "target": options.target, **_jsonable(asdict(estimate))}
    if options.max_dimension is not None:
        from coralmeter.extract.base import robust_bounds
        from coralmeter.units import parse_length_cm

        points = np.concatenate([camera.unproject(np.where(mask, depth, 0.0))
                                 for camera, (depth, _), mask in zip(cameras, depths, masks)])
        if len(points) < 100:
            raise CoralmeterError("stereo found too few colony points to measure its extent: give a scale --target")
        _, extent, _ = robust_bounds(points)
        length_cm = parse_length_cm(options.max_dimension)
        return length_cm / extent, {"source": "max_dimension", "max_dimension_cm": length_cm, "extent_units": extent}
    return None, {}

