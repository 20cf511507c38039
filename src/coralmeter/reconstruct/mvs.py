"""Multi-view stereo on the CPU: per-view depth maps with confidence, from registered photos.

For each reference view a plane sweep in inverse depth warps its nearest source views onto it
(per-pixel reprojection and ``grid_sample``), scores every hypothesis by windowed normalised
cross-correlation (box filters), keeps the mean of the best sources (occlusion) and takes the
winner with a parabolic sub-plane fit. A coarse sweep over the colony's whole depth range at
reduced resolution is followed by narrow per-pixel sweeps around it at the working resolution,
which gives precision without many planes. The masks act twice: depth is only sought inside the
reference mask, and a hypothesis whose point falls on a source view's background is rejected
(the visual hull). Finally each depth map is checked against its neighbours' (reprojected depth
and pixel must agree): pixels with too few agreeing views are dropped, the others take the mean
of their own depth and the agreeing ones.

Cost: about 40 ns per pixel, hypothesis and source view on one core; the sweep covers the
mask's bounding box only, so it scales with the colony's size in the image, not the image's.

Confidence multiplies three factors in [0, 1]: the matching score (NCC), how distinct the
winning peak is from the best hypothesis elsewhere along the ray (low on weak or repetitive
texture), and the share of neighbours that agree.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace

import numpy as np
import torch
import torch.nn.functional as F
from scipy import ndimage
from tqdm import tqdm

from coralmeter.errors import CoralmeterError
from coralmeter.io.scene import Camera, axes_meeting_point

log = logging.getLogger(__name__)


@dataclass
class MvsOptions:
    """How to compute depth maps by plane-sweep stereo."""

    neighbours: int = 6
    """Source views per reference view (chosen by triangulation angle at the colony)."""
    planes: int = 48
    """Depth hypotheses of the coarse sweep over the whole depth range (uniform in inverse depth)."""
    window: int = 7
    """NCC window, pixels (odd), of the refining sweeps at the working resolution (smaller: sharper, less complete)."""
    coarse_window: int = 7
    """NCC window, pixels (odd), of the coarse sweep at its resolution (large: robust on weak texture)."""
    downscale: int = 1
    """Work at 1/downscale resolution, upsample the result (1 = full)."""
    coarse_downscale: int = 2
    """The coarse sweep runs at a further 1/coarse_downscale of the working resolution."""
    refine_planes: int = 7
    """Hypotheses per pixel in each refining sweep around the previous estimate."""
    refine_passes: int = 2
    """Refining sweeps at the working resolution; each one halves the search span."""
    best_sources: int = 2
    """A hypothesis scores the mean NCC of this many best-matching source views (robust to occlusion)."""
    min_score: float = 0.3
    """Pixels whose aggregated NCC at the chosen depth is below this get no depth."""
    texture_floor: float = 0.01
    """Grey-level standard deviation (0-1 scale) added to the NCC denominators: damps scores on flat texture."""
    hull: bool = True
    """Reject hypotheses that project onto a source view's background (the masks' visual hull)."""
    mask_margin: float = 3.0
    """Slack of the visual-hull test, full-resolution pixels (masks may be a little too tight)."""
    consistency_views: int = 8
    """Views (nearest first, as for matching) whose depth maps a pixel's depth is checked against."""
    min_consistent: int = 2
    """A pixel is kept when at least this many of those views agree geometrically (0 = no filter)."""
    consistency_tolerance: float = 0.01
    """Relative depth difference for agreement."""
    reprojection_tolerance: float = 1.0
    """Largest distance, working-resolution pixels, between a pixel and its round trip through a neighbour."""
    threads: int = 1
    """Torch CPU threads (more help only on otherwise idle cores)."""
    chunk: int = 100_000
    """Hypothesis-pixels warped at once (at least one hypothesis of the whole crop): small stays in cache."""

    def validate(self) -> MvsOptions:
        """Check the values and return self.

        Raises:
            CoralmeterError: naming the first bad value.
        """
        for name in ("neighbours", "downscale", "coarse_downscale", "best_sources", "consistency_views", "threads"):
            if getattr(self, name) < 1:
                raise CoralmeterError(f"mvs {name} must be at least 1, got {getattr(self, name)}")
        if self.planes < 3:
            raise CoralmeterError(f"mvs planes must be at least 3, got {self.planes}")
        for name in ("window", "coarse_window"):
            if getattr(self, name) < 3 or getattr(self, name) % 2 == 0:
                raise CoralmeterError(f"mvs {name} must be an odd number of pixels >= 3, got {getattr(self, name)}")
        if self.refine_passes < 0:
            raise CoralmeterError(f"mvs refine_passes must be >= 0, got {self.refine_passes}")
        if self.refine_passes and self.refine_planes < 3:
            raise CoralmeterError(f"mvs refine_planes must be at least 3, got {self.refine_planes}")
        if self.best_sources > self.neighbours:
            raise CoralmeterError(f"mvs best_sources ({self.best_sources}) must not exceed neighbours ({self.neighbours})")
        if not 0 <= self.min_consistent <= self.consistency_views:
            raise CoralmeterError(f"mvs min_consistent must be between 0 and consistency_views "
                                  f"({self.consistency_views}), got {self.min_consistent}")
        if not -1.0 <= self.min_score < 1.0:
            raise CoralmeterError(f"mvs min_score must lie in [-1, 1), got {self.min_score}")
        if not self.texture_floor > 0:
            raise CoralmeterError(f"mvs texture_floor must be > 0, got {self.texture_floor}")
        if not self.mask_margin >= 0:
            raise CoralmeterError(f"mvs mask_margin must be >= 0 pixels, got {self.mask_margin}")
        if not self.consistency_tolerance > 0 or not self.reprojection_tolerance > 0:
            raise CoralmeterError(f"mvs consistency_tolerance and reprojection_tolerance must be > 0, got "
                                  f"{self.consistency_tolerance}, {self.reprojection_tolerance}")
        if self.chunk < 1:
            raise CoralmeterError(f"mvs chunk must be at least 1, got {self.chunk}")
        return self


