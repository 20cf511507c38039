"""Masks of the colony in photos: a plain backdrop, or GrabCut seeded from the colony's SfM points.

A colony photographed on a plain backdrop (a black or white cloth, a blue board) is cut out
by its colour distance to the backdrop, which is estimated from the image border as a smooth
(quadratic) field so uneven light and vignetting do not show as coral. A colony on the reef
has no such border: there the sparse points of structure from motion tell which pixels are
colony (points above the ground plane near where the cameras look) and which are not (the
ground), and GrabCut grows the mask from those seeds. Dense seeds come from the ground plane
itself: a photo's neighbours, warped into it through the plane, match it where it shows the
ground and disagree with it where something stands off the plane, so ground is told from
colony even where their colours are alike (pale coral on pale sand).

The backdrop threshold sits just above the noise, not midway between backdrop and colony, so
pixels that mix the two at the colony's edge count as colony: a silhouette a little too large
only loosens a visual hull, one too small carves away true coral.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np
from scipy import ndimage
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import Camera, axes_meeting_point

logger = logging.getLogger(__name__)

BORDER_SHARE = 0.01
"""Width of the border band the backdrop is estimated from, as a share of the image's smaller side (at least 2 px)."""
BACKDROP_NOISE_MAX = 4.0
"""Largest noise (per Lab channel, 8-bit units) of the border left by a smooth fit for the backdrop to be plain."""
BACKDROP_INLIERS_MIN = 0.7
"""Least share of the border matching the fitted backdrop (the rest may be colony cut by the frame)."""
BORDER_RUNS_MAX = 10
"""Most stretches of the border off the backdrop: a colony cut by the frame makes a few, a textured
background dozens, even where its colours are calm enough to pass the noise test."""
WEAK_THRESHOLD_MIN = 6.0
"""Least colour distance (8-bit Lab units) from the backdrop for a pixel to be colony."""
WEAK_THRESHOLD_SIGMAS = 5.0
"""Colour distance, in the border's noise levels, a colony pixel must be from the backdrop."""
SPECK_SHARE = 1e-4
"""Connected pieces of mask, and holes in it, smaller than this share of the image (at least 4 px) are noise."""
GROUND_TOLERANCE = 0.01
"""Distance from the ground plane of ground points, as a share of the median camera distance."""
GROUND_TILT_MAX_DEG = 30.0
"""Steepest ground plane accepted, degrees from horizontal (world +Z is up)."""
GROUND_INLIERS_MIN = 0.05
"""Least share of the points on a plane for it to be the ground."""
GROUND_BENEATH_SHARE = 0.5
"""Least share of the points below a plane that another plane beneath it holds for that one to be the ground
instead (stray points below the ground lie on no plane; the ground below a tabular top holds nearly all)."""
COLONY_MARGIN_SIGMAS = 4.0
"""Colony points lie this many times the ground points' scatter about the ground plane above it, or more..."""
COLONY_MARGIN_MIN = 0.5
"""...and at least this many ground tolerances."""
FOOT_RADIUS = 4.0
"""Ground points closer than this to a colony point, in ground tolerances, are the colony's foot: GrabCut decides."""
CONTRADICTED_SHARE = 0.25
"""A backdrop mask with more than this share of its area far from every colony point is rejected."""
FLOOR_SEEDS = 20
"""A backdrop mask with at least this many sparse points off the colony on its backdrop, farther from the mask
than :data:`FLOOR_DISTANCE`, is rejected: a plain backdrop gives structure from motion nothing to match, so they lie
on a textured floor, which smooth sand at the photo's border, or sensor noise, let pass the backdrop's colour test."""
FLOOR_DISTANCE = 0.1
"""Share of the colony's span in the photo beyond its mask where points off the colony count as floor (nearer, they
may be the colony's own base, or lie behind it)."""
FRAME_MARGIN = 1.25
"""Colony points lie within this multiple of the radius the cameras frame around where they look."""
GRABCUT_MAX_SIDE = 1024
"""GrabCut runs on photos shrunk to this longer side (its cost grows with the pixels, its result barely)."""
GRABCUT_ITERATIONS = 5
"""GrabCut's rounds (3 cost 30 % less, but lower the photo path's median mask IoU by 0.012 and raise its MAPE)."""
GRABCUT_FINE_ITERATIONS = 2
"""Of those, the last ones at full size; the others run at half size (at a quarter of the cost), on photos of at
least ``GRABCUT_COARSE_MIN_PIXELS``."""
GRABCUT_COARSE_MIN_PIXELS = 60_000
"""Smaller photos (at GrabCut's size) run every round at full size."""
COLOUR_VETO = True
"""GrabCut's probable colony coloured like its sure background is taken for background."""
VETO_WINDOW = 7
"""Side, pixels at GrabCut's size, of the window whose share of background votes the veto weighs..."""
VETO_SHARE = 0.7
"""...and the share above which a background-coloured probable colony pixel is vetoed."""
COLOUR_NEIGHBOURS = 10
"""Colour neighbours that vote on whether a colony seed looks like background."""
PROBABLE_COLONY_BAND = 1.0
"""Pixels this close to a colony seed, in seed spacings, start GrabCut as probable colony."""
PROBABLE_BACKGROUND_BAND = 4.0
"""Pixels farther than this from every colony seed, in seed spacings, are background for sure..."""
SURE_BACKGROUND_SHARE = 0.02
"""...and farther than this share of the image diagonal: structure from motion leaves patches of
colony without points (no texture), and GrabCut must be free to fill them."""
SUSPICIOUS_AREA_RATIO = 4.0
"""A mask whose area is more than this factor from the median mask's is reported suspicious."""
FULL_SHARE = 0.95
"""A mask covering more than this share of its photo is reported full."""

COLONY_TOP_MARGIN = 1.2
"""The colony's cylinder reaches this multiple of its highest points' height above the ground."""
AGREEMENT_MAX_SIDE = 1024
"""The ground-plane agreement test runs on photos shrunk to this longer side."""
AGREEMENT_BLURRED_SCALE = 0.9
"""Photos whose finest texture spans more pixels than this are blurred (``texture_scale``, median over the
photos; the photo model's training captures: 0.59-0.78, at most 0.82). They are compared shrunk by
``(AGREEMENT_BLURRED_SCALE / scale)²``, so that a 1.4-pixel texture spans 0.6 pixels: a blur's texture
lacks a sharp photo's finest detail at any size, so it is shrunk beyond a sharp photo's 0.7."""
AGREEMENT_NEIGHBOURS = 4
"""Nearest cameras whose photos, warped through the ground plane, are compared with each photo."""
AGREEMENT_MAX_ANGLE_DEG = 30.0
"""...of those, only the ones within this angle of the photo's camera, seen from the colony."""
AGREEMENT_WINDOW = 5
"""Side of the window, pixels of the shrunk photo, whose correlation tells ground from raised."""
AGREEMENT_ERODE = 3
"""Side of the square both verdicts are eroded by (a window on the colony's edge sees some of each)."""
AGREEMENT_TEXTURE_MIN = 4.0
"""Least standard deviation of grey levels (8-bit) in the window for the test to speak."""
AGREEMENT_GROUND = 0.8
"""Correlation with some neighbour at or above which a pixel is ground."""
AGREEMENT_RAISED = 0.3
"""Correlation with every neighbour below which a pixel stands off the ground."""

_RANSAC_TRIALS = 500
_LAB_NOISE_FROM_MEDIAN = 1.5382
"""Median of the length of a 3-vector of unit normal noise: turns a median colour distance into a noise level."""


def _cv2():
    try:
        import cv2
    except ImportError as error:
        raise MissingExtraError("opencv-python-headless", "photos", "masks from photos") from error
    return cv2


