"""Scale from an ArUco marker of known size, or from two marked points a known distance apart.

Structure from motion fixes a scene only up to scale. A printed ArUco marker of known side
photographed with the colony gives it back: its corners are detected in every photo,
triangulated with the photos' cameras, and the mean side length in scene units against the
printed side gives the length of one scene unit in centimetres.

Targets are written ``aruco:<family>[_<size>]:<side>``, e.g. ``aruco:4x4:5cm`` or
``aruco:6x6_250:40mm``; the dictionary size defaults to 50 markers (the smaller a dictionary,
the fewer false detections in textured scenes).

Without a marker, two points a known distance apart (two nails, the ends of a ruler) marked by
hand in two or more photos do the same (`read_scale_points`, `points_scale`): each point is
triangulated from the photos that registered and the distance between them against the known
one gives the unit.
"""

from __future__ import annotations

import json
import logging
import math
import re
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import OPENGL_TO_OPENCV, Camera
from coralmeter.units import parse_length_cm

logger = logging.getLogger(__name__)

FAMILIES: tuple[str, ...] = ("4x4", "5x5", "6x6", "7x7")
"""Marker grids supported (bits per side, without the border)."""
SIZES: tuple[int, ...] = (50, 100, 250, 1000)
"""Dictionary sizes OpenCV predefines for each family."""
DEFAULT_SIZE = 50
OUTLIER_PX = 2.0
"""A view whose corner lies farther than this from the triangulated corner's projection is left out (pixels)."""

_DICTIONARY = re.compile(r"(?:dict_)?([4-7])x\1(?:_(\d+))?")
_TARGET_EXAMPLE = "write aruco:<4x4|5x5|6x6|7x7>[_50|_100|_250|_1000]:<side>, e.g. aruco:4x4:5cm"


@dataclass(frozen=True)
class TargetSpec:
    """A printed marker of known size.

    Attributes:
        dictionary: ArUco dictionary, ``"4x4"`` (= 4x4_50) or with its size, ``"4x4_250"``.
        side_cm: side length of the marker's outer black square, centimetres.
    """

    dictionary: str
    side_cm: float

    def __post_init__(self) -> None:
        _dictionary_name(self.dictionary)
        if not (np.isfinite(self.side_cm) and self.side_cm > 0):
            raise CoralmeterError(f"the marker side must be a positive length, got {self.side_cm!r} cm")


@dataclass
class ScaleEstimate:
    """The scene's scale measured on the marker(s).

    Attributes:
        unit_cm: length of one scene unit in cm.
        side_units: mean marker side in scene units.
        views: photos the marker was detected in.
        markers: markers measured (distinct ids with all four corners triangulated).
        spread: relative spread (standard deviation / mean) of the measured edge lengths: a few
            thousandths for a flat, well-seen marker; more means bad corners or bad cameras.
    """

    unit_cm: float
    side_units: float
    views: int
    markers: int
    spread: float


def parse_target(text: str) -> TargetSpec:
    """Read a target written ``aruco:4x4:5cm`` (mm, cm, m or in; a bare number is cm).

    Raises:
        CoralmeterError: when the text is not such a target.
    """
    parts = [part.strip() for part in str(text).split(":")]
    if len(parts) != 3 or parts[0].lower() != "aruco":
        raise CoralmeterError(f"cannot read the scale target {text!r}: {_TARGET_EXAMPLE}")
    match = _DICTIONARY.fullmatch(parts[1].lower())
    if not match:
        raise CoralmeterError(f"unknown ArUco dictionary {parts[1]!r} in {text!r}: {_TARGET_EXAMPLE}")
    size = int(match.group(2)) if match.group(2) else DEFAULT_SIZE
    try:
        side_cm = parse_length_cm(parts[2])
    except CoralmeterError as error:
        raise CoralmeterError(f"cannot read the marker side {parts[2]!r} in {text!r}: give a positive length "
                              "with mm, cm, m or in, e.g. aruco:4x4:5cm") from error
    return TargetSpec(dictionary=f"{match.group(1)}x{match.group(1)}_{size}", side_cm=side_cm)


