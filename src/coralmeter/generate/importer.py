"""``coralmeter import-mesh``: user meshes (scans, other generators) as dataset corals.

A scan of a colony on its substrate is open where it meets the rock. ``cap_base`` closes
each boundary loop with a fan of triangles to the loop's centroid, which for a colony's
base ring is a good stand-in for the attachment surface. The result must be a closed,
consistently wound volume (``trimesh.is_volume``); a mesh that is not, even after capping,
is refused with a message rather than given a wrong ground truth.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import numpy as np
import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.generate.dataset import coral_record
from coralmeter.generate.geometry import normalise
from coralmeter.io.atomic import atomic_path, write_json
from coralmeter.io.dataset import CoralRecord, Dataset

log = logging.getLogger(__name__)

IMPORTED_MORPHOLOGY = "imported"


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


def prepare_mesh(path: str | Path, cap_base: bool = False) -> tuple[trimesh.Trimesh, dict]:
    """Load, optionally cap, check and normalise a mesh; also return what was done to it.

    Returns:
        the normalised watertight mesh and a dict with the original extent (``scale``, in the
        file's units), the original ``surface_area_open`` (before capping, file units²) and
        the number of holes capped.
    """
    path = Path(path)
    if not path.is_file():
        raise CoralmeterError(f"{path} does not exist: give an OBJ, PLY, STL or OFF mesh file")
    try:
        mesh = trimesh.load(path, force="mesh", process=True)
    except Exception as error:  # trimesh raises many types for unreadable files
        raise CoralmeterError(f"cannot read {path} as a mesh ({type(error).__name__}): export it as PLY, OBJ or STL")
    if len(mesh.vertices) == 0:
        raise CoralmeterError(f"{path} holds no mesh (no vertices, no faces): export the colony as PLY, OBJ or STL")
    if len(mesh.faces) == 0:
        raise CoralmeterError(f"{path} has no faces: a point cloud cannot be imported as a mesh")
    mesh.merge_vertices()
    mesh.update_faces(mesh.nondegenerate_faces())
    if len(mesh.faces) == 0:
        raise CoralmeterError(f"{path}: every face is degenerate (zero area): the mesh has no surface to import")
    info = {"file": path.name, "scale": float(mesh.extents.max()), "surface_area_open": float(mesh.area), "holes_capped": 0}
    if not mesh.is_watertight:
        if not cap_base:
            raise CoralmeterError(f"{path} is open (not watertight): pass --cap-base to close the base of a scan")
        info["holes_capped"] = len(boundary_loops(mesh))
        mesh = cap_holes(mesh)
    trimesh.repair.fix_normals(mesh, multibody=True)
    if not mesh.is_volume:
        raise CoralmeterError(f"{path} is not a closed volume even after capping: repair it (e.g. ManifoldPlus) and import again")
    return normalise(mesh), info


def import_meshes(paths: list[str | Path], dataset_root: str | Path, cap_base: bool = False,
                  split: str = "test") -> list[CoralRecord]:
    """Add meshes to a dataset (created if missing) as corals with their ground truth.

    Ids are ``import_<name>_<hash>``; importing the same file again replaces its coral.
    """
    dataset = Dataset(dataset_root)
    existing = dataset.records() if dataset.exists() else []
    added = []
    for path in paths:
        mesh, info = prepare_mesh(path, cap_base)
        digest = hashlib.sha1(Path(path).read_bytes()).hexdigest()[:8]
        coral_id = f"import_{Path(path).stem}_{digest}"
        with atomic_path(dataset.mesh_path(coral_id)) as tmp:
            mesh.export(tmp)
        write_json(dataset.coral_dir(coral_id) / "import.json", info)
        reloaded = trimesh.load(dataset.mesh_path(coral_id), force="mesh", process=False)
        added.append(coral_record(reloaded, coral_id, IMPORTED_MORPHOLOGY, 0, split, f"import:{Path(path).name}"))
    replaced = {r.id for r in added}
    dataset.write_records([r for r in existing if r.id not in replaced] + added)
    if not dataset.json_path.is_file():
        dataset.write_info({"generator": {"generator": "import"}})
    return added
