"""``coralmeter import-mesh``: user meshes (scans, other generators) as dataset corals.

A scan of a colony on its substrate is open where it meets the rock. ``cap_base`` closes
each boundary loop with a fan of triangles to the loop's centroid, which for a colony's
base ring is a good stand-in for the attachment surface. Any mesh that is still not a closed
volume is repaired (:mod:`coralmeter.generate.repair`: union of overlapping bodies, open
bodies capped, or a watertight wrap); one that no repair makes trustworthy is refused with
the reason rather than given a wrong ground truth.
"""

from __future__ import annotations

import hashlib
import logging
from pathlib import Path

import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.generate.dataset import coral_record
from coralmeter.generate.repair import MAX_FACES, boundary_loops, cap_holes, repair
from coralmeter.io.atomic import atomic_path, write_json
from coralmeter.io.dataset import CoralRecord, Dataset

log = logging.getLogger(__name__)

IMPORTED_MORPHOLOGY = "imported"


def prepare_mesh(path: str | Path, cap_base: bool = False, repair_mesh: bool = True,
                 max_faces: int = MAX_FACES) -> tuple[trimesh.Trimesh, dict]:
    """Load, optionally cap, repair, check and normalise a mesh; also return what was done to it.

    Args:
        path: an OBJ, PLY, STL, OFF, GLB or GLTF file (a scene's meshes are joined).
        cap_base: first close every hole with a fan (a scan open where it meets the substrate).
        repair_mesh: make a mesh that is not a closed volume one (:func:`coralmeter.generate.repair.repair`);
            False refuses such a mesh.
        max_faces: face budget of the result (larger meshes are simplified).

    Returns:
        the normalised watertight mesh and a dict with the original extent (``scale``, in the
        file's units), the original ``surface_area_open`` (file units²), the number of holes
        capped and the repair report (normalised units).
    """
    path = Path(path)
    if not path.is_file():
        raise CoralmeterError(f"{path} does not exist: give an OBJ, PLY, STL, OFF, GLB or GLTF mesh file")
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
    if cap_base and not mesh.is_watertight:
        info["holes_capped"] = len(boundary_loops(mesh))
        mesh = cap_holes(mesh)
    if mesh.is_watertight:
        trimesh.repair.fix_normals(mesh, multibody=True)
    hint = "" if repair_mesh else ": drop --no-repair to repair it, or pass --cap-base to close the base of a scan"
    try:
        mesh, report = repair(mesh, max_faces=max_faces, allow_repair=repair_mesh)
    except CoralmeterError as error:
        # Merging coincident vertices and dropping the zero-area faces between them (slivers
        # along a T-junction, as booleans leave them) can open a surface that is closed as
        # written; a thin one then has no repair. Taken as written, it needs none.
        written = None if mesh.is_watertight else _closed_as_written(path)
        if written is None:
            raise CoralmeterError(f"{path}: {error}{hint}") from error
        log.info("%s: merging its coincident vertices opened it (%s); taken as written, it is closed", path, error)
        info["holes_capped"], info["taken_as_written"] = 0, True
        try:
            mesh, report = repair(written, max_faces=max_faces, allow_repair=repair_mesh)
        except CoralmeterError as again:
            raise CoralmeterError(f"{path}: {again}{hint}") from again
    info["repair"] = report.to_dict()
    return mesh, info


def _closed_as_written(path: Path) -> trimesh.Trimesh | None:
    """The file's mesh without merging or dropping anything, when that is a closed volume (else None)."""
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception:  # read once already: a second failure means nothing more to try
        return None
    return mesh if len(mesh.faces) and mesh.is_volume else None


def import_meshes(paths: list[str | Path], dataset_root: str | Path, cap_base: bool = False,
                  split: str = "test", repair_mesh: bool = True) -> list[CoralRecord]:
    """Add meshes to a dataset (created if missing) as corals with their ground truth.

    Ids are ``import_<name>_<hash>``; importing the same file again replaces its coral. What
    repair did is kept in ``corals/<id>/import.json``.
    """
    dataset = Dataset(dataset_root)
    existing = dataset.records() if dataset.exists() else []
    added = []
    for path in paths:
        mesh, info = prepare_mesh(path, cap_base, repair_mesh)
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
