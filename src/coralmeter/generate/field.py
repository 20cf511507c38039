"""Implicit fields on a regular grid, and their watertight meshing.

A coral is built as a signed field (negative inside) sampled on a grid that just encloses
it: primitives are added block by block (each touches only the voxels near it, which keeps a
coral to a second or two), surface detail is added as a displacement in a narrow band around
the zero level, and the zero level is meshed with marching cubes. The grid is padded with
outside values, so the surface is closed: the marching-cubes mesh is a closed 2-manifold; its largest shell is kept,
and manifold3d checks it and simplifies it without changing its topology.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import manifold3d
import numpy as np
import trimesh
from scipy import ndimage, sparse
from scipy.sparse import csgraph
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

MAX_FACES = 150_000
"""Meshes are simplified until they have at most this many triangles."""

PAD_CELLS = 3
"""Outside cells around the coral, so that every surface closes inside the grid."""

Distance = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]
"""A signed distance of broadcastable x, y, z coordinate arrays (negative inside)."""


@dataclass(frozen=True)
class Grid:
    """A regular grid of cubic cells.

    Attributes:
        origin: coordinates of voxel (0, 0, 0), shape (3,).
        spacing: the cell side, in scene units.
        shape: voxels along x, y, z.
    """

    origin: np.ndarray
    spacing: float
    shape: tuple[int, int, int]

    @classmethod
    def around(cls, lower: np.ndarray, upper: np.ndarray, resolution: int) -> "Grid":
        """The grid with ``resolution`` cells along the longest side of the box [lower, upper], padded."""
        lower, upper = np.asarray(lower, float), np.asarray(upper, float)
        spacing = float((upper - lower).max()) / resolution
        shape = np.ceil((upper - lower) / spacing).astype(int) + 1 + 2 * PAD_CELLS
        return cls(lower - PAD_CELLS * spacing, spacing, tuple(int(n) for n in shape))

    def axes(self, lower: np.ndarray, upper: np.ndarray) -> tuple[tuple[slice, ...], tuple[np.ndarray, ...]]:
        """The voxels inside the box [lower, upper]: their slices and broadcastable x, y, z coordinates."""
        start = np.clip(np.floor((np.asarray(lower) - self.origin) / self.spacing).astype(int), 0, self.shape)
        stop = np.clip(np.ceil((np.asarray(upper) - self.origin) / self.spacing).astype(int) + 1, 0, self.shape)
        slices = tuple(slice(int(a), int(b)) for a, b in zip(start, stop))
        coords = []
        for axis, (a, b) in enumerate(zip(start, stop)):
            values = (self.origin[axis] + self.spacing * np.arange(a, b)).astype(np.float32)
            view = [1, 1, 1]
            view[axis] = -1
            coords.append(values.reshape(view))
        return slices, tuple(coords)

    def points(self, index: tuple[np.ndarray, ...]) -> np.ndarray:
        """Coordinates of the voxels with integer ``index`` arrays, shape (N, 3)."""
        return self.origin + self.spacing * np.stack(index, axis=1)


class Field:
    """A signed field on a grid, built by smooth unions of primitives.

    Outside the blocks of all primitives the field holds ``far``, a positive value beyond the
    reach of the blends and of the later displacement, so that a union only needs to compute
    a primitive's distance on the voxels within ``far`` of it.
    """

    def __init__(self, grid: Grid, blend: float, amplitude: float):
        """
        Args:
            grid: where the field is sampled.
            blend: size of the fillet where two primitives meet (polynomial smooth minimum).
            amplitude: the largest displacement that will be added by ``displace``.
        """
        self.grid = grid
        self.blend = blend
        self.amplitude = amplitude
        self.far = blend + amplitude + 2.0 * grid.spacing
        self.values = np.full(grid.shape, self.far, dtype=np.float32)

    def union(self, lower: np.ndarray, upper: np.ndarray, distance: Distance) -> None:
        """Smoothly unite the solid ``distance < 0``, which lies inside the box [lower, upper]."""
        slices, (x, y, z) = self.grid.axes(np.asarray(lower) - self.far, np.asarray(upper) + self.far)
        if any(s.stop <= s.start for s in slices):
            return
        self.values[slices] = smooth_min(self.values[slices], distance(x, y, z), self.blend)

    def union_tube(self, centres: np.ndarray, radii: np.ndarray) -> None:
        """Smoothly unite a tube of varying radius along the polyline ``centres``.

        The segments of one tube are joined with a hard minimum, so the tube has no bulge at
        its joints; only different tubes are blended.

        Args:
            centres: polyline vertices, shape (M, 3), M >= 2.
            radii: tube radius at each vertex, shape (M,).
        """
        margin = self.far
        lower, upper = centres.min(0) - radii.max() - margin, centres.max(0) + radii.max() + margin
        slices, _ = self.grid.axes(lower, upper)
        if any(s.stop <= s.start for s in slices):
            return
        tube = np.full(tuple(s.stop - s.start for s in slices), self.far, dtype=np.float32)
        offset = np.array([s.start for s in slices])
        for a, b, ra, rb in zip(centres[:-1], centres[1:], radii[:-1], radii[1:]):
            r = max(ra, rb)
            sub, (x, y, z) = self.grid.axes(np.minimum(a, b) - r - margin, np.maximum(a, b) + r + margin)
            local = tuple(slice(s.start - o, s.stop - o) for s, o in zip(sub, offset))
            np.minimum(tube[local], cone_distance(x, y, z, a, b, ra, rb), out=tube[local])
        self.values[slices] = smooth_min(self.values[slices], tube, self.blend)

    def intersect(self, distance: Distance) -> None:
        """Keep only the solid also inside ``distance < 0`` (hard maximum, on the whole grid)."""
        slices, (x, y, z) = self.grid.axes(self.grid.origin, self.grid.origin + self.grid.spacing * np.array(self.grid.shape))
        np.maximum(self.values, distance(x, y, z), out=self.values)

    def displace(self, displacement: Callable[[np.ndarray], np.ndarray]) -> None:
        """Add ``displacement(points)``, clipped to ±amplitude, to the field near its surface.

        Only voxels within ``amplitude`` plus two cells of the zero level are changed: further
        away the sign cannot flip, so the surface is the same as for a field displaced
        everywhere.
        """
        amplitude = self.amplitude
        band = amplitude + 2.0 * self.grid.spacing
        index = np.nonzero(np.abs(self.values) < band)
        if index[0].size == 0:
            return
        shift = np.clip(displacement(self.grid.points(index)), -amplitude, amplitude)
        self.values[index] += shift.astype(np.float32)

    def sample(self, points: np.ndarray, sigma_cells: float = 0.0) -> np.ndarray:
        """The field (optionally Gaussian-blurred by ``sigma_cells``) at ``points`` (N, 3), trilinear."""
        values = ndimage.gaussian_filter(self.values, sigma_cells) if sigma_cells > 0 else self.values
        index = ((points - self.grid.origin) / self.grid.spacing).T
        return ndimage.map_coordinates(values, index, order=1, mode="nearest")

    def mesh(self, max_faces: int = MAX_FACES) -> trimesh.Trimesh:
        """The watertight mesh of the largest solid of ``field < 0``, internal voids filled.

        Raises:
            ValueError: if the field has no inside voxel.
        """
        spacing = self.grid.spacing
        if not (self.values < 0).any():
            raise ValueError("the field has no inside voxel")
        # A value at (or within float32 rounding of) 0 puts vertices of several cube edges on
        # one grid node: triangles of near-zero area whose corners merge once saved as float32.
        # Keeping |value| >= 1 % of a cell keeps every vertex that far from the nodes.
        margin = np.float32(0.01 * spacing)
        values = np.where(np.abs(self.values) < margin, np.where(self.values < 0, -margin, margin), self.values)
        values[[0, -1], :, :] = values[:, [0, -1], :] = values[:, :, [0, -1]] = spacing
        vertices, faces, _, _ = marching_cubes(values, 0.0, spacing=(spacing,) * 3)
        vertices, faces = largest_shell(vertices + self.grid.origin, faces)
        solid = manifold3d.Manifold(manifold3d.Mesh64(vert_properties=vertices, tri_verts=faces.astype(np.uint32)))
        if solid.status() != manifold3d.Error.NoError:
            raise RuntimeError(f"marching cubes produced a non-manifold mesh ({solid.status()})")
        tolerance = 0.05 * spacing
        simplified = solid.simplify(tolerance)
        while simplified.num_tri() > max_faces:
            tolerance *= 2.0
            simplified = solid.simplify(tolerance)
        out = simplified.to_mesh64()
        # manifold3d splits vertices where two shells touched at a point; only now are those
        # specks separate shells, so pick the largest again.
        vertices, faces = largest_shell(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts, dtype=np.int64))
        # Those split copies still share a position: a reader that merges coincident vertices
        # (trimesh.load does) would make the point non-manifold again.
        vertices = separate_touching(vertices, faces, 1e-3 * spacing)
        return trimesh.Trimesh(vertices, faces, process=False)


def separate_touching(vertices: np.ndarray, faces: np.ndarray, distance: float, step: float = 0.1) -> np.ndarray:
    """Move apart vertices that lie within ``distance`` of another vertex of the mesh.

    Where a simplified surface touches itself (at a point or along an edge), the mesh has two
    vertices at each contact, one on each sheet. Each is moved ``step`` of the way towards the centroid of its own neighbours,
    into its own sheet, which opens a gap of about ``step`` of an edge length between them and
    changes volume and area by a negligible amount. Returns new vertices; faces are unchanged.
    """
    pairs = cKDTree(vertices).query_pairs(distance, output_type="ndarray")
    if len(pairs) == 0:
        return vertices
    moved = np.unique(pairs)
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    edges = edges[np.isin(edges[:, 0], moved)]
    total = np.zeros((len(vertices), 3))
    np.add.at(total, edges[:, 0], vertices[edges[:, 1]])
    count = np.bincount(edges[:, 0], minlength=len(vertices))[moved]
    out = vertices.copy()
    centroid = total[moved] / np.maximum(count, 1)[:, None]
    out[moved] += step * (centroid - vertices[moved])
    return out


def face_components(vertex_count: int, faces: np.ndarray) -> tuple[np.ndarray, int]:
    """Which connected piece (through shared vertices) each face belongs to, numbered 0…count-1.

    Shape:
        faces: (F, 3); returns: (F,) labels and their count.
    """
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]]])
    graph = sparse.coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(vertex_count,) * 2)
    _, label = csgraph.connected_components(graph, directed=False)
    used, face_label = np.unique(label[faces[:, 0]], return_inverse=True)
    return face_label.reshape(-1), len(used)


def largest_shell(vertices: np.ndarray, faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The connected shell of a closed mesh that encloses the largest volume, reindexed.

    Stray specks and internal voids are separate shells (voids enclose a negative volume), so
    keeping this one leaves a single solid with its voids filled. The largest is taken by
    absolute volume, so that a surface oriented inwards (as marching cubes sometimes gives:
    every shell's volume negative) keeps its outer shell, not its least negative speck. Done
    here with a sparse graph, because manifold3d's ``decompose`` is slow when noise leaves
    hundreds of specks.
    """
    shell, count = face_components(len(vertices), faces)
    if count == 1:
        return vertices, faces
    a, b, c = (vertices[faces[:, k]] for k in range(3))
    volume = np.bincount(shell, weights=np.einsum("ij,ij->i", a, np.cross(b, c)), minlength=count)
    keep = faces[shell == np.abs(volume).argmax()]
    used, inverse = np.unique(keep, return_inverse=True)
    return vertices[used], inverse.reshape(keep.shape)


