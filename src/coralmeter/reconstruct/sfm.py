"""Cameras from photos: structure from motion with COLMAP (pycolmap), in the scene's axes.

COLMAP gives world-to-camera poses with OpenCV axes (+Z forward, +Y down) in a world of its
own choosing. The scene wants OpenGL camera-to-world matrices (`coralmeter.io.scene`) and a
world with +Z up: the up direction is the normal of the plane the cameras lie in (a ring
around the colony), signed so the cameras are above the colony, which sits at the origin
(the point nearest all optical axes). Known intrinsics (EXIF, ``--focal-px``) are held fixed:
letting COLMAP estimate focal lengths is much worse on thin colonies. A model made so is then checked: bundle
adjustment with the focal lengths free, from that model, moves them all alike when they do not fit the photos (an
in-air focal length under water behind a flat port is about 1.33 times too short), and they are refitted
(:func:`check_focal`).
"""

from __future__ import annotations

import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import OPENGL_TO_OPENCV, Camera, axes_meeting_point

logger = logging.getLogger(__name__)

MAPPERS: tuple[str, ...] = ("auto", "incremental", "global")
"""auto: incremental mapping, then global mapping (GLOMAP) when it leaves photos out; the better model is kept."""

MATCHERS: tuple[str, ...] = ("auto", "exhaustive", "ring")
"""auto: exhaustive for up to 60 photos, else ring; ring: each photo with its neighbours in name order, wrapping
round (the loop closure of a capture that circles the colony)."""

UPSAMPLING: tuple[str, ...] = ("auto", "always", "never")
"""SIFT on photos doubled in size first (COLMAP's first octave -1): always, never, or auto (the photos as they are
first, doubled only when that leaves photos unregistered)."""

CAMERA_MODELS: tuple[str, ...] = ("PINHOLE", "OPENCV")
"""PINHOLE: no lens distortion; OPENCV: radial and tangential distortion refined, photos undistorted to a pinhole."""

EXHAUSTIVE_LIMIT = 60
COLMAP_THREADS = 1
"""COLMAP's extraction, matching and mapping run on one thread. With more, the photos reach its database in the
order the threads finish, and the same photos gave other models from run to run (BENCHMARKS.md, "0.21.0")."""
SCENE_CAMERA_DISTANCE = 2.5
"""Median camera distance from the colony in the reconstructed scene's units (rendered scenes have about this)."""
FOCAL_TOLERANCE = 0.05
"""Known focal lengths that bundle adjustment moves by more than this share (their median), and with
:data:`FOCAL_GAIN`, do not fit the photos."""
FOCAL_GAIN = 0.2
"""... when freeing them also lowers the mean reprojection error by at least this share. Focal length and the cameras'
distance trade off: on a small, plain colony bundle adjustment moved a right focal length by 6 % for a fit 1 % better,
and a focal length 25 % short by 31 % for one 65 % better."""
FOCAL_AGREEMENT = 0.05
"""The photos' focal lengths, each freed, moved alike when no more than this share of them moved the other way from
1 than their median (one lens whose focal length was given wrong, not two cameras of which one was). Each photo's
own moves by several per cent about the median on a branching colony."""
FOCAL_CAUSE = "an in-air focal length under water, behind a flat port, is about 1.33 times too short"
"""Why known focal lengths most often do not fit, for the warnings."""


@dataclass
class SfmOptions:
    """Settings of structure from motion."""

    mapper: str = "auto"
    """Mapper: auto (incremental, then global when photos are left out), incremental or global."""
    matcher: str = "auto"
    """Pairs to match: auto (exhaustive up to 60 photos, else ring), exhaustive or ring."""
    ring_overlap: int = 8
    """Ring matching: neighbours on each side a photo is matched with."""
    camera_model: str = "PINHOLE"
    """Lens model: PINHOLE, or OPENCV (distortion refined; photos are undistorted to a pinhole)."""
    max_features: int = 8192
    """SIFT features per photo."""
    upsample: str = "auto"
    """SIFT on photos doubled in size: auto (only when the photos as they are leave some unregistered), always
    (COLMAP's default: several times the features and the time) or never."""
    max_reprojection_px: float = 1.5
    """A model whose mean reprojection error is larger is refused (mirrored or broken models show ~1 px and more)."""
    min_registered: int = 3
    """Fewest photos a usable model registers."""
    min_photo_points: int = 15
    """A photo observing fewer of its model's points is left unregistered: nothing ties its pose to the colony
    (global mapping places such photos from their rotations alone, in models of a point or two)."""
    seed: int = 0
    """Random seed of COLMAP's estimators."""
    refit_focal: bool = True
    """Known focal lengths that do not fit the photos (freed, bundle adjustment moves them all alike by more than 5 %
    for a fit a fifth better) are refitted; False keeps them as given and only reports it."""

    def validate(self) -> "SfmOptions":
        """Check the values and return self.

        Raises:
            CoralmeterError: naming the first bad value.
        """
        for name, choices in (("mapper", MAPPERS), ("matcher", MATCHERS), ("camera_model", CAMERA_MODELS),
                              ("upsample", UPSAMPLING)):
            if getattr(self, name) not in choices:
                raise CoralmeterError(f"--sfm.{name.replace('_', '-')} {getattr(self, name)!r} is unknown: "
                                      f"choose one of {', '.join(choices)}")
        if self.ring_overlap < 1 or self.max_features < 64 or self.min_registered < 2 or self.min_photo_points < 0:
            raise CoralmeterError("ring_overlap must be >= 1, max_features >= 64, min_registered >= 2 "
                                  "and min_photo_points >= 0")
        if not self.max_reprojection_px > 0:
            raise CoralmeterError(f"max_reprojection_px must be positive, got {self.max_reprojection_px}")
        return self