def marker_scale(images: list[np.ndarray], cameras: list[Camera], spec: TargetSpec) -> ScaleEstimate:
    """Measure the scene's scale on the ArUco markers seen in the photos.

    Every photo is searched for markers of ``spec.dictionary`` (subpixel corners); each corner
    seen in two photos or more is triangulated (linear DLT, then least squares on the
    reprojection error, leaving out one by one the photos more than ``OUTLIER_PX`` off) and
    each marker's four edges are measured in scene units. Every marker seen is taken to be of
    the printed side; a marker id seen twice in one photo is ignored there.

    Args:
        images: the photos, RGB or grey uint8.
        cameras: their cameras, in the scene's axes.
        spec: the marker's dictionary and printed side.

    Shape:
        images: each (H, W, 3) or (H, W), of its camera's size.

    Raises:
        CoralmeterError: when the marker is seen in fewer than 2 photos, or no marker's four
            corners could be triangulated.
        MissingExtraError: without OpenCV.
    """
    if len(images) != len(cameras):
        raise CoralmeterError(f"{len(images)} photos but {len(cameras)} cameras: give one camera per photo")
    cv2 = _cv2()
    detector = _detector(cv2, spec)
    # (marker id, corner index) -> [(view, uv)]: a corner is triangulated from every view that sees it.
    observations: dict[tuple[int, int], list[tuple[int, np.ndarray]]] = defaultdict(list)
    seen_in: list[int] = []
    for view, (image, camera) in enumerate(zip(images, cameras)):
        corners = _detect(cv2, detector, image, camera, view)
        if corners:
            seen_in.append(view)
        for marker_id, uv in corners.items():
            for index in range(4):
                observations[(marker_id, index)].append((view, uv[index]))
    if len(seen_in) < 2:
        raise CoralmeterError(_too_few_marker_photos(spec, len(seen_in), len(images)))
    projections = [_projection_matrix(camera) for camera in cameras]
    points: dict[tuple[int, int], np.ndarray] = {}
    residuals = []
    for key, seen in observations.items():
        views = [view for view, _ in seen]
        uv = np.array([corner for _, corner in seen])
        point, errors = None, np.empty(0)
        while len(views) >= 2:
            point, errors = _triangulate([projections[view] for view in views], uv)
            if point is None or errors.max() <= OUTLIER_PX or len(views) == 2:
                break
            # One bad corner (a marker half hidden, a wrong camera) would pull the point off: drop its view.
            worst = int(np.argmax(errors))
            logger.debug("marker %d corner %d: photo %d is %.1f px off, left out", *key, views[worst], errors[worst])
            views.pop(worst)
            uv = np.delete(uv, worst, axis=0)
        if point is not None:
            points[key] = point
            residuals.extend(errors)
    edges: dict[int, list[float]] = {}
    for marker_id in sorted({marker_id for marker_id, _ in observations}):
        corners = [points.get((marker_id, index)) for index in range(4)]
        if any(corner is None for corner in corners):
            continue
        edges[marker_id] = [float(np.linalg.norm(corners[index] - corners[(index + 1) % 4])) for index in range(4)]
    if not edges:
        raise CoralmeterError(f"no {spec.dictionary} marker had all four corners seen in 2 photos or more: "
                              "photograph the marker whole from several sides")
    lengths = np.concatenate(list(edges.values()))
    side_units = float(lengths.mean())
    spread = float(lengths.std() / side_units)
    logger.info("scale: %d marker(s) in %d photos, side %.5f units (spread %.4f), corner reprojection rms %.2f px",
                len(edges), len(seen_in), side_units, spread, float(np.sqrt(np.mean(np.square(residuals)))))
    return ScaleEstimate(unit_cm=spec.side_cm / side_units, side_units=side_units, views=len(seen_in),
                         markers=len(edges), spread=spread)


def _too_few_marker_photos(spec: TargetSpec, seen: int, photos: int, when: str = "") -> str:
    return (f"the {spec.dictionary} ArUco marker was found in {seen} of {photos} photos{when}: it must be seen in at "
            "least 2; photograph it flat, whole and in focus from several sides or give the colony's size instead")