MVS_PRESETS: dict[str, MvsOptions] = {
    "default": MvsOptions(),
    "fast": MvsOptions(downscale=2, planes=32, refine_planes=5, refine_passes=1, window=5, coarse_window=5),
}
"""Named option sets: "default" (accurate, full resolution) and "fast" (half resolution, fewer hypotheses)."""


def depth_range(cameras: list[Camera], masks: list[np.ndarray],
                points: np.ndarray | None = None) -> list[tuple[float, float]]:
    """Per-view (near, far) z-depth bounds of the colony.

    With sparse 3D points (SfM), the bounds are robust percentiles of the depths of the points
    that fall on each view's mask. Without them (or where a view sees too few), the masks are
    intersected on a voxel grid (the visual hull) around the point nearest all optical axes.

    Args:
        cameras: the views.
        masks: True on the colony, one per view.
        points: optional world points of the colony and its surroundings.

    Shape:
        masks: each (H, W) bool, of its camera's size.
        points: (N, 3).

    Raises:
        CoralmeterError: when the inputs disagree or no view sees the colony.
    """
    _check_inputs(cameras, masks)
    masks = [np.asarray(mask, dtype=bool) for mask in masks]
    hull_ranges: list[tuple[float, float]] | None = None
    ranges: list[tuple[float, float] | None] = [None] * len(cameras)
    if points is not None and len(points):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        for index, (camera, mask) in enumerate(zip(cameras, masks)):
            ranges[index] = _points_range(camera, mask, points)
    if any(r is None for r in ranges):
        hull_ranges = _hull_ranges(cameras, masks)
    return [r if r is not None else hull_ranges[i] for i, r in enumerate(ranges)]


def stereo_depths(cameras: list[Camera], images: list[np.ndarray], masks: list[np.ndarray],
                  options: MvsOptions | None = None, ranges: list[tuple[float, float]] | None = None,
                  progress: bool = False) -> list[tuple[np.ndarray, np.ndarray]]:
    """Depth and confidence maps of every view from its neighbours.

    Args:
        cameras: registered views (intrinsics may differ per view).
        images: RGB photos, one per view, of its camera's size.
        masks: True on the colony; depth is only computed inside.
        options: stereo settings; None = ``MVS_PRESETS["default"]``.
        ranges: per-view (near, far) z-depth bounds; None = `depth_range` from cameras and masks.
        progress: show a progress bar over the views.

    Shape:
        images: each (H, W, 3) uint8.
        masks: each (H, W) bool.
        returns: per view (depth (H, W) float32, 0 = none; confidence (H, W) float32 in [0, 1],
        0 where depth is 0).

    Raises:
        CoralmeterError: on fewer than two views, inputs of the wrong size, or bad options.
    """
    options = (options or MVS_PRESETS["default"]).validate()
    _check_inputs(cameras, masks, images)
    masks = [np.asarray(mask, dtype=bool) for mask in masks]
    if len(cameras) < 2:
        raise CoralmeterError(f"multi-view stereo needs at least 2 views, got {len(cameras)}")
    if ranges is None:
        ranges = depth_range(cameras, masks)
    if len(ranges) != len(cameras):
        raise CoralmeterError(f"got {len(ranges)} depth ranges for {len(cameras)} views")
    for index, (near, far) in enumerate(ranges):
        if not 0 < near < far < math.inf:
            raise CoralmeterError(f"depth range of view {index} is ({near}, {far}): need 0 < near < far")
    ordered = select_neighbours(cameras, ranges, max(options.neighbours, options.consistency_views), masks)
    neighbours = [views[:options.neighbours] for views in ordered]
    checkers = [views[:options.consistency_views] for views in ordered]
    available = len(cameras) - 1
    if options.min_consistent > available:
        log.warning("only %d other views: min_consistent lowered from %d", available, options.min_consistent)
        options = replace(options, min_consistent=available)
    if options.best_sources > available:
        options = replace(options, best_sources=available)

    previous_threads = torch.get_num_threads()
    torch.set_num_threads(options.threads)
    try:
        with torch.no_grad():
            work = [_level(c, i, m, options.downscale, options) for c, i, m in zip(cameras, images, masks)]
            coarse = [_level(c, i, m, options.downscale * options.coarse_downscale, options)
                      for c, i, m in zip(cameras, images, masks)]
            results = []
            for index in tqdm(range(len(cameras)), desc="stereo", unit="view", disable=not progress):
                sources = neighbours[index]
                results.append(_view_depth(work[index], [work[s] for s in sources], coarse[index],
                                           [coarse[s] for s in sources], ranges[index], options))
            depths = [r[0] for r in results]
            agreeing = consistency_counts([level.camera for level in work], depths, checkers, options)
    finally:
        torch.set_num_threads(previous_threads)

    out = []
    for index, ((_, score, distinct), (count, depth)) in enumerate(zip(results, agreeing)):
        keep = (depth > 0) & (count >= options.min_consistent)
        confidence = np.clip(score, 0.0, 1.0) * distinct * np.minimum(1.0, count / max(1, len(checkers[index])))
        depth = np.where(keep, depth, 0.0).astype(np.float32)
        confidence = np.where(keep, confidence, 0.0).astype(np.float32)
        out.append(_upsample(depth, confidence, cameras[index], masks[index]))
    return out


