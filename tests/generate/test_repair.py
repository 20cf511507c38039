"""Repair of imported meshes: union of overlapping bodies, capping of open ones, a watertight wrap, and refusals."""

import numpy as np
import pytest
import trimesh

from coralmeter.cli import main
from coralmeter.errors import CoralmeterError
from coralmeter.generate.geometry import normalise
from coralmeter.generate.importer import prepare_mesh
from coralmeter.generate.repair import repair
from coralmeter.io.dataset import Dataset


def _normalised_volume_area(mesh: trimesh.Trimesh) -> tuple[float, float]:
    mesh = normalise(mesh.copy())
    return float(mesh.volume), float(mesh.area)


def test_a_valid_volume_is_kept_exactly():
    sphere = trimesh.creation.icosphere(3)
    mesh, report = repair(sphere)
    assert report.method == "kept" and report.faces_out == len(sphere.faces)
    assert mesh.volume == pytest.approx(_normalised_volume_area(sphere)[0], rel=1e-12)


def test_overlapping_closed_bodies_become_their_exact_union():
    a = trimesh.creation.icosphere(4, radius=0.5)
    b = a.copy()
    b.apply_translation([0.4, 0.0, 0.0])
    mesh, report = repair(trimesh.util.concatenate([a, b]))
    exact = trimesh.boolean.union([a, b], engine="manifold")
    assert report.method == "union" and report.bodies == 2 and mesh.is_volume
    assert (report.volume_after, report.area_after) == pytest.approx(_normalised_volume_area(exact), rel=1e-6)
    assert report.volume_before > report.volume_after  # the overlap was counted twice
    assert report.scanline_volume == pytest.approx(report.volume_after, rel=0.01)


def test_small_holes_are_capped_before_the_union_large_ones_are_not():
    box = trimesh.creation.box((2.0, 1.0, 1.0)).subdivide().subdivide()
    box.update_faces(np.arange(1, len(box.faces)))  # one small triangle missing
    ball = trimesh.creation.icosphere(3, radius=0.3)
    ball.apply_translation([0.0, 0.0, 1.2])  # apart from the box: a body of its own, kept
    mesh, report = repair(trimesh.util.concatenate([box, ball]))
    assert report.method == "union (1 bodies capped)" and report.open_bodies == 1 and mesh.is_volume
    # box 2 x 1 x 1 and a ball of radius 0.3, the whole 2 long: scale 1/2
    assert mesh.volume == pytest.approx((2.0 + ball.volume) / 8.0, rel=1e-6)
    bowl = trimesh.creation.box((2.0, 1.0, 1.0))
    bowl.update_faces(np.flatnonzero(bowl.triangles_center[:, 2] > -0.49))  # no bottom: a cup, not a hole
    with pytest.raises(CoralmeterError, match="encloses no volume"):
        repair(bowl)


def test_a_single_body_that_overlaps_itself_is_refused():
    a = trimesh.creation.icosphere(3, radius=0.5)
    b = a.copy()
    b.apply_translation([0.5, 0.0, 0.0])  # shares four vertices with a: one body, closed, overlapping
    both = trimesh.util.concatenate([a, b])
    both.merge_vertices()
    with pytest.raises(CoralmeterError, match="overlap or cross"):
        repair(both)


def test_cubes_touching_along_an_edge_keep_their_volume():
    first = trimesh.creation.box((1.0, 1.0, 1.0))
    second = first.copy()
    second.apply_translation([1.0, 1.0, 0.0])
    touching = trimesh.util.concatenate([first, second])
    touching.merge_vertices()  # one body whose shared edge has four faces
    mesh, report = repair(touching)
    assert mesh.is_volume and report.method.startswith(("union", "wrap"))
    assert mesh.volume == pytest.approx(0.25, rel=0.01)  # two cubes of side 1/2
    assert mesh.area == pytest.approx(3.0, rel=0.02)


@pytest.mark.parametrize("thickness", [0.06, 0.1, 0.2])
def test_a_broken_mesh_gets_the_right_volume_or_a_refusal_never_a_wrong_one(thickness):
    plates = trimesh.util.concatenate([trimesh.creation.box((1.0, 1.0, thickness)),
                                       trimesh.creation.box((1.0, 1.0, thickness))])
    plates.vertices[len(plates.vertices) // 2:] += [1.0, 1.0, 0.0]
    plates.merge_vertices()
    plates.update_faces(np.arange(1, len(plates.faces)))  # a hole where an edge has four faces: no fan closes it
    try:
        mesh, report = repair(plates, resolution=128)
    except CoralmeterError as error:
        assert "overlap or cross" in str(error) or "thin sheets" in str(error)
    else:
        assert mesh.is_volume and mesh.volume == pytest.approx(2 * thickness / 8, rel=0.03)


def test_thin_open_sheets_are_refused_rather_than_inflated():
    sheet = trimesh.creation.box((1.0, 1.0, 0.004))
    sheet.update_faces(np.flatnonzero(sheet.triangles_center[:, 2] > 0))  # only the top: an open sheet
    with pytest.raises(CoralmeterError, match="thin sheets"):
        repair(sheet, resolution=128)


def test_a_large_mesh_is_reduced_to_the_face_budget_with_its_ground_truth():
    sphere = trimesh.creation.icosphere(6)  # 81 920 faces
    mesh, report = repair(sphere, max_faces=5_000)
    assert report.faces_out <= 5_000 and mesh.is_volume
    assert mesh.volume == pytest.approx(np.pi / 6, rel=0.01)
    assert report.volume_after == pytest.approx(mesh.volume, rel=1e-12)


def test_import_reports_the_repair(tmp_path, capsys):
    a = trimesh.creation.icosphere(3, radius=0.5)
    b = a.copy()
    b.apply_translation([0.43, 0.0, 0.0])
    path = tmp_path / "two.glb"
    trimesh.Scene([a, b]).export(path)
    assert main(["import-mesh", str(path), "--dataset", str(tmp_path / "dataset")]) == 0
    assert "union" in capsys.readouterr().out
    record = Dataset(tmp_path / "dataset").records()[0]
    info = (Dataset(tmp_path / "dataset").coral_dir(record.id) / "import.json").read_text()
    assert '"method": "union"' in info
    with pytest.raises(CoralmeterError, match="drop --no-repair"):
        prepare_mesh(path, repair_mesh=False)