def smooth_min(a: np.ndarray, b: np.ndarray, blend: float) -> np.ndarray:
    """Polynomial smooth minimum: exact min where |a - b| >= blend, a fillet of size ~blend/4 elsewhere."""
    h = np.clip(blend - np.abs(a - b), 0.0, None) / blend
    return (np.minimum(a, b) - 0.25 * blend * h * h).astype(np.float32)


def cone_distance(x, y, z, a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> np.ndarray:
    """Distance to a segment [a, b] with a radius varying linearly from ``ra`` to ``rb`` (rounded ends).

    The radius is taken at the closest axis point, which is exact for a cylinder and close
    enough for the gentle tapers of coral branches.
    """
    axis = b - a
    length2 = max(float(axis @ axis), 1e-12)
    px, py, pz = x - a[0], y - a[1], z - a[2]
    t = np.clip((px * axis[0] + py * axis[1] + pz * axis[2]) / length2, 0.0, 1.0)
    dx, dy, dz = px - t * axis[0], py - t * axis[1], pz - t * axis[2]
    return np.sqrt(dx * dx + dy * dy + dz * dz) - (ra + t * (rb - ra))


class WaveNoise:
    """Smooth isotropic noise as a sum of plane waves of random direction and phase.

    With a single wavelength (``spread`` = 0) the zero set of such a sum is a labyrinth of
    meanders of even width, and its high values are evenly spaced spots: the two patterns
    of meandroid brain corals and of corallite pits, from one cheap function of points.
    """

    def __init__(self, rng: np.random.Generator, wavelength: float, waves: int = 24, spread: float = 0.0, planar: bool = False):
        """
        Args:
            rng: source of the directions, phases and wavelengths.
            wavelength: the mean wavelength, in scene units.
            waves: number of plane waves summed.
            spread: relative spread of the wavelengths (0 = all equal).
            planar: waves travel in the xy plane only, so the pattern is the same at every z.
        """
        directions = rng.normal(size=(waves, 3))
        if planar:
            directions[:, 2] = 0.0
        directions /= np.linalg.norm(directions, axis=1, keepdims=True)
        frequency = 2.0 * np.pi / wavelength * (1.0 + spread * rng.uniform(-1.0, 1.0, size=waves))
        # float32 is four times faster here, and phases of a few hundred radians keep 1e-4 precision.
        self.vectors = (directions * frequency[:, None]).T.astype(np.float32)
        self.phases = rng.uniform(0.0, 2.0 * np.pi, size=waves).astype(np.float32)
        self.norm = np.float32(np.sqrt(2.0 / waves))

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Noise values of unit variance (float32) at ``points`` (N, 3)."""
        phase = points.astype(np.float32) @ self.vectors
        phase += self.phases
        return self.norm * np.cos(phase, out=phase).sum(axis=1)