@dataclass
class Intrinsics:
    """Pinhole intrinsics of one photo, pixels; distortion in OpenCV's order (k1, k2, p1, p2) when known."""

    width: int
    height: int
    fl_x: float
    fl_y: float
    cx: float
    cy: float
    distortion: tuple[float, float, float, float] = (0.0, 0.0, 0.0, 0.0)

    @classmethod
    def from_focal(cls, width: int, height: int, focal_px: float) -> "Intrinsics":
        """Square pixels, principal point at the image centre."""
        return cls(width, height, focal_px, focal_px, width / 2.0, height / 2.0)


@dataclass
class SfmResult:
    """Registered cameras and sparse points in the scene's axes.

    Attributes:
        cameras: per photo, its camera, or None when the photo did not register.
        distortion: per photo, (k1, k2, p1, p2) of its lens (zeros for PINHOLE).
        points: (N, 3) sparse 3D points.
        report: mapper, models, registered photos, reprojection error, seconds.
    """

    cameras: list[Camera | None]
    distortion: list[tuple[float, float, float, float]]
    points: np.ndarray
    report: dict[str, Any] = field(default_factory=dict)

    @property
    def registered(self) -> int:
        return sum(camera is not None for camera in self.cameras)


def _pycolmap():
    try:
        import pycolmap
    except ImportError as error:
        raise MissingExtraError("pycolmap", "photos", "cameras from photos") from error
    # COLMAP logs every step through glog (and a failed mapper as an error we handle): --debug only.
    pycolmap.logging.minloglevel = 0 if logger.isEnabledFor(logging.DEBUG) else 3
    return pycolmap


def opencv_pose_to_camera(rotation: np.ndarray, translation: np.ndarray, intrinsics: Intrinsics) -> Camera:
    """Our camera from an OpenCV/COLMAP world-to-camera pose ``x_cam = R x_world + t``.

    Shape:
        rotation: (3, 3); translation: (3,).
    """
    world_to_camera = np.eye(4)
    world_to_camera[:3, :3] = rotation
    world_to_camera[:3, 3] = translation
    camera_to_world = np.linalg.inv(world_to_camera) @ OPENGL_TO_OPENCV
    return Camera(width=intrinsics.width, height=intrinsics.height, fl_x=intrinsics.fl_x, fl_y=intrinsics.fl_y,
                  cx=intrinsics.cx, cy=intrinsics.cy, camera_to_world=camera_to_world)


