from pathlib import Path

import numpy as np
import pytest
import trimesh

from coralmeter.cli import main
from coralmeter.errors import CoralmeterError
from coralmeter.generate.geometry import scanline_estimates
from coralmeter.generate.importer import prepare_mesh
from coralmeter.io.dataset import Dataset

SCANS = Path(__file__).resolve().parents[3] / "shared" / "data" / "real_scans"


def _open_box(tmp_path):
    box = trimesh.creation.box((2.0, 1.0, 1.0))
    bottom = np.where(box.triangles_center[:, 2] < -0.49)[0]
    box.update_faces(np.setdiff1d(np.arange(len(box.faces)), bottom))
    path = tmp_path / "open_box.ply"
    box.export(path)
    return path


def test_capping_an_open_box_restores_its_volume(tmp_path):
    mesh, info = prepare_mesh(_open_box(tmp_path), cap_base=True)
    assert mesh.is_volume and info["holes_capped"] == 1
    assert mesh.volume == pytest.approx(0.5 * 0.5 * 1.0)  # 2 x 1 x 1 scaled by 1/2
    assert mesh.extents.max() == pytest.approx(1.0)
    assert info["scale"] == pytest.approx(2.0)


def test_a_mesh_open_at_its_base_needs_cap_base(tmp_path):
    with pytest.raises(CoralmeterError, match="encloses no volume"):
        prepare_mesh(_open_box(tmp_path))
    with pytest.raises(CoralmeterError, match="drop --no-repair.*--cap-base"):
        prepare_mesh(_open_box(tmp_path), repair_mesh=False)


def test_missing_file_is_a_user_error(tmp_path):
    with pytest.raises(CoralmeterError, match="does not exist"):
        prepare_mesh(tmp_path / "none.ply")


@pytest.mark.skipif(not SCANS.is_dir(), reason="shared real scans not present")
@pytest.mark.parametrize("name", ["habtools_mcap_open.ply", "habtools_mcap2_open.ply"])
def test_real_scans_become_closed_volumes(name):
    mesh, info = prepare_mesh(SCANS / name, cap_base=True)
    assert mesh.is_volume and info["holes_capped"] >= 1
    volume, area = scanline_estimates(mesh, directions=24, lines=200)
    assert volume == pytest.approx(mesh.volume, rel=0.02)
    assert info["surface_area_open"] == pytest.approx({"habtools_mcap_open.ply": 0.2698,
                                                       "habtools_mcap2_open.ply": 0.2835}[name], rel=1e-3)


def test_import_adds_rows_and_is_idempotent(tmp_path, capsys):
    path = _open_box(tmp_path)
    root = tmp_path / "dataset"
    assert main(["import-mesh", str(path), "--dataset", str(root), "--cap-base"]) == 0
    assert main(["import-mesh", str(path), "--dataset", str(root), "--cap-base"]) == 0
    records = Dataset(root).records()
    assert len(records) == 1 and records[0].split == "test" and records[0].source == "import:open_box.ply"
    assert records[0].volume == pytest.approx(0.25, rel=1e-6)
    assert Dataset(root).mesh_path(records[0].id).is_file()


def _with_a_sliver(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """``mesh`` with one edge split at its midpoint on one side only, closed by a zero-area sliver
    face (a T-junction, as booleans leave them): still a closed volume as written."""
    vertices, faces = mesh.vertices.copy(), mesh.faces.copy()
    a, b, x = faces[0]
    middle = len(vertices)
    vertices = np.vstack([vertices, (vertices[a] + vertices[b]) / 2])
    faces = np.vstack([faces[1:], [[a, middle, x], [middle, b, x], [a, b, middle]]])
    return trimesh.Trimesh(vertices, faces, process=False)


def test_a_thin_mesh_that_merging_would_open_is_taken_as_written(tmp_path):
    plate = _with_a_sliver(trimesh.creation.box((1.0, 1.0, 0.01)))
    assert plate.is_volume
    merged = plate.copy()
    merged.merge_vertices()
    merged.update_faces(merged.nondegenerate_faces())
    assert not merged.is_watertight  # what loading used to do: the sliver goes, a hole opens
    plate.export(tmp_path / "plate.ply")
    mesh, info = prepare_mesh(tmp_path / "plate.ply")
    assert info["taken_as_written"] and info["repair"]["method"] == "kept" and mesh.is_volume
    assert mesh.volume == pytest.approx(0.01, rel=1e-6)  # normalised: the longest side is 1 already
    # without repair, a mesh that is not closed as written either is still refused, with the reason
    open_plate = trimesh.Trimesh(plate.vertices, plate.faces[:-3], process=False)
    open_plate.export(tmp_path / "open.ply")
    with pytest.raises(CoralmeterError, match="open.ply.*drop --no-repair"):
        prepare_mesh(tmp_path / "open.ply", repair_mesh=False)
