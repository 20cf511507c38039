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
    triangles = vertices[faces]
    xy = triangles[:, :, :2]
    start = np.ceil((xy.min(axis=1) + radius) / spacing - offset).astype(np.int64)
    stop = np.floor((xy.max(axis=1) + radius) / spacing - offset).astype(np.int64)
    size = np.clip(stop - start + 1, 0, None)
    counts = size[:, 0] * size[:, 1]
    owner = np.repeat(np.arange(len(faces)), counts)
    rank = np.arange(counts.sum()) - np.repeat(np.cumsum(counts) - counts, counts)
    i = start[owner, 0] + rank % np.maximum(size[owner, 0], 1)
    j = start[owner, 1] + rank // np.maximum(size[owner, 0], 1)
    px = -radius + (i + offset[0]) * spacing
    py = -radius + (j + offset[1]) * spacing
    a, b, c = (triangles[owner, k] for k in range(3))
    # Edge functions: all three share the sign of the triangle's projected area when the line
    # passes inside it; that sign says whether the triangle faces +Z (an exit) or -Z (an entry).
    w0 = (b[:, 0] - px) * (c[:, 1] - py) - (c[:, 0] - px) * (b[:, 1] - py)
    w1 = (c[:, 0] - px) * (a[:, 1] - py) - (a[:, 0] - px) * (c[:, 1] - py)
    w2 = (a[:, 0] - px) * (b[:, 1] - py) - (b[:, 0] - px) * (a[:, 1] - py)
    total = w0 + w1 + w2
    hit = ((w0 > 0) & (w1 > 0) & (w2 > 0)) | ((w0 < 0) & (w1 < 0) & (w2 < 0))
    depth = (w0 * a[:, 2] + w1 * b[:, 2] + w2 * c[:, 2])[hit] / total[hit]
    return float(spacing * spacing * np.sum(np.sign(total[hit]) * depth)), int(hit.sum())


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