def require_marker(images: list[np.ndarray], spec: TargetSpec, full_size: Callable[[int], np.ndarray] | None = None) -> int:
    """Refuse photos in fewer than 2 of which a marker of ``spec.dictionary`` is seen, before the cameras are sought.

    :func:`marker_scale` needs the marker in 2 registered photos or more; a capture that framed it
    out is refused here in seconds rather than after structure from motion and stereo.

    Args:
        images: the photos as they are read (perhaps scaled down).
        spec: the marker's dictionary and printed side.
        full_size: photo index -> the photo at its full size, to search again where the photos as
            read show the marker too small to be found; None = search only ``images``.

    Returns:
        How many photos show the marker (counting stops at 2 where the full-size photos were searched).

    Raises:
        CoralmeterError: when fewer than 2 photos show the marker.
        MissingExtraError: without OpenCV.
    """
    seen = [region is not None for region in marker_regions(images, spec)]
    if sum(seen) < 2 and full_size is not None:
        for index in (index for index, found in enumerate(seen) if not found):
            seen[index] = marker_regions([full_size(index)], spec)[0] is not None
            if sum(seen) >= 2:
                break
    if sum(seen) < 2:
        raise CoralmeterError(_too_few_marker_photos(spec, sum(seen), len(images), " before the cameras were sought"))
    return sum(seen)


def _cv2():
    try:
        import cv2
    except ImportError as error:
        raise MissingExtraError("opencv-python-headless", "photos", "the ArUco scale target") from error
    return cv2


def _dictionary_name(dictionary: str) -> str:
    """OpenCV's name of a dictionary written ``4x4`` or ``4x4_250``, e.g. ``DICT_4X4_250``."""
    match = _DICTIONARY.fullmatch(str(dictionary).strip().lower())
    size = int(match.group(2)) if match and match.group(2) else DEFAULT_SIZE
    if not match or size not in SIZES:
        raise CoralmeterError(f"unknown ArUco dictionary {dictionary!r}: choose one of {', '.join(FAMILIES)}, "
                              f"optionally with _{'/_'.join(map(str, SIZES))}")
    return f"DICT_{match.group(1)}X{match.group(1)}_{size}"


MARKER_CARD = 1.6
"""The printed card around a detected marker, as a multiple of the marker's side about its
centre: the white quiet zone that frames the code belongs to the card, not to the colony."""


def marker_regions(images: list[np.ndarray], spec: TargetSpec) -> list[np.ndarray | None]:
    """Pixels of the marker cards seen in each photo (None where no marker is seen).

    Each detected marker's quadrilateral is grown by :data:`MARKER_CARD` about its centre and
    filled: masks must not take a card on the ground beside the colony for part of it.

    Shape:
        images: each (H, W, 3) or (H, W); returns: each (H, W) bool or None.
    """
    cv2 = _cv2()
    detector = _detector(cv2, spec)
    regions: list[np.ndarray | None] = []
    for image in images:
        corners, ids = _detect_raw(cv2, detector, image)
        if ids is None or len(ids) == 0:
            regions.append(None)
            continue
        region = np.zeros(np.asarray(image).shape[:2], dtype=np.uint8)
        for quad in corners:
            quad = np.asarray(quad, dtype=np.float64).reshape(4, 2)
            centre = quad.mean(axis=0)
            cv2.fillConvexPoly(region, np.round(centre + MARKER_CARD * (quad - centre)).astype(np.int32), 1)
        regions.append(region.astype(bool))
    return regions


def _detector(cv2, spec: TargetSpec):
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, _dictionary_name(spec.dictionary)))
    parameters = cv2.aruco.DetectorParameters()
    # The default corners are only as good as the contour fit (about a pixel); subpixel refinement
    # takes them to a tenth of one, which is what a 1 % scale needs on a marker a hundred pixels wide.
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(dictionary, parameters)


def _detect_raw(cv2, detector, image: np.ndarray) -> tuple[tuple, np.ndarray | None]:
    """OpenCV's detections in a photo (RGB or grey): corner quads in OpenCV's pixel convention, and ids."""
    image = np.asarray(image)
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3], dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = detector.detectMarkers(np.ascontiguousarray(image, dtype=np.uint8))
    return corners, ids