def select_neighbours(cameras: list[Camera], ranges: list[tuple[float, float]], count: int,
                      masks: list[np.ndarray] | None = None) -> list[list[int]]:
    """Source views of every reference view, best first.

    A source scores by the triangulation angle at the reference's look-at point (the ray through
    the mask's centroid, else the optical axis, at mid-range): best near 15 degrees, falling off
    quickly below (poor depth resolution) and slowly above (appearance changes). Sources that do
    not see the look-at point in frame or in front are used only when nothing better is left.

    Shape:
        masks: each (H, W) bool.
        returns: per view, up to ``count`` view indices.
    """
    positions = np.array([c.position for c in cameras])
    out = []
    for index, camera in enumerate(cameras):
        u, v = camera.cx, camera.cy
        if masks is not None and masks[index].any():
            rows, cols = np.nonzero(masks[index])
            u, v = cols.mean() + 0.5, rows.mean() + 0.5
        target = _lift(camera, np.array([u]), np.array([v]), np.array([0.5 * sum(ranges[index])]))[0]
        to_ref = camera.position - target
        scores = np.full(len(cameras), -np.inf)
        for other, source in enumerate(cameras):
            if other == index:
                continue
            to_src = positions[other] - target
            cosine = to_ref @ to_src / (np.linalg.norm(to_ref) * np.linalg.norm(to_src) + 1e-12)
            angle = math.degrees(math.acos(np.clip(cosine, -1.0, 1.0)))
            sigma = 5.0 if angle < 15.0 else 15.0
            score = math.exp(-((angle - 15.0) ** 2) / (2 * sigma**2))
            uv, z = source.project(target[None])
            seen = z[0] > 0 and 0 <= uv[0, 0] < source.width and 0 <= uv[0, 1] < source.height
            scores[other] = score if seen else score - 2.0
        order = [int(i) for i in np.argsort(-scores) if np.isfinite(scores[i])]
        out.append(order[:count])
    return out


def consistency_counts(cameras: list[Camera], depths: list[np.ndarray], neighbours: list[list[int]],
                       options: MvsOptions) -> list[tuple[np.ndarray, np.ndarray]]:
    """How many neighbours agree with each pixel's depth, and the mean depth of those that do.

    A pixel's point is projected into a neighbour, that neighbour's depth there (bilinear among
    its valid pixels) is lifted back to 3D and projected into the reference: the neighbour agrees
    when the round trip lands within ``reprojection_tolerance`` pixels and its depth within
    ``consistency_tolerance``. Averaging the agreeing depths with the pixel's own reduces the
    matching noise, which is largely independent between views.

    Args:
        cameras: the views, at the depth maps' resolution.
        depths: z-depth maps, 0 = none.
        neighbours: per view, the views to check it against.
        options: the tolerances.

    Shape:
        depths: per view (h, w) float32.
        returns: per view (h, w) int32 counts and (h, w) float32 fused depths, 0 where depth is 0.
    """
    counts = []
    for index, depth in enumerate(depths):
        ref = cameras[index]
        count = np.zeros(depth.shape, dtype=np.int32)
        fused = depth.astype(np.float64)
        v, u = np.nonzero(depth > 0)
        if len(v):
            z = depth[v, u].astype(np.float64)
            world = _lift(ref, u + 0.5, v + 0.5, z)
            for other in neighbours[index]:
                src_uv, src_z = cameras[other].project(world)
                src_depth = _sample_valid(depths[other], src_uv[:, 0], src_uv[:, 1], src_z > 0)
                back_uv, bz = ref.project(_lift(cameras[other], src_uv[:, 0], src_uv[:, 1], src_depth))
                with np.errstate(invalid="ignore"):
                    moved = np.hypot(back_uv[:, 0] - (u + 0.5), back_uv[:, 1] - (v + 0.5))
                    agree = (src_depth > 0) & (moved < options.reprojection_tolerance)
                    agree &= np.abs(bz - z) < options.consistency_tolerance * z
                count[v, u] += agree
                fused[v, u] += np.where(agree, bz, 0.0)
        counts.append((count, (fused / (count + 1)).astype(np.float32)))
    return counts


