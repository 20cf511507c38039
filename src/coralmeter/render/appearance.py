"""Photo-like appearance: fine surface detail on the coral, plain or reef backgrounds, an ArUco marker.

Everything drawn here is a function of world position and of the coral's seeds: the detail is
the same from every view (what stereo matching locks on to) and a re-render reproduces it. The
coral's masks and depth never see any of it; they come from ray casting the coral alone.

- Surface detail: per-vertex colours, so the mesh is first split (midpoint subdivision, which
  leaves the surface where it is) until its edges are about a pixel long; then polyp-like
  spots, growth lines, speckle and mottling at 0.5-6 % of the colony's size modulate the colours.
- Reef: a ground plane just below the colony's lowest point, textured with sand ripples,
  rubble and grain that fade into the water colour with distance, under a dome whose colour
  runs from that haze at the horizon to a darker or lighter blue overhead. Ground and dome
  are unlit (lit once into their colours): the scene lights are directional, so a flat floor's
  shading is one constant, and an unlit floor meets the unlit dome at the horizon exactly.
- Marker: an ArUco marker on white paper lying on the ground beside the colony, placed where the
  most views see it whole.
"""

from __future__ import annotations

import itertools
import logging
import math
from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np

from coralmeter.errors import CoralmeterError, MissingExtraError
from coralmeter.io.scene import Camera

log = logging.getLogger(__name__)

UNIFORM_COLOURS: tuple[tuple[int, int, int], ...] = (
    (236, 236, 232), (196, 196, 192), (132, 132, 130), (40, 80, 164), (46, 150, 76), (20, 38, 74))
"""Plain backdrops (white, light grey, grey, blue, green, dark blue), sRGB; one is drawn per coral."""
WATER_COLOURS: tuple[tuple[int, int, int], ...] = (
    (36, 104, 138), (28, 84, 120), (54, 122, 128), (22, 66, 104), (64, 116, 104), (44, 96, 112))
"""Reef water haze at the horizon, sRGB."""
SAND_COLOURS: tuple[tuple[int, int, int], ...] = ((196, 182, 148), (176, 166, 136), (206, 198, 172), (162, 150, 120))
"""Sand, sRGB."""
RUBBLE_COLOURS: tuple[tuple[int, int, int], ...] = ((218, 214, 202), (150, 140, 118), (112, 110, 86), (176, 160, 140))
"""Coral rubble and stones, bleached or grown over, sRGB."""

MARKER_DICTIONARY = "DICT_4X4_50"
"""The rendered marker's ArUco dictionary (OpenCV's name) and id."""
MARKER_ID = 0
MARKER_CELLS = 6
"""Cells across the black square: 4 data bits and a black border cell on each side."""
MARKER_PAPER = 8 / 6
"""Side of the white paper (one cell of white around the black square), in marker sides."""
MARKER_SEEN = 7 / 6
"""Side of what a view must hold for the marker to count as seen: the black square and half a cell of white
around it (enough quiet zone for a detector)."""
MARKER_INK = (24, 24, 24)
MARKER_WHITE = (232, 232, 226)

MAX_DETAIL_FACES = 4_000_000
"""Subdivision for surface detail stops before the mesh exceeds this many faces."""
PIXELS_PER_EDGE = 1.25
"""Subdivision for surface detail stops once the median edge is this many pixels long or less."""
NEAR_GROUND = 3.0
"""Half side of the finely textured ground square, in colony sizes (the coarse one reaches FAR_GROUND)."""
FAR_GROUND = 25.0
DOME = 60.0
"""Radius of the backdrop dome, in colony sizes."""
GROUND_STRIP = 256
"""Texel rows of a ground texture computed at once."""
HAZE_COMPLETE = (14.0, 20.0)
"""Distances (colony sizes) over which the ground's last colour gives way to the water's haze."""
WATER_REACH = (0.5, 0.8, 1.0)
"""How far red, green and blue light carry through the water, relative to blue."""
WATER_TINT = np.array([0.86, 0.96, 1.0], np.float32)
"""What the water between camera and floor leaves of red, green and blue, near the colony."""


# --- noise ----------------------------------------------------------------------------------------

_AXIS_KEYS = (np.uint64(0x9E3779B97F4A7C15), np.uint64(0xC2B2AE3D27D4EB4F), np.uint64(0x165667B19E3779F9))
_MIX = (np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB))


def _lattice(indices: Sequence[np.ndarray], seed: int) -> np.ndarray:
    """Pseudo-random values in [-1, 1) at integer lattice points (a splitmix64-style hash of the coordinates).

    Shape:
        indices: one int64 array per axis, broadcastable together; returns their broadcast shape, float32.
    """
    hashed = np.full(np.broadcast_shapes(*(np.shape(index) for index in indices)), np.uint64(seed % 2**64))
    for key, index in zip(_AXIS_KEYS, indices):
        hashed ^= np.asarray(index).astype(np.uint64) * key
        hashed *= _MIX[0]
    # One splitmix64 finish for all axes: the per-axis multiplies already keep the axes apart.
    hashed ^= hashed >> np.uint64(30)
    hashed *= _MIX[0]
    hashed ^= hashed >> np.uint64(27)
    hashed *= _MIX[1]
    hashed ^= hashed >> np.uint64(31)
    return ((hashed >> np.uint64(40)).astype(np.float32) * np.float32(2.0**-23) - np.float32(1.0))