def _detect(cv2, detector, image: np.ndarray, camera: Camera, view: int) -> dict[int, np.ndarray]:
    """Corners of each marker detected once in a photo, in our pixel convention.

    Shape:
        returns: marker id -> (4, 2) corners (u, v), in the marker's own corner order.
    """
    image = np.asarray(image)
    if image.shape[:2] != (camera.height, camera.width):
        raise CoralmeterError(f"photo {view} is {image.shape[1]}x{image.shape[0]}, not its camera's "
                              f"{camera.width}x{camera.height}: give the photos the cameras were made from")
    corners, ids = _detect_raw(cv2, detector, image)
    if ids is None:
        return {}
    found: dict[int, list[np.ndarray]] = defaultdict(list)
    for marker_id, quad in zip(ids.ravel().tolist(), corners):
        # OpenCV puts pixel centres at whole numbers, our cameras at half-integers.
        found[marker_id].append(np.asarray(quad, dtype=np.float64).reshape(4, 2) + 0.5)
    duplicated = [marker_id for marker_id, quads in found.items() if len(quads) > 1]
    if duplicated:
        # Which physical marker each detection is cannot be told apart: measure neither.
        logger.warning("photo %d: marker id(s) %s detected more than once, ignored there", view, duplicated)
    return {marker_id: quads[0] for marker_id, quads in found.items() if len(quads) == 1}


def _projection_matrix(camera: Camera) -> np.ndarray:
    """3x4 world-to-pixel projection ``K [R | t]`` in OpenCV's camera axes."""
    world_to_camera = OPENGL_TO_OPENCV @ camera.world_to_camera
    return camera.intrinsics @ world_to_camera[:3]


def _triangulate(projections: list[np.ndarray], uv: np.ndarray) -> tuple[np.ndarray | None, np.ndarray]:
    """One point seen in several views: DLT, then Gauss-Newton on the reprojection error.

    Shape:
        projections: V matrices (3, 4); uv: (V, 2) pixels.
        returns: (3,) world point, or None when it does not lie in front of the views, and
        (V,) reprojection errors, pixels (infinite without a point).
    """
    failed = np.full(len(uv), np.inf)
    stack = np.stack(projections)
    rows = np.concatenate([uv[:, :1] * stack[:, 2] - stack[:, 0], uv[:, 1:] * stack[:, 2] - stack[:, 1]])
    # Rows are scaled to unit norm so views close to the marker do not outweigh the others.
    rows /= np.linalg.norm(rows, axis=1, keepdims=True)
    homogeneous = np.linalg.svd(rows)[2][-1]
    if abs(homogeneous[3]) < 1e-12:
        return None, failed
    point = homogeneous[:3] / homogeneous[3]
    for _ in range(10):
        cam = stack[:, :, :3] @ point + stack[:, :, 3]
        if (cam[:, 2] <= 0).any():
            return None, failed
        residual = (cam[:, :2] / cam[:, 2:] - uv).ravel()
        # d(x/z)/dX = (P_x - (x/z) P_z) / z for each view and image axis.
        jacobian = ((stack[:, :2, :3] - (cam[:, :2] / cam[:, 2:])[:, :, None] * stack[:, 2:, :3])
                    / cam[:, 2, None, None]).reshape(-1, 3)
        step = np.linalg.lstsq(jacobian, -residual, rcond=None)[0]
        point = point + step
        if np.linalg.norm(step) < 1e-12 * max(1.0, np.linalg.norm(point)):
            break
    cam = stack[:, :, :3] @ point + stack[:, :, 3]
    if (cam[:, 2] <= 0).any():
        return None, failed
    return point, np.linalg.norm(cam[:, :2] / cam[:, 2:] - uv, axis=1)


# --- Scale from two marked points a known distance apart ---------------------------------------

POINTS_RMS_PX = 3.0
"""A marked point whose marks miss their triangulated point by more than this (rms over its photos,
in the scene cameras' pixels, i.e. after scaling to ``max_image_size``) is refused: a mark is on
the wrong feature or in the wrong photo."""
POINT_NAMES: tuple[str, ...] = ("a", "b")
_PAIR_KEYS = ("distance", *POINT_NAMES)
_FORMAT_HINT = ('see README, "Photos": {"distance": "10cm", "a": {"IMG_1.JPG": [u, v], ...}, '
                '"b": {"IMG_1.JPG": [u, v], ...}}')


