"""The ``depth`` extractor: fuse each view's depth map with its camera.

Every masked pixel with a depth is unprojected to the world; the clouds of all views are
merged. Confidence comes from geometry alone: how squarely the view sees the surface
(|cos| between the viewing ray and the normal of the depth map) times how well the other
views agree that a surface is there (times the stereo confidence of a photo scene's depth
maps). An optional noise model makes the clean render-depth
cloud look like a learned point map (VGGT-like), for training models that must cope with one.
"""

from __future__ import annotations

import logging
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import CONFIDENCE_FLOOR, ExtractOptions, PointCloud, downsample, finish_cloud, robust_bounds
from coralmeter.io.scene import Camera, Frame, load_scene

logger = logging.getLogger(__name__)



@dataclass
class DepthNoise:
    """Errors of a learned point-map regressor (VGGT-like), applied to the rendered depth.

    Defaults are of the size VGGT shows on object-centric captures: a percent-level
    per-view scale error (0.3 % of depth, about 1.5 % of a colony at the paper's camera
    distances), a small per-view shift, sub-percent pixel noise, and smeared
    silhouettes where foreground and background depths are blended.
    """

    scale_std: float = 0.003
    """Per-view multiplicative depth scale drift: std of the factor around 1."""
    offset_std: float = 0.002
    """Per-view additive depth offset: std, as a fraction of the view's median depth."""
    relative_std: float = 0.002
    """Per-pixel Gaussian depth noise: std as a fraction of the pixel's depth."""
    edge_width: int = 2
    """Flying pixels are drawn among the masked pixels within this many pixels of the silhouette."""
    flying_fraction: float = 0.3
    """Share of those silhouette pixels that fly."""
    flying_extent: float = 0.02
    """A flying pixel's depth is pushed back by a uniform draw in [0, extent] times its depth
    (towards the background, as a regressor blends the two sides of a depth jump)."""
    flying_confidence: float = 0.1
    """Confidence factor of a flying pixel."""


@dataclass
class DepthOptions(ExtractOptions):
    """Settings of the ``depth`` extractor."""

    max_views: int = 0
    """Use at most this many views, evenly spaced through the scene's frames (0 = all)."""
    agreement_views: int = 6
    """Number of nearest other views (by viewing direction) each view's points are checked in."""
    agreement_tolerance: float = 0.01
    """Relative depth difference within which another view's depth map agrees with a point."""
    noise: bool = False
    """Apply the learned-point-map noise model ``noise_model`` to the depth maps."""
    noise_model: DepthNoise = field(default_factory=DepthNoise)
    """Parameters of the noise model (used when ``noise`` is set)."""
    smooth_radius: float = 0.0
    """Smooth the capped cloud along its normals within balls of this radius, a fraction of the
    cloud's robust extent (0 = off; see :func:`smooth_along_normals`). For stereo depth, whose
    noise thickens thin plates; no shipped model reads smoothed clouds (a photo model trained on
    them did no better: BENCHMARKS.md, "0.22.0")."""

    def validate(self) -> None:
        super().validate()
        if not 0.0 <= self.smooth_radius < 0.5:
            raise CoralmeterError(f"smooth_radius must lie in [0, 0.5) (a fraction of the colony's extent; 0 = off), "
                                  f"got {self.smooth_radius}")