def _sample_valid(depth: np.ndarray, u: np.ndarray, v: np.ndarray, ahead: np.ndarray) -> np.ndarray:
    """Bilinear depth at pixel coordinates, from the valid (> 0) taps only; 0 where none is valid.

    Shape:
        depth: (h, w).
        u, v, ahead: (N,).
        returns: (N,).
    """
    x, y = u - 0.5, v - 0.5
    inside = ahead & np.isfinite(x) & np.isfinite(y) & (x > -1) & (x < depth.shape[1]) & (y > -1) & (y < depth.shape[0])
    x0 = np.floor(np.where(inside, x, 0.0)).astype(np.int64)
    y0 = np.floor(np.where(inside, y, 0.0)).astype(np.int64)
    fx, fy = np.where(inside, x, 0.0) - x0, np.where(inside, y, 0.0) - y0
    total = np.zeros(len(u))
    weight = np.zeros(len(u))
    for dy, dx, w in ((0, 0, (1 - fx) * (1 - fy)), (0, 1, fx * (1 - fy)), (1, 0, (1 - fx) * fy), (1, 1, fx * fy)):
        row, col = y0 + dy, x0 + dx
        ok = inside & (row >= 0) & (row < depth.shape[0]) & (col >= 0) & (col < depth.shape[1])
        value = np.zeros(len(u))
        value[ok] = depth[row[ok], col[ok]]
        w = np.where(value > 0, w, 0.0)
        total += w * value
        weight += w
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(weight > 1e-3, total / weight, 0.0)


@dataclass
class _Level:
    """One view at one resolution, as the sweep needs it.

    Attributes:
        camera: the view's camera scaled to this resolution.
        gray: grey levels in [0, 1], shape (h, w).
        hull: 1 on the mask dilated by the hull test's slack (everywhere without the test), else 0,
            shape (h, w).
        mask: the colony at this resolution, shape (h, w) bool.
    """

    camera: Camera
    gray: torch.Tensor
    hull: torch.Tensor
    mask: np.ndarray


def _level(camera: Camera, image: np.ndarray, mask: np.ndarray, downscale: int, options: MvsOptions) -> _Level:
    """A view resampled to 1/downscale (area averaging)."""
    height, width = max(1, round(camera.height / downscale)), max(1, round(camera.width / downscale))
    rgb = torch.tensor(image, dtype=torch.float32).div_(255.0)
    gray = (rgb @ torch.tensor([0.299, 0.587, 0.114]))[None, None]
    mask_t = torch.tensor(mask, dtype=torch.float32)[None, None]
    if (height, width) != (camera.height, camera.width):
        gray = F.interpolate(gray, size=(height, width), mode="area")
        mask_t = F.interpolate(mask_t, size=(height, width), mode="area")
    small_mask = mask_t[0, 0].numpy() >= 0.5
    scaled = camera.resized(width, height)
    margin = options.mask_margin * width / camera.width
    hull = ndimage.distance_transform_edt(~small_mask) <= margin if options.hull else np.ones_like(small_mask)
    return _Level(camera=scaled, gray=gray[0, 0], hull=torch.from_numpy(hull.astype(np.float32)), mask=small_mask)


def _lift(camera: Camera, u: np.ndarray, v: np.ndarray, z: np.ndarray) -> np.ndarray:
    """World points at pixel coordinates (continuous, pixel centres at i + 0.5) and z-depths.

    Shape:
        u, v, z: (N,).
        returns: (N, 3).
    """
    cam = np.stack([(u - camera.cx) / camera.fl_x * z, -(v - camera.cy) / camera.fl_y * z, -z], axis=1)
    return cam @ camera.camera_to_world[:3, :3].T + camera.camera_to_world[:3, 3]


