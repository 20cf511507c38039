"""Scene folders: images, masks, depth and cameras in nerfstudio's ``transforms.json`` convention.

Cameras are pinhole, ``transform_matrix`` is camera-to-world with OpenGL axes (the camera
looks down its -Z axis, +Y is up, +X right). Depth maps are float32 z-depth along the camera
axis (positive, in scene units), 0 where there is no surface.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from PIL import Image

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_path, write_json

OPENGL_TO_OPENCV = np.diag([1.0, -1.0, -1.0, 1.0])

RENDER_KEY = "coralmeter_render"
"""Top-level transforms.json key recording the render settings of a rendered (not photographed) scene."""


@dataclass
class Camera:
    """A pinhole camera.

    Attributes:
        width: image width in pixels.
        height: image height in pixels.
        fl_x: focal length along x, pixels.
        fl_y: focal length along y, pixels.
        cx: principal point x, pixels (0 = left edge of the first pixel).
        cy: principal point y, pixels (0 = top edge of the first pixel).
        camera_to_world: 4x4 camera-to-world matrix, OpenGL axes.
    """

    width: int
    height: int
    fl_x: float
    fl_y: float
    cx: float
    cy: float
    camera_to_world: np.ndarray

    @property
    def intrinsics(self) -> np.ndarray:
        """3x3 K matrix (OpenCV convention: +y down in the image)."""
        return np.array([[self.fl_x, 0.0, self.cx], [0.0, self.fl_y, self.cy], [0.0, 0.0, 1.0]])

    @property
    def world_to_camera(self) -> np.ndarray:
        return np.linalg.inv(self.camera_to_world)

    @property
    def position(self) -> np.ndarray:
        return self.camera_to_world[:3, 3].copy()

    def resized(self, width: int, height: int) -> Camera:
        """The camera of the same view with its image resampled to width x height pixels."""
        sx, sy = width / self.width, height / self.height
        return Camera(width=width, height=height, fl_x=self.fl_x * sx, fl_y=self.fl_y * sy,
                      cx=self.cx * sx, cy=self.cy * sy, camera_to_world=self.camera_to_world)

    @property
    def fov_y_degrees(self) -> float:
        return float(np.degrees(2.0 * np.arctan(self.height / (2.0 * self.fl_y))))

    def project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Project world points to pixel coordinates.

        Shape:
            points: (N, 3) world coordinates.
            returns: (N, 2) pixel coordinates (u right, v down) and (N,) z-depth (positive in
            front of the camera).
        """
        world_to_camera = self.world_to_camera
        cam = points @ world_to_camera[:3, :3].T.astype(points.dtype, copy=False) + world_to_camera[:3, 3].astype(points.dtype)
        depth = -cam[:, 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            u = self.fl_x * cam[:, 0] / depth + self.cx
            v = -self.fl_y * cam[:, 1] / depth + self.cy
        return np.c_[u, v], depth

    def pixel_rays(self) -> tuple[np.ndarray, np.ndarray]:
        """World-space rays through every pixel centre, row-major.

        Shape:
            returns: origins (H*W, 3) and unit directions (H*W, 3); the direction's component
            along the camera's viewing axis is ``1 / norm`` of the unnormalised ray, so
            z-depth = hit distance * ``(direction . forward)``.
        """
        v, u = np.mgrid[0 : self.height, 0 : self.width]
        x = (u.ravel() + 0.5 - self.cx) / self.fl_x
        y = -(v.ravel() + 0.5 - self.cy) / self.fl_y
        directions_cam = np.c_[x, y, -np.ones_like(x)]
        rotation = self.camera_to_world[:3, :3]
        directions = directions_cam @ rotation.T
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        origins = np.broadcast_to(self.position, directions.shape).copy()
        return origins, directions

    def unproject(self, depth: np.ndarray) -> np.ndarray:
        """World points for every pixel with depth > 0.

        Shape:
            depth: (H, W) z-depth.
            returns: (M, 3) world points, row-major order of the valid pixels.
        """
        v, u = np.nonzero(depth > 0)
        z = depth[v, u].astype(np.float64)
        x = (u + 0.5 - self.cx) / self.fl_x * z
        y = -(v + 0.5 - self.cy) / self.fl_y * z
        cam = np.c_[x, y, -z, np.ones_like(z)]
        return (self.camera_to_world @ cam.T).T[:, :3]

    @property
    def forward(self) -> np.ndarray:
        """Unit viewing direction in world space."""
        return -self.camera_to_world[:3, 2] / np.linalg.norm(self.camera_to_world[:3, 2])


@dataclass
class Frame:
    """One view of a scene."""

    camera: Camera
    image_path: Path | None = None
    mask_path: Path | None = None
    depth_path: Path | None = None
    confidence_path: Path | None = None
    """Per-pixel confidence of the depth map in [0, 1] (photo scenes: stereo's), when the scene has one."""

    def load_image(self) -> np.ndarray:
        """(H, W, 3) uint8 RGB.

        Raises:
            CoralmeterError: naming the file when it is missing, unreadable or not of the camera's size.
        """
        if self.image_path is None:
            raise CoralmeterError("scene frame has no image: render without --no-rgb")
        return np.asarray(_read_image(self.image_path, "image", self.camera).convert("RGB"))

    def load_mask(self) -> np.ndarray:
        """(H, W) bool, True on the coral.

        Raises:
            CoralmeterError: naming the file when it is missing, unreadable or not of the camera's size.
        """
        if self.mask_path is None:
            raise CoralmeterError("scene frame has no mask_path: give masks in transforms.json")
        return np.asarray(_read_image(self.mask_path, "mask", self.camera).convert("L")) >= 128

    def load_depth(self) -> np.ndarray:
        """(H, W) float32 z-depth, 0 = none.

        Raises:
            CoralmeterError: naming the file when it is missing or unreadable, not of the
                camera's size, or holds NaN, infinite or negative depths.
        """
        if self.depth_path is None:
            raise CoralmeterError("scene frame has no depth_file_path: use an image-based extractor")
        if not self.depth_path.is_file():
            raise CoralmeterError(f"{self.depth_path}: the depth map is missing: re-render the scene or fix depth_file_path")
        try:
            depth = np.load(self.depth_path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise CoralmeterError(f"{self.depth_path} is not a readable .npy depth map ({type(error).__name__}): "
                                  "re-render the scene") from error
        expected = (self.camera.height, self.camera.width)
        if depth.shape != expected:
            raise CoralmeterError(f"{self.depth_path} is {depth.shape[::-1] if depth.ndim == 2 else depth.shape}, "
                                  f"not the camera's {expected[1]}x{expected[0]}: re-render the scene")
        depth = depth.astype(np.float32)
        if not np.isfinite(depth).all() or (depth < 0).any():
            raise CoralmeterError(f"{self.depth_path} holds NaN, infinite or negative depths: "
                                  "write 0 where there is no surface")
        return depth

    def load_depth_confidence(self) -> np.ndarray | None:
        """(H, W) float32 confidence of the depth map in [0, 1], or None when the scene has none.

        Raises:
            CoralmeterError: naming the file when it is missing, unreadable, not of the
                camera's size, or holds values outside [0, 1].
        """
        if self.confidence_path is None:
            return None
        redo = "reconstruct the scene again or remove depth_confidence_path"
        try:
            confidence = np.load(self.confidence_path, allow_pickle=False)
        except (OSError, ValueError, EOFError) as error:
            raise CoralmeterError(f"{self.confidence_path} is not a readable .npy confidence map "
                                  f"({type(error).__name__}): {redo}") from error
        if confidence.shape != (self.camera.height, self.camera.width):
            raise CoralmeterError(f"{self.confidence_path} is not of the camera's size "
                                  f"{self.camera.width}x{self.camera.height}: {redo}")
        confidence = confidence.astype(np.float32)
        if not (np.isfinite(confidence).all() and confidence.min(initial=0) >= 0 and confidence.max(initial=0) <= 1):
            raise CoralmeterError(f"{self.confidence_path} holds values outside [0, 1]: {redo}")
        return confidence


@dataclass
class Scene:
    """A scene folder read into memory (images are loaded lazily per frame).

    Attributes:
        root: the scene folder.
        frames: the views.
        unit_cm: length of one scene unit in centimetres when the capture is metric, else None.
        meta: any other top-level keys of transforms.json.
    """

    root: Path
    frames: list[Frame]
    unit_cm: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)


_INTRINSIC_KEYS = ("w", "h", "fl_x", "fl_y", "cx", "cy")


def load_scene(root: str | Path) -> Scene:
    """Read a scene folder's ``transforms.json``.

    Raises:
        CoralmeterError: when the folder or its cameras are missing or malformed.
    """
    root = Path(root)
    path = root / "transforms.json"
    if not path.is_file():
        raise CoralmeterError(f"{root} is not a scene folder: {path.name} is missing (see README, 'Scene folder')")
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as error:
        detail = f"{error.msg} at line {error.lineno}" if isinstance(error, json.JSONDecodeError) else "not text"
        raise CoralmeterError(f"{path} is not valid JSON ({detail}): fix or re-export it")
    if not isinstance(data, dict) or not isinstance(data.get("frames", []), list):
        raise CoralmeterError(f"{path} is not a transforms.json (an object with a list of frames): see README, 'Scene folder'")
    camera_model = data.get("camera_model", "OPENCV")
    if camera_model not in ("OPENCV", "PINHOLE", "SIMPLE_PINHOLE"):
        raise CoralmeterError(f"{path}: camera_model {camera_model!r} is not supported: undistort the images to PINHOLE first")
    frames = []
    for index, raw in enumerate(data.get("frames", [])):
        if not isinstance(raw, dict):
            raise CoralmeterError(f"{path}: frame {index} is not an object with file_path and transform_matrix")
        intrinsics = {}
        for key in _INTRINSIC_KEYS:
            value = raw.get(key, data.get(key))
            if value is None:
                raise CoralmeterError(f"{path}: frame {index} has no '{key}' (neither per frame nor global)")
            try:
                intrinsics[key] = float(value)
            except (TypeError, ValueError) as error:
                raise CoralmeterError(f"{path}: frame {index} '{key}' is {value!r}, not a number") from error
        if "transform_matrix" not in raw:
            raise CoralmeterError(f"{path}: frame {index} has no transform_matrix")
        try:
            matrix = np.asarray(raw["transform_matrix"], dtype=np.float64)
        except (TypeError, ValueError) as error:
            raise CoralmeterError(f"{path}: frame {index} transform_matrix is not a 4x4 matrix of numbers") from error
        if matrix.shape != (4, 4):
            raise CoralmeterError(f"{path}: frame {index} transform_matrix is {matrix.shape}, not 4x4")
        _check_camera(path, index, intrinsics, matrix)
        camera = Camera(
            width=int(intrinsics["w"]), height=int(intrinsics["h"]),
            fl_x=intrinsics["fl_x"], fl_y=intrinsics["fl_y"], cx=intrinsics["cx"], cy=intrinsics["cy"],
            camera_to_world=matrix,
        )
        frames.append(Frame(
            camera=camera,
            image_path=_resolve(root, raw.get("file_path")),
            mask_path=_resolve(root, raw.get("mask_path")),
            depth_path=_resolve(root, raw.get("depth_file_path")),
            confidence_path=_resolve(root, raw.get("depth_confidence_path")),
        ))
    if not frames:
        raise CoralmeterError(f"{path} has no frames")
    scale = data.get("scale") or {}
    unit_cm = scale.get("unit_cm") if isinstance(scale, dict) else None
    if unit_cm is not None and not (isinstance(unit_cm, (int, float)) and np.isfinite(unit_cm) and unit_cm > 0):
        raise CoralmeterError(f"{path}: scale.unit_cm is {unit_cm!r}: give the length of one scene unit in cm (> 0)")
    meta = {key: value for key, value in data.items() if key not in ("frames", "scale", *_INTRINSIC_KEYS)}
    return Scene(root=root, frames=frames, unit_cm=None if unit_cm is None else float(unit_cm), meta=meta)


def _read_image(path: Path, what: str, camera: Camera) -> Image.Image:
    """An image file of a scene, fully read, of the camera's size."""
    if not path.is_file():
        raise CoralmeterError(f"{path}: the {what} is missing: add it or fix its path in transforms.json")
    try:
        image = Image.open(path)
        image.load()
    except (OSError, SyntaxError, ValueError) as error:
        raise CoralmeterError(f"{path} is not a readable {what} ({type(error).__name__}: {error}): re-export it") from error
    if image.size != (camera.width, camera.height):
        raise CoralmeterError(f"{path} is {image.size[0]}x{image.size[1]}, not the camera's "
                              f"{camera.width}x{camera.height}: give images and masks of the size in transforms.json")
    return image


def _check_camera(path: Path, index: int, intrinsics: dict[str, float], matrix: np.ndarray) -> None:
    """One-line errors for cameras that cannot be right."""
    where = f"{path}: frame {index}"
    if not all(np.isfinite(value) for value in intrinsics.values()):
        raise CoralmeterError(f"{where} has a NaN or infinite intrinsic: fix w, h, fl_x, fl_y, cx, cy")
    if intrinsics["w"] < 1 or intrinsics["h"] < 1 or intrinsics["w"] != int(intrinsics["w"]) or intrinsics["h"] != int(intrinsics["h"]):
        raise CoralmeterError(f"{where}: image size {intrinsics['w']:g}x{intrinsics['h']:g} is not a positive whole number of pixels")
    if not (intrinsics["fl_x"] > 0 and intrinsics["fl_y"] > 0):
        raise CoralmeterError(f"{where}: focal lengths must be positive pixels, got fl_x {intrinsics['fl_x']:g}, "
                              f"fl_y {intrinsics['fl_y']:g}")
    if not (0 <= intrinsics["cx"] <= intrinsics["w"] and 0 <= intrinsics["cy"] <= intrinsics["h"]):
        raise CoralmeterError(f"{where}: principal point ({intrinsics['cx']:g}, {intrinsics['cy']:g}) lies outside the "
                              f"{intrinsics['w']:g}x{intrinsics['h']:g} image: cx, cy are pixels from the top-left corner")
    if not np.isfinite(matrix).all():
        raise CoralmeterError(f"{where} transform_matrix holds NaN or infinite values")
    rotation = matrix[:3, :3]
    if (not np.allclose(rotation @ rotation.T, np.eye(3), atol=1e-3) or abs(np.linalg.det(rotation) - 1.0) > 1e-3
            or not np.allclose(matrix[3], [0.0, 0.0, 0.0, 1.0], atol=1e-6)):
        raise CoralmeterError(f"{where} transform_matrix is not a rigid camera-to-world transform (rotation and "
                              "translation, last row 0 0 0 1): scale the scene through \"scale\", not the cameras")


def axes_meeting_point(cameras: list[Camera], pull: float = 0.0) -> np.ndarray | None:
    """The point nearest (least squares) to every camera's optical axis: where the cameras look.

    Args:
        cameras: the cameras.
        pull: weight (per camera) of a pull toward the cameras' mean position, which keeps the
            system solvable when the axes are (nearly) parallel.

    Shape:
        returns: (3,), or None when the axes are (nearly) parallel and ``pull`` is 0.
    """
    system, rhs = np.zeros((3, 3)), np.zeros(3)
    for camera in cameras:
        projector = np.eye(3) - np.outer(camera.forward, camera.forward)
        system += projector
        rhs += projector @ camera.position
    if pull > 0:
        weight = pull * len(cameras)
        mean = np.mean([camera.position for camera in cameras], axis=0)
        return np.linalg.solve(system + weight * np.eye(3), rhs + weight * mean)
    if np.linalg.cond(system) > 1e8:
        return None
    return np.linalg.solve(system, rhs)


def _resolve(root: Path, relative: Any) -> Path | None:
    if relative is None:
        return None
    if not isinstance(relative, str) or not relative:
        raise CoralmeterError(f"{root / 'transforms.json'}: a frame's file path is {relative!r}, not a path to a file "
                              "of the scene folder")
    path = root / relative
    if not path.exists() and path.suffix == "" and path.with_suffix(".png").exists():
        path = path.with_suffix(".png")
    return path


def write_transforms(root: str | Path, frames: list[dict[str, Any]], cameras: list[Camera],
                     unit_cm: float | None = None, extra: dict[str, Any] | None = None) -> None:
    """Write ``transforms.json`` for ``cameras``; ``frames`` holds each frame's file paths.

    Intrinsics shared by all cameras are written once at the top level, as nerfstudio does.
    """
    first = cameras[0]
    shared = all(
        (c.width, c.height, c.fl_x, c.fl_y, c.cx, c.cy) == (first.width, first.height, first.fl_x, first.fl_y, first.cx, first.cy)
        for c in cameras
    )
    data: dict[str, Any] = {"camera_model": "OPENCV"}
    if shared:
        data.update(w=first.width, h=first.height, fl_x=first.fl_x, fl_y=first.fl_y, cx=first.cx, cy=first.cy)
    out_frames = []
    for paths, camera in zip(frames, cameras, strict=True):
        entry = dict(paths)
        if not shared:
            entry.update(w=camera.width, h=camera.height, fl_x=camera.fl_x, fl_y=camera.fl_y, cx=camera.cx, cy=camera.cy)
        entry["transform_matrix"] = np.asarray(camera.camera_to_world, dtype=float).tolist()
        out_frames.append(entry)
    data["frames"] = out_frames
    if unit_cm is not None:
        data["scale"] = {"unit_cm": float(unit_cm)}
    if extra:
        data.update(extra)
    write_json(Path(root) / "transforms.json", data)


PNG_COMPRESSION = 1
"""zlib level of the PNGs written: a third of the default's time (6) for files 3 % larger."""


def save_png(path: str | Path, array: np.ndarray) -> None:
    """Save a uint8 image (H, W) or (H, W, 3) as PNG, atomically."""
    with atomic_path(path) as tmp:
        Image.fromarray(array).save(tmp, format="PNG", compress_level=PNG_COMPRESSION)


def save_npy(path: str | Path, array: np.ndarray) -> None:
    """Save an array as .npy, atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "wb") as handle:
            np.save(handle, array)