def extract_depth(scene_dir: str | Path, options: DepthOptions | None = None) -> PointCloud:
    """Merge the masked, unprojected depth maps of a scene into one confidence-weighted cloud.

    Args:
        scene_dir: a scene folder with masks and depth maps.
        options: settings; defaults when None.

    Returns:
        the cloud in scene coordinates, confidence in [0.05, 1].

    Raises:
        CoralmeterError: when the scene, its masks or its depth maps are missing or malformed.
    """
    options = options or DepthOptions()
    options.validate()
    started = time.perf_counter()
    scene = load_scene(scene_dir)
    frames = _pick_frames(scene.frames, options.max_views)
    depths, masks = [], []
    for index, frame in enumerate(frames):
        depth, mask = _load_view(frame, index)
        if options.noise:
            depth, noise_confidence = apply_depth_noise(depth, mask, options.noise_model, rng=np.random.default_rng([options.seed, index]))
        else:
            noise_confidence = np.ones_like(depth)
        stereo_confidence = frame.load_depth_confidence()
        if stereo_confidence is not None:
            # Photo scenes: how sure multi-view stereo is of each pixel's depth.
            noise_confidence = noise_confidence * stereo_confidence
        depths.append(depth)
        masks.append((mask & (depth > 0), noise_confidence))
    neighbours = _nearest_views([frame.camera for frame in frames], options.agreement_views)
    all_points, all_confidence, all_views, per_view = [], [], [], []
    for index, frame in enumerate(frames):
        valid, noise_confidence = masks[index]
        points, cosine = _unproject_with_cosine(frame.camera, depths[index], valid)
        agreement = _agreement(points, [frames[j].camera for j in neighbours[index]], [depths[j] for j in neighbours[index]],
                               options.agreement_tolerance)
        confidence = CONFIDENCE_FLOOR + (1.0 - CONFIDENCE_FLOOR) * cosine * agreement * noise_confidence[valid]
        all_points.append(points)
        all_confidence.append(confidence)
        all_views.append(np.full(len(points), index, dtype=np.int32))
        per_view.append(int(len(points)))
    if not sum(per_view):
        raise CoralmeterError(f"{scene_dir}: no masked pixel has a depth: check the scene's masks and depth maps")
    meta = {
        "extractor": "depth", "settings": asdict(options), "views_used": len(frames),
        "points_per_view": per_view, "frame": "scene",
    }
    points, confidence = np.concatenate(all_points), np.concatenate(all_confidence)
    if options.smooth_radius > 0:
        kept = downsample(points, confidence, options.max_points, options.downsample, options.seed)
        points, confidence = points[kept], confidence[kept]
        viewers = np.array([frame.camera.position for frame in frames])[np.concatenate(all_views)[kept]]
        _, scale, _ = robust_bounds(points, seed=options.seed, confidence=confidence)
        points, supported = smooth_along_normals(points, viewers, options.smooth_radius * scale)
        points, confidence = points[supported], confidence[supported]
        meta["smoothing_dropped"] = int((~supported).sum())
    cloud = finish_cloud(points, confidence, options, meta)
    cloud.meta["seconds"] = time.perf_counter() - started
    logger.info("depth: %d points from %d views in %.2f s", len(cloud), len(frames), cloud.meta["seconds"])
    return cloud