def _opencv_pose(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
    """Camera-to-world rotation with OpenCV axes (x right, y down, +z forward) and the camera centre."""
    return camera.camera_to_world[:3, :3] * np.array([1.0, -1.0, -1.0]), camera.position


def _view_depth(ref: _Level, sources: list[_Level], ref_coarse: _Level, sources_coarse: list[_Level],
                near_far: tuple[float, float], options: MvsOptions) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Depth, NCC score and peak distinctiveness of one reference view at the working resolution.

    Shape:
        returns: three (h, w) float32 maps; depth 0 where none was found.
    """
    empty = np.zeros(ref.mask.shape, dtype=np.float32)
    if not ref.mask.any() or not ref_coarse.mask.any():
        # Also a colony too small to survive the coarse level: nothing to sweep.
        return empty, empty.copy(), empty.copy()
    near, far = near_far
    plane_inverse = torch.linspace(1.0 / far, 1.0 / near, options.planes)
    step = float(plane_inverse[1] - plane_inverse[0])

    box_c = _box(ref_coarse.mask, options.coarse_window)
    scores = _sweep(ref_coarse, sources_coarse, box_c, plane_inverse[:, None, None], options.coarse_window, options)
    inverse_c, score_c = _winner(scores, plane_inverse[:, None, None], step)
    distinct_c = _distinctiveness(scores)
    valid_c = torch.from_numpy(ref_coarse.mask[_slices(box_c)]) & (score_c > options.min_score)

    box = _box(ref.mask, options.window)
    inverse = _to_finer(inverse_c, valid_c, box_c, ref_coarse, box, ref, fill=0.5 * (1 / near + 1 / far))
    distinct = _to_finer(distinct_c, torch.ones_like(valid_c), box_c, ref_coarse, box, ref, fill=0.0)
    span = 1.5 * step
    score = None
    for _ in range(options.refine_passes):
        offsets = torch.linspace(-span, span, options.refine_planes)
        hypotheses = (inverse[None] + offsets[:, None, None]).clamp_min(1e-6)
        scores = _sweep(ref, sources, box, hypotheses, options.window, options)
        inverse, score = _winner(scores, hypotheses, float(offsets[1] - offsets[0]))
        span = 0.5 * span
    if score is None:
        # No refinement: the coarse score, sampled like the depth, stands for the match quality.
        score = _to_finer(score_c, torch.ones_like(valid_c), box_c, ref_coarse, box, ref, fill=-1.0)

    depth = empty.copy()
    score_map = empty.copy()
    distinct_map = empty.copy()
    crop = _slices(box)
    keep = ref.mask[crop] & (score.numpy() > options.min_score) & (inverse.numpy() > 0)
    depth[crop] = np.where(keep, 1.0 / inverse.clamp_min(1e-12).numpy(), 0.0)
    score_map[crop] = np.where(keep, score.numpy(), 0.0)
    distinct_map[crop] = np.where(keep, distinct.clamp(0.0, 1.0).numpy(), 0.0)
    return depth, score_map, distinct_map


def _sweep(ref: _Level, sources: list[_Level], box: tuple[int, int, int, int], inverse: torch.Tensor,
           window: int, options: MvsOptions) -> torch.Tensor:
    """Aggregated NCC of every inverse-depth hypothesis of every pixel of a crop of the reference.

    Args:
        box: the crop (row0, row1, col0, col1).
        inverse: hypotheses, per pixel or shared, in inverse z-depth.
        window: NCC window, pixels.

    Shape:
        inverse: (D, h, w) or (D, 1, 1).
        returns: (D, h, w) mean NCC of the best ``best_sources`` sources, -1 where the hypothesis
        breaks the visual hull or too few sources see it.
    """
    row0, row1, col0, col1 = box
    h, w = row1 - row0, col1 - col0
    floor = options.texture_floor**2
    reference = ref.gray[row0:row1, col0:col1]
    mean_r = _box_mean(reference, window)
    var_r = (_box_mean(reference * reference, window) - mean_r**2).clamp_min(0.0) + floor

    v, u = np.mgrid[row0:row1, col0:col1] + 0.5
    camera = ref.camera
    rays = np.stack([(u - camera.cx) / camera.fl_x, (v - camera.cy) / camera.fl_y, np.ones_like(u)], axis=-1)  # z = 1
    ref_rotation, ref_position = _opencv_pose(camera)
    geometry = []
    for src in sources:
        k = src.camera
        # Source pixel coordinates in grid_sample's units (align_corners=False: -1 and 1 are the outer
        # pixel edges), made linear in camera coordinates so that a hypothesis at depth z maps to
        # (offset + z * direction) with one division by its last component.
        to_grid = np.array([[2.0 * k.fl_x / k.width, 0.0, 2.0 * k.cx / k.width - 1.0],
                            [0.0, 2.0 * k.fl_y / k.height, 2.0 * k.cy / k.height - 1.0],
                            [0.0, 0.0, 1.0]])
        src_rotation, src_position = _opencv_pose(k)
        offset = torch.from_numpy(to_grid @ src_rotation.T @ (ref_position - src_position)).float()
        direction = torch.from_numpy(rays @ (to_grid @ src_rotation.T @ ref_rotation).T).float()
        geometry.append((offset, direction[None]))

    depth_count = inverse.shape[0]
    per_chunk = max(1, options.chunk // (h * w))
    out = torch.empty(depth_count, h, w)
    keep = min(options.best_sources, len(sources))
    for start in range(0, depth_count, per_chunk):
        z = inverse[start:start + per_chunk].reciprocal()[..., None]
        chunk = z.shape[0]
        # The best `keep` source scores so far, highest first (a running insertion: cheaper than topk).
        best = [torch.full((chunk, h, w), -1.0) for _ in range(keep)]
        broken = torch.zeros(chunk, h, w, dtype=torch.bool)
        moments = torch.empty(3 * chunk, h, w)
        for src, (offset, direction) in zip(sources, geometry):
            projected = torch.addcmul(offset, direction, z)
            # Points behind the source land far outside its frame.
            grid = (projected[..., :2] / projected[..., 2:].clamp_min(1e-6)).reshape(1, chunk * h, w, 2)
            gray = F.grid_sample(src.gray[None, None], grid, mode="bilinear", padding_mode="zeros",
                                 align_corners=False).reshape(chunk, h, w)
            inside = grid.abs().amax(dim=-1).reshape(chunk, h, w) <= 1.0
            moments[:chunk].copy_(gray)
            torch.mul(gray, gray, out=moments[chunk:2 * chunk])
            torch.mul(gray, reference, out=moments[2 * chunk:])
            mean_s, square_s, cross = _box_mean(moments, window).reshape(3, chunk, h, w)
            var_s = torch.addcmul(square_s, mean_s, mean_s, value=-1.0).clamp_min_(0.0).add_(floor)
            ncc = torch.addcmul(cross, mean_s, mean_r, value=-1.0).mul_(var_s.mul_(var_r).rsqrt_()).clamp_(-1.0, 1.0)
            score = torch.where(inside, ncc, -1.0)
            for rank in range(keep):
                higher = torch.maximum(best[rank], score)
                torch.minimum(best[rank], score, out=score)
                best[rank] = higher
            if options.hull:
                on_hull = F.grid_sample(src.hull[None, None], grid, mode="nearest", padding_mode="zeros",
                                        align_corners=False).reshape(chunk, h, w)
                broken |= inside & (on_hull < 0.5)
        total = torch.stack(best).mean(dim=0)
        out[start:start + chunk] = total.masked_fill_(broken, -1.0)
    return out


def _box_mean(values: torch.Tensor, window: int) -> torch.Tensor:
    """Mean over a window x window box around every pixel, zeros beyond the borders.

    Sums of shifted slices: exact like ``avg_pool2d`` and several times faster on the CPU.

    Shape:
        values: (..., h, w).
        returns: (..., h, w).
    """
    height, width = values.shape[-2:]
    padded = F.pad(values, (window // 2,) * 4)
    rows = padded[..., :, :width].clone()
    for shift in range(1, window):
        rows += padded[..., :, shift:shift + width]
    out = rows[..., :height, :].clone()
    for shift in range(1, window):
        out += rows[..., shift:shift + height, :]
    return out.mul_(1.0 / (window * window))


def _winner(scores: torch.Tensor, hypotheses: torch.Tensor, step: float) -> tuple[torch.Tensor, torch.Tensor]:
    """Best hypothesis per pixel, refined by a parabola through it and its two neighbours.

    Args:
        scores: higher is better.
        hypotheses: inverse depths, evenly spaced by ``step`` along the first axis.

    Shape:
        scores: (D, h, w).
        hypotheses: (D, h, w) or (D, 1, 1).
        returns: inverse depth (h, w) and its score (h, w).
    """
    best_score, best = scores.max(dim=0)
    below = scores.gather(0, (best - 1).clamp_min(0)[None])[0]
    above = scores.gather(0, (best + 1).clamp_max(scores.shape[0] - 1)[None])[0]
    curvature = below - 2.0 * best_score + above
    interior = (best > 0) & (best < scores.shape[0] - 1) & (curvature < 0)
    shift = torch.where(interior, 0.5 * (below - above) / torch.where(interior, curvature, -1.0), 0.0).clamp(-0.5, 0.5)
    base = hypotheses.expand_as(scores).gather(0, best[None])[0]
    refined_score = torch.where(interior, best_score - 0.25 * (below - above) * shift, best_score)
    return base + shift * step, refined_score


def _distinctiveness(scores: torch.Tensor) -> torch.Tensor:
    """How much the winning peak stands out: 1 - (1 - best) / (1 - best elsewhere), in [0, 1].

    "Elsewhere" excludes the winner and two hypotheses either side (the same peak's flanks).
    A flat or twin-peaked NCC curve (weak or repeated texture) gives values near 0.

    Shape:
        scores: (D, h, w).
        returns: (h, w).
    """
    best_score, best = scores.max(dim=0)
    index = torch.arange(scores.shape[0])[:, None, None]
    rival = torch.where((index - best[None]).abs() > 2, scores, -1.0).max(dim=0).values
    return (1.0 - (1.0 - best_score) / (1.0 - rival).clamp_min(1e-6)).clamp(0.0, 1.0)


def _to_finer(values: torch.Tensor, valid: torch.Tensor, box_from: tuple[int, int, int, int], level_from: _Level,
              box_to: tuple[int, int, int, int], level_to: _Level, fill: float) -> torch.Tensor:
    """Resample a map of a coarse crop onto a finer crop of the same view.

    Invalid pixels take the value of the nearest valid one first, so that bilinear sampling near
    holes and mask edges does not mix in garbage; with no valid pixel at all, ``fill``.

    Shape:
        values, valid: (h_from, w_from).
        returns: (h_to, w_to).
    """
    valid_np = valid.numpy()
    if not valid_np.any():
        return torch.full((box_to[1] - box_to[0], box_to[3] - box_to[2]), fill)
    nearest = ndimage.distance_transform_edt(~valid_np, return_distances=False, return_indices=True)
    filled = values.numpy()[nearest[0], nearest[1]]
    scale_x = level_from.camera.width / level_to.camera.width
    scale_y = level_from.camera.height / level_to.camera.height
    row0, row1, col0, col1 = box_to
    # Pixel centres of the fine crop in the coarse crop's pixel units, then grid_sample's [-1, 1].
    u = (torch.arange(col0, col1, dtype=torch.float32) + 0.5) * scale_x - box_from[2]
    v = (torch.arange(row0, row1, dtype=torch.float32) + 0.5) * scale_y - box_from[0]
    gx = u * (2.0 / filled.shape[1]) - 1.0
    gy = v * (2.0 / filled.shape[0]) - 1.0
    grid = torch.stack(torch.meshgrid(gy, gx, indexing="ij")[::-1], dim=-1)[None]
    sampled = F.grid_sample(torch.from_numpy(np.ascontiguousarray(filled))[None, None], grid, mode="bilinear",
                            padding_mode="border", align_corners=False)
    return sampled[0, 0]


def _box(mask: np.ndarray, window: int) -> tuple[int, int, int, int]:
    """Bounding box (row0, row1, col0, col1) of a mask, grown by a window so NCC sees its borders."""
    rows, cols = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    grow = window
    return (max(0, rows[0] - grow), min(mask.shape[0], rows[-1] + 1 + grow),
            max(0, cols[0] - grow), min(mask.shape[1], cols[-1] + 1 + grow))


def _slices(box: tuple[int, int, int, int]) -> tuple[slice, slice]:
    return slice(box[0], box[1]), slice(box[2], box[3])


def _upsample(depth: np.ndarray, confidence: np.ndarray, camera: Camera,
              mask: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Working-resolution maps to the camera's resolution, inside its mask only.

    Depth is interpolated bilinearly among valid pixels only (normalised by the valid weight),
    so holes and the background do not bleed into it; a full-resolution pixel keeps a depth when
    most of its interpolation weight is valid.

    Shape:
        depth, confidence: (h, w).
        mask: (H, W).
        returns: (H, W) float32 each.
    """
    size = (camera.height, camera.width)
    if depth.shape == size:
        return depth, confidence
    valid = torch.from_numpy((depth > 0).astype(np.float32))[None, None]
    stack = torch.cat([torch.from_numpy(depth)[None, None] * valid, torch.from_numpy(confidence)[None, None] * valid,
                       valid], dim=1)
    up = F.interpolate(stack, size=size, mode="bilinear", align_corners=False)[0]
    weight = up[2].numpy()
    keep = mask & (weight > 0.5)
    with np.errstate(divide="ignore", invalid="ignore"):
        full_depth = np.where(keep, up[0].numpy() / weight, 0.0).astype(np.float32)
        full_confidence = np.where(keep, up[1].numpy() / weight, 0.0).astype(np.float32)
    return full_depth, np.clip(full_confidence, 0.0, 1.0)


def _check_inputs(cameras: list[Camera], masks: list[np.ndarray], images: list[np.ndarray] | None = None) -> None:
    """One-line errors for inputs that do not match the cameras."""
    if len(masks) != len(cameras) or (images is not None and len(images) != len(cameras)):
        raise CoralmeterError(f"got {len(cameras)} cameras, {len(masks)} masks"
                              + ("" if images is None else f" and {len(images)} images") + ": give one of each per view")
    for index, camera in enumerate(cameras):
        size = (camera.height, camera.width)
        if np.shape(masks[index]) != size:
            raise CoralmeterError(f"mask of view {index} is {np.shape(masks[index])}, not the camera's {size}")
        if images is not None and (np.shape(images[index]) != (*size, 3) or images[index].dtype != np.uint8):
            raise CoralmeterError(f"image of view {index} is {np.shape(images[index])} {images[index].dtype}, "
                                  f"not the camera's {size} RGB uint8")


def _points_range(camera: Camera, mask: np.ndarray, points: np.ndarray) -> tuple[float, float] | None:
    """Depth bounds of the sparse points on a view's mask, or None when it sees fewer than 10."""
    uv, z = camera.project(points)
    col, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
    inside = (z > 0) & (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
    on_mask = np.zeros(len(points), dtype=bool)
    on_mask[inside] = mask[row[inside].astype(int), col[inside].astype(int)]
    if on_mask.sum() < 10:
        return None
    low, high = np.percentile(z[on_mask], [2.0, 98.0])
    pad = 0.15 * (high - low) + 0.02 * high
    return float(max(low - pad, 1e-3 * high)), float(high + pad)


def _axes_centre(cameras: list[Camera]) -> np.ndarray:
    """The point nearest all optical axes (least squares), pulled slightly toward the cameras' mean.

    The pull keeps the system solvable when the axes are (nearly) parallel.
    """
    return axes_meeting_point(cameras, pull=1e-6)


def _hull_ranges(cameras: list[Camera], masks: list[np.ndarray], resolution: int = 64) -> list[tuple[float, float]]:
    """Per-view depth bounds of the masks' visual hull, carved on a voxel grid.

    A voxel survives when, in every view that sees it in front and in frame, its projection lies
    within its own projected half-diagonal of the mask (so thin branches are not carved away).
    """
    centre = _axes_centre(cameras)
    extents = []
    for camera, mask in zip(cameras, masks):
        if not mask.any():
            continue
        distance = np.linalg.norm(camera.position - centre)
        v, u = np.nonzero(mask)
        rays = np.c_[(u + 0.5 - camera.cx) / camera.fl_x, (v + 0.5 - camera.cy) / camera.fl_y]
        uv, _ = camera.project(centre[None])
        axis = np.array([(uv[0, 0] - camera.cx) / camera.fl_x, (uv[0, 1] - camera.cy) / camera.fl_y])
        spread = np.sqrt(((rays - axis) ** 2).sum(axis=1).max())
        extents.append(distance * min(spread, 5.0))
    if not extents:
        raise CoralmeterError("no mask covers any pixel: the colony is not visible in any view")
    radius = 1.5 * max(extents)
    axis = np.linspace(-radius, radius, resolution)
    grid = np.stack(np.meshgrid(axis, axis, axis, indexing="ij"), axis=-1).reshape(-1, 3) + centre
    half_diagonal = math.sqrt(3.0) * radius / (resolution - 1)
    # Carve the surviving voxels only: after a few views most of the cube is gone.
    alive = np.arange(len(grid))
    seen_by = np.zeros(len(grid), dtype=np.int32)
    for camera, mask in zip(cameras, masks):
        distance_to_mask = ndimage.distance_transform_edt(~mask)
        uv, z = camera.project(grid[alive])
        col, row = np.floor(uv[:, 0]), np.floor(uv[:, 1])
        seen = (z > 0) & (col >= 0) & (col < camera.width) & (row >= 0) & (row < camera.height)
        reach = max(camera.fl_x, camera.fl_y) * half_diagonal / z[seen] + 1.0
        gap = distance_to_mask[row[seen].astype(int), col[seen].astype(int)]
        carved = np.zeros(len(alive), dtype=bool)
        carved[seen] = gap > reach
        seen_by[alive[seen]] += 1
        alive = alive[~carved]
    # Voxels that few views frame are barely carved (e.g. close in front of a zoomed-in view); stereo
    # needs a point in several views anyway.
    alive = alive[seen_by[alive] >= min(len(cameras), max(2, math.ceil(0.25 * len(cameras))))]
    ranges = []
    for camera in cameras:
        distance = float(np.linalg.norm(camera.position - centre))
        if not len(alive):
            ranges.append((max(distance - radius, 1e-3 * distance), distance + radius))
            continue
        uv, z = camera.project(grid[alive])
        seen = (z > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
        depths = z[seen] if seen.any() else z[z > 0]
        if not len(depths):
            ranges.append((max(distance - radius, 1e-3 * distance), distance + radius))
            continue
        ranges.append((float(max(depths.min() - half_diagonal, 1e-3 * distance)), float(depths.max() + half_diagonal)))
    return ranges
