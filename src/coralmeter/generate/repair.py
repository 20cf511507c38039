"""Making imported meshes closed volumes with a ground truth one can trust.

Meshes from scanners and other generators are rarely clean volumes: Infinigen's corals are
hundreds of overlapping bodies, some open, with edges shared by three to seven faces. In
order of preference, :func:`repair` keeps a valid volume as it is; joins several closed,
overlapping bodies into their exact union (manifold3d), first closing each open body's holes
with fans of triangles; and otherwise wraps the surface watertight, the role ManifoldPlus
plays in the paper:

1. the surface is sampled densely and the samples mark the voxels of a grid whose pitch
   follows the mesh's detail;
2. the marked shell is closed across gaps of a cell or two (small holes, cracks between
   bodies), filled (every voxel the outside cannot reach is inside) and meshed
   by marching cubes, halfway between the shell and the outside, which is closed and
   manifold by construction;
3. each vertex is moved onto the nearest sample of the original surface, so the wrap follows
   the surface to within a fraction of a voxel instead of lying half a voxel outside.

A closed surface that passes through itself (a tube bent back through its own wall; bodies
welded at a few vertices; Infinigen's table and tube corals) is neither a volume nor a set of
bodies a union can take apart: its divergence volume counts the overlaps twice. It becomes its
union (:func:`resolve_crossings`): the points of nonzero winding number, counted along grid
lines, meshed by marching cubes and moved back onto the outward-facing parts of the surface;
refused when its volume differs by more than 5 % from the volume that lines cast through the
surface find inside it (walls thinner than a cell are lost or thickened on the grid); it keeps up
to four times the face budget, which thin walls on a grid need.

A wrap is refused when it cannot be right: when most of the wrapped volume lies within one
voxel of the surface (thin sheets or open shells, which a wrap inflates to a voxel's
thickness). Any result is refused when it disagrees with independent estimates of its own
volume and area (lines cast through it; the share of random points inside it, which
overlapping parts do not fool). Every result is reduced to a face budget (manifold3d's simplification),
keeping more faces, up to four times the budget, where a coarser pass would change the volume by
more than 1 % (thin walls), and the ground truth is that of the reduced mesh, the one that is rendered. A mesh with vertex colours
passes them on: each vertex of the result takes the colour of the input's nearest vertex.
"""

from __future__ import annotations

import logging
from dataclasses import asdict, dataclass

import manifold3d
import numpy as np
import trimesh
from scipy import ndimage
from scipy.spatial import cKDTree
from skimage.measure import marching_cubes

from coralmeter.errors import CoralmeterError
from coralmeter.generate.field import MAX_FACES, face_components, largest_shell, separate_touching
from coralmeter.generate.geometry import normalise, scanline_estimates, union_volume, winding_occupancy

log = logging.getLogger(__name__)

MANIFOLD_ERRORS: tuple[type[BaseException], ...] = tuple(
    error for error in (getattr(manifold3d, "ManifoldError", None),) if error is not None) or (RuntimeError,)
"""What manifold3d raises for a mesh it cannot take (newer versions raise; older ones set a status)."""

WRAP_RESOLUTIONS = (128, 384)
"""Smallest and largest wrap grid (cells along the longest side)."""
MIN_INTERIOR_SHARE = 0.5
"""A wrap whose interior (voxels more than one from the surface) is less than this share of
its volume is refused: its volume is set by the voxel size, not by the colony."""
SCANLINE_TOLERANCE = {"volume": 0.03, "surface_area": 0.05}
"""Largest relative disagreement with the independent scanline estimate of the result."""
MAX_UNION_CHANGE = 0.05
"""Largest relative change of volume that making a self-crossing surface a union on a grid may
cause, against the volume lines cast through the surface find inside it (thin walls, a few cells
thick on the grid, lose a little to marching cubes)."""
CROSSING_FACE_FACTOR = 4
"""A self-crossing surface made a union keeps this many times the face budget: marching cubes
on a fine grid gives millions of faces, and its thin walls thin when reduced much further."""
MAX_REDUCTION_CHANGE = 0.01
"""Largest relative change of volume that reducing a mesh to its face budget may cause; a thin
wall that a coarser pass would thin keeps more faces instead (up to :data:`CROSSING_FACE_FACTOR`
times the budget)."""
BODY_WRAP_RESOLUTION = 48
"""Grid cells along a broken body's longest side when it is wrapped on its own."""
MAX_CAP_SHARE = 0.05
"""Repair caps a body's holes only when the caps add at most this share to its area (larger
openings are sheets or cups, not holes; a scan's base is capped on request, ``--cap-base``)."""
MAX_DROPPED_AREA = 0.01
"""Largest share of the surface that broken loose bodies may hold and be dropped from a union."""
_SAMPLES_PER_CELL = 3.0
_PAD = 4
_CLOSING = 1
_MAX_SAMPLES = 12_000_000