def apply_depth_noise(depth: np.ndarray, mask: np.ndarray, noise: DepthNoise,
                      rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """One view's depth map as a learned regressor might predict it, with a confidence factor.

    Args:
        depth: clean z-depth, 0 = none.
        mask: the coral's pixels.
        noise: the noise parameters.
        rng: random source (seed it per view for reproducible noise).

    Returns:
        the noisy depth (0 kept where there was none) and a per-pixel confidence factor in
        (0, 1]: the Gaussian likelihood of the pixel's noise draw, ``flying_confidence`` on
        flying pixels.

    Shape:
        depth, mask: (H, W); returns two (H, W) float32 arrays.
    """
    valid = mask & (depth > 0)
    noisy = depth.astype(np.float64).copy()
    factor = np.ones(depth.shape)
    if not valid.any():
        return noisy.astype(np.float32), factor.astype(np.float32)
    median = float(np.median(depth[valid]))
    scale = 1.0 + rng.normal(0.0, noise.scale_std)
    offset = rng.normal(0.0, noise.offset_std) * median
    standard = rng.standard_normal(depth.shape)
    noisy = noisy * scale + offset + standard * noise.relative_std * noisy
    factor = np.exp(-0.5 * standard**2)
    if noise.edge_width > 0 and noise.flying_fraction > 0:
        interior = ndimage.binary_erosion(mask, iterations=noise.edge_width, border_value=0)
        edge = valid & ~interior
        flying = edge & (rng.random(depth.shape) < noise.flying_fraction)
        push = rng.uniform(0.0, noise.flying_extent, size=depth.shape)
        noisy = np.where(flying, noisy * (1.0 + push), noisy)
        factor = np.where(flying, noise.flying_confidence, factor)
    noisy = np.where(valid, np.maximum(noisy, 1e-6), depth)
    return noisy.astype(np.float32), np.where(valid, factor, 1.0).astype(np.float32)


SMOOTH_NEIGHBOURS = 32
"""Nearest points (within the radius) that fit a point's tangent plane and move it."""
SMOOTH_AGREEMENT = 0.7
"""Cosine between two points' normals above which both lie on the same side of the surface."""
SMOOTH_SUPPORT = 5
"""Fewest same-side neighbours within the radius for a point to be kept (fewer: a stray)."""


def smooth_along_normals(points: np.ndarray, viewers: np.ndarray, radius: float,
                         chunk: int = 50_000) -> tuple[np.ndarray, np.ndarray]:
    """Move each point along its normal onto the mean of its neighbours on the same side.

    A point's normal is the smallest principal axis of its neighbours within ``radius``,
    turned towards the camera that saw it. Neighbours whose normals point the other way lie
    on the far side of a thin plate or branch: they are left out of the fit and of the move,
    so that smoothing takes the noise off each face without closing the plate. Points with
    fewer than ``SMOOTH_SUPPORT`` neighbours on their own side are strays and are dropped:
    the stray points of stereo depth fill coarse voxels that a surface does not.

    Shape:
        points, viewers: (N, 3) (viewers: the centre of the camera each point came from);
        returns: (N, 3) float64 smoothed points and (N,) bool, which ones to keep.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    count = len(points)
    if count <= SMOOTH_SUPPORT:
        return points, np.ones(count, dtype=bool)
    k = min(SMOOTH_NEIGHBOURS, count - 1) + 1
    distance, index = cKDTree(points).query(points, k=k, distance_upper_bound=radius)
    valid = np.isfinite(distance)
    index = np.where(valid, index, 0)
    normals = np.zeros_like(points)
    for start in range(0, count, chunk):
        part = slice(start, start + chunk)
        near, weight = points[index[part]], valid[part, :, None]
        mean = (near * weight).sum(axis=1) / weight.sum(axis=1)
        offset = (near - mean[:, None]) * weight
        normals[part] = np.linalg.eigh(np.einsum("nki,nkj->nij", offset, offset))[1][:, :, 0]
    normals[((viewers - points) * normals).sum(axis=1) < 0] *= -1.0
    smoothed = points.copy()
    supported = np.zeros(count, dtype=bool)
    for start in range(0, count, chunk):
        part = slice(start, start + chunk)
        normal = normals[part]
        same = valid[part] & ((normals[index[part]] * normal[:, None]).sum(axis=-1) > SMOOTH_AGREEMENT)
        support = same.sum(axis=1)
        along = ((points[index[part]] - points[part, None]) * normal[:, None]).sum(axis=-1)
        shift = (along * same).sum(axis=1) / np.maximum(support, 1)
        supported[part] = support >= SMOOTH_SUPPORT
        smoothed[part] += np.where(supported[part], shift, 0.0)[:, None] * normal
    if not supported.any():
        supported[:] = True
    return smoothed, supported


def _pick_frames(frames: list[Frame], max_views: int) -> list[Frame]:
    if max_views <= 0 or max_views >= len(frames):
        return list(frames)
    chosen = np.unique(np.linspace(0, len(frames) - 1, max_views).round().astype(int))
    return [frames[i] for i in chosen]


def _load_view(frame: Frame, index: int) -> tuple[np.ndarray, np.ndarray]:
    depth = frame.load_depth()
    mask = frame.load_mask()
    shape = (frame.camera.height, frame.camera.width)
    if depth.shape != shape or mask.shape != shape:
        raise CoralmeterError(
            f"frame {index}: depth {depth.shape} and mask {mask.shape} must match the camera's {shape} (h, w): re-render the scene"
        )
    return depth, mask


def _nearest_views(cameras: list[Camera], count: int) -> list[list[int]]:
    """For each camera, the ``count`` other cameras with the most similar viewing direction."""
    forward = np.array([camera.forward for camera in cameras])
    similarity = forward @ forward.T
    np.fill_diagonal(similarity, -np.inf)
    count = min(count, len(cameras) - 1)
    return [list(np.argsort(-row)[:count]) for row in similarity]


def _unproject_with_cosine(camera: Camera, depth: np.ndarray, valid: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World points of the valid pixels and |cos| between their viewing ray and surface normal.

    Normals come from the camera-space point map: central differences where both
    neighbours are valid, one-sided ones otherwise; a pixel with no valid neighbour along an
    axis gets cos = 0.5 (unknown).

    Shape:
        depth, valid: (H, W); returns (M, 3) float64 world points and (M,) cosines.
    """
    rows = np.flatnonzero(valid.any(axis=1))
    cols = np.flatnonzero(valid.any(axis=0))
    if not len(rows):
        return np.zeros((0, 3)), np.zeros(0)
    # only the valid pixels' bounding box matters: neighbours outside it are invalid anyway
    window = (slice(rows[0], rows[-1] + 1), slice(cols[0], cols[-1] + 1))
    valid = valid[window]
    v, u = np.mgrid[window]
    z = depth[window].astype(np.float64)
    cam = np.stack([(u + 0.5 - camera.cx) / camera.fl_x * z, -(v + 0.5 - camera.cy) / camera.fl_y * z, -z], axis=-1)
    derivative_u, known_u = _derivative(cam, valid, axis=1)
    derivative_v, known_v = _derivative(cam, valid, axis=0)
    normal = np.cross(derivative_u, derivative_v)
    norm = np.linalg.norm(normal, axis=-1)
    ray = cam / np.maximum(np.linalg.norm(cam, axis=-1, keepdims=True), 1e-12)
    with np.errstate(invalid="ignore", divide="ignore"):
        cosine = np.abs((normal * ray).sum(axis=-1)) / norm
    cosine = np.where(known_u & known_v & (norm > 0), cosine, 0.5)
    selected = cam[valid]
    world = np.c_[selected, np.ones(len(selected))] @ camera.camera_to_world.T
    return world[:, :3], np.clip(cosine[valid], 0.0, 1.0)


def _derivative(values: np.ndarray, valid: np.ndarray, axis: int) -> tuple[np.ndarray, np.ndarray]:
    """Derivative of a (H, W, 3) map along ``axis`` using only valid pixels, and where it is known."""
    forward_valid = np.zeros_like(valid)
    backward_valid = np.zeros_like(valid)
    forward = np.zeros_like(values)
    backward = np.zeros_like(values)
    ahead = [slice(None)] * 2
    behind = [slice(None)] * 2
    ahead[axis], behind[axis] = slice(1, None), slice(None, -1)
    ahead_, behind_ = tuple(ahead), tuple(behind)
    difference = values[ahead_] - values[behind_]
    both = valid[ahead_] & valid[behind_]
    forward[behind_] = difference
    forward_valid[behind_] = both
    backward[ahead_] = difference
    backward_valid[ahead_] = both
    central = forward_valid & backward_valid
    derivative = np.where(central[..., None], (forward + backward) / 2.0,
                          np.where(forward_valid[..., None], forward, backward))
    return derivative, valid & (forward_valid | backward_valid)


def _agreement(points: np.ndarray, cameras: list[Camera], depths: list[np.ndarray], tolerance: float) -> np.ndarray:
    """Share of other views whose depth maps confirm each point, with one pseudo-vote for it.

    A view confirms a point when its depth at the point's pixel matches the point's depth
    within ``tolerance`` (relative); it contradicts it when it sees background there or a
    surface farther away (the point would float in free space); a nearer surface occludes
    the point and casts no vote, nor does a view the point projects outside of.

    Shape:
        points: (M, 3); returns (M,) in (0, 1].
    """
    agree = np.zeros(len(points))
    disagree = np.zeros(len(points))
    for camera, depth in zip(cameras, depths):
        pixels, z = camera.project(points)
        u = np.floor(pixels[:, 0])
        v = np.floor(pixels[:, 1])
        inside = (z > 0) & (u >= 0) & (v >= 0) & (u < camera.width) & (v < camera.height)
        seen = np.zeros(len(points))
        seen[inside] = depth[v[inside].astype(int), u[inside].astype(int)]
        close = inside & (seen > 0) & (np.abs(z - seen) <= tolerance * seen)
        floating = inside & ~close & ((seen == 0) | (z < seen * (1.0 - tolerance)))
        agree += close
        disagree += floating
    return (agree + 1.0) / (agree + disagree + 1.0)