@dataclass(frozen=True)
class MarkedPair:
    """Two points a known distance apart, marked by hand in some of the photos.

    Marks are pixels of the photo as it is shown (EXIF orientation applied) at its full size:
    ``(u, v)`` with u to the right and v down, from the top-left corner of the top-left pixel,
    so that pixel's centre is ``(0.5, 0.5)`` (the scene cameras' convention; a whole-number
    pixel index as most viewers show it is off by half a pixel, which rarely matters).

    Attributes:
        distance_cm: the points' true distance, centimetres.
        marks: point name (``"a"``, ``"b"``) -> photo file name -> ``(u, v)``.
        label: the pair in messages: ``""`` for a file of one pair, ``"pair 2"`` for the second of a list.
    """

    distance_cm: float
    marks: dict[str, dict[str, tuple[float, float]]]
    label: str = ""

    def point(self, name: str) -> str:
        """How messages name one of its points: ``point a`` or ``pair 2 point a``."""
        return f"{self.label} point {name}" if self.label else f"point {name}"


@dataclass
class PairScale:
    """One marked pair measured in the scene.

    Attributes:
        distance_cm: the given distance.
        length_units: the triangulated points' distance, scene units.
        unit_cm: ``distance_cm / length_units``.
        views: point name -> the photos it was triangulated from.
        reprojection_px: point name -> rms distance of its marks from its projections, scene pixels.
    """

    distance_cm: float
    length_units: float
    unit_cm: float
    views: dict[str, list[str]]
    reprojection_px: dict[str, float]


@dataclass
class PointsScaleEstimate:
    """The scene's scale measured on marked pairs of points.

    Attributes:
        unit_cm: length of one scene unit in cm (the mean over the pairs).
        length_units: the first pair's measured distance, scene units.
        spread: relative spread (standard deviation / mean) of the pairs' ``unit_cm``; None for one pair.
        pairs: each pair's measurement.
        dropped: photos with marks left out because they did not register.
    """

    unit_cm: float
    length_units: float
    spread: float | None
    pairs: list[PairScale]
    dropped: list[str] = field(default_factory=list)


class _DuplicateKey(ValueError):
    pass


def _no_duplicates(items: list[tuple[str, object]]) -> dict:
    found: dict = {}
    for key, value in items:
        if key in found:
            raise _DuplicateKey(key)
        found[key] = value
    return found


def read_scale_points(path: str | Path, photo_sizes: dict[str, tuple[int, int]] | None = None,
                      folder: str | Path | None = None) -> list[MarkedPair]:
    """Read a file of marked points: ``{"distance": "10cm", "a": {PHOTO: [u, v], ...}, "b": {...}}``.

    Several pairs go in a list, ``{"pairs": [{"distance", "a", "b"}, ...]}``; their scales are
    averaged. Distances are lengths with mm, cm, m or in (a bare number is cm). Photos are
    named by file name (``IMG_0001.JPG``) or, where that is unambiguous, by stem
    (``IMG_0001``); marks follow `MarkedPair`'s pixel convention.

    Args:
        path: the JSON file.
        photo_sizes: the folder's photos, file name -> (width, height) as shown; given, every
            photo named must be one of them and every mark must lie on its photo, and the pairs
            come back keyed by file name.
        folder: the photo folder, for messages.

    Raises:
        CoralmeterError: one line naming the file and what is wrong with it.
    """
    where = f"--scale-points {path}"
    path = Path(path)
    if not path.is_file():
        raise CoralmeterError(f"{where} does not exist: give the JSON file of the marked points ({_FORMAT_HINT})")
    try:
        data = json.loads(path.read_text(encoding="utf-8"), object_pairs_hook=_no_duplicates)
    except _DuplicateKey as error:
        raise CoralmeterError(f"{where} gives {str(error)!r} twice in one object: give each key once") from error
    except json.JSONDecodeError as error:
        raise CoralmeterError(f"{where} is not valid JSON ({error.msg} at line {error.lineno}): {_FORMAT_HINT}") from error
    except (OSError, UnicodeDecodeError) as error:
        raise CoralmeterError(f"{where} cannot be read as UTF-8 text ({type(error).__name__}): {_FORMAT_HINT}") from error
    if not isinstance(data, dict):
        raise CoralmeterError(f"{where} holds a JSON {type(data).__name__}, not an object: {_FORMAT_HINT}")
    if "pairs" in data:
        extra = sorted(set(data) - {"pairs"})
        if extra:
            raise CoralmeterError(f"{where} has {extra[0]!r} beside 'pairs': put each pair's distance, a and b "
                                  "inside the list")
        raw_pairs = data["pairs"]
        if not isinstance(raw_pairs, list) or not raw_pairs:
            raise CoralmeterError(f"{where}: 'pairs' must be a non-empty list of {{\"distance\", \"a\", \"b\"}} objects")
        pairs = [_read_pair(raw, f"pair {index + 1}", where) for index, raw in enumerate(raw_pairs)]
    else:
        pairs = [_read_pair(data, "", where)]
    if photo_sizes is not None:
        pairs = [_check_on_photos(pair, photo_sizes, where, folder) for pair in pairs]
    return pairs


