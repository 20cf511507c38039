"""Normalisation and ground truth of watertight meshes, with independent cross-checks.

The ground truth is trimesh's volume (divergence theorem over the triangles) and area (sum of
triangle areas) of the normalised mesh. ``scanline_estimates`` measures both another way —
by casting parallel lines through the mesh from many directions — so that a wrong winding,
a hole or a stray shell shows up as a disagreement instead of silently wrong labels.
"""

from __future__ import annotations

import numpy as np
import trimesh


def normalise(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Centre ``mesh``'s bounding box at the origin and scale its longest side to 1, in place.

    Returns:
        the same mesh, for chaining.
    """
    lower, upper = mesh.bounds
    scale = 1.0 / float((upper - lower).max())
    mesh.vertices = (mesh.vertices - 0.5 * (lower + upper)) * scale
    return mesh


def ground_truth(mesh: trimesh.Trimesh) -> tuple[float, float, np.ndarray]:
    """Volume, surface area and bounding-box extents (3,) of a watertight mesh."""
    return float(mesh.volume), float(mesh.area), np.asarray(mesh.extents, float)


def scanline_estimates(mesh: trimesh.Trimesh, directions: int = 48, lines: int = 300, seed: int = 0) -> tuple[float, float]:
    """Volume and area of a closed mesh from lines cast through it, independent of ``ground_truth``.

    For each direction a square grid of parallel lines (``lines`` across the mesh's bounding
    sphere, with a random sub-spacing offset) is intersected with every triangle. Along a line,
    the length inside is the sum of exit minus entry depths, so the volume is the spacing²
    times the sum over lines. By the Cauchy–Crofton formula, the area is twice the mean over
    directions of the number of crossings times spacing², since the mean of |n·u| over
    directions u is 1/2.

    Args:
        mesh: a closed, consistently outward-wound mesh.
        directions: number of line directions (a Fibonacci half-sphere, randomly rotated).
        lines: lines per side of each direction's grid.
        seed: seed of the rotation and offsets.

    Returns:
        (volume, area) estimates.
    """
    rng = np.random.default_rng(seed)
    centre = mesh.bounds.mean(axis=0)
    vertices = np.asarray(mesh.vertices, float) - centre
    radius = float(np.linalg.norm(vertices, axis=1).max())
    spacing = 2.0 * radius / lines
    rotation = _random_rotation(rng)
    volumes, crossings = [], []
    for direction in _half_sphere(directions) @ rotation.T:
        basis = _frame(direction)
        offset = rng.uniform(0.0, 1.0, size=2)
        volume, count = _cast(vertices @ basis.T, np.asarray(mesh.faces), spacing, radius, offset)
        volumes.append(volume)
        crossings.append(count)
    return float(np.mean(volumes)), float(2.0 * spacing * spacing * np.mean(crossings))


def _cast(vertices: np.ndarray, faces: np.ndarray, spacing: float, radius: float, offset: np.ndarray) -> tuple[float, int]:
    """Intersect lines parallel to +Z at x, y = -radius + (i + offset) * spacing with the triangles.

    Returns:
        (spacing² × Σ signed exit/entry depth, number of crossings).
    """
    _, _, depth, exits = line_crossings(vertices[faces], -radius + offset * spacing, spacing)
    return float(spacing * spacing * np.sum(np.where(exits, depth, -depth))), len(depth)


def line_crossings(triangles: np.ndarray, origin: np.ndarray, spacing: float
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Where lines parallel to +Z at (x, y) = origin + (i, j) * spacing cross the triangles.

    A line through a triangle's edge or corner exactly is missed (the lines are offset from
    the vertices in practice).

    Shape:
        triangles: (F, 3, 3).
        returns: i, j (line indices, may be negative), z of the crossing and whether the
        triangle faces +Z (an exit from an outward-wound solid), each (H,).
    """
    xy = triangles[:, :, :2]
    start = np.ceil((xy.min(axis=1) - origin) / spacing).astype(np.int64)
    stop = np.floor((xy.max(axis=1) - origin) / spacing).astype(np.int64)
    size = np.clip(stop - start + 1, 0, None)
    counts = size[:, 0] * size[:, 1]
    owner = np.repeat(np.arange(len(triangles)), counts)
    rank = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    i = start[owner, 0] + rank % np.maximum(size[owner, 0], 1)
    j = start[owner, 1] + rank // np.maximum(size[owner, 0], 1)
    px = origin[0] + i * spacing
    py = origin[1] + j * spacing
    a, b, c = (triangles[owner, k] for k in range(3))
    # Edge functions: all three share the sign of the triangle's projected area when the line
    # passes inside it; that sign says whether the triangle faces +Z (an exit) or -Z (an entry).
    w0 = (b[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (b[:, 1] - py)
    w1 = (c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)
    w2 = (a[:, 0] - px) * (b[:, 1] - py) - (b[:, 0] - px) * (a[:, 1] - py)
    total = w0 + w1 + w2
    hit = ((w0 > 0) & (w1 > 0) & (w2 > 0)) | ((w0 < 0) & (w1 < 0) & (w2 < 0))
    depth = (w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2])[hit] / total[hit]
    return i[hit], j[hit], depth, total[hit] > 0


def union_volume(mesh: trimesh.Trimesh, directions: int = 3, lines: int = 512, seed: int = 0) -> float:
    """Volume of the points of nonzero winding number of a closed mesh that may cross itself.

    Along each of ``lines``² parallel lines (as in :func:`scanline_estimates`), the crossings
    are sorted and counted (entries +1, exits -1); the length where the count is not zero is
    inside. Overlaps count once, as in a boolean union, and a wall thinner than any grid is
    measured at its true share of the lines, so this checks a union made on a grid.
    """
    rng = np.random.default_rng(seed)
    centre = mesh.bounds.mean(axis=0)
    vertices = np.asarray(mesh.vertices, float) - centre
    radius = float(np.linalg.norm(vertices, axis=1).max())
    spacing = 2.0 * radius / lines
    volumes = []
    for direction in _half_sphere(directions) @ _random_rotation(rng).T:
        projected = (vertices @ _frame(direction).T)[np.asarray(mesh.faces)]
        i, j, depth, exits = line_crossings(projected, -radius + rng.uniform(0.0, 1.0, size=2) * spacing, spacing)
        line = (i - i.min(initial=0)) * (lines + 2) + (j - j.min(initial=0))
        order = np.lexsort((depth, line))
        line, depth, step = line[order], depth[order], np.where(exits[order], -1, 1)
        count = np.cumsum(step)
        # the count after each crossing, within its line (each line starts from zero)
        first = np.r_[True, line[1:] != line[:-1]]
        count -= np.repeat(count[first] - step[first], np.diff(np.r_[np.flatnonzero(first), len(line)]))
        within = (line[1:] == line[:-1]) & (count[:-1] != 0)
        volumes.append(spacing * spacing * float(np.sum((depth[1:] - depth[:-1])[within])))
    return float(np.mean(volumes))


def winding_occupancy(mesh: trimesh.Trimesh, lower: np.ndarray, pitch: float, shape: tuple[int, int, int]) -> np.ndarray:
    """Which nodes lower + (i, j, k) * pitch of a grid lie inside a closed mesh that may cross itself.

    A node is inside when its winding number is not zero (the nonzero rule): where parts of the
    surface pass through each other, the solid is their union, as a boolean union would make it;
    a body turned inside out (winding -1) is a body, a void inside a body (1 - 1) is a void.
    The winding number is counted along lines parallel to +Z through the nodes (entries +1, exits
    -1). A line that slips through a gap between triangles does not close (its count does not
    return to zero); it takes its neighbours' occupancy instead.

    Shape:
        returns: bool (shape).
    """
    triangles = np.asarray(mesh.vertices, float)[np.asarray(mesh.faces)]
    i, j, depth, exits = line_crossings(triangles, np.asarray(lower[:2], float), pitch)
    k = np.ceil((depth - lower[2]) / pitch).astype(np.int64)
    keep = (i >= 0) & (i < shape[0]) & (j >= 0) & (j < shape[1])
    step = np.zeros(shape, dtype=np.int16)
    np.add.at(step, (i[keep], j[keep], np.clip(k[keep], 0, shape[2] - 1)), np.where(exits[keep], -1, 1).astype(np.int16))
    winding = np.cumsum(step, axis=2, dtype=np.int16)
    inside = winding != 0
    leaky = winding[:, :, -1] != 0
    if leaky.any():
        beside = np.zeros(shape, dtype=np.int16)
        closed = ~leaky
        for shift in ((1, 0), (-1, 0), (0, 1), (0, -1)):
            beside += np.roll(inside & closed[:, :, None], shift, axis=(0, 1))
        inside[leaky] = beside[leaky] >= 2
    return inside


def _half_sphere(count: int) -> np.ndarray:
    """``count`` nearly uniform unit vectors with z > 0 (a Fibonacci lattice), shape (count, 3)."""
    index = np.arange(count) + 0.5
    z = 1.0 - index / count
    angle = np.pi * (3.0 - np.sqrt(5.0)) * index
    r = np.sqrt(1.0 - z * z)
    return np.stack([r * np.cos(angle), r * np.sin(angle), z], axis=1)


def _frame(direction: np.ndarray) -> np.ndarray:
    """A rotation matrix whose third row is ``direction``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(direction[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    first = np.cross(direction, helper)
    first /= np.linalg.norm(first)
    return np.stack([first, np.cross(direction, first), direction])


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    return q * np.sign(np.diag(r))