@dataclass
class RepairReport:
    """What repair did to a mesh, in normalised units (bbox max side = 1)."""

    method: str
    """kept (already a volume), union (of closed bodies, open ones capped first) or wrap; "+ crossings
    resolved" when a kept or united surface that crossed itself was made its union."""
    bodies: int
    """Connected bodies of the input."""
    open_bodies: int
    """Bodies with a hole."""
    faces_in: int
    faces_out: int
    area_before: float
    """Sum of the input's triangle areas (counting hidden overlaps)."""
    volume_before: float | None
    """The input's volume when it was a closed volume (or a set of them, summed), else None."""
    volume_after: float
    area_after: float
    scanline_volume: float
    """Independent estimate of the result's volume (lines cast through it)."""
    scanline_area: float
    inside_volume: float
    """Monte-Carlo estimate of the result's volume: the share of random points of its box that
    are inside it (ray parity), which overlapping parts do not fool as they fool the other two."""
    inside_error: float | None = None
    """Standard error of ``inside_volume`` (a thin coral fills a few % of its box: a few % error)."""
    wrap_resolution: int | None = None
    interior_share: float | None = None
    """Wrap only: share of the wrapped volume more than one voxel from the surface."""
    union_volume: float | None = None
    """Crossings resolved only: the volume that lines cast through the self-crossing surface
    find inside it (overlaps once), before it was made a union on a grid."""

    def to_dict(self) -> dict:
        return asdict(self)


def _edge_stats(mesh: trimesh.Trimesh, label: np.ndarray) -> tuple[np.ndarray, int]:
    """Faces per unique edge, and how many bodies have a boundary edge (a hole)."""
    edges = mesh.edges_sorted
    keys = edges[:, 0].astype(np.int64) * len(mesh.vertices) + edges[:, 1]
    _, inverse, counts = np.unique(keys, return_inverse=True, return_counts=True)
    boundary_faces = mesh.edges_face[counts[inverse] == 1]
    return counts, len(np.unique(label[boundary_faces]))


def boundary_loops(mesh: trimesh.Trimesh) -> list[np.ndarray]:
    """Each hole's boundary as a vertex loop, in the direction of its faces' edges.

    Shape:
        returns: a list of (L,) vertex-index arrays.
    """
    edges = mesh.edges
    unique = trimesh.grouping.group_rows(mesh.edges_sorted, require_count=1)
    boundary = edges[unique]
    following = {int(a): int(b) for a, b in boundary}
    if len(following) != len(boundary):
        raise CoralmeterError("the mesh's holes share vertices (a non-manifold boundary): repair it first, e.g. in MeshLab")
    loops, seen = [], set()
    for start in following:
        if start in seen:
            continue
        loop, vertex = [], start
        while vertex not in seen:
            seen.add(vertex)
            loop.append(vertex)
            vertex = following.get(vertex, start)
        loops.append(np.asarray(loop))
    return loops


