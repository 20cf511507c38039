"""Scale from an ArUco marker of known size lying in the scene.

Structure from motion fixes a scene only up to scale. A printed ArUco marker of known side
photographed with the colony gives it back: its corners are detected in every photo,
triangulated with the photos' cameras, and the mean side length in scene units against the
printed side gives the length of one scene unit in centimetres.

Targets are written ``aruco:<family>[_<size>]:<side>``, e.g. ``aruco:4x4:5cm`` or
``aruco:6x6_250:40mm``; the dictionary size defaults to 50 markers (the smaller a dictionary,
the fewer false detections in textured scenes).
"""

from __future__ import annotations

import logging
import re
from collections import defaultdict
from dataclasses import dataclass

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
        raise CoralmeterError(f"the {spec.dictionary} ArUco marker was found in {len(seen_in)} of {len(images)} photos: "
                              "it must be seen in at least 2; photograph it flat, whole and in focus from several sides "
                              "or give the colony's size instead")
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


def _detector(cv2, spec: TargetSpec):
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, _dictionary_name(spec.dictionary)))
    parameters = cv2.aruco.DetectorParameters()
    # The default corners are only as good as the contour fit (about a pixel); subpixel refinement
    # takes them to a tenth of one, which is what a 1 % scale needs on a marker a hundred pixels wide.
    parameters.cornerRefinementMethod = cv2.aruco.CORNER_REFINE_SUBPIX
    return cv2.aruco.ArucoDetector(dictionary, parameters)


def _detect(cv2, detector, image: np.ndarray, camera: Camera, view: int) -> dict[int, np.ndarray]:
    """Corners of each marker detected once in a photo, in our pixel convention.

    Shape:
        returns: marker id -> (4, 2) corners (u, v), in the marker's own corner order.
    """
    image = np.asarray(image)
    if image.shape[:2] != (camera.height, camera.width):
        raise CoralmeterError(f"photo {view} is {image.shape[1]}x{image.shape[0]}, not its camera's "
                              f"{camera.width}x{camera.height}: give the photos the cameras were made from")
    if image.ndim == 3:
        image = cv2.cvtColor(np.ascontiguousarray(image[..., :3], dtype=np.uint8), cv2.COLOR_RGB2GRAY)
    corners, ids, _ = detector.detectMarkers(np.ascontiguousarray(image, dtype=np.uint8))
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