def _smooth(fraction: np.ndarray) -> np.ndarray:
    return fraction * fraction * (3.0 - 2.0 * fraction)


def value_noise(points: np.ndarray, cell: float, seed: int) -> np.ndarray:
    """Smooth lattice noise in [-1, 1] at scattered points, with features about ``cell`` across.

    Shape:
        points: (N, D) coordinates; returns (N,) float32.
    """
    scaled = np.asarray(points, dtype=np.float64) / cell
    base = np.floor(scaled)
    weights = _smooth((scaled - base).astype(np.float32))
    base = base.astype(np.int64)
    result = np.zeros(len(scaled), dtype=np.float32)
    for corner in itertools.product((0, 1), repeat=scaled.shape[1]):
        weight = np.ones(len(scaled), dtype=np.float32)
        for axis, offset in enumerate(corner):
            weight *= weights[:, axis] if offset else 1.0 - weights[:, axis]
        result += weight * _lattice([base[:, axis] + offset for axis, offset in enumerate(corner)], seed)
    return result


def grid_noise(xs: np.ndarray, ys: np.ndarray, cell: float, seed: int) -> np.ndarray:
    """`value_noise` in 2D on the grid ``xs`` x ``ys``, by separable interpolation of the lattice.

    Shape:
        xs: (W,), ys: (H,); returns (H, W) float32.
    """
    def axis(coordinates: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        scaled = np.asarray(coordinates, dtype=np.float64) / cell
        base = np.floor(scaled)
        return base.astype(np.int64), _smooth((scaled - base).astype(np.float32))

    base_x, weight_x = axis(xs)
    base_y, weight_y = axis(ys)
    lattice_x = np.arange(base_x.min(), base_x.max() + 2)
    lattice_y = np.arange(base_y.min(), base_y.max() + 2)
    table = _lattice([lattice_x[None, :], lattice_y[:, None]], seed)
    # Along x first, on the small table; then whole rows are gathered, which is a plain copy.
    column = base_x - lattice_x[0]
    columns = table[:, column] * (1.0 - weight_x) + table[:, column + 1] * weight_x
    row = base_y - lattice_y[0]
    return columns[row] * (1.0 - weight_y)[:, None] + columns[row + 1] * weight_y[:, None]


def _fbm(noise, cell: float, octaves: int, seed: int) -> np.ndarray:
    """Octaves of ``noise(cell, seed)`` at halving cells and amplitudes, scaled back into [-1, 1]."""
    total = None
    for octave in range(octaves):
        layer = noise(cell / 2**octave, seed + octave) * np.float32(0.5**octave)
        total = layer if total is None else total + layer
    return total / np.float32(sum(0.5**octave for octave in range(octaves)))


def _smoothstep(low: float, high: float, value: np.ndarray) -> np.ndarray:
    return _smooth(np.clip((value - low) / (high - low), 0.0, 1.0))


# --- surface detail -------------------------------------------------------------------------------

def subdivide(vertices: np.ndarray, faces: np.ndarray,
              attributes: Sequence[np.ndarray]) -> tuple[np.ndarray, np.ndarray, list[np.ndarray]]:
    """Split every triangle into four at its edge midpoints (the surface itself does not move).

    Shape:
        vertices: (V, 3); faces: (F, 3); each attribute (V, ...). Returns (V + E, 3), (4F, 3)
        and the attributes at the new vertices (midpoints get their edge's mean).
    """
    faces = np.asarray(faces, dtype=np.int64)
    count = len(vertices)
    edges = np.sort(faces[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2), axis=1)
    _, first, inverse = np.unique(edges[:, 0] * count + edges[:, 1], return_index=True, return_inverse=True)
    ends = edges[first]
    middle = count + inverse.reshape(-1, 3)
    a, b, c = faces.T
    ab, bc, ca = middle.T
    new_faces = np.stack([np.stack([a, ab, ca], 1), np.stack([ab, b, bc], 1), np.stack([ca, bc, c], 1),
                          np.stack([ab, bc, ca], 1)], axis=1).reshape(-1, 3)
    new_attributes = [np.concatenate([values, (values[ends[:, 0]] + values[ends[:, 1]]) / 2])
                      for values in (vertices, *attributes)]
    return new_attributes[0], new_faces, new_attributes[1:]


def detail_levels(vertices: np.ndarray, faces: np.ndarray, pixel_size: float) -> int:
    """Subdivisions that bring the median edge to `PIXELS_PER_EDGE` pixels (of ``pixel_size`` units).

    The face count stays within `MAX_DETAIL_FACES`.
    """
    corners = np.asarray(vertices)[np.asarray(faces)]
    edge = float(np.median(np.linalg.norm(corners - np.roll(corners, 1, axis=1), axis=2)))
    levels = 0
    while edge / 2**levels > PIXELS_PER_EDGE * pixel_size and len(faces) * 4 ** (levels + 1) <= MAX_DETAIL_FACES:
        levels += 1
    return levels


@dataclass(frozen=True)
class DetailStyle:
    """One coral's surface detail, drawn from its seed (lengths in colony sizes)."""

    polyp_spacing: float
    """Distance between neighbouring polyp spots."""
    line_spacing: float
    """Distance between growth lines."""
    polyp_tint: float
    """How much darker and more saturated the polyp centres are."""
    seed: int
    """Seeds the noise lattices."""

    @classmethod
    def draw(cls, rng: np.random.Generator) -> "DetailStyle":
        return cls(polyp_spacing=float(rng.uniform(0.012, 0.03)), line_spacing=float(rng.uniform(0.007, 0.014)),
                   polyp_tint=float(rng.uniform(0.3, 0.7)), seed=int(rng.integers(2**62)))


def polyp_centres(vertices: np.ndarray, faces: np.ndarray, spacing: float, rng: np.random.Generator) -> np.ndarray:
    """Points spread evenly over the surface, about ``spacing`` apart (scene units).

    Shape:
        returns: (P, 3).
    """
    import trimesh
    from trimesh.points import remove_close

    mesh = trimesh.Trimesh(vertices, faces, process=False)
    # Random points thinned to a minimum distance: even enough for polyps, never a regular grid.
    count = int(min(max(4.0 * mesh.area / spacing**2, 1), 2_000_000))
    points, _ = trimesh.sample.sample_surface(mesh, count, seed=rng)
    points, _ = remove_close(points, 0.8 * spacing)
    return np.asarray(points)


def broad_detail(vertices: np.ndarray, size: float, style: DetailStyle) -> np.ndarray:
    """The detail that varies over 4 % of the colony or more: growth-line phase, where lines show, mottling.

    Computed on the mesh before it is split: these vary slowly, and the phase's height term is
    linear, so midpoint interpolation carries them to the new vertices (at a fraction of the cost).

    Shape:
        vertices: (V, 3); returns (V, 3) float32: phase, line strength in [0, 1], mottling in [-1, 1].
    """
    points = (np.asarray(vertices, dtype=np.float64) - vertices.min(axis=0)) / size
    # Growth lines run round the colony, bent by noise, in patches.
    phase = points[:, 2] / style.line_spacing + 1.5 * value_noise(points, 0.04, style.seed + 1)
    lines = _smoothstep(-0.1, 0.4, value_noise(points, 0.12, style.seed + 3))
    return np.stack([phase, lines, value_noise(points, 0.06, style.seed + 6)], axis=1).astype(np.float32)


def detail_colours(vertices: np.ndarray, colours: np.ndarray, broad: np.ndarray, polyps: np.ndarray, size: float,
                   strength: float, style: DetailStyle) -> np.ndarray:
    """The colours with the surface detail laid over them.

    Args:
        vertices: vertex positions.
        colours: their base colours, 0-255.
        broad: `broad_detail` at these vertices.
        polyps: polyp spot centres (`polyp_centres`).
        size: the colony's size (largest bounding-box side), which the detail's scales follow.
        strength: ``RenderConfig.texture``.
        style: the coral's detail style.

    Shape:
        vertices: (V, 3); colours: (V, 3) float; broad: (V, 3); polyps: (P, 3); returns (V, 3) uint8.
    """
    from scipy.spatial import cKDTree

    corner = np.asarray(vertices, dtype=np.float64).min(axis=0)
    points = (np.asarray(vertices, dtype=np.float64) - corner) / size
    distance, _ = cKDTree((polyps - corner) / size).query(points, workers=-1)
    radius = distance.astype(np.float32) / np.float32(0.4 * style.polyp_spacing)
    pit = np.exp(-2.5 * radius**2)
    polyp = 0.6 * np.exp(-(((radius - 1.1) / 0.3) ** 2)) - pit
    phase, line_strength, mottle = broad.T
    lines = np.cos(2.0 * np.pi * phase) * line_strength
    speckle = 0.6 * value_noise(points, 0.005, style.seed + 4) + 0.4 * value_noise(points, 0.01, style.seed + 5)
    lightness = np.maximum(1.0 + strength * (0.5 * polyp + 0.15 * lines + 0.3 * speckle + 0.15 * mottle), 0.1)
    base = np.asarray(colours, dtype=np.float32) / 255.0
    # Polyp centres are darker and more saturated: the colour raised to a power above 1.
    tint = np.clip(strength * style.polyp_tint * pit, 0.0, 1.0)[:, None]
    coloured = (base * (1.0 - tint) + base**1.8 * tint) * lightness[:, None]
    return np.clip(np.rint(coloured * 255.0), 0, 255).astype(np.uint8)


def textured_surface(vertices: np.ndarray, faces: np.ndarray, normals: np.ndarray, colours: np.ndarray,
                     strength: float, pixel_size: float,
                     rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The coral split finely enough to carry its surface detail in vertex colours, and those colours.

    Args:
        vertices: the mesh's vertices.
        faces: its triangles.
        normals: its unit vertex normals (interpolated onto new vertices, so shading stays as smooth).
        colours: its vertex colours, 0-255.
        strength: ``RenderConfig.texture`` (> 0).
        pixel_size: the smallest pixel footprint at the colony among the views, scene units.
        rng: the coral's detail generator.

    Shape:
        vertices: (V, 3); faces: (F, 3); normals: (V, 3); colours: (V, 3) uint8. Returns the
        same four for the split mesh, float64 / int64 / float32 / uint8.
    """
    vertices = np.asarray(vertices, dtype=np.float64)
    size = float(np.ptp(vertices, axis=0).max())
    style = DetailStyle.draw(rng)
    polyps = polyp_centres(vertices, faces, style.polyp_spacing * size, rng)
    levels = detail_levels(vertices, faces, pixel_size)
    attributes = [np.asarray(normals, dtype=np.float64), np.asarray(colours, dtype=np.float32),
                  broad_detail(vertices, size, style)]
    for _ in range(levels):
        vertices, faces, attributes = subdivide(vertices, faces, attributes)
    normals, colours, broad = attributes
    normals = normals / np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    log.debug("surface detail: %d subdivisions, %d faces, %d polyps", levels, len(faces), len(polyps))
    return (vertices, np.asarray(faces, dtype=np.int64), normals.astype(np.float32),
            detail_colours(vertices, colours, broad, polyps, size, strength, style))


# --- marker ---------------------------------------------------------------------------------------

@dataclass(frozen=True)
class Marker:
    """A square ArUco marker lying flat, its printed side facing +Z.

    Attributes:
        centre: (3,) centre of the marker.
        side: side of its black square, scene units (the white paper is `MARKER_PAPER` times wider).
        right: (3,) unit vector along the marker image's rows (left to right).
        up: (3,) unit vector along its columns (bottom to top); ``right x up = +Z``.
        views: the views that see it (`MARKER_SEEN`) whole and unoccluded.
    """

    centre: np.ndarray
    side: float
    right: np.ndarray
    up: np.ndarray
    views: tuple[int, ...] = ()

    def corners(self, scale: float = 1.0) -> np.ndarray:
        """Corners of the black square (times ``scale``), in the order OpenCV detects them.

        That is top-left, top-right, bottom-right, bottom-left of the marker image.

        Shape:
            returns: (4, 3).
        """
        half = 0.5 * self.side * scale
        signs = np.array([[-1.0, 1.0], [1.0, 1.0], [1.0, -1.0], [-1.0, -1.0]])
        return self.centre + half * (signs[:, :1] * self.right + signs[:, 1:] * self.up)

    def samples(self, per_side: int = 5) -> np.ndarray:
        """A grid of points over the part of the paper a view must hold (`MARKER_SEEN`), edges included.

        Shape:
            returns: (per_side**2, 3).
        """
        steps = np.linspace(-0.5, 0.5, per_side) * self.side * MARKER_SEEN
        across, along = np.meshgrid(steps, steps)
        return self.centre + across.reshape(-1, 1) * self.right + along.reshape(-1, 1) * self.up

    def record(self) -> dict:
        """JSON-ready placement, recorded in transforms.json."""
        return {"dictionary": MARKER_DICTIONARY, "id": MARKER_ID, "side": float(self.side),
                "centre": [float(v) for v in self.centre], "corners": self.corners().tolist(),
                "visible_views": list(self.views)}


def aruco_image(pixels_per_cell: int = 32) -> np.ndarray:
    """The marker printed on its white paper, as it lies: row 0 along the marker's top edge.

    Shape:
        returns: (8 * pixels_per_cell, 8 * pixels_per_cell, 3) uint8.

    Raises:
        MissingExtraError: without OpenCV.
    """
    try:
        import cv2
    except ImportError as error:
        raise MissingExtraError("opencv-python-headless", "photos", "the rendered ArUco marker (--marker)") from error
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, MARKER_DICTIONARY))
    bits = cv2.aruco.generateImageMarker(dictionary, MARKER_ID, MARKER_CELLS * pixels_per_cell, borderBits=1) > 127
    bits = np.pad(bits, pixels_per_cell, constant_values=True)
    return np.where(bits[..., None], np.array(MARKER_WHITE, np.uint8), np.array(MARKER_INK, np.uint8))


def marker_candidates(vertices: np.ndarray, side: float, ground_z: float, rng: np.random.Generator,
                      directions: int = 16) -> list[Marker]:
    """Places for the marker around the colony, none under it.

    Each direction from the footprint's centre gets three places: the paper as close as it
    goes with no vertex above it (plus a small gap), and a quarter and a half of a paper further out.
    """
    xy = np.asarray(vertices, dtype=np.float64)[:, :2]
    middle = (xy.min(axis=0) + xy.max(axis=0)) / 2.0
    paper = side * MARKER_PAPER
    gap = 0.05 * paper
    start = rng.uniform(0.0, 2.0 * np.pi)
    candidates = []
    for angle in start + 2.0 * np.pi * np.arange(directions) / directions:
        outward = np.array([np.cos(angle), np.sin(angle)])
        sideways = np.array([-outward[1], outward[0]])
        along, across = (xy - middle) @ outward, (xy - middle) @ sideways
        beside = np.abs(across) <= paper / 2 + gap
        reach = float(along[beside].max(initial=0.0))
        for extra in (0.0, 0.25 * paper, 0.5 * paper):
            centre = np.r_[middle + (reach + gap + paper / 2 + extra) * outward, ground_z]
            up = np.r_[outward, 0.0]
            candidates.append(Marker(centre=centre, side=side, right=np.cross(up, [0.0, 0.0, 1.0]), up=up))
    return candidates


def marker_visibility(camera: Camera, depth: np.ndarray, candidates: Sequence[Marker]) -> np.ndarray:
    """Whether each candidate (`MARKER_SEEN`) lies wholly in frame and in front of the coral in one view.

    Args:
        camera: the view.
        depth: the coral's z-depth in that view (0 = none).
        candidates: the marker places.

    Shape:
        depth: (H, W); returns (len(candidates),) bool.
    """
    visible = np.zeros(len(candidates), dtype=bool)
    for index, candidate in enumerate(candidates):
        pixels, z = camera.project(candidate.samples())
        inside = ((z > 0) & (pixels[:, 0] >= 1) & (pixels[:, 0] < camera.width - 1)
                  & (pixels[:, 1] >= 1) & (pixels[:, 1] < camera.height - 1))
        if not inside.all():
            continue
        column, row = np.floor(pixels).astype(int).T
        coral = depth[row, column]
        visible[index] = not ((coral > 0) & (coral < z)).any()
    return visible


def marker_pixels(camera: Camera, marker: Marker) -> np.ndarray:
    """Pixels whose centre ray meets the marker's paper (the coral in front is not considered).

    Shape:
        returns: (H, W) bool.
    """
    from coralmeter.render.raycast import camera_rays

    origin, directions = camera_rays(camera)
    directions = directions.astype(np.float64)
    with np.errstate(divide="ignore", invalid="ignore"):
        distance = (marker.centre[2] - origin[2]) / directions[:, 2]
    hit = origin + np.nan_to_num(distance)[:, None] * directions - marker.centre
    half = 0.5 * marker.side * MARKER_PAPER
    inside = (distance > 0) & (np.abs(hit @ marker.right) <= half) & (np.abs(hit @ marker.up) <= half)
    return inside.reshape(camera.height, camera.width)


# --- ground and backdrop --------------------------------------------------------------------------

@dataclass(frozen=True)
class GroundLayer:
    """A horizontal textured square.

    Attributes:
        centre: (3,) centre of the square.
        half_side: half its side, scene units.
        texture: (N, N, 3) uint8 colours; row 0 lies along +Y's far edge, column 0 along -X.
    """

    centre: np.ndarray
    half_side: float
    texture: np.ndarray


@dataclass(frozen=True)
class Scenery:
    """What the colour images show besides the coral.

    Attributes:
        background: ``RenderConfig.background``.
        colour: the render window's background colour (black, the plain colour, or the water's haze).
        ground_z: height of the ground, just below the colony's lowest point.
        origin: (3,) point of the ground below the colony's centre, centre of the dome.
        size: the colony's size (largest bounding-box side).
        zenith: reef only: the dome's colour overhead.
        layers: reef only: the ground squares, coarse first (the fine one lies on top).
        candidates: marker places still to choose from (`place_marker`).
        marker: the placed marker.
        marker_texture: its image (`aruco_image`), when colour images are rendered.
    """

    background: str
    colour: tuple[int, int, int]
    ground_z: float
    origin: np.ndarray
    size: float
    zenith: tuple[int, int, int] | None = None
    layers: tuple[GroundLayer, ...] = ()
    candidates: tuple[Marker, ...] = ()
    marker: Marker | None = None
    marker_texture: np.ndarray | None = field(default=None, repr=False)

    @property
    def reach(self) -> float:
        """Distance from ``origin`` within which everything of the scenery lies."""
        if self.background == "reef":
            return DOME * self.size
        if self.marker is not None:
            return float(np.linalg.norm(self.marker.centre - self.origin)) + self.marker.side * MARKER_PAPER
        return 0.0

    def check_cameras(self, cameras: Sequence[Camera], layout: str) -> None:
        """Refuse views from below the ground, which would see the floor in front of the colony.

        Raises:
            CoralmeterError: naming the first such view.
        """
        for index, camera in enumerate(cameras):
            if camera.position[2] <= self.ground_z:
                what = f"background {self.background!r}" if self.background == "reef" else "the marker"
                raise CoralmeterError(
                    f"{what} puts a ground at the colony's base but view {index} of layout {layout!r} looks from below "
                    "it: use layout ring or section80 with elevations above 0, or background black without a marker")

    def place_marker(self, visibility: Sequence[np.ndarray]) -> "Scenery":
        """The scenery with the candidate that the most views see whole (the first such one on a tie).

        Args:
            visibility: per view, `marker_visibility` of the candidates.
        """
        seen = np.asarray(visibility, dtype=bool).reshape(-1, len(self.candidates))
        best = int(np.argmax(seen.sum(axis=0)))
        views = tuple(int(view) for view in np.flatnonzero(seen[:, best]))
        if len(views) < min(2, len(seen)):
            log.warning("the marker is seen whole in only %d of %d views: a smaller --marker fits the frame better",
                        len(views), len(seen))
        return replace(self, candidates=(), marker=replace(self.candidates[best], views=views))


def make_scenery(background: str, marker: float, vertices: np.ndarray, pixel_size: float, rgb: bool,
                 rng: np.random.Generator) -> Scenery | None:
    """Backdrop, ground and marker candidates for one coral; None for today's black background.

    Args:
        background: ``RenderConfig.background``.
        marker: ``RenderConfig.marker`` (side, scene units; 0 = none).
        vertices: the coral's vertices.
        pixel_size: the smallest pixel footprint at the colony among the views, scene units
            (sets the ground texture's resolution).
        rgb: whether colour images will be rendered (else only the marker's place is needed).
        rng: the coral's scenery generator.

    Raises:
        MissingExtraError: for a marker without OpenCV.
    """
    if background == "black" and marker == 0:
        return None
    vertices = np.asarray(vertices, dtype=np.float64)
    low, high = vertices.min(axis=0), vertices.max(axis=0)
    size = float((high - low).max())
    ground_z = float(low[2] - 0.002 * size)
    origin = np.r_[(low[:2] + high[:2]) / 2.0, ground_z]
    if background == "uniform":
        plain = np.asarray(UNIFORM_COLOURS[rng.integers(len(UNIFORM_COLOURS))]) * rng.uniform(0.92, 1.05)
        colour = _jitter(plain, 3, rng)
    elif background == "reef":
        colour = _jitter(WATER_COLOURS[rng.integers(len(WATER_COLOURS))], 10, rng)
    else:
        colour = (0, 0, 0)
    scenery = Scenery(background=background, colour=colour, ground_z=ground_z, origin=origin, size=size)
    if background == "reef":
        zenith = tuple(int(v) for v in np.clip(np.array(colour) * rng.uniform(0.45, 1.5), 0, 255))
        scenery = replace(scenery, zenith=zenith)
        if rgb:
            scenery = replace(scenery, layers=_ground_layers(vertices, origin, size, colour, pixel_size, rng))
    if marker > 0:
        # Just above the ground squares, so the paper is drawn over them.
        candidates = marker_candidates(vertices, marker, ground_z + 0.001 * size, rng)
        scenery = replace(scenery, candidates=tuple(candidates), marker_texture=aruco_image() if rgb else None)
    return scenery


def _jitter(colour: Sequence[float], spread: int, rng: np.random.Generator) -> tuple[int, int, int]:
    values = np.clip(np.rint(np.asarray(colour, dtype=np.float64)) + rng.integers(-spread, spread + 1, size=3), 0, 255)
    return (int(values[0]), int(values[1]), int(values[2]))


def _texels(half_side: float, pixel_size: float, low: int, high: int) -> int:
    """A power of two of texels across a square of ``2 * half_side``, near one texel per pixel."""
    wanted = 2.0 * half_side / max(pixel_size, 1e-12)
    return int(np.clip(2 ** int(np.ceil(np.log2(max(wanted, 1.0)))), low, high))


def _ground_layers(vertices: np.ndarray, origin: np.ndarray, size: float, haze: tuple[int, int, int],
                   pixel_size: float, rng: np.random.Generator) -> tuple[GroundLayer, GroundLayer]:
    """The coarse and the fine ground square, both sampling one colour function of position.

    The fine square adds grain, ripples and stones, faded out towards its edge, where it shows
    exactly what the coarse square below it shows.
    """
    # Brightness varies more than hue: a channel-wise jitter as wide turns sand pink or green.
    sand, sand_b = (np.array(_jitter(SAND_COLOURS[rng.integers(len(SAND_COLOURS))], 4, rng), np.float32) / 255
                    * np.float32(rng.uniform(0.88, 1.08)) * WATER_TINT for _ in range(2))
    rubble = np.array(RUBBLE_COLOURS, np.float32)[rng.permutation(len(RUBBLE_COLOURS))[:3]] / 255 * WATER_TINT
    haze_rgb = np.array(haze, np.float32) / 255
    style = dict(
        seed=int(rng.integers(2**62)), rubble_threshold=float(rng.uniform(-0.1, 0.5)),
        ripple_length=float(rng.uniform(0.05, 0.14)), ripple_angle=float(rng.uniform(0.0, np.pi)),
        ripple_depth=float(rng.uniform(0.0, 0.08)), visibility=float(rng.uniform(3.0, 8.0)),
        light=float(rng.uniform(0.0, 2.0 * np.pi)),
    )
    shadow = _shadow_map(vertices, origin, size)
    layers = []
    for half, texels, fine in ((FAR_GROUND, _texels(FAR_GROUND * size, 8 * pixel_size, 256, 1024), False),
                               (NEAR_GROUND, _texels(NEAR_GROUND * size, pixel_size, 256, 4096), True)):
        steps = ((np.arange(texels) + 0.5) / texels * 2.0 - 1.0) * half
        texture = np.empty((texels, texels, 3), dtype=np.uint8)
        # Strips of rows keep the working arrays small; one texel more on each side gives the
        # stones' slopes their neighbours across a strip's edge.
        step = steps[1] - steps[0]
        for start in range(0, texels, GROUND_STRIP):
            ys = steps[::-1][start:start + GROUND_STRIP]
            padded = np.r_[ys[0] + step, ys, ys[-1] - step]
            colours = _ground_colours(steps, padded, fine, sand, sand_b, rubble, haze_rgb, style,
                                      shadow if fine else None)[1:-1]
            texture[start:start + len(ys)] = np.clip(np.rint(colours * 255), 0, 255)
        centre = origin + np.array([0.0, 0.0, 0.0 if fine else -0.001 * size])
        layers.append(GroundLayer(centre=centre, half_side=half * size, texture=texture))
    return layers[0], layers[1]


def _shadow_map(vertices: np.ndarray, origin: np.ndarray, size: float):
    """Soft darkening of the floor under and around the colony (light from above is blocked there).

    Returns:
        A function of ground coordinates (colony sizes from ``origin``; xs (W,), ys (H,)) giving
        (H, W) darkening in [0, 1].
    """
    from scipy.ndimage import gaussian_filter, map_coordinates

    extent, bins = 1.5, 192
    local = (vertices[:, :2] - origin[:2]) / size
    # Low parts shade the floor more sharply than the canopy far above it.
    height = (vertices[:, 2] - origin[2]) / size
    near, _, _ = np.histogram2d(local[:, 1], local[:, 0], bins=bins, range=[[-extent, extent]] * 2,
                                weights=np.exp(-height / 0.08))
    canopy, _, _ = np.histogram2d(local[:, 1], local[:, 0], bins=bins, range=[[-extent, extent]] * 2)
    texel = 2 * extent / bins
    contact = gaussian_filter(near, 0.02 / texel)
    broad = gaussian_filter(canopy, 0.12 / texel)
    darkening = (0.4 * np.clip(contact / max(np.percentile(contact[contact > 0], 90), 1e-12), 0, 1)
                 + 0.3 * np.clip(broad / max(broad.max(), 1e-12), 0, 1))
    darkening = np.clip(darkening, 0, 0.6)

    def sample(xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
        result = np.zeros((len(ys), len(xs)), dtype=np.float32)
        # Only the block over the map is interpolated: the floor further out is not darkened.
        inside_x, inside_y = np.flatnonzero(np.abs(xs) < extent), np.flatnonzero(np.abs(ys) < extent)
        if len(inside_x) and len(inside_y):
            rows = (ys[inside_y] + extent) / texel - 0.5
            columns = (xs[inside_x] + extent) / texel - 0.5
            grid_rows, grid_columns = np.meshgrid(rows, columns, indexing="ij")
            block = map_coordinates(darkening, [grid_rows, grid_columns], order=1, mode="nearest")
            result[inside_y[0]:inside_y[-1] + 1, inside_x[0]:inside_x[-1] + 1] = block
        return result

    return sample


def _broad_ground(xs: np.ndarray, ys: np.ndarray, style: dict) -> list[np.ndarray]:
    """The floor's fields that vary over 0.3 colony sizes or more, on a grid of ground coordinates.

    Returns:
        (H, W) float32 fields: shading, sand mix, rubble patches, ripple bend, ripple strength,
        and the water haze's share of red, green and blue.
    """
    seed = style["seed"]

    def fbm(cell: float, octaves: int, offset: int) -> np.ndarray:
        return _fbm(lambda c, s: grid_noise(xs, ys, c, s), cell, octaves, seed + offset)

    threshold = style["rubble_threshold"]
    fields = [1.0 + 0.08 * fbm(0.8, 2, 0), _smoothstep(-0.3, 0.3, grid_noise(xs, ys, 1.5, seed + 10)),
              _smoothstep(threshold - 0.08, threshold + 0.08, fbm(0.35, 3, 20)), 3.0 * fbm(0.3, 2, 40),
              style["ripple_depth"] * _smoothstep(-0.2, 0.3, grid_noise(xs, ys, 0.6, seed + 41))]
    # The water's haze: the floor fades into it with distance from the colony, red first (water
    # absorbs it soonest), so distant sand turns blue-green rather than grey.
    distance = np.maximum(np.hypot(xs[None, :], ys[:, None]) - 1.5, 0.0)
    complete = _smoothstep(HAZE_COMPLETE[0] - 1.5, HAZE_COMPLETE[1] - 1.5, distance)
    for reach in WATER_REACH:
        fields.append(np.maximum(1.0 - np.exp(-distance / (reach * style["visibility"])), complete))
    return fields


def _every(count: int, step: int) -> np.ndarray:
    """Every ``step``-th index of ``count``, and the last."""
    return np.unique(np.r_[np.arange(0, count, step), count - 1])


def _upsample(values: np.ndarray, rows: np.ndarray, columns: np.ndarray, height: int, width: int) -> np.ndarray:
    """Linear interpolation of values sampled at texel ``rows`` x ``columns`` back to every texel.

    Shape:
        values: (len(rows), len(columns)); returns (height, width).
    """
    def weights(samples: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        position = np.arange(count)
        after = np.clip(np.searchsorted(samples, position, side="right"), 1, len(samples) - 1)
        before = after - 1
        return before, after, ((position - samples[before]) / (samples[after] - samples[before])).astype(np.float32)

    left, right, across = weights(columns, width)
    top, bottom, down = weights(rows, height)
    spread = values[:, left] * (1.0 - across) + values[:, right] * across
    return spread[top] * (1.0 - down)[:, None] + spread[bottom] * down[:, None]


def _ground_colours(xs: np.ndarray, ys: np.ndarray, fine: bool, sand: np.ndarray, sand_b: np.ndarray,
                    rubble: np.ndarray, haze: np.ndarray, style: dict, shadow) -> np.ndarray:
    """Floor colours, 0-1, at ground coordinates in colony sizes from the colony's centre.

    Shape:
        xs: (W,); ys: (H,); returns (H, W, 3) float32.
    """
    seed = style["seed"]
    xs, ys = np.asarray(xs, np.float32), np.asarray(ys, np.float32)
    if fine:
        # The broad fields hardly change over four texels of the fine square: sampled there, interpolated between.
        rows, columns = _every(len(ys), 4), _every(len(xs), 4)
        broad = [_upsample(values, rows, columns, len(ys), len(xs))
                 for values in _broad_ground(xs[columns], ys[rows], style)]
    else:
        broad = _broad_ground(xs, ys, style)
    shade, mix, patches, bend, ripple_depth, *haze_shares = broad
    colour = [sand[k] + (sand_b[k] - sand[k]) * mix for k in range(3)]
    if fine:
        # Fine detail fades out before the square's edge, where the coarse square takes over.
        weight = 1.0 - _smoothstep(NEAR_GROUND - 0.8, NEAR_GROUND - 0.05,
                                   np.maximum(np.abs(xs)[None, :], np.abs(ys)[:, None]))
        stones = grid_noise(xs, ys, 0.035, seed + 30) + 0.5 * grid_noise(xs, ys, 0.016, seed + 31)
        body = _smoothstep(0.12, 0.2, stones)
        crevice = np.exp(-(((stones - 0.12) / 0.05) ** 2))
        # A stone's relief, lit from one side: the noise's slope along the light's direction.
        slope_y, slope_x = np.gradient(stones, ys, xs)
        relief = np.clip(0.012 * (math.cos(style["light"]) * slope_x + math.sin(style["light"]) * slope_y), -0.25, 0.25)
        pick = grid_noise(xs, ys, 0.035, seed + 32)
        stony = patches * weight
        shade *= 1.0 + stony * (relief * body - 0.35 * crevice)
        stony *= body
        across = math.cos(style["ripple_angle"]) * xs[None, :] + math.sin(style["ripple_angle"]) * ys[:, None]
        ripples = np.cos(2 * np.pi * across / style["ripple_length"] + bend)
        grain = grid_noise(xs, ys, 0.006, seed + 50)
        # Ripples come and go, and stay off the rubble.
        shade *= 1.0 + weight * (ripple_depth * (1.0 - patches) * ripples + 0.12 * grain)
        shade *= 1.0 - shadow(xs, ys)
        kind = (pick >= -0.2).astype(np.intp) + (pick >= 0.25)
        for k in range(3):
            colour[k] = colour[k] * (1.0 - stony) + rubble[:, k][kind] * stony
    return np.stack([colour[k] * shade * (1.0 - haze_shares[k]) + haze[k] * haze_shares[k] for k in range(3)], axis=-1)


def dome_colours(points: np.ndarray, origin: np.ndarray, horizon: Sequence[int], zenith: Sequence[int]) -> np.ndarray:
    """The backdrop's colour at points of the dome: the horizon's haze below the horizon, then towards the zenith.

    Shape:
        points: (N, 3); returns (N, 3) uint8.
    """
    offset = np.asarray(points, dtype=np.float64) - origin
    height = np.clip(offset[:, 2] / np.linalg.norm(offset, axis=1), 0.0, 1.0) ** 0.6
    colours = np.asarray(horizon, np.float64) + (np.asarray(zenith, np.float64) - np.asarray(horizon)) * height[:, None]
    return np.clip(np.rint(colours), 0, 255).astype(np.uint8)