def cap_holes(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Close every hole with a fan to its centroid, wound to match the neighbouring faces."""
    loops = boundary_loops(mesh)
    vertices, faces = [mesh.vertices], [mesh.faces]
    next_index = len(mesh.vertices)
    for loop in loops:
        centre = mesh.vertices[loop].mean(axis=0)
        vertices.append(centre[None])
        # a face's boundary edge runs a -> b; the cap's face across it must run b -> a
        following = np.roll(loop, -1)
        faces.append(np.c_[following, loop, np.full(len(loop), next_index)])
        next_index += 1
    capped = trimesh.Trimesh(np.vstack(vertices), np.vstack(faces), process=True)
    log.info("capped %d holes", len(loops))
    return capped


def _to_manifold(vertices: np.ndarray, faces: np.ndarray) -> manifold3d.Manifold | None:
    """The manifold of a closed mesh whose every edge has two faces, else None.

    manifold3d accepts some meshes with edges of four faces and returns a wrong solid, so
    those are refused here, before it sees them.
    """
    edges = np.sort(np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]]), axis=1).astype(np.int64)
    _, counts = np.unique(edges[:, 0] * len(vertices) + edges[:, 1], return_counts=True)
    if len(counts) == 0 or (counts != 2).any():
        return None
    try:
        solid = manifold3d.Manifold(manifold3d.Mesh64(vert_properties=np.asarray(vertices, np.float64),
                                                      tri_verts=np.asarray(faces, np.uint32)))
    except MANIFOLD_ERRORS:  # newer manifold3d raises where older ones set a status
        return None
    return solid if solid.status() == manifold3d.Error.NoError and solid.num_tri() > 0 else None


def _from_manifold(solid: manifold3d.Manifold, max_faces: int, tolerance: float,
                   largest_only: bool = False, ceiling: int | None = None) -> trimesh.Trimesh:
    """A manifold reduced to ``max_faces`` (its largest shell only, if asked), touching vertices moved apart.

    A reduction pass that would change the volume by more than :data:`MAX_REDUCTION_CHANGE` (thin
    walls thinned) is not taken when the pass before it has at most ``ceiling`` faces (default:
    :data:`CROSSING_FACE_FACTOR` × ``max_faces``): the result then keeps more faces than asked.
    """
    ceiling = CROSSING_FACE_FACTOR * max_faces if ceiling is None else ceiling
    volume = abs(solid.volume())
    simplified = solid
    while simplified.num_tri() > max_faces:
        # each pass starts from the last one (a pass over millions of faces is the cost), so the
        # deviation stays below the sum of the tolerances: twice the last
        reduced = simplified.simplify(tolerance)
        tolerance *= 2.0
        change = abs(reduced.volume()) - volume
        if abs(change) > MAX_REDUCTION_CHANGE * volume and simplified.num_tri() <= ceiling:
            log.info("reduction stopped at %d faces (budget %d): the next pass changes the volume by %+.1f %%",
                     simplified.num_tri(), max_faces, 100 * change / volume)
            break
        simplified = reduced
    out = simplified.to_mesh64()
    vertices, faces = np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts, dtype=np.int64)
    if largest_only:
        vertices, faces = largest_shell(vertices, faces)
    vertices = separate_touching(vertices, faces, 1e-6)
    return trimesh.Trimesh(vertices, faces, process=False)


@dataclass
class _Union:
    solid: manifold3d.Manifold
    capped: int
    wrapped: int
    dropped: int
    dropped_area_share: float
    volume: float


def _union(mesh: trimesh.Trimesh, label: np.ndarray, bodies: int, max_dropped_area: float) -> _Union | None:
    """The exact union of the mesh's bodies, each open one closed by fans across its holes.

    A body that no fan closes into a manifold (its surface touches itself) is wrapped on a grid
    of its own; bodies that not even that closes are dropped when together they hold at most
    ``max_dropped_area`` of the surface; otherwise there is no union (None) and the caller
    wraps the whole mesh.
    """
    solids, capped, wrapped, dropped, dropped_area, volume = [], 0, 0, 0, 0.0, 0.0
    for body in range(bodies):
        faces = mesh.faces[label == body]
        used, inverse = np.unique(faces, return_inverse=True)
        part = trimesh.Trimesh(mesh.vertices[used], inverse.reshape(faces.shape), process=False)
        solid = None
        try:
            closed = part
            if len(boundary_loops(part)):
                closed = cap_holes(part)
                # a small hole is capped; a large one is an open sheet or cup, which a cap would fill
                if closed.area - part.area > MAX_CAP_SHARE * part.area:
                    raise CoralmeterError("hole too large to cap")
            if closed.volume < 0:
                closed.invert()
            solid = _to_manifold(closed.vertices, closed.faces)
            capped += solid is not None and closed is not part
        except CoralmeterError:
            pass
        if solid is None:
            # a small broken body (a polyp whose surface touches itself): wrapped on a grid of its own
            try:
                closed, share = wrap(part, BODY_WRAP_RESOLUTION)
                solid = _to_manifold(closed.vertices, closed.faces) if share >= MIN_INTERIOR_SHARE else None
                wrapped += solid is not None
            except CoralmeterError:
                pass
        if solid is None:
            dropped += 1
            dropped_area += float(part.area)
            continue
        solids.append(solid)
        volume += float(abs(closed.volume))
    share = dropped_area / float(mesh.area)
    if not solids or share > max_dropped_area:
        return None
    return _Union(manifold3d.Manifold.batch_boolean(solids, manifold3d.OpType.Add), capped, wrapped, dropped, share,
                  volume)


def vertex_colours_of(mesh: trimesh.Trimesh) -> np.ndarray | None:
    """The mesh's RGBA vertex colours (V, 4) uint8, or None when it has none (face colours or a texture count as none)."""
    visual = mesh.visual
    if getattr(visual, "kind", None) != "vertex":
        return None
    colours = np.asarray(visual.vertex_colors)
    if colours.shape not in ((len(mesh.vertices), 3), (len(mesh.vertices), 4)):
        return None
    if colours.shape[1] == 3:
        colours = np.c_[colours, np.full(len(colours), 255)]
    return np.ascontiguousarray(colours, dtype=np.uint8)


def nearest_vertex_colours(vertices: np.ndarray, colours: np.ndarray, points: np.ndarray) -> np.ndarray:
    """The colour of the vertex nearest each point.

    Shape:
        vertices: (V, 3); colours: (V, 4); points: (N, 3), in the vertices' frame; returns (N, 4).
    """
    _, nearest = cKDTree(vertices).query(points, workers=-1)
    return colours[nearest]


def monte_carlo_volume(mesh: trimesh.Trimesh, count: int = 200_000, seed: int = 0) -> tuple[float, float]:
    """Volume of a mesh from the share of uniform points of its bounding box inside it, and its standard error."""
    rng = np.random.default_rng(seed)
    lower, upper = mesh.bounds
    points = rng.uniform(lower, upper, size=(count, 3))
    share = float(mesh.contains(points).mean())
    box = float(np.prod(upper - lower))
    return share * box, box * float(np.sqrt(max(share * (1.0 - share), 1e-12) / count))


def wrap_resolution(mesh: trimesh.Trimesh) -> int:
    """Grid cells along the longest side for a wrap: two cells per median edge, within ``WRAP_RESOLUTIONS``."""
    median_edge = float(np.median(mesh.edges_unique_length)) / float(mesh.extents.max())
    return int(np.clip(round(0.5 / max(median_edge, 1e-9)), *WRAP_RESOLUTIONS))


def wrap(mesh: trimesh.Trimesh, resolution: int, seed: int = 0) -> tuple[trimesh.Trimesh, float]:
    """A watertight wrap of a mesh's surface (any defects) and its interior share; the grid has
    ``resolution`` cells along the mesh's longest side.

    Shape:
        returns: the wrap (closed, outward, vertices on the original surface) and the share
        of its voxels more than one voxel from the surface.

    Raises:
        CoralmeterError: when the surface encloses no volume at this resolution.
    """
    pitch = float(mesh.extents.max()) / resolution
    samples, _ = _surface_samples(mesh, pitch, seed)
    # half a cell off, so that faces on the bounding box (or any plane through a grid node)
    # fall inside one layer of cells instead of scattering over two
    lower = mesh.bounds[0] - (_PAD + 0.5) * pitch
    shape = np.ceil((mesh.bounds[1] + (_PAD + 0.5) * pitch - lower) / pitch).astype(int) + 1
    occupied = np.zeros(shape, dtype=bool)
    cells = np.floor((samples - lower) / pitch).astype(np.int64)
    occupied[cells[:, 0], cells[:, 1], cells[:, 2]] = True
    # bridges gaps of up to about two cells (small holes, cracks between bodies)
    shell = ndimage.binary_closing(occupied, structure=ndimage.generate_binary_structure(3, 3), iterations=_CLOSING)
    solid = ndimage.binary_fill_holes(shell)
    interior = solid & ~shell
    if not interior.any():
        raise CoralmeterError(f"the surface encloses no volume at the wrap's resolution ({resolution} cells): thin sheets "
                              "or open shells, which a wrap would inflate to a voxel's thickness")
    share = float(interior.sum() / solid.sum())
    # halfway between the shell's voxel centres and the outside's
    level = ndimage.gaussian_filter(np.where(solid, 1.0, 0.0).astype(np.float32), 0.5)
    return _meshed_onto(level, lower, pitch, samples), share


def _surface_samples(mesh: trimesh.Trimesh, pitch: float, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Points on a mesh's surface, ``_SAMPLES_PER_CELL`` per cell side of ``pitch`` (capped), and their faces."""
    count = int(min(_MAX_SAMPLES, mesh.area / (pitch / _SAMPLES_PER_CELL) ** 2))
    return trimesh.sample.sample_surface(mesh, max(count, 1000), seed=seed)


def _meshed_onto(level: np.ndarray, lower: np.ndarray, pitch: float, samples: np.ndarray) -> trimesh.Trimesh:
    """The largest shell of ``level``'s 0.5 surface on the grid (lower, pitch), oriented outwards,
    each vertex moved onto its nearest sample if one is within 1.5 cells."""
    vertices, faces, _, _ = marching_cubes(level, 0.5, spacing=(pitch,) * 3)
    vertices, faces = largest_shell(vertices + lower, faces)
    distance, nearest = cKDTree(samples).query(vertices, distance_upper_bound=1.5 * pitch, workers=-1)
    close = np.isfinite(distance)
    vertices[close] = samples[nearest[close]]
    surface = trimesh.Trimesh(vertices, faces, process=False)
    if surface.volume < 0:
        surface.invert()
    return surface


def _crosses(volume: float, inside_volume: float, inside_error: float) -> bool:
    """Whether a closed mesh's divergence volume disagrees with the share of points inside it:
    parts of its surface pass through each other (overlaps counted twice, or inside out)."""
    return abs(inside_volume - volume) > 3.0 * inside_error + SCANLINE_TOLERANCE["volume"] * volume


def resolve_crossings(mesh: trimesh.Trimesh, resolution: int, seed: int = 0) -> trimesh.Trimesh:
    """The union of a closed surface that passes through itself, as one manifold surface.

    A closed, consistently wound surface whose parts cross each other (a tube bent back
    through its own wall, two bodies welded at a few vertices) has a well-defined inside: the
    points of nonzero winding number. That set is found on a grid of ``resolution`` cells
    along the longest side (:func:`~coralmeter.generate.geometry.winding_occupancy`), meshed by
    marching cubes, and every vertex is moved onto the nearest sample of the original surface
    that faces the outside (a surface inside the union does not), so the result follows the
    surface to within a fraction of a cell. Sheets of no thickness (faces back to back) enclose
    nothing and are left out.

    Shape:
        returns: the union (closed, outward). A wall thinner than a cell is lost or thickened to
        a cell: compare its volume with :func:`~coralmeter.generate.geometry.union_volume` of ``mesh``.

    Raises:
        CoralmeterError: when the grid sees no inside (every part thinner than a cell).
    """
    pitch = float(mesh.extents.max()) / resolution
    # half a cell off the vertices, so that lines through the nodes miss the triangles' edges
    lower = mesh.bounds[0] - (_PAD + 0.5) * pitch + 0.37 * pitch
    shape = tuple(int(n) for n in np.ceil((mesh.bounds[1] + _PAD * pitch - lower) / pitch).astype(int) + 1)
    inside = winding_occupancy(mesh, lower, pitch, shape)
    if not inside.any():
        raise CoralmeterError(f"the surface encloses no volume at {resolution} cells: its parts are thinner than a cell")
    level = ndimage.gaussian_filter(inside.astype(np.float32), 0.35)
    samples, face = _surface_samples(mesh, pitch, seed)
    # a sample faces the outside when a cell beyond it along its normal is outside the union
    beyond = (samples + pitch * mesh.face_normals[face] - lower) / pitch
    outer = ndimage.map_coordinates(level, beyond.T, order=1, mode="constant", cval=0.0) < 0.5
    return _meshed_onto(level, lower, pitch, samples[outer])


def repair(mesh: trimesh.Trimesh, max_faces: int = MAX_FACES, resolution: int | None = None,
           allow_repair: bool = True, max_dropped_area: float = MAX_DROPPED_AREA) -> tuple[trimesh.Trimesh, RepairReport]:
    """A normalised closed volume from ``mesh`` (normalised here), with what was done.

    Args:
        mesh: any triangle mesh (vertices merged, degenerate faces removed); its vertex colours,
            if any, are carried over (:func:`nearest_vertex_colours`), else the result has none.
        max_faces: face budget of the result (the union of a self-crossing surface keeps
            :data:`CROSSING_FACE_FACTOR` times as many).
        resolution: wrap grid cells along the longest side (default: from the mesh's detail).
        allow_repair: when False, a mesh that is not one closed volume is refused (only the
            face budget is applied).
        max_dropped_area: the largest share of the surface that broken loose bodies (ones that
            neither a cap nor a wrap of their own closes) may hold and be left out of the union.
            A user's mesh keeps :data:`MAX_DROPPED_AREA`; a generated coral, whose ground truth is
            that of the mesh rendered, may leave out more (``generate.infinigen``).

    Raises:
        CoralmeterError: for a mesh that no step makes a trustworthy volume, with the reason.
    """
    mesh = normalise(mesh.copy())
    label, bodies = face_components(len(mesh.vertices), mesh.faces)
    counts, open_bodies = _edge_stats(mesh, label)
    area_before = float(mesh.area)
    faces_in = len(mesh.faces)
    closed_manifold = open_bodies == 0 and counts.max(initial=2) == 2
    volume_before = None
    method, share, used_resolution = "kept", None, None
    tolerance = 2e-4  # of the longest side
    if closed_manifold and bodies == 1 and mesh.is_volume:
        volume_before = float(mesh.volume)
        solid = _to_manifold(mesh.vertices, mesh.faces)
        result = _from_manifold(solid, max_faces, tolerance) if solid is not None and faces_in > max_faces else mesh
    elif not allow_repair:
        raise CoralmeterError(f"the mesh is not one closed volume ({bodies} bodies, {open_bodies} open, "
                              f"{int((counts > 2).sum())} edges shared by more than two faces)")
    else:
        union = _union(mesh, label, bodies, max_dropped_area)
        if union is not None:
            notes = [f"{union.capped} bodies capped"] * bool(union.capped) + [
                f"{union.wrapped} bodies wrapped"] * bool(union.wrapped) + [
                f"{union.dropped} broken bodies dropped, {100 * union.dropped_area_share:.2f} % of the area"] * bool(union.dropped)
            method = "union" + (f" ({'; '.join(notes)})" if notes else "")
            volume_before = union.volume
            result = _from_manifold(union.solid, max_faces, tolerance)
        else:
            method, used_resolution = "wrap", resolution or wrap_resolution(mesh)
            wrapped, share = wrap(mesh, used_resolution)
            if share < MIN_INTERIOR_SHARE:
                raise CoralmeterError(
                    f"a watertight wrap would be mostly shell ({100 * share:.0f} % of its volume is interior at "
                    f"{used_resolution} cells): thin sheets or open shells inflate to a voxel's thickness, so its volume "
                    "would be wrong; close the mesh (e.g. ManifoldPlus, MeshLab) and import again")
            solid = _to_manifold(wrapped.vertices, wrapped.faces)
            if solid is None:
                raise CoralmeterError("the watertight wrap is not a manifold (internal error): report the mesh")
            result = _from_manifold(solid, max_faces, tolerance, largest_only=True)
    colours = vertex_colours_of(mesh)
    if colours is not None and result is not mesh:
        # before the result's own normalisation, while both are in the input's (normalised) frame:
        # the result's box differs from the input's when bodies or stray shells were dropped
        result.visual.vertex_colors = nearest_vertex_colours(mesh.vertices, colours, result.vertices)
    result = normalise(result)
    volume, area = float(result.volume), float(result.area)
    inside_volume, inside_error = monte_carlo_volume(result)
    union_estimate = None
    if not method.startswith("wrap") and _crosses(volume, inside_volume, inside_error):
        # a closed surface that passes through itself (parts of one body, or bodies the union
        # could not take apart): its union, on a grid (a wrap that crosses itself is refused below)
        crossed = result
        expected = union_volume(crossed)
        # the mesh's detail sets the grid; a finer one when walls thinner than its cells would
        # change the volume
        for used_resolution in sorted({wrap_resolution(mesh), WRAP_RESOLUTIONS[1]}):
            resolved = resolve_crossings(crossed, used_resolution)
            if abs(resolved.volume - expected) <= MAX_UNION_CHANGE * expected:
                break
        else:
            raise CoralmeterError(
                f"the mesh's surface crosses itself, and its union at {used_resolution} cells has volume "
                f"{resolved.volume:.4g} where lines cast through the surface find {expected:.4g} (walls thinner than a "
                "cell); repair it by hand (e.g. a boolean union in Blender or MeshLab) and import again")
        solid = _to_manifold(resolved.vertices, resolved.faces)
        if solid is None:
            raise CoralmeterError("the union of the self-crossing surface is not a manifold (internal error): report the mesh")
        result = _from_manifold(solid, CROSSING_FACE_FACTOR * max_faces, tolerance, largest_only=True,
                                ceiling=CROSSING_FACE_FACTOR * max_faces)
        if colours is not None:
            result.visual.vertex_colors = nearest_vertex_colours(
                crossed.vertices, np.asarray(crossed.visual.vertex_colors), result.vertices)
        scale = 1.0 / float(result.extents.max())
        result = normalise(result)
        union_estimate = expected * scale ** 3
        method += " + crossings resolved"
        volume, area = float(result.volume), float(result.area)
        inside_volume, inside_error = monte_carlo_volume(result)
    scan_volume, scan_area = scanline_estimates(result, directions=24, lines=160)
    if union_estimate is not None and abs(volume - union_estimate) > MAX_UNION_CHANGE * union_estimate:
        raise CoralmeterError(f"after repair ({method}) the mesh's volume {volume:.4g} differs from the {union_estimate:.4g} "
                              f"that lines cast through the self-crossing surface find inside it (reduced to "
                              f"{CROSSING_FACE_FACTOR * max_faces} "
                              "faces, its thin walls thinned); repair it by hand (e.g. a boolean union in Blender or "
                              "MeshLab) and import again")
    if _crosses(volume, inside_volume, inside_error):
        raise CoralmeterError(f"after repair ({method}) the mesh's volume {volume:.4g} disagrees with the volume of the "
                              f"points inside it ({inside_volume:.4g}): parts of it overlap or cross; repair it by hand "
                              "(e.g. a boolean union in Blender or MeshLab) and import again")
    report = RepairReport(method=method, bodies=bodies, open_bodies=open_bodies, faces_in=faces_in,
                          faces_out=len(result.faces), area_before=area_before, volume_before=volume_before,
                          volume_after=volume, area_after=area, scanline_volume=scan_volume, scanline_area=scan_area,
                          inside_volume=inside_volume, inside_error=inside_error,
                          wrap_resolution=used_resolution, interior_share=share, union_volume=union_estimate)
    for name, value, estimate in (("volume", volume, scan_volume), ("surface_area", area, scan_area)):
        if abs(value - estimate) > SCANLINE_TOLERANCE[name] * estimate:
            raise CoralmeterError(f"after repair ({method}) the mesh's {name} {value:.4g} disagrees with an independent "
                                  f"estimate {estimate:.4g}: its surface crosses itself; repair it by hand and import again")
    log.info("repair: %s of %d bodies (%d open), %d -> %d faces, volume %s -> %.4g, area %.4g -> %.4g", method, bodies,
             open_bodies, faces_in, len(result.faces), volume_before, volume, area_before, area)
    return result, report