def camera_to_opencv_pose(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of `opencv_pose_to_camera`: (R (3, 3), t (3,)) with ``x_cam = R x_world + t``, OpenCV axes."""
    world_to_camera = np.linalg.inv(camera.camera_to_world @ OPENGL_TO_OPENCV)
    return world_to_camera[:3, :3].copy(), world_to_camera[:3, 3].copy()


def convergence_point(cameras: list[Camera]) -> np.ndarray:
    """The point nearest (least squares) to every camera's optical axis: where the photos look.

    Shape:
        returns: (3,).
    """
    point = axes_meeting_point(cameras)
    if point is None:
        # Parallel axes (a single view, or a straight pass): fall back to in front of the cameras.
        distance = np.median([np.linalg.norm(c.position) for c in cameras]) or 1.0
        return np.mean([c.position + distance * c.forward for c in cameras], axis=0)
    return point


def up_direction(cameras: list[Camera], centre: np.ndarray) -> np.ndarray:
    """World up: the normal of the cameras' best-fit plane, signed so the cameras are above ``centre``.

    When the cameras do not span a plane (fewer than 3, or nearly on a line), the mean of the
    cameras' own up axes (photos are taken upright) is used instead.

    Shape:
        returns: (3,) unit vector.
    """
    positions = np.array([camera.position for camera in cameras])
    camera_up = np.mean([camera.camera_to_world[:3, 1] for camera in cameras], axis=0)
    if len(cameras) >= 3:
        offsets = positions - positions.mean(axis=0)
        _, singular, vt = np.linalg.svd(offsets, full_matrices=False)
        if singular[1] > 0.2 * singular[0]:
            normal = vt[2]
            height = float(np.mean(positions @ normal) - centre @ normal)
            if abs(height) < 1e-9:
                height = float(normal @ camera_up)
            return normal * np.sign(height)
    norm = np.linalg.norm(camera_up)
    if norm < 1e-9:
        raise CoralmeterError("cannot tell which way is up from the cameras: give cameras that face the colony")
    return camera_up / norm


def align_to_scene(cameras: list[Camera | None], points: np.ndarray) -> tuple[list[Camera | None], np.ndarray, np.ndarray]:
    """Move cameras and points into the scene's axes: colony at the origin, +Z up, a fixed camera distance.

    A similarity transform: shapes and ratios are kept, the length unit becomes arbitrary
    (a scale target or ``--max-dimension`` gives centimetres later).

    Returns:
        The moved cameras, the moved points, and the 4x4 similarity (scene ← input).
    """
    registered = [camera for camera in cameras if camera is not None]
    centre = convergence_point(registered)
    up = up_direction(registered, centre)
    # A rotation taking ``up`` to +Z (Rodrigues about up × z).
    z = np.array([0.0, 0.0, 1.0])
    axis = np.cross(up, z)
    sine, cosine = np.linalg.norm(axis), float(up @ z)
    if sine < 1e-12:
        rotation = np.eye(3) if cosine > 0 else np.diag([1.0, -1.0, -1.0])
    else:
        k = axis / sine
        skew = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
        rotation = np.eye(3) + sine * skew + (1 - cosine) * skew @ skew
    distance = float(np.median([np.linalg.norm(c.position - centre) for c in registered]))
    scale = SCENE_CAMERA_DISTANCE / distance if distance > 0 else 1.0
    similarity = np.eye(4)
    similarity[:3, :3] = scale * rotation
    similarity[:3, 3] = -scale * rotation @ centre
    moved = []
    for camera in cameras:
        if camera is None:
            moved.append(None)
            continue
        matrix = np.eye(4)
        matrix[:3, :3] = rotation @ camera.camera_to_world[:3, :3]
        matrix[:3, 3] = similarity[:3, :3] @ camera.position + similarity[:3, 3]
        moved.append(Camera(camera.width, camera.height, camera.fl_x, camera.fl_y, camera.cx, camera.cy, matrix))
    moved_points = points @ similarity[:3, :3].T + similarity[:3, 3] if len(points) else points.reshape(0, 3)
    return moved, moved_points, similarity


def _pairs_file(names: list[str], overlap: int, path: Path) -> Path:
    """Ring pairs: each photo with ``overlap`` neighbours on each side in name order, wrapping round."""
    count = len(names)
    pairs = set()
    for i in range(count):
        for step in range(1, min(overlap, count - 1) + 1):
            j = (i + step) % count
            pairs.add((min(i, j), max(i, j)))
    path.write_text("".join(f"{names[i]} {names[j]}\n" for i, j in sorted(pairs)))
    return path


def _model_summary(reconstruction, names: list[str], min_photo_points: int = 0) -> dict[str, Any]:
    """Registered photos (those with a pose that observe at least ``min_photo_points`` of the model's
    points), the model's points and reprojection error; ``weak_photos``: posed photos left out."""
    observed = {image.name: sum(1 for _ in image.get_observation_points2D())
                for image in reconstruction.images.values() if image.has_pose}
    registered = sorted(name for name, count in observed.items() if count >= min_photo_points)
    return {
        "registered": len(registered), "registered_photos": registered,
        "weak_photos": sorted(set(observed) - set(registered)),
        "points": int(reconstruction.num_points3D()),
        "reprojection_px": float(reconstruction.compute_mean_reprojection_error()),
        "missing_photos": [name for name in names if name not in set(registered)],
    }


def _cheirality(reconstruction) -> float:
    """Share of observations whose point lies in front of the observing camera (1 for a sound model)."""
    in_front = total = 0
    for image in reconstruction.images.values():
        if not image.has_pose:
            continue
        pose = image.cam_from_world()
        matrix = pose.matrix()
        for point2d in image.get_observation_points2D():
            xyz = reconstruction.points3D[point2d.point3D_id].xyz
            in_front += (matrix[2, :3] @ xyz + matrix[2, 3]) > 0
            total += 1
    return in_front / total if total else 0.0


def _usable(summary: dict[str, Any], options: SfmOptions) -> str | None:
    """Why a model is refused, or None."""
    if summary["registered"] < options.min_registered:
        weak = len(summary["weak_photos"])
        return (f"registers only {summary['registered']} photos"
                + (f" ({weak} more posed, each observing fewer than {options.min_photo_points} of its "
                   f"{summary['points']} points)" if weak else ""))
    if summary["reprojection_px"] > options.max_reprojection_px:
        return (f"mean reprojection error {summary['reprojection_px']:.2f} px > {options.max_reprojection_px:g} px "
                "(a mirrored or broken model)")
    if summary.get("in_front", 1.0) < 0.99:
        return f"only {100 * summary['in_front']:.1f} % of the observed points lie in front of their cameras"
    return None


def run_sfm(image_dir: Path, names: list[str], intrinsics: list[Intrinsics | None], work_dir: Path,
            options: SfmOptions | None = None, mask_dir: Path | None = None) -> SfmResult:
    """Register photos with COLMAP and return their cameras in the scene's axes.

    Args:
        image_dir: folder holding the photos.
        names: the photos' file names inside ``image_dir``.
        intrinsics: per photo, known intrinsics (held fixed), or None to let COLMAP estimate them.
        work_dir: scratch folder (COLMAP's database and models).
        options: settings; defaults when None.
        mask_dir: COLMAP masks (``<name>.png``, 0 = ignore), features only where they are non-zero.

    Raises:
        CoralmeterError: when no model registers enough photos or every model is refused, listing
            which photos registered.
    """
    pycolmap = _pycolmap()
    options = (options or SfmOptions()).validate()
    started = time.perf_counter()
    work_dir.mkdir(parents=True, exist_ok=True)
    first_octaves = {"auto": [0, -1], "always": [-1], "never": [0]}[options.upsample]
    tried: list[dict[str, Any]] = []
    best = None
    seconds = {"features_and_matching": 0.0, "mapping": 0.0}
    for first_octave in first_octaves:
        mark = time.perf_counter()
        database_path, known, matcher = _features_and_matches(pycolmap, image_dir, names, intrinsics, work_dir, options,
                                                              mask_dir, first_octave)
        matched = time.perf_counter()
        seconds["features_and_matching"] += matched - mark
        best = _best_model(pycolmap, database_path, image_dir, names, known, work_dir, options, first_octave, tried,
                           best)
        seconds["mapping"] += time.perf_counter() - matched
        if best is not None and best[1]["registered"] == len(names):
            break
        if first_octave != first_octaves[-1]:
            logger.info("SIFT on the photos as they are left %d of %d photos unregistered: again on photos doubled "
                        "in size", len(names) - (best[1]["registered"] if best else 0), len(names))
    if best is None:
        doubled = " (photos doubled)" if len(first_octaves) > 1 else ""
        reasons = "; ".join(f"{t['mapper']}{doubled if t['first_octave'] < 0 else ''}: {_why_not(t)}"
                            for t in tried) or "no model"
        raise CoralmeterError(
            f"structure from motion registered no usable model of the {len(names)} photos ({reasons}): "
            "take more overlapping photos (30 around the colony), give --focal-px, or give cameras with --colmap-model")
    reconstruction, summary = best
    cameras, distortion = _cameras_from(reconstruction, names, summary["registered_photos"])
    if summary["weak_photos"]:
        logger.warning("%d photos posed by %s mapping observe fewer than %d of its points and are left unregistered: %s",
                       len(summary["weak_photos"]), summary["mapper"], options.min_photo_points,
                       ", ".join(summary["weak_photos"]))
    points = np.array([point.xyz for point in reconstruction.points3D.values()], dtype=np.float64).reshape(-1, 3)
    report = {
        "mapper": summary["mapper"], "matcher": matcher, "models_tried": tried,
        "registered": summary["registered"], "photos": len(names), "missing_photos": summary["missing_photos"],
        "reprojection_px": summary["reprojection_px"], "points": summary["points"],
        "intrinsics_fixed": int(sum(k is not None for k in intrinsics)), "first_octave": summary["first_octave"],
        "seconds": seconds,
    }
    if "focal" in summary:
        report["focal"] = summary["focal"]
        if summary["focal"]["refitted"]:
            logger.warning("the photos' focal length does not fit them: bundle adjustment moves it ×%.3f (%s); the "
                           "cameras use the refitted one", summary["focal"]["factor"], FOCAL_CAUSE)
    logger.info("structure from motion: %d/%d photos registered by %s mapping, %.2f px, %.1f s", report["registered"],
                len(names), summary["mapper"], summary["reprojection_px"], time.perf_counter() - started)
    return SfmResult(cameras=cameras, distortion=distortion, points=points, report=report)


def _features_and_matches(pycolmap, image_dir: Path, names: list[str], intrinsics: list[Intrinsics | None],
                          work_dir: Path, options: SfmOptions, mask_dir: Path | None,
                          first_octave: int) -> tuple[Path, bool, str]:
    """SIFT features and their verified matches in a new COLMAP database: its path, whether the intrinsics are
    held fixed, and the matcher used."""
    database_path = work_dir / "database.db"
    database_path.unlink(missing_ok=True)
    model = "OPENCV" if options.camera_model == "OPENCV" else "PINHOLE"
    reader = pycolmap.ImageReaderOptions()
    reader.camera_model = model
    if mask_dir is not None:
        reader.mask_path = str(mask_dir)
    extraction = pycolmap.FeatureExtractionOptions()
    extraction.sift.max_num_features = options.max_features
    extraction.sift.first_octave = first_octave
    extraction.num_threads = COLMAP_THREADS
    pycolmap.extract_features(database_path, image_dir, image_names=names, camera_mode=pycolmap.CameraMode.PER_IMAGE,
                              reader_options=reader, extraction_options=extraction, device=pycolmap.Device.cpu)
    known = _set_known_intrinsics(pycolmap, database_path, names, intrinsics, model)
    matching = pycolmap.FeatureMatchingOptions()
    matching.num_threads = COLMAP_THREADS
    verification = pycolmap.TwoViewGeometryOptions()
    verification.ransac.random_seed = options.seed
    matcher = options.matcher
    if matcher == "auto":
        matcher = "exhaustive" if len(names) <= EXHAUSTIVE_LIMIT else "ring"
    if matcher == "exhaustive":
        pycolmap.match_exhaustive(database_path, matching_options=matching, verification_options=verification,
                                  device=pycolmap.Device.cpu)
    else:
        pairing = pycolmap.ImportedPairingOptions()
        pairing.match_list_path = str(_pairs_file(names, options.ring_overlap, work_dir / "pairs.txt"))
        pycolmap.match_image_pairs(database_path, matching_options=matching, pairing_options=pairing,
                                   verification_options=verification, device=pycolmap.Device.cpu)
    return database_path, known, matcher


def _best_model(pycolmap, database_path: Path, image_dir: Path, names: list[str], known: bool, work_dir: Path,
                options: SfmOptions, first_octave: int, tried: list[dict[str, Any]],
                best: tuple | None) -> tuple | None:
    """Map with each mapper until one registers every photo; the best usable model so far, each model's summary
    appended to ``tried``."""
    mappers = ["incremental", "global"] if options.mapper == "auto" else [options.mapper]
    for mapper in mappers:
        output = work_dir / mapper
        shutil.rmtree(output, ignore_errors=True)
        output.mkdir(parents=True)
        try:
            models = _map(pycolmap, mapper, database_path, image_dir, output, names, known, options)
        except Exception as error:  # COLMAP reports failures as plain runtime errors
            logger.warning("%s mapping failed: %s", mapper, error)
            tried.append({"mapper": mapper, "first_octave": first_octave, "models": 0, "error": str(error)})
            continue
        for reconstruction in models.values():
            focal = None
            if known:
                reconstruction, focal = check_focal(pycolmap, reconstruction, options)
            summary = _model_summary(reconstruction, names, options.min_photo_points)
            if focal is not None:
                summary["focal"] = focal
            summary["in_front"] = _cheirality(reconstruction)
            summary["mapper"] = mapper
            summary["first_octave"] = first_octave
            summary["refused"] = _usable(summary, options)
            tried.append({key: value for key, value in summary.items() if key != "registered_photos"})
            if summary["refused"] is None and (best is None or _better(summary, best[1])):
                best = (reconstruction, summary)
        logger.info("%s mapping: %d model(s); best so far registers %s of %d photos", mapper, len(models),
                    best[1]["registered"] if best else 0, len(names))
        if best is not None and best[1]["registered"] == len(names):
            break
    return best


def check_focal(pycolmap, reconstruction, options: SfmOptions) -> tuple[Any, dict[str, Any]]:
    """Whether a model's known focal lengths, held fixed while it was made, fit its photos.

    Bundle adjustment of a copy with every registered photo's focal length free gives each one's factor from its
    given value. When their median lies more than :data:`FOCAL_TOLERANCE` from 1, the fit is better by
    :data:`FOCAL_GAIN` or more, and the factors agree (:data:`FOCAL_AGREEMENT`: their 5th and 95th percentiles on
    the median's side of 1), the given focal lengths are wrong alike: with ``options.refit_focal`` every one is
    multiplied by the median and the model bundle-adjusted again with them held fixed at that.

    Returns:
        The model to use (the refitted copy, or ``reconstruction`` as it was) and the check: ``factor`` (the median),
        ``spread`` (the factors' 5th and 95th percentiles over the median), ``given_px`` (the median focal length
        given), ``camera_model``, ``mismatch``, ``agree``, ``refitted`` and ``reprojection_px`` (``given``,
        ``free``, and ``refitted`` when it was).
    """
    registered = sorted({image.camera_id for image in reconstruction.images.values() if image.has_pose})
    given = {camera_id: np.array(reconstruction.cameras[camera_id].params, dtype=float) for camera_id in registered}
    before = float(reconstruction.compute_mean_reprojection_error())
    trial = pycolmap.Reconstruction(reconstruction)
    _bundle_adjust(pycolmap, trial, options, refine_focal=True)
    ratios = np.array([np.mean(np.array(trial.cameras[c].params[:2]) / given[c][:2]) for c in registered])
    if not len(ratios) or not np.all(np.isfinite(ratios)):
        return reconstruction, {"factor": 1.0, "spread": [1.0, 1.0], "given_px": None, "mismatch": False,
                                "agree": False, "refitted": False, "reprojection_px": {"given": before}}
    factor = float(np.median(ratios))
    spread = [float(q) for q in np.quantile(ratios, [FOCAL_AGREEMENT, 1.0 - FOCAL_AGREEMENT]) / factor]
    check = {"factor": factor, "spread": spread, "given_px": float(np.median([g[0] for g in given.values()])),
             "camera_model": options.camera_model, "mismatch": False,
             "agree": bool(factor * spread[0] > 1.0 if factor > 1.0 else factor * spread[1] < 1.0), "refitted": False,
             "reprojection_px": {"given": before, "free": float(trial.compute_mean_reprojection_error())}}
    check["mismatch"] = abs(factor - 1.0) > FOCAL_TOLERANCE and \
        check["reprojection_px"]["free"] <= (1.0 - FOCAL_GAIN) * before
    if not (check["mismatch"] and check["agree"] and options.refit_focal):
        return reconstruction, check
    for camera_id in registered:
        params = given[camera_id].copy()
        params[:2] *= factor
        trial.cameras[camera_id].params = params
    _bundle_adjust(pycolmap, trial, options, refine_focal=False)
    check["refitted"] = True
    check["reprojection_px"]["refitted"] = float(trial.compute_mean_reprojection_error())
    return trial, check


def _bundle_adjust(pycolmap, reconstruction, options: SfmOptions, refine_focal: bool) -> None:
    adjustment = pycolmap.BundleAdjustmentOptions()
    adjustment.refine_focal_length = refine_focal
    adjustment.refine_principal_point = False
    adjustment.refine_extra_params = options.camera_model == "OPENCV"
    adjustment.print_summary = False
    adjustment.ceres.solver_options.num_threads = COLMAP_THREADS  # the same photos, the same cameras
    pycolmap.bundle_adjustment(reconstruction, adjustment)


def _why_not(tried: dict[str, Any]) -> str:
    """One tried model's (or mapper's) failure, for the refusal message."""
    if tried.get("error"):
        return tried["error"]
    if tried["refused"].startswith("registers"):
        return tried["refused"]
    return f"{tried.get('registered', 0)} photos, {tried['refused']}"


def _better(candidate: dict[str, Any], best: dict[str, Any]) -> bool:
    if candidate["registered"] != best["registered"]:
        return candidate["registered"] > best["registered"]
    return candidate["reprojection_px"] < best["reprojection_px"]


def _set_known_intrinsics(pycolmap, database_path: Path, names: list[str], intrinsics: list[Intrinsics | None],
                          model: str) -> bool:
    """Write the known intrinsics into COLMAP's database; True when every photo's are known."""
    database = pycolmap.Database.open(database_path)
    try:
        by_name = {image.name: image for image in database.read_all_images()}
        for name, known in zip(names, intrinsics):
            if known is None or name not in by_name:
                continue
            camera = database.read_camera(by_name[name].camera_id)
            params = [known.fl_x, known.fl_y, known.cx, known.cy]
            if model == "OPENCV":
                params += list(known.distortion)
            camera.params = params
            camera.has_prior_focal_length = True
            database.update_camera(camera)
    finally:
        database.close()
    return all(known is not None for known in intrinsics)


def _map(pycolmap, mapper: str, database_path: Path, image_dir: Path, output: Path, names: list[str],
         known: bool, options: SfmOptions) -> dict:
    refine_focal = not known
    refine_extra = options.camera_model == "OPENCV"
    if mapper == "incremental":
        pipeline = pycolmap.IncrementalPipelineOptions()
        pipeline.num_threads = COLMAP_THREADS
        pipeline.random_seed = options.seed
        pipeline.min_model_size = options.min_registered
        pipeline.ba_refine_focal_length = refine_focal
        pipeline.ba_refine_principal_point = False
        pipeline.ba_refine_extra_params = refine_extra
        pipeline.mapper.abs_pose_refine_focal_length = refine_focal
        pipeline.mapper.abs_pose_refine_extra_params = refine_extra
        return pycolmap.incremental_mapping(database_path, image_dir, output, options=pipeline)
    pipeline = pycolmap.GlobalPipelineOptions()
    pipeline.num_threads = COLMAP_THREADS
    pipeline.random_seed = options.seed
    pipeline.min_model_size = options.min_registered
    pipeline.mapper.bundle_adjustment.refine_focal_length = refine_focal
    pipeline.mapper.bundle_adjustment.refine_principal_point = False
    pipeline.mapper.bundle_adjustment.refine_extra_params = refine_extra
    pipeline.mapper.global_positioning.use_gpu = False
    return pycolmap.global_mapping(database_path, image_dir, output, options=pipeline)


def _cameras_from(reconstruction, names: list[str],
                  registered: list[str] | None = None) -> tuple[list[Camera | None], list[tuple[float, float, float, float]]]:
    """Per photo name, our camera (None when unregistered, or not among ``registered`` when given) and its distortion."""
    by_name = {image.name: image for image in reconstruction.images.values()
               if image.has_pose and (registered is None or image.name in registered)}
    cameras: list[Camera | None] = []
    distortion = []
    for name in names:
        image = by_name.get(name)
        if image is None:
            cameras.append(None)
            distortion.append((0.0, 0.0, 0.0, 0.0))
            continue
        colmap_camera = reconstruction.cameras[image.camera_id]
        params = [float(p) for p in colmap_camera.params]
        fl_x, fl_y, cx, cy = params[:4]
        lens = tuple(params[4:8]) if len(params) >= 8 else (0.0, 0.0, 0.0, 0.0)
        pose = image.cam_from_world()
        matrix = pose.matrix()
        intrinsics = Intrinsics(int(colmap_camera.width), int(colmap_camera.height), fl_x, fl_y, cx, cy, lens)
        cameras.append(opencv_pose_to_camera(matrix[:3, :3], matrix[:3, 3], intrinsics))
        distortion.append(lens)
    return cameras, distortion


def read_colmap_model(model_dir: str | Path, names: list[str]) -> SfmResult:
    """Cameras from an existing COLMAP model folder (cameras/images/points3D .bin or .txt).

    The cameras keep the model's own image size (each COLMAP camera's width and height), which
    need not be the photos' size: `coralmeter.reconstruct.pipeline` rescales them to the photos.

    Raises:
        CoralmeterError: when the folder is not a COLMAP model or names none of the photos.
    """
    pycolmap = _pycolmap()
    model_dir = Path(model_dir)
    if not any((model_dir / f"cameras.{ext}").is_file() for ext in ("bin", "txt")):
        raise CoralmeterError(f"{model_dir} is not a COLMAP model folder (no cameras.bin or cameras.txt): "
                              "give the folder holding cameras, images and points3D")
    reconstruction = pycolmap.Reconstruction(str(model_dir))
    for camera in reconstruction.cameras.values():
        if camera.model_name not in ("PINHOLE", "SIMPLE_PINHOLE", "OPENCV", "SIMPLE_RADIAL", "RADIAL"):
            raise CoralmeterError(f"{model_dir}: camera model {camera.model_name} is not supported: "
                                  "undistort the model with COLMAP's image_undistorter first")
    pinhole = _pinhole_copy(pycolmap, reconstruction)
    cameras, distortion = _cameras_from(pinhole, names)
    if not any(camera is not None for camera in cameras):
        raise CoralmeterError(f"{model_dir} registers none of the photos by name: give the model made from these photos")
    points = np.array([point.xyz for point in reconstruction.points3D.values()], dtype=np.float64).reshape(-1, 3)
    summary = _model_summary(reconstruction, names)
    report = {"mapper": "colmap-model", "registered": sum(c is not None for c in cameras), "photos": len(names),
              "missing_photos": [n for n, c in zip(names, cameras) if c is None],
              "reprojection_px": summary["reprojection_px"], "points": len(points)}
    return SfmResult(cameras=cameras, distortion=distortion, points=points, report=report)


def _pinhole_copy(pycolmap, reconstruction):
    """The model with every camera's parameters as (fx, fy, cx, cy, k1, k2, p1, p2) in OPENCV form."""
    copy = pycolmap.Reconstruction(reconstruction)
    for camera in copy.cameras.values():
        params = [float(p) for p in camera.params]
        name = camera.model_name
        if name == "SIMPLE_PINHOLE":
            f, cx, cy = params
            camera.model = pycolmap.CameraModelId.PINHOLE
            camera.params = [f, f, cx, cy]
        elif name in ("SIMPLE_RADIAL", "RADIAL"):
            f, cx, cy, k1 = params[:4]
            k2 = params[4] if name == "RADIAL" else 0.0
            camera.model = pycolmap.CameraModelId.OPENCV
            camera.params = [f, f, cx, cy, k1, k2, 0.0, 0.0]
    return copy


def similarity_between(source: list[Camera], target: list[Camera]) -> tuple[float, np.ndarray, np.ndarray, float]:
    """The similarity ``x -> s R x + t`` taking the source cameras' centres best onto the target's (Umeyama).

    Returns:
        s, R (3, 3), t (3,), and -1.0 when the best fit needed a reflection (R is then the best
        proper rotation), else 1.0 (also when the centres lie on one plane, which a reflection
        across it leaves as they are).
    """
    source_centres = np.array([camera.position for camera in source])
    target_centres = np.array([camera.position for camera in target])
    mu_s, mu_t = source_centres.mean(axis=0), target_centres.mean(axis=0)
    covariance = (target_centres - mu_t).T @ (source_centres - mu_s) / len(source)
    u, singular, vt = np.linalg.svd(covariance)
    sign = float(np.sign(np.linalg.det(u @ vt)) or 1.0)
    correction = np.diag([1.0, 1.0, sign])
    if singular[2] <= 1e-9 * singular[0]:
        # centres on one plane (a ring): a reflection across it fits them as well as the rotation,
        # and the sign of the last singular vectors is LAPACK's choice, so no reflection is needed
        sign = 1.0
    rotation = u @ correction @ vt
    variance = ((source_centres - mu_s) ** 2).sum() / len(source)
    scale = float(np.trace(np.diag(singular) @ correction) / variance) if variance > 0 else 1.0
    return scale, rotation, mu_t - scale * rotation @ mu_s, sign


def pose_errors(estimated: list[Camera | None], truth: list[Camera]) -> dict[str, Any]:
    """Rotation and camera-centre errors of registered cameras after the best similarity alignment.

    The alignment (Umeyama on the camera centres) removes the reconstruction's free choice of
    world axes and unit; centre errors are relative to the true median camera distance from
    the point the cameras look at.

    Returns:
        registered count, median and max rotation error (degrees), median and max centre error
        (fraction of the camera distance), and ``mirrored`` (the best alignment needs a reflection).
    """
    pairs = [(e, t) for e, t in zip(estimated, truth) if e is not None]
    if len(pairs) < 3:
        return {"registered": len(pairs)}
    scale, rotation, shift, sign = similarity_between([e for e, _ in pairs], [t for _, t in pairs])
    source = np.array([e.position for e, _ in pairs])
    target = np.array([t.position for _, t in pairs])
    aligned = scale * source @ rotation.T + shift
    centre = convergence_point([t for _, t in pairs])
    distance = float(np.median(np.linalg.norm(target - centre, axis=1)))
    centre_errors = np.linalg.norm(aligned - target, axis=1) / distance
    rotation_errors = []
    for e, t in pairs:
        relative = t.camera_to_world[:3, :3].T @ rotation @ e.camera_to_world[:3, :3]
        rotation_errors.append(np.degrees(np.arccos(np.clip((np.trace(relative) - 1.0) / 2.0, -1.0, 1.0))))
    return {
        "registered": len(pairs), "rotation_deg_median": float(np.median(rotation_errors)),
        "rotation_deg_max": float(np.max(rotation_errors)), "centre_median": float(np.median(centre_errors)),
        "centre_max": float(np.max(centre_errors)), "mirrored": bool(sign < 0),
    }