def _read_pair(raw: object, label: str, where: str) -> MarkedPair:
    what = label or "the file"
    if not isinstance(raw, dict):
        raise CoralmeterError(f"{where}: {what} is not an object with distance, a and b")
    extra = sorted(set(raw) - set(_PAIR_KEYS))
    if extra:
        raise CoralmeterError(f"{where}: {what} has an unknown key {extra[0]!r}: give distance, a and b only")
    if "distance" not in raw:
        raise CoralmeterError(f"{where}: {what} has no distance: give the points' true distance, e.g. \"distance\": \"10cm\"")
    distance = raw["distance"]
    try:
        if isinstance(distance, bool) or not isinstance(distance, (str, int, float)):
            raise CoralmeterError("not a length")
        distance_cm = parse_length_cm(str(distance))
    except CoralmeterError as error:
        raise CoralmeterError(f"{where}: {what}'s distance {distance!r} is not a positive length: write e.g. "
                              "\"10cm\" or \"100 mm\" (mm, cm, m or in; a bare number is cm)") from error
    marks: dict[str, dict[str, tuple[float, float]]] = {}
    for name in POINT_NAMES:
        point = f"{label} point {name}" if label else f"point {name}"
        if name not in raw:
            raise CoralmeterError(f"{where}: {what} has no {name!r}: give {point}'s marks as {{PHOTO: [u, v], ...}}")
        given = raw[name]
        if not isinstance(given, dict) or not given:
            raise CoralmeterError(f"{where}: {point} must be an object of marks {{PHOTO: [u, v], ...}} in 2 photos or more")
        marks[name] = {}
        for photo, uv in given.items():
            if not (isinstance(uv, (list, tuple)) and len(uv) == 2
                    and all(isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) for x in uv)):
                raise CoralmeterError(f"{where}: {point}'s mark in {photo} is {json.dumps(uv)}: give [u, v], two finite "
                                      "numbers of pixels")
            marks[name][photo] = (float(uv[0]), float(uv[1]))
        if len(marks[name]) < 2:
            raise CoralmeterError(f"{where}: {point} is marked in {len(marks[name])} photo ({', '.join(marks[name])}): "
                                  "mark it in 2 photos or more, taken from different places")
    return MarkedPair(distance_cm=distance_cm, marks=marks, label=label)


def _check_on_photos(pair: MarkedPair, photo_sizes: dict[str, tuple[int, int]], where: str,
                     folder: str | Path | None) -> MarkedPair:
    """The pair keyed by the photos' file names; every photo named is in the folder and every mark on its photo."""
    by_stem: dict[str, list[str]] = defaultdict(list)
    for name in photo_sizes:
        by_stem[Path(name).stem].append(name)
    place = f"the photo folder {folder}" if folder is not None else "the photo folder"
    examples = ", ".join(list(photo_sizes)[:3]) + (", ..." if len(photo_sizes) > 3 else "")
    marks: dict[str, dict[str, tuple[float, float]]] = {}
    for name, given in pair.marks.items():
        marks[name] = {}
        for photo, (u, v) in given.items():
            resolved = photo if photo in photo_sizes else None
            if resolved is None and len(by_stem.get(photo, [])) == 1:
                resolved = by_stem[photo][0]
            if resolved is None:
                raise CoralmeterError(f"{where}: {pair.point(name)} is marked in {photo!r}, which is not a photo in "
                                      f"{place} ({examples}): name the photos by file name")
            if resolved in marks[name]:
                raise CoralmeterError(f"{where}: {pair.point(name)} is marked twice in {resolved}: give one mark per photo")
            width, height = photo_sizes[resolved]
            if not (0.0 <= u <= width and 0.0 <= v <= height):
                raise CoralmeterError(f"{where}: {pair.point(name)}'s mark ({u:g}, {v:g}) lies outside {resolved}, "
                                      f"which is {width}x{height}: marks are full-size pixels from the top-left corner, "
                                      "u right, v down")
            marks[name][resolved] = (u, v)
    return MarkedPair(distance_cm=pair.distance_cm, marks=marks, label=pair.label)