def backdrop_mask(image: np.ndarray) -> tuple[np.ndarray, dict[str, Any]] | None:
    """Colony mask of a photo on a plain backdrop of any colour.

    The backdrop is a quadratic colour field (CIE Lab) fitted robustly to the image border; a
    pixel is colony when its colour distance to that field is above both a noise threshold
    and, for its connected piece, somewhere above Otsu's threshold (hysteresis), after which
    specks are dropped and pinholes filled.

    Args:
        image: the photo, RGB (or grey) uint8.

    Shape:
        image: (H, W, 3) or (H, W).
        returns: (H, W) bool mask, True on the colony.

    Returns:
        The mask and how it was made (backdrop colour, noise, thresholds, share of the border
        on the backdrop), or None when the border is not a plain backdrop.
    """
    cv2 = _cv2()
    rgb = _rgb(image)
    height, width = rgb.shape[:2]
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB).astype(np.float32)
    band = max(2, round(BORDER_SHARE * min(height, width)))
    border = np.zeros((height, width), dtype=bool)
    border[:band], border[-band:], border[:, :band], border[:, -band:] = True, True, True, True
    v, u = np.nonzero(border)
    x, y = (u + 0.5) / width - 0.5, (v + 0.5) / height - 0.5
    design = np.c_[np.ones_like(x), x, y, x * x, x * y, y * y]
    colours = lab[v, u]
    # Start from the median colour, not a least-squares fit, so colony cut by the frame does not pull it.
    fitted = np.broadcast_to(np.median(colours, axis=0), colours.shape)
    inliers = np.ones(len(colours), dtype=bool)
    for _ in range(4):
        distance = np.linalg.norm(colours - fitted, axis=1)
        noise = float(np.median(distance[inliers])) / _LAB_NOISE_FROM_MEDIAN
        inliers = distance <= max(WEAK_THRESHOLD_MIN, WEAK_THRESHOLD_SIGMAS * noise)
        if inliers.sum() < design.shape[1] * 4:
            return None
        coefficients = np.linalg.lstsq(design[inliers], colours[inliers], rcond=None)[0]
        fitted = design @ coefficients
    distance = np.linalg.norm(colours - fitted, axis=1)
    noise = float(np.median(distance[inliers])) / _LAB_NOISE_FROM_MEDIAN
    weak = max(WEAK_THRESHOLD_MIN, WEAK_THRESHOLD_SIGMAS * noise)
    share = float(np.mean(distance <= weak))
    runs = _off_backdrop_runs(lab, coefficients, band // 2, weak)
    if noise > BACKDROP_NOISE_MAX or share < BACKDROP_INLIERS_MIN or runs > BORDER_RUNS_MAX:
        logger.debug("not a plain backdrop: border noise %.1f, %.0f %% of the border on it, %d runs off it",
                     noise, 100 * share, runs)
        return None
    backdrop = _quadratic_field(coefficients, height, width)
    distance = np.linalg.norm(lab - backdrop, axis=2)
    otsu, _ = cv2.threshold(np.clip(distance, 0, 255).astype(np.uint8), 0, 255, cv2.THRESH_BINARY + cv2.THRESH_OTSU)
    # Otsu alone splits shaded coral from lit coral on a dark backdrop; hysteresis keeps the
    # shade wherever it joins something clearly not backdrop.
    strong = max(float(otsu), 2.0 * weak)
    mask = _hysteresis(cv2, distance > weak, distance > strong)
    mask = _clean(cv2, mask)
    centre = backdrop[height // 2, width // 2]
    info = {
        "backdrop_rgb": cv2.cvtColor(np.clip(centre, 0, 255).astype(np.uint8)[None, None], cv2.COLOR_LAB2RGB)[0, 0].tolist(),
        "noise": noise, "threshold": weak, "strong_threshold": strong, "border_on_backdrop": share,
        "border_runs_off": runs,
    }
    return mask, info


def colony_points(points: np.ndarray, cameras: list[Camera]) -> np.ndarray:
    """Which sparse points lie on the colony rather than on the ground or the background.

    The ground is the plane (within 30° of horizontal, world +Z up) found by RANSAC that holds
    the most points with the fewest below it, or a plane beneath it that holds most of the points
    below it (a tabular top that fills the frame hides all but patches of the floor); colony points lie clearly above it (by four times
    the ground points' scatter), below the highest camera, within the radius the cameras frame
    around the point their optical axes pass nearest. Without a ground plane (a colony on a plain backdrop has few points off it) every
    point in that cylinder is colony.

    Args:
        points: sparse points of structure from motion, scene axes.
        cameras: the cameras that took the photos, above the colony.

    Shape:
        points: (N, 3).
        returns: (N,) bool.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    if not cameras:
        raise CoralmeterError("no cameras: colony points are told from the ground by where the cameras look")
    centre = _axes_convergence(cameras)
    finite = np.isfinite(points).all(axis=1)
    ground = ground_plane(points, cameras)
    if ground is None:
        normal = np.array([0.0, 0.0, 1.0])
        height, margin = np.full(len(points), np.inf), 0.0
        logger.info("no ground plane among %d points: every point near where the cameras look is colony", len(points))
    else:
        normal, offset, margin = ground
        height = points @ normal - offset
    radius = _frame_radius(cameras, centre)
    offsets = points - centre
    lateral = np.linalg.norm(offsets - (offsets @ normal)[:, None] * normal, axis=1)
    # Points above every camera are noise (or fish); a colony may rise above the lowest camera.
    below_cameras = offsets @ normal < float(np.max([(camera.position - centre) @ normal for camera in cameras]))
    colony = finite & (height > margin) & (lateral <= radius) & below_cameras
    logger.info("%d of %d points on the colony (ground plane %s, colony from %.3g above it, frame radius %.3g)",
                colony.sum(), len(points), "found" if ground is not None else "none", margin, radius)
    return colony


def grabcut_mask(image: np.ndarray, foreground: np.ndarray, background: np.ndarray | None = None,
                 probable: np.ndarray | None = None, exclude: np.ndarray | None = None,
                 agreement: tuple[np.ndarray, np.ndarray] | None = None) -> np.ndarray:
    """Colony mask by OpenCV's GrabCut, seeded with pixels known to be colony or not.

    Around the foreground (and probable) seeds lies a band of probable colony as wide as their
    spacing, then a wider one of probable background; pixels farther from every seed are
    background for sure (with background seeds given, only outside the seeds' convex hull). Background seeds within the probable-colony band are dropped: ground
    behind the colony projects there although it is hidden.

    Args:
        image: the photo, RGB (or grey) uint8.
        foreground: pixels on the colony (e.g. colony points projected into the photo).
        background: pixels off the colony (e.g. ground points projected); None: the image border.
        probable: pixels that may be either (e.g. ground points at the colony's foot): they
            widen the bands like foreground seeds but leave GrabCut to decide.
        exclude: pixels known not to be colony (a scale marker's card), full size.
        agreement: ``(on_ground, raised)`` of ``ground_agreement``, full size: ground is sure
            background; raised pixels near a colony seed are sure colony and widen the bands
            like seeds.

    Shape:
        image: (H, W, 3) or (H, W).
        foreground: (N, 2) (u, v); background: (M, 2) (u, v); probable: (P, 2) (u, v).
        returns: (H, W) bool.
    """
    cv2 = _cv2()
    rgb = _rgb(image)
    height, width = rgb.shape[:2]
    if exclude is not None:
        # seeds on the card are not colony, whatever their height says
        foreground = _outside(foreground, exclude)
        probable = None if probable is None else _outside(probable, exclude)
    shrink = min(1.0, GRABCUT_MAX_SIDE / max(height, width))
    seeded = (foreground, background, probable, exclude, agreement)
    working = _resized(cv2, rgb, shrink)
    labels = _grabcut_labels(cv2, working, shrink, *seeded)
    if labels is None or _all_colony(cv2, labels):
        if labels is None:
            logger.warning("no colony seed falls inside the %dx%d photo: its mask is empty", width, height)
        else:
            logger.warning("colony seeds cover the whole %dx%d photo: its mask is full", width, height)
        return np.full((height, width), labels is not None, dtype=bool)
    background_model, foreground_model = np.zeros((1, 65)), np.zeros((1, 65))
    half = _resized(cv2, rgb, shrink / 2) if labels.size >= GRABCUT_COARSE_MIN_PIXELS else None
    coarse = None if half is None else _grabcut_labels(cv2, half, shrink / 2, *seeded)
    if coarse is not None and not _all_colony(cv2, coarse):
        # The first rounds at half size (a quarter of the cost) learn the colour models and a rough
        # cut; the last ones refine it at full size, where the seeds' own labels are kept.
        cv2.grabCut(half, coarse, None, background_model, foreground_model,
                    GRABCUT_ITERATIONS - GRABCUT_FINE_ITERATIONS, cv2.GC_INIT_WITH_MASK)
        rough = cv2.resize(coarse, labels.shape[::-1], interpolation=cv2.INTER_NEAREST)
        undecided = (labels == cv2.GC_PR_FGD) | (labels == cv2.GC_PR_BGD)
        labels[undecided] = np.where(np.isin(rough[undecided], (cv2.GC_FGD, cv2.GC_PR_FGD)), cv2.GC_PR_FGD,
                                     cv2.GC_PR_BGD)
        cv2.grabCut(working, labels, None, background_model, foreground_model, GRABCUT_FINE_ITERATIONS, cv2.GC_EVAL)
    else:
        cv2.grabCut(working, labels, None, background_model, foreground_model, GRABCUT_ITERATIONS,
                    cv2.GC_INIT_WITH_MASK)
    if COLOUR_VETO:
        _veto_background_coloured(cv2, working, labels)
    mask = ((labels == cv2.GC_FGD) | (labels == cv2.GC_PR_FGD)).astype(np.uint8)
    if shrink < 1.0:
        mask = cv2.resize(mask, (width, height), interpolation=cv2.INTER_NEAREST)
    mask = _clean(cv2, mask.astype(bool))
    return mask if exclude is None else mask & ~exclude


def _veto_background_coloured(cv2, rgb: np.ndarray, labels: np.ndarray) -> None:
    """Turn GrabCut's probable colony coloured more like its sure background than its sure colony into background.

    GrabCut's smoothness closes the gaps of a lattice (a fan's mesh seen against open water, where
    no point or ground shows): the colours alone, voted by nearest neighbours, reopen them. A
    pixel is vetoed when it votes background and so do most pixels about it
    (``VETO_WINDOW``, ``VETO_SHARE``): a colony's own texture votes background in specks.

    Shape:
        rgb: (h, w, 3) at the labels' size; labels: (h, w) uint8, changed in place.
    """
    probable = labels == cv2.GC_PR_FGD
    rows, columns = np.nonzero(probable)
    sure_rows, sure_columns = np.nonzero(labels == cv2.GC_FGD)
    background_rows, background_columns = np.nonzero(labels == cv2.GC_BGD)
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    votes = np.zeros(labels.shape, np.float32)
    votes[rows, columns] = _coloured_like(lab, np.c_[columns, rows], np.c_[sure_columns, sure_rows],
                                          np.c_[background_columns, background_rows], share=True)
    votes[np.isin(labels, (cv2.GC_BGD, cv2.GC_PR_BGD))] = 1.0
    # A colony's texture (polyps, shading) votes background pixel by pixel; a gap does so all over.
    region = cv2.boxFilter(votes, -1, (VETO_WINDOW, VETO_WINDOW))
    labels[probable & (region > VETO_SHARE) & (votes > 0.5)] = cv2.GC_PR_BGD


def _all_colony(cv2, labels: np.ndarray) -> bool:
    """Whether GrabCut's labels leave no pixel that may be background (the seeds cover the photo)."""
    return not np.isin(labels, (cv2.GC_BGD, cv2.GC_PR_BGD)).any()


def _resized(cv2, rgb: np.ndarray, shrink: float) -> np.ndarray:
    """A photo shrunk by ``shrink`` (itself when 1)."""
    if shrink >= 1.0:
        return rgb
    height, width = rgb.shape[:2]
    return cv2.resize(rgb, (round(width * shrink), round(height * shrink)), interpolation=cv2.INTER_AREA)


def _grabcut_labels(cv2, rgb: np.ndarray, shrink: float, foreground: np.ndarray, background: np.ndarray | None,
                    probable: np.ndarray | None, exclude: np.ndarray | None,
                    agreement: tuple[np.ndarray, np.ndarray] | None) -> np.ndarray | None:
    """GrabCut's starting labels for the photo shrunk by ``shrink`` (``rgb``, at that size), as ``grabcut_mask``
    describes them; the seeds are in full-size pixels.

    Returns None when no colony seed falls inside the photo.

    Shape:
        rgb: (h, w, 3); returns: (h, w) uint8, GrabCut's label values.
    """
    small_height, small_width = rgb.shape[:2]
    seeds = _pixels(foreground, shrink, small_height, small_width)
    if len(seeds) == 0:
        return None
    maybe = _pixels(np.empty((0, 2)) if probable is None else probable, shrink, small_height, small_width)
    on_ground = raised = None
    if agreement is not None:
        on_ground, raised = (_at_size(cv2, part, small_width, small_height) for part in agreement)
        if exclude is not None:
            raised = raised & ~_at_size(cv2, exclude, small_width, small_height)
    to_seed, near, far = _seed_bands(cv2, np.concatenate([seeds, maybe]), small_height, small_width)
    if raised is not None:
        # Raised pixels far from every colony point are something else (or noise on a calm ground).
        raised = raised & (to_seed <= far)
        to_seed, near, far = _seed_bands(cv2, np.concatenate([seeds, maybe]), small_height, small_width, extra=raised)
    labels = np.full((small_height, small_width), cv2.GC_PR_BGD, dtype=np.uint8)
    labels[to_seed <= near] = cv2.GC_PR_FGD
    far_away = to_seed > far
    if background is not None:
        # Inside the seeds' convex hull a region without seeds may still be colony (a smooth or
        # overexposed patch gives SfM no features); with background seeds to show the gaps,
        # GrabCut decides there rather than taking it for background.
        hull = np.zeros((small_height, small_width), dtype=np.uint8)
        cv2.fillConvexPoly(hull, cv2.convexHull(seeds.astype(np.int32)), 1)
        far_away &= hull == 0
    labels[far_away] = cv2.GC_BGD
    if exclude is not None:
        labels[_at_size(cv2, exclude, small_width, small_height)] = cv2.GC_BGD
    if background is None:
        ring = np.zeros((small_height, small_width), dtype=bool)
        ring[0], ring[-1], ring[:, 0], ring[:, -1] = True, True, True, True
        rows, columns = np.nonzero(ring)
        negatives = np.c_[columns, rows]
    else:
        negatives = _pixels(background, shrink, small_height, small_width)
    negatives = negatives[to_seed[negatives[:, 1], negatives[:, 0]] > near]
    labels[negatives[:, 1], negatives[:, 0]] = cv2.GC_BGD
    # A seed on the colony's very edge often lands a pixel outside it (reprojection error): as a
    # sure seed it teaches GrabCut's colony model the background's colours.
    lab = cv2.cvtColor(rgb, cv2.COLOR_RGB2LAB)
    sure = seeds[~_background_coloured(lab, seeds, negatives)]
    if on_ground is not None:
        labels[on_ground] = cv2.GC_BGD
        rows, columns = np.nonzero(raised)
        # Ground seen through a gap between branches is hidden from the neighbours, so it looks
        # raised: raised pixels coloured like the ground are left to GrabCut.
        ground_rows, ground_columns = np.nonzero(on_ground)
        doubtful = _coloured_like(lab, np.c_[columns, rows], sure,
                                  np.concatenate([negatives, np.c_[ground_columns, ground_rows]]))
        labels[rows, columns] = np.where(doubtful, cv2.GC_PR_FGD, cv2.GC_FGD)
    labels[sure[:, 1], sure[:, 0]] = cv2.GC_FGD
    return labels


def _at_size(cv2, exclude: np.ndarray, width: int, height: int) -> np.ndarray:
    """A full-size pixel map at GrabCut's working size."""
    if exclude.shape == (height, width):
        return exclude
    return cv2.resize(exclude.astype(np.uint8), (width, height), interpolation=cv2.INTER_NEAREST).astype(bool)


def _outside(pixels: np.ndarray, exclude: np.ndarray) -> np.ndarray:
    """The (u, v) pixels that do not fall on ``exclude`` (those off the image are kept for the caller to drop)."""
    pixels = np.asarray(pixels)
    if len(pixels) == 0:
        return pixels
    height, width = exclude.shape
    finite = np.isfinite(pixels).all(axis=1)
    uv = np.where(finite[:, None], pixels, 0.0)
    column = np.clip(np.floor(uv[:, 0]).astype(np.int64), 0, width - 1)
    row = np.clip(np.floor(uv[:, 1]).astype(np.int64), 0, height - 1)
    return pixels[~finite | ~exclude[row, column]]


PINHOLE_SHARE = 1e-3
"""Holes in a mask of at most this share of its area are colony (BENCHMARKS.md, "0.30.0")."""


def fill_pinholes(mask: np.ndarray, share: float = PINHOLE_SHARE) -> tuple[np.ndarray, int]:
    """The mask with its holes of at most ``share`` of its area filled, and how many were.

    GrabCut leaves pixels of a finely textured colony photographed from near as background
    inside its mask (0.3–2 per mille of the mask each, several a photo). The silhouette
    descriptors' distance transform takes each for an edge and reads a massive colony's parts
    half as wide. Holes are background the mask encloses (not touching the image's border);
    larger ones — a fan's gaps, water between branches — are kept.

    Shape:
        mask: (H, W) bool; returns: (H, W) bool.
    """
    mask = np.asarray(mask, dtype=bool)
    holes, count = ndimage.label(ndimage.binary_fill_holes(mask) & ~mask)
    if not count:
        return mask, 0
    sizes = np.bincount(holes.ravel(), minlength=count + 1)
    small = sizes <= share * mask.sum()
    small[0] = False
    return mask | small[holes], int(small.sum())


def auto_masks(images: list[np.ndarray], cameras: list[Camera] | None = None,
               points: np.ndarray | None = None,
               exclude: list[np.ndarray | None] | None = None) -> tuple[list[np.ndarray], dict[str, Any]]:
    """Colony masks of photos: a plain backdrop where there is one, else GrabCut from the SfM points.

    With cameras and points, a backdrop mask is also checked against the colony points
    projected into its photo: one that misses most of them, or spreads far from all of them (a
    natural background smooth enough at the border to pass for plain), or whose backdrop holds
    sparse points of a floor (:data:`FLOOR_SEEDS`), is replaced by GrabCut's.

    Args:
        images: the photos, RGB (or grey) uint8.
        cameras: their cameras (needed when some photo has no plain backdrop).
        points: sparse points of structure from motion (likewise).
        exclude: per photo, pixels known not to be colony (a scale marker's card), or None.

    Shape:
        images: each (H, W, 3) or (H, W).
        points: (N, 3).
        returns: masks, each (H, W) bool.

    Returns:
        The masks and a report: ``method`` per photo (``backdrop`` or ``grabcut``),
        ``area_fraction`` per photo, ``suspicious`` (photos whose mask is empty, full, or of an
        area far from the median mask's, each ``{"photo", "area_fraction", "reason"}``),
        ``backdrop_rejected`` (``{"photo", "reason"}`` for backdrop masks the points
        contradicted), ``pinholes_filled`` (holes :func:`fill_pinholes` filled, over all photos) and, with points,
        ``colony_points`` (how many lie on the colony) and
        ``ground_agreement_photos`` (GrabCut photos the ground plane's agreement spoke in: those
        with a ground plane and a near neighbour).

    Raises:
        CoralmeterError: when a photo has no plain backdrop and cameras or points are missing,
            or no point lies on the colony.
    """
    if cameras is not None and len(cameras) != len(images):
        raise CoralmeterError(f"{len(images)} photos but {len(cameras)} cameras: give one camera per photo")
    seeds = _Seeds(points, cameras) if cameras is not None and points is not None else None
    masks: list[np.ndarray | None] = []
    methods, rejected = [], []
    for index, image in enumerate(images):
        plain = backdrop_mask(image)
        projected = seeds.project(cameras[index]) if seeds is not None else None
        if plain is not None and projected is not None:
            reason = _contradiction(plain[0], projected[0]) or _floor_on_backdrop(plain[0], projected[1])
            if reason is not None:
                logger.info("photo %d: the backdrop mask %s: GrabCut instead", index, reason)
                rejected.append({"photo": index, "reason": reason})
                plain = None
        card = None if exclude is None else exclude[index]
        if plain is not None:
            masks.append(plain[0] if card is None else plain[0] & ~card)
            methods.append("backdrop")
            continue
        if projected is None:
            raise CoralmeterError(f"photo {index} has no plain backdrop, so its mask needs the cameras and sparse points "
                                  "of structure from motion: run the reconstruction first, or give masks of your own")
        masks.append(None)
        methods.append("grabcut")
    # The ground-plane test compares photos with each other: only those on the natural background.
    natural = [index for index, method in enumerate(methods) if method == "grabcut"]
    agreeing = 0
    if natural:
        agreement = seeds.agreement([images[index] for index in natural], [cameras[index] for index in natural])
        for index, found in zip(natural, agreement):
            agreeing += found is not None and bool(found[0].any() or found[1].any())
            card = None if exclude is None else exclude[index]
            masks[index] = grabcut_mask(images[index], *seeds.project(cameras[index]), exclude=card, agreement=found)
    filled = 0
    for index, mask in enumerate(masks):
        card = None if exclude is None else exclude[index]
        mask, count = fill_pinholes(mask)
        masks[index] = mask if card is None else mask & ~card
        filled += count
    areas = [float(mask.mean()) for mask in masks]
    report: dict[str, Any] = {"method": methods, "area_fraction": areas, "suspicious": _suspicious(areas),
                              "backdrop_rejected": rejected, "pinholes_filled": filled}
    if seeds is not None:
        report["colony_points"] = len(seeds.colony)
        report["ground_agreement_photos"] = agreeing
    for entry in report["suspicious"]:
        logger.warning("photo %d: mask %s (%.1f %% of the photo)", entry["photo"], entry["reason"],
                       100 * entry["area_fraction"])
    return masks, report


class _Seeds:
    """A capture's sparse points split once into colony and background, projected per photo for GrabCut."""

    def __init__(self, points: np.ndarray, cameras: list[Camera]):
        points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        on_colony = colony_points(points, cameras)
        if not on_colony.any():
            raise CoralmeterError(f"none of the {len(points)} sparse points lies on the colony above the ground: "
                                  "centre the colony in the photos, or give masks of your own")
        self.colony = points[on_colony]
        ground = points[~on_colony & np.isfinite(points).all(axis=1)]
        # Points at the colony's foot are neither: the base's lowest points are taken as ground,
        # and the ground there projects onto the base from low views.
        foot = FOOT_RADIUS * GROUND_TOLERANCE * _median_distance(cameras)
        at_foot = np.isfinite(cKDTree(self.colony).query(ground, distance_upper_bound=foot)[0])
        self.foot, self.background = ground[at_foot], ground[~at_foot]
        self.ground = ground_plane(points, cameras)

    def agreement(self, images: list[np.ndarray], cameras: list[Camera]) -> list[tuple[np.ndarray, np.ndarray] | None]:
        """Per photo, ``ground_agreement``'s ground and raised pixels (None each without a ground plane)."""
        if self.ground is None:
            return [None] * len(images)
        normal, offset, _ = self.ground
        heights = self.colony @ normal - offset
        top = COLONY_TOP_MARGIN * float(np.quantile(heights, 0.99))
        return ground_agreement(images, cameras, self.ground, top)

    def project(self, camera: Camera) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Colony, background and foot seeds in the camera's photo, in ``grabcut_mask``'s order.

        Shape:
            returns: (N, 2), (M, 2) and (P, 2) (u, v).
        """
        return _visible(camera, self.colony), _visible(camera, self.background), _visible(camera, self.foot)


def _rgb(image: np.ndarray) -> np.ndarray:
    """A photo as contiguous (H, W, 3) uint8."""
    image = np.asarray(image)
    if image.ndim == 2:
        image = np.repeat(image[..., None], 3, axis=2)
    if image.ndim != 3 or image.shape[2] not in (3, 4) or image.dtype != np.uint8:
        raise CoralmeterError(f"a photo of shape {image.shape} and type {image.dtype} is not an 8-bit RGB image: "
                              "read photos with coralmeter's scene or photo readers")
    return np.ascontiguousarray(image[..., :3])


def _off_backdrop_runs(lab: np.ndarray, coefficients: np.ndarray, inset: int, threshold: float) -> int:
    """Stretches of two pixels or more, along a loop round the image, whose colour is off the fitted backdrop.

    Shape:
        lab: (H, W, 3) Lab image; coefficients: (6, 3) of the backdrop's quadratic field.
    """
    height, width = lab.shape[:2]
    columns, rows = np.arange(inset, width - inset), np.arange(inset, height - inset)
    u = np.concatenate([columns, np.full(len(rows), width - 1 - inset), columns[::-1], np.full(len(rows), inset)])
    v = np.concatenate([np.full(len(columns), inset), rows, np.full(len(columns), height - 1 - inset), rows[::-1]])
    x, y = (u + 0.5) / width - 0.5, (v + 0.5) / height - 0.5
    fitted = np.c_[np.ones_like(x), x, y, x * x, x * y, y * y] @ coefficients
    off = np.linalg.norm(lab[v, u] - fitted, axis=1) > threshold
    off &= np.roll(off, 1) | np.roll(off, -1)
    if off.all():
        return 1
    return int(np.sum(off & ~np.roll(off, 1)))


def _quadratic_field(coefficients: np.ndarray, height: int, width: int) -> np.ndarray:
    """Evaluate ``[1, x, y, x², xy, y²] @ coefficients`` on every pixel centre without a per-pixel design matrix.

    Shape:
        coefficients: (6, C).
        returns: (H, W, C) float32.
    """
    x = ((np.arange(width) + 0.5) / width - 0.5)[None, :, None]
    y = ((np.arange(height) + 0.5) / height - 0.5)[:, None, None]
    c = coefficients.astype(np.float32)
    return (c[0] + c[1] * x + c[3] * x * x) + (c[2] * y + c[5] * y * y) + c[4] * (y * x)


def _hysteresis(cv2, weak: np.ndarray, strong: np.ndarray) -> np.ndarray:
    """Connected pieces of ``weak`` that hold some pixel of ``strong``."""
    count, labels = cv2.connectedComponents(weak.astype(np.uint8), connectivity=8)
    keep = np.zeros(count, dtype=bool)
    keep[np.unique(labels[strong & weak])] = True
    keep[0] = False
    return keep[labels]


def _clean(cv2, mask: np.ndarray) -> np.ndarray:
    """Drop pieces of mask smaller than a speck and fill holes smaller than one.

    Larger holes stay: tabular and branching colonies show the backdrop through them. There is
    no morphological opening or closing: opening erases the thinnest branches, closing fills
    the narrow gaps between them, and the pieces and holes they would remove are the specks.
    """
    speck = max(4, round(SPECK_SHARE * mask.size))
    _, labels, stats, _ = cv2.connectedComponentsWithStats(mask.astype(np.uint8), connectivity=8)
    keep = stats[:, cv2.CC_STAT_AREA] >= speck
    keep[0] = False
    mask = keep[labels]
    _, labels, stats, _ = cv2.connectedComponentsWithStats((~mask).astype(np.uint8), connectivity=4)
    height, width = mask.shape
    touches = ((stats[:, cv2.CC_STAT_LEFT] == 0) | (stats[:, cv2.CC_STAT_TOP] == 0)
               | (stats[:, cv2.CC_STAT_LEFT] + stats[:, cv2.CC_STAT_WIDTH] == width)
               | (stats[:, cv2.CC_STAT_TOP] + stats[:, cv2.CC_STAT_HEIGHT] == height))
    fill = (stats[:, cv2.CC_STAT_AREA] < speck) & ~touches
    fill[0] = False
    return mask | fill[labels]


def _axes_convergence(cameras: list[Camera]) -> np.ndarray:
    """The point nearest (least squares) to every camera's optical axis.

    Shape:
        returns: (3,).
    """
    point = axes_meeting_point(cameras)
    if point is None:
        raise CoralmeterError("the cameras' optical axes are parallel: photograph the colony from several sides")
    return point


def ground_plane(points: np.ndarray, cameras: list[Camera]) -> tuple[np.ndarray, float, float] | None:
    """The ground the colony stands on, from sparse SfM points, or None (a plain backdrop has none).

    Shape:
        points: (N, 3) scene axes, +Z up.
        returns: unit normal (3,) pointing up, offset d of the plane ``n . x = d``, and the height
        above it where coral begins (the ground's own roughness, not a fixed share of the scene).
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    centre = _axes_convergence(cameras)
    tolerance = GROUND_TOLERANCE * float(np.median([np.linalg.norm(camera.position - centre) for camera in cameras]))
    plane = _ground_plane(points[np.isfinite(points).all(axis=1)], tolerance)
    if plane is None:
        return None
    normal, offset, scatter = plane
    return normal, offset, max(COLONY_MARGIN_MIN * tolerance, COLONY_MARGIN_SIGMAS * scatter)


def _ground_plane(points: np.ndarray, tolerance: float) -> tuple[np.ndarray, float, float] | None:
    """The ground: the lowest plane near horizontal that holds a good share of the points.

    RANSAC (:func:`_best_plane`) finds the plane with the most points on it and the fewest below
    (:data:`GROUND_INLIERS_MIN` of all of them on it, at least 10); while a plane holds most of
    the points below it (:data:`GROUND_BENEATH_SHARE`, at least 10), that plane is taken instead. A
    tabular colony photographed close fills the frame with its top, a plane that holds most of the
    points; the ground, a few patches seen past its rim (4-22 % of the points at margins 0.6-0.8),
    lies under it, and three random points seldom all fall there.

    Shape:
        points: (N, 3).
        returns: unit normal (3,) pointing up, offset d of the plane ``n . x = d`` and the robust
        scatter (standard deviation) of the points on it; or None.
    """
    plane = _best_plane(points, tolerance, max(10, GROUND_INLIERS_MIN * len(points)))
    while plane is not None:
        below = points[points @ plane[0] - plane[1] < -3 * tolerance]
        lower = _best_plane(below, tolerance, max(10, GROUND_BENEATH_SHARE * len(below))) if len(below) >= 10 else None
        if lower is None:
            break
        plane = lower
    return plane


def _best_plane(points: np.ndarray, tolerance: float, least: float) -> tuple[np.ndarray, float, float] | None:
    """RANSAC plane near horizontal with the most points on it and the fewest below, or None.

    Points below count against a plane three times: the top of a tabular colony is a large
    plane too, but the colony's stalk and the ground lie under it. A plane with fewer than
    ``least`` points on it is none.

    Shape:
        points: (N, 3).
        returns: as :func:`_ground_plane`.
    """
    if len(points) < 10:
        return None
    rng = np.random.default_rng(0)
    min_up = np.cos(np.radians(GROUND_TILT_MAX_DEG))
    triples = points[rng.integers(0, len(points), (_RANSAC_TRIALS, 3))]
    normals = np.cross(triples[:, 1] - triples[:, 0], triples[:, 2] - triples[:, 0])
    lengths = np.linalg.norm(normals, axis=1)
    valid = lengths > 0
    normals[valid] /= lengths[valid, None]
    normals *= np.sign(normals[:, 2:3] + (normals[:, 2:3] == 0))
    valid &= normals[:, 2] >= min_up
    best, best_score = None, -np.inf
    for normal, anchor in zip(normals[valid], triples[valid, 0]):
        height = (points - anchor) @ normal
        score = np.sum(np.abs(height) <= tolerance) - 3 * np.sum(height < -3 * tolerance)
        if score > best_score:
            best, best_score = (normal, float(anchor @ normal)), score
    if best is None:
        return None
    normal, offset = best
    for _ in range(3):
        on_plane = points[np.abs(points @ normal - offset) <= tolerance]
        centroid = on_plane.mean(axis=0)
        refined = np.linalg.svd(on_plane - centroid, full_matrices=False)[2][-1]
        normal = refined * np.sign(refined[2])
        offset = float(centroid @ normal)
    residual = points @ normal - offset
    on_plane = np.abs(residual) <= tolerance
    if on_plane.sum() < least or normal[2] < min_up:
        return None
    return normal, offset, 1.4826 * float(np.median(np.abs(residual[on_plane])))


def _visible(camera: Camera, points: np.ndarray) -> np.ndarray:
    """Projections of the points in front of the camera that fall inside its photo.

    Shape:
        points: (N, 3).
        returns: (M, 2) (u, v).
    """
    uv, depth = camera.project(points)
    inside = (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    return uv[inside]


def _pixels(uv: np.ndarray, shrink: float, height: int, width: int) -> np.ndarray:
    """Unique pixel indices (column, row) of (u, v) positions, in an image shrunk by ``shrink``.

    Shape:
        uv: (N, 2).
        returns: (M, 2) int.
    """
    uv = np.asarray(uv, dtype=np.float64).reshape(-1, 2)
    uv = uv[np.isfinite(uv).all(axis=1)]
    # Pixel i spans u in [i, i + 1): its centre is at i + 0.5.
    pixels = np.floor(uv * shrink).astype(np.int64)
    inside = (pixels[:, 0] >= 0) & (pixels[:, 0] < width) & (pixels[:, 1] >= 0) & (pixels[:, 1] < height)
    return np.unique(pixels[inside], axis=0)


def _background_coloured(lab: np.ndarray, seeds: np.ndarray, negatives: np.ndarray) -> np.ndarray:
    """Which colony seeds have a colour more like the background seeds' than the other colony seeds'.

    Each seed's nearest colours among as many background as colony seeds vote (k nearest neighbours).

    Shape:
        lab: (H, W, 3) uint8 Lab image; seeds, negatives: (N, 2) and (M, 2) pixel indices (column, row).
        returns: (N,) bool.
    """
    if len(negatives) == 0 or len(seeds) < 2:
        return np.zeros(len(seeds), dtype=bool)
    rng = np.random.default_rng(0)
    count = min(len(seeds), len(negatives))
    negatives = negatives[rng.choice(len(negatives), count, replace=False)]
    colours = lab[seeds[:, 1], seeds[:, 0]].astype(np.float32)
    references = np.concatenate([colours, lab[negatives[:, 1], negatives[:, 0]].astype(np.float32)])
    is_background = np.r_[np.zeros(len(colours), dtype=bool), np.ones(count, dtype=bool)]
    k = min(COLOUR_NEIGHBOURS, len(references) - 1)
    # The nearest reference of a colony seed is the seed itself: skip it.
    _, index = cKDTree(references).query(colours, k=k + 1)
    return is_background[index[:, 1:]].mean(axis=1) > 0.5


def _coloured_like(lab: np.ndarray, queries: np.ndarray, colony: np.ndarray, negatives: np.ndarray,
                   samples: int = 4000, share: bool = False) -> np.ndarray:
    """Which query pixels have a colour more like the negatives' than the colony seeds' (k nearest neighbours).

    Up to ``samples`` of each reference set vote, as many negatives as colony seeds.

    Shape:
        lab: (H, W, 3) uint8 Lab image; queries, colony, negatives: (N, 2), (C, 2), (M, 2) pixel indices (column, row).
        returns: (N,) bool; with ``share``, (N,) float: the share of the neighbours that are negatives.
    """
    if len(queries) == 0 or len(colony) == 0 or len(negatives) == 0:
        return np.zeros(len(queries), dtype=float if share else bool)
    rng = np.random.default_rng(0)
    count = min(samples, len(colony), len(negatives))
    colony = colony[rng.choice(len(colony), count, replace=False)]
    negatives = negatives[rng.choice(len(negatives), count, replace=False)]
    references = np.concatenate([lab[colony[:, 1], colony[:, 0]], lab[negatives[:, 1], negatives[:, 0]]]).astype(np.float32)
    is_background = np.r_[np.zeros(count, dtype=bool), np.ones(count, dtype=bool)]
    k = min(COLOUR_NEIGHBOURS, len(references))
    _, index = cKDTree(references).query(lab[queries[:, 1], queries[:, 0]].astype(np.float32), k=k)
    votes = is_background[index.reshape(len(queries), -1)].mean(axis=1)
    return votes if share else votes > 0.5


def _seed_bands(cv2, seeds: np.ndarray, height: int, width: int,
                extra: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """Distance of every pixel to the nearest seed, and the radii of the probable-colony and probable-background bands.

    ``extra`` pixels count as seeds for the distance but not for the spacing the radii follow
    (they are dense where the sparse seeds are not).

    Shape:
        seeds: (N, 2) pixel indices (column, row), N >= 1; extra: (H, W) bool.
        returns: (H, W) float32 distances, pixels; near and far radii, pixels.
    """
    seed_image = np.ones((height, width), dtype=np.uint8)
    seed_image[seeds[:, 1], seeds[:, 0]] = 0
    if extra is not None:
        seed_image[extra] = 0
    spacing = _spacing(seeds)
    near = max(2.0, PROBABLE_COLONY_BAND * spacing)
    far = max(SURE_BACKGROUND_SHARE * np.hypot(height, width), PROBABLE_BACKGROUND_BAND * spacing)
    return cv2.distanceTransform(seed_image, cv2.DIST_L2, 5), near, far


def _contradiction(mask: np.ndarray, colony_uv: np.ndarray) -> str | None:
    """Why the colony points projected into a photo contradict its backdrop mask, or None.

    Shape:
        mask: (H, W) bool; colony_uv: (N, 2) (u, v).
    """
    height, width = mask.shape
    seeds = _pixels(colony_uv, 1.0, height, width)
    if len(seeds) == 0 or not mask.any():
        return None
    if mask[seeds[:, 1], seeds[:, 0]].mean() < 0.5:
        return "misses most colony points"
    to_seed, _, far = _seed_bands(_cv2(), seeds, height, width)
    share = float((to_seed[mask] > far).mean())
    if share > CONTRADICTED_SHARE:
        return f"lies {100 * share:.0f} % far from every colony point"
    return None


def _floor_on_backdrop(mask: np.ndarray, background_uv: np.ndarray) -> str | None:
    """Why the points off the colony projected into a photo say its backdrop is a textured floor, or None.

    Shape:
        mask: (H, W) bool; background_uv: (N, 2) (u, v).
    """
    height, width = mask.shape
    seeds = _pixels(background_uv, 1.0, height, width)
    if len(seeds) < FLOOR_SEEDS or not mask.any():
        return None
    rows, columns = np.nonzero(mask.any(axis=1))[0], np.nonzero(mask.any(axis=0))[0]
    span = max(rows[-1] - rows[0], columns[-1] - columns[0]) + 1
    cv2 = _cv2()
    distance = cv2.distanceTransform((~mask).astype(np.uint8), cv2.DIST_L2, 3)
    far = int(np.count_nonzero(distance[seeds[:, 1], seeds[:, 0]] > FLOOR_DISTANCE * span))
    if far >= FLOOR_SEEDS:
        return f"has {far} sparse points of a textured floor on its backdrop"
    return None


def _frame_radius(cameras: list[Camera], centre: np.ndarray) -> float:
    """The radius about ``centre`` within which colony lies: a margin beyond what the cameras frame there."""
    distances = np.array([np.linalg.norm(camera.position - centre) for camera in cameras])
    half_fov = np.array([min(np.arctan(camera.width / (2 * camera.fl_x)), np.arctan(camera.height / (2 * camera.fl_y)))
                         for camera in cameras])
    return FRAME_MARGIN * float(np.median(distances * np.tan(half_fov)))


def _median_distance(cameras: list[Camera]) -> float:
    """Median distance of the cameras from the point their optical axes pass nearest."""
    centre = _axes_convergence(cameras)
    return float(np.median([np.linalg.norm(camera.position - centre) for camera in cameras]))


def _spacing(pixels: np.ndarray) -> float:
    """Median distance from each seed pixel to its nearest other seed (1 for a lone seed)."""
    if len(pixels) < 2:
        return 1.0
    distances, _ = cKDTree(pixels).query(pixels, k=2)
    return float(np.median(distances[:, 1]))


def far_from_median(areas: list[float], ratio: float) -> list[bool]:
    """Which masks' areas are more than ``ratio`` times larger or smaller than the median of ``areas``
    (none when the median is 0; an empty mask is not far, it is empty)."""
    median = float(np.median(areas)) if areas else 0.0
    return [median > 0 and area > 0 and max(area / median, median / area) > ratio for area in areas]


def _suspicious(areas: list[float]) -> list[dict[str, Any]]:
    """Photos whose mask is empty, full, or far from the median mask in area."""
    median = float(np.median(areas)) if areas else 0.0
    far = far_from_median(areas, SUSPICIOUS_AREA_RATIO)
    flagged = []
    for photo, area in enumerate(areas):
        reason = None
        if area == 0.0:
            reason = "empty"
        elif area > FULL_SHARE:
            reason = "full"
        elif far[photo]:
            reason = f"{area / median:.2f} times the median area"
        if reason:
            flagged.append({"photo": photo, "area_fraction": area, "reason": reason})
    return flagged


def ground_agreement(images: list[np.ndarray], cameras: list[Camera], ground: tuple[np.ndarray, float, float],
                     top: float) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per photo, which pixels lie on the ground plane and which stand clearly off it.

    Each photo's neighbours (the cameras nearest it) are warped into it through the ground
    plane: where the ground shows, the warped neighbours match the photo (normalised cross
    correlation of a small window); where something stands off the plane (the colony), its
    parallax makes every neighbour disagree. A pixel is ground when some neighbour agrees
    (the ground the colony hides from one side shows from the other), raised when every
    neighbour that sees it disagrees. Pixels without texture, and those whose ray misses the
    ground or leaves the neighbours' photos, are neither: GrabCut decides there.

    Blurred photos (``texture_scale`` above ``AGREEMENT_BLURRED_SCALE``) are compared shrunk,
    so that their finest texture spans fewer pixels: in a small window a blurred colony's
    smooth texture correlates with the warped ground by chance, and those pixels, sure
    background for GrabCut, became holes in the colony's masks (BENCHMARKS.md, "0.26.0").

    Args:
        images: the photos, RGB (or grey) uint8, all of one camera's size each.
        cameras: their cameras, scene axes (+Z up).
        ground: the ground plane, as ``ground_plane`` returns it.
        top: height of the colony's top above the ground: only pixels whose ray passes
            through the colony's cylinder (the frame radius about where the cameras look, up
            to this height) may be raised.

    Shape:
        images: each (H, W, 3) or (H, W).
        returns: per photo, ``(on_ground, raised)``, each (H, W) bool at the photo's size.
    """
    cv2 = _cv2()
    normal, offset, _ = ground
    if len(cameras) < 2:
        return [(np.zeros(image.shape[:2], bool), np.zeros(image.shape[:2], bool)) for image in images]
    shrinks = [min(1.0, AGREEMENT_MAX_SIDE / max(camera.width, camera.height)) for camera in cameras]
    greys = [cv2.cvtColor(_rgb(image), cv2.COLOR_RGB2GRAY) for image in images]
    blur = capture_texture_scale([cv2.resize(grey, None, fx=shrink, fy=shrink, interpolation=cv2.INTER_AREA)
                                  for grey, shrink in zip(greys, shrinks)])
    soften = min(1.0, (AGREEMENT_BLURRED_SCALE / blur) ** 2) if blur > 0 else 1.0
    small = []
    for index, (grey, camera) in enumerate(zip(greys, cameras)):
        shrink = shrinks[index] * soften
        size = (max(1, round(camera.width * shrink)), max(1, round(camera.height * shrink)))
        greys[index] = cv2.resize(grey, size, interpolation=cv2.INTER_AREA).astype(np.float32)
        small.append(camera.resized(*size))
    positions = np.array([camera.position for camera in cameras])
    count = min(AGREEMENT_NEIGHBOURS, len(cameras) - 1)
    centre = axes_meeting_point(cameras)
    if centre is None:
        return [(np.zeros(image.shape[:2], bool), np.zeros(image.shape[:2], bool)) for image in images]
    radius = _frame_radius(cameras, centre)
    erode = np.ones((AGREEMENT_ERODE, AGREEMENT_ERODE), np.uint8)
    results = []
    for index, (camera, grey) in enumerate(zip(small, greys)):
        height, width = grey.shape
        rows, columns = np.mgrid[0:height, 0:width].astype(np.float32)
        # Through the ground plane a neighbour's photo maps onto this one by a homography: the
        # ray through a pixel meets the ground in front of the camera where its direction's
        # component along the normal has the sign of the plane's offset from the camera.
        # Pixel indices throughout: a pixel's centre is its index + 0.5 for the rays, its index for warpPerspective.
        rays = _pixel_to_ray(camera) @ _FROM_INDEX
        height_below = offset - float(camera.position @ normal)
        facing = normal @ rays
        hits = (facing[0] * columns + facing[1] * rows + facing[2]) * height_below > 0
        mean, spread = _window_stats(cv2, grey)
        textured = spread > AGREEMENT_TEXTURE_MIN
        # Neighbours seen from the colony at a wide angle see other parts of the ground hidden
        # (between branches, behind the base): their disagreement is not parallax.
        nearest = [other for other in np.argsort(np.linalg.norm(positions - positions[index], axis=1))[1 : count + 1]
                   if _angle(positions[other] - centre, positions[index] - centre) <= AGREEMENT_MAX_ANGLE_DEG]
        best = np.full((height, width), -np.inf, dtype=np.float32)
        seen = np.zeros((height, width), dtype=bool)
        for other in nearest:
            homography = _ground_homography(camera, small[other], rays, normal, height_below)
            # the neighbour's z-depth of the ground point, up to the positive factor |normal . ray|
            depth = (homography[2, 0] * columns + homography[2, 1] * rows + homography[2, 2]) * np.sign(height_below)
            valid = hits & (depth > 0)
            warped = cv2.warpPerspective(greys[other], _TO_INDEX @ homography, (width, height),
                                         flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                         borderMode=cv2.BORDER_CONSTANT, borderValue=-1.0)
            warped[~valid] = -1.0
            inside = cv2.erode((warped >= 0).astype(np.uint8), np.ones((AGREEMENT_WINDOW, AGREEMENT_WINDOW), np.uint8)) > 0
            warped_mean, warped_spread = _window_stats(cv2, warped)
            product = cv2.boxFilter(grey * warped, -1, (AGREEMENT_WINDOW, AGREEMENT_WINDOW))
            with np.errstate(divide="ignore", invalid="ignore"):
                ncc = (product - mean * warped_mean) / (spread * warped_spread)
            ncc = np.where(inside & np.isfinite(ncc), ncc, -np.inf)
            best = np.maximum(best, ncc)
            seen |= inside
        # A window straddling the colony's edge disagrees although part of it is ground: both
        # verdicts are drawn in a little (not by the whole window: thin branches would go).
        on_ground = cv2.erode((textured & (best >= AGREEMENT_GROUND)).astype(np.uint8), erode) > 0
        raised = cv2.erode((textured & seen & (best < AGREEMENT_RAISED)).astype(np.uint8), erode) > 0
        candidate_rows, candidate_columns = np.nonzero(raised)
        directions = np.c_[candidate_columns + 0.5, candidate_rows + 0.5, np.ones(len(candidate_rows))] @ rays.T
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        origins = np.broadcast_to(camera.position, directions.shape)
        raised[candidate_rows, candidate_columns] = _through_cylinder(origins, directions, normal, offset, centre, radius, top)
        size = (cameras[index].width, cameras[index].height)
        results.append(tuple(cv2.resize(part.astype(np.uint8), size, interpolation=cv2.INTER_NEAREST).astype(bool)
                             for part in (on_ground, raised)))
    return results


_FROM_INDEX = np.array([[1.0, 0.0, 0.5], [0.0, 1.0, 0.5], [0.0, 0.0, 1.0]])
"""A pixel's index (column, row, 1) to its centre's (u, v, 1), ``Camera.project``'s pixel coordinates."""
_TO_INDEX = np.linalg.inv(_FROM_INDEX)


def _pixel_to_ray(camera: Camera) -> np.ndarray:
    """The 3x3 matrix taking a pixel's homogeneous coordinates (u, v, 1) to its ray's world direction (not unit).

    The same rays as ``Camera.pixel_rays`` (which puts a pixel's centre at index + 0.5).
    """
    intrinsics_inverse = np.array([[1.0 / camera.fl_x, 0.0, -camera.cx / camera.fl_x],
                                   [0.0, -1.0 / camera.fl_y, camera.cy / camera.fl_y],
                                   [0.0, 0.0, -1.0]])
    return camera.camera_to_world[:3, :3] @ intrinsics_inverse


def _ground_homography(camera: Camera, other: Camera, rays: np.ndarray, normal: np.ndarray,
                       height_below: float) -> np.ndarray:
    """The homography taking a pixel of ``camera`` to the pixel of ``other`` that sees the same ground point.

    A pixel's ray ``d`` meets the plane at ``o + h d / (n . d)`` (``h`` = ``height_below``, the
    plane's offset from the camera along ``n``), so up to the factor ``1 / (n . d)`` the point
    relative to the other camera is ``((o - o') n^T + h I) d``: a linear map of the pixel.
    Its third output row is the other camera's z-depth times ``n . d`` (``project``'s depth).

    Shape:
        rays: (3, 3) of ``_pixel_to_ray(camera)``; normal: (3,); returns: (3, 3).
    """
    to_other = (np.outer(camera.position - other.position, normal) + height_below * np.eye(3)) @ rays
    world_to_camera = other.world_to_camera[:3, :3]
    projection = np.array([[other.fl_x, 0.0, -other.cx], [0.0, -other.fl_y, -other.cy], [0.0, 0.0, -1.0]])
    return projection @ world_to_camera @ to_other


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors, degrees."""
    cosine = float(a @ b) / max(float(np.linalg.norm(a) * np.linalg.norm(b)), 1e-300)
    return float(np.degrees(np.arccos(np.clip(cosine, -1.0, 1.0))))


def _through_cylinder(origins: np.ndarray, directions: np.ndarray, normal: np.ndarray, offset: float,
                      centre: np.ndarray, radius: float, top: float) -> np.ndarray:
    """Which rays pass within ``radius`` of the vertical axis through ``centre`` between the ground and ``top`` above it.

    Shape:
        origins, directions: (N, 3); normal, centre: (3,).
        returns: (N,) bool.
    """
    relative = origins - centre
    flat_origin = relative - np.outer(relative @ normal, normal)
    flat_direction = directions - np.outer(directions @ normal, normal)
    rise = directions @ normal
    height = origins @ normal - offset
    with np.errstate(divide="ignore", invalid="ignore"):
        low, high = (0.0 - height) / rise, (top - height) / rise
    first = np.where(rise != 0, np.minimum(low, high), np.where((height >= 0) & (height <= top), 0.0, np.inf))
    last = np.where(rise != 0, np.maximum(low, high), np.where((height >= 0) & (height <= top), np.inf, -np.inf))
    first = np.maximum(first, 0.0)
    squared = np.einsum("ij,ij->i", flat_direction, flat_direction)
    with np.errstate(divide="ignore", invalid="ignore"):
        nearest = -np.einsum("ij,ij->i", flat_origin, flat_direction) / squared
    nearest = np.where(squared > 0, nearest, first)
    along = np.clip(nearest, first, np.minimum(last, 1e30))
    closest = flat_origin + along[:, None] * flat_direction
    return (first <= last) & (np.linalg.norm(closest, axis=1) <= radius)


def _window_stats(cv2, grey: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Mean and standard deviation of the grey levels in a window about every pixel.

    Shape:
        grey: (H, W) float32.
        returns: two (H, W) float32.
    """
    window = (AGREEMENT_WINDOW, AGREEMENT_WINDOW)
    mean = cv2.boxFilter(grey, -1, window)
    square = cv2.boxFilter(grey * grey, -1, window)
    return mean, np.sqrt(np.maximum(square - mean * mean, 0.0))


def capture_texture_scale(images: list[np.ndarray]) -> float:
    """How blurred a capture is: the median over its photos of ``texture_scale``, at the photos' size.

    Shape:
        images: each (H, W, 3) RGB or (H, W) grey, uint8.
    """
    cv2 = _cv2()
    greys = [image if np.ndim(image) == 2 else cv2.cvtColor(_rgb(image), cv2.COLOR_RGB2GRAY) for image in images]
    return float(np.median([texture_scale(cv2, np.asarray(grey, np.float32)) for grey in greys]))


def texture_scale(cv2, grey: np.ndarray) -> float:
    """How many pixels a photo's finest texture spans: 0.5-0.85 for a sharp photo, more when it is blurred.

    The correlation ρ of neighbouring pixels of the photo's detail (the photo less its 9-pixel
    box mean, so that shading does not count), read as a Gaussian texture's scale
    ``s = 1 / sqrt(-4 ln ρ)`` (ρ = exp(-1 / 4s²)); 0 for a photo without detail.

    Shape:
        grey: (H, W) float32.
    """
    detail = grey - cv2.blur(grey, (9, 9))
    across, down = detail[:, :-1] * detail[:, 1:], detail[:-1, :] * detail[1:, :]
    power = float(np.mean(detail * detail))
    if not power > 0:
        return 0.0
    rho = 0.5 * (float(np.mean(across)) + float(np.mean(down))) / power
    return float(1.0 / np.sqrt(-4.0 * np.log(rho))) if 0.0 < rho < 1.0 else 0.0