def camera_pixels(uv: np.ndarray, photo_size: tuple[int, int], camera: Camera,
                  distortion: tuple[float, ...] | None = None) -> np.ndarray:
    """Marks in a full-size photo's pixels taken to its scene camera's pixels.

    The photo was scaled to the camera's size (``max_image_size``) and, with a lens model,
    undistorted to the pinhole camera; the marks go the same way. Both pixel frames put the
    origin at the top-left corner of the top-left pixel, so scaling is a plain product.

    Args:
        uv: marks ``(u, v)`` in the photo as shown, full size.
        photo_size: the photo's (width, height), full size, as shown.
        camera: its scene camera (the photo's intrinsics at the size it was processed at).
        distortion: the photo's lens, OpenCV's (k1, k2, p1, p2) for ``camera``; None or zeros = none.

    Shape:
        uv: (N, 2) or (2,); returns: (N, 2).
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    width, height = photo_size
    scaled = uv * np.array([camera.width / width, camera.height / height])
    if distortion is None or not any(distortion):
        return scaled
    k1, k2, p1, p2 = (list(map(float, distortion)) + [0.0] * 4)[:4]
    # Distorted normalised coordinates (the pixel convention cancels: cx is in ours too).
    xd = (scaled[:, 0] - camera.cx) / camera.fl_x
    yd = (scaled[:, 1] - camera.cy) / camera.fl_y
    x, y = xd.copy(), yd.copy()
    # The inverse of OpenCV's radial-tangential model by fixed-point iteration (as cv2.undistortPoints,
    # run to convergence): what the image undistortion maps each mark to.
    for _ in range(200):
        r2 = x * x + y * y
        radial = 1.0 + k1 * r2 + k2 * r2 * r2
        dx = 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x)
        dy = p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y
        x_new, y_new = (xd - dx) / radial, (yd - dy) / radial
        change = max(np.abs(x_new - x).max(initial=0.0), np.abs(y_new - y).max(initial=0.0))
        x, y = x_new, y_new
        if change < 1e-12:
            break
    return np.c_[x * camera.fl_x + camera.cx, y * camera.fl_y + camera.cy]


def points_scale(pairs: list[MarkedPair], cameras: dict[str, Camera],
                 photo_sizes: dict[str, tuple[int, int]] | None = None,
                 distortion: dict[str, tuple[float, ...]] | None = None,
                 max_rms_px: float = POINTS_RMS_PX) -> PointsScaleEstimate:
    """Measure the scene's scale on pairs of points a known distance apart, marked in the photos.

    Each point is triangulated from the registered photos it is marked in (linear DLT, then
    least squares on the reprojection error); marks on photos that did not register are left
    out (logged). A point whose marks disagree (rms reprojection error over ``max_rms_px``) is
    refused rather than mended: marks are placed by hand, so a bad one is a mistake to correct,
    and the error names the photo whose mark disagrees most (the one without which the others
    agree best). ``unit_cm = distance_cm / |A - B|``, averaged over the pairs.

    Args:
        pairs: the marked pairs (`read_scale_points`), marks in full-size photo pixels.
        cameras: the registered photos' scene cameras, by file name.
        photo_sizes: full-size (width, height) by file name; None = marks are in the cameras' pixels.
        distortion: the photos' lenses (k1, k2, p1, p2) by file name, when the photos were undistorted.
        max_rms_px: the largest rms reprojection error of a point, scene pixels.

    Raises:
        CoralmeterError: naming the point, when it is marked in fewer than 2 registered photos,
            its marks disagree, or the two points of a pair fall together.
    """
    if not pairs:
        raise CoralmeterError("no marked pair of points to measure the scale on: give distance, a and b")
    projections = {name: _projection_matrix(camera) for name, camera in cameras.items()}
    measured: list[PairScale] = []
    dropped: set[str] = set()
    for pair in pairs:
        points: dict[str, np.ndarray] = {}
        views: dict[str, list[str]] = {}
        rms: dict[str, float] = {}
        for name in POINT_NAMES:
            marked = pair.marks[name]
            used = [photo for photo in marked if photo in cameras]
            left_out = [photo for photo in marked if photo not in cameras]
            if left_out:
                logger.warning("scale points: %s's marks in %s left out: the photo(s) did not register",
                            pair.point(name), ", ".join(left_out))
                dropped.update(left_out)
            if len(used) < 2:
                registered = sorted(cameras)
                shown = ", ".join(registered[:12]) + (f" and {len(registered) - 12} more" if len(registered) > 12 else "")
                raise CoralmeterError(
                    f"--scale-points: {pair.point(name)} is marked in {len(used)} registered photo(s)"
                    + (f" ({', '.join(used)})" if used else "")
                    + (f"; {', '.join(left_out)} did not register" if left_out else "")
                    + f": mark it in at least 2 of the registered photos: {shown or 'none'}")
            uv = np.concatenate([_marks_in_camera(marked[photo], photo, cameras, photo_sizes, distortion)
                                 for photo in used])
            point, errors = _triangulate([projections[photo] for photo in used], uv)
            point_rms = float(np.sqrt(np.mean(np.square(errors))))
            if point is None or point_rms > max_rms_px:
                raise CoralmeterError(_disagreement(pair.point(name), used, projections, uv, point_rms, max_rms_px))
            points[name], views[name], rms[name] = point, used, point_rms
        length = float(np.linalg.norm(points["a"] - points["b"]))
        reach = float(np.mean([np.linalg.norm(points["a"] - cameras[photo].position) for photo in views["a"]]))
        if not length > 1e-6 * reach:
            raise CoralmeterError(f"--scale-points: {pair.point('a')} and {pair.point('b')} triangulate to the same place: "
                                  "mark the two ends of the known distance")
        measured.append(PairScale(distance_cm=pair.distance_cm, length_units=length,
                                  unit_cm=pair.distance_cm / length, views=views, reprojection_px=rms))
    units = np.array([entry.unit_cm for entry in measured])
    unit_cm = float(units.mean())
    spread = float(units.std() / unit_cm) if len(units) > 1 else None
    logger.info("scale: %d marked pair(s), 1 unit = %.5g cm%s, mark reprojection rms up to %.2f px",
                len(measured), unit_cm, f" (spread {spread:.4f})" if spread is not None else "",
                max(max(entry.reprojection_px.values()) for entry in measured))
    return PointsScaleEstimate(unit_cm=unit_cm, length_units=measured[0].length_units, spread=spread,
                               pairs=measured, dropped=sorted(dropped))


def _marks_in_camera(uv: tuple[float, float], photo: str, cameras: dict[str, Camera],
                     photo_sizes: dict[str, tuple[int, int]] | None,
                     distortion: dict[str, tuple[float, ...]] | None) -> np.ndarray:
    camera = cameras[photo]
    size = photo_sizes[photo] if photo_sizes is not None else (camera.width, camera.height)
    lens = distortion.get(photo) if distortion is not None else None
    return camera_pixels(np.asarray(uv), size, camera, lens)


def _disagreement(point: str, photos: list[str], projections: dict[str, np.ndarray], uv: np.ndarray,
                  rms: float, max_rms_px: float) -> str:
    """The message for a point whose marks do not meet in one place, naming the mark most at fault."""
    start = f"--scale-points: {point}'s marks disagree"
    start += f" (rms {rms:.1f} px over {len(photos)} photos, at most {max_rms_px:g} px)" if np.isfinite(rms) else \
        " (their rays do not meet in front of the cameras)"
    if len(photos) == 2:
        return f"{start}: check its marks in {photos[0]} and {photos[1]}, or mark it in a third photo"
    # The worst mark is the one without which the others agree best.
    without = []
    for index in range(len(photos)):
        rest = [projections[photo] for i, photo in enumerate(photos) if i != index]
        _, errors = _triangulate(rest, np.delete(uv, index, axis=0))
        without.append(float(np.sqrt(np.mean(np.square(errors)))))
    worst = int(np.argmin(without))
    after = f"rms {without[worst]:.1f} px without it" if np.isfinite(without[worst]) else "the others still disagree"
    return f"{start}: its mark in {photos[worst]} is the worst ({after}): correct or remove that mark"
