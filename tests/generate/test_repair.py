"""Repair of imported meshes: union of overlapping bodies, capping of open ones, a watertight wrap, and refusals."""

import manifold3d
import numpy as np
import pytest
import trimesh

from coralmeter.cli import main
from coralmeter.errors import CoralmeterError
from coralmeter.generate.geometry import normalise, union_volume, winding_occupancy
from coralmeter.generate.importer import prepare_mesh
import coralmeter.generate.repair as repair_module
from coralmeter.generate.repair import _to_manifold, nearest_vertex_colours, repair, vertex_colours_of
from coralmeter.io.dataset import Dataset
from coralmeter.render.base import RenderConfig
from coralmeter.render.rasterise import vertex_colors
from shapes import box_with_loose_sheets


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


def test_a_single_body_that_crosses_itself_becomes_its_union():
    a = trimesh.creation.icosphere(3, radius=0.5)
    b = a.copy()
    b.apply_translation([0.5, 0.0, 0.0])  # shares four vertices with a: one body, closed, overlapping
    both = trimesh.util.concatenate([a, b])
    both.merge_vertices()
    assert both.body_count == 1
    exact_volume, exact_area = _normalised_volume_area(trimesh.boolean.union([a, b], engine="manifold"))
    mesh, report = repair(both)
    assert report.method == "kept + crossings resolved" and mesh.is_volume
    assert mesh.volume == pytest.approx(exact_volume, rel=0.005)
    assert mesh.area == pytest.approx(exact_area, rel=0.01)
    assert report.union_volume == pytest.approx(exact_volume, rel=0.01)
    assert _normalised_volume_area(both)[0] > 1.1 * exact_volume  # the lens between them counted twice


def test_the_winding_number_grid_is_the_union_and_leaves_out_inverted_voids():
    lower, pitch, shape = np.array([-1.03, -1.07, -1.01]), 0.05, (42, 42, 42)
    nodes = lower + np.stack(np.meshgrid(*(np.arange(n) for n in shape), indexing="ij"), axis=-1) * pitch
    first = trimesh.creation.box((1.2, 0.8, 0.6))
    second = trimesh.creation.box((0.5, 1.4, 1.0))
    second.apply_translation([0.4, 0.1, -0.2])
    void = trimesh.creation.box((0.4, 0.3, 0.2))
    void.invert()  # faces turned inwards: a cavity of the first box
    grid = winding_occupancy(trimesh.util.concatenate([first, second, void]), lower, pitch, shape)

    def in_box(box):
        half = box.extents / 2.0
        return (np.abs(nodes - box.bounds.mean(axis=0)) < half).all(axis=-1)

    expected = (in_box(first) | in_box(second)) & ~(in_box(void) & ~in_box(second))
    assert grid.sum() > 1000 and np.array_equal(grid, expected)


def _plate_with_fins(fin: float) -> trimesh.Trimesh:
    """A plate with a fin ``fin`` thick welded at each corner, crossing it: one closed body."""
    parts = [trimesh.creation.box((1.0, 1.0, 0.05))]
    for sx in (-1, 1):
        for sy in (-1, 1):
            fin_box = trimesh.creation.box((fin, 0.8, 0.8))
            # its corner on the plate's corner (sx / 2, sy / 2, -0.025)
            fin_box.apply_translation([sx * (0.5 - fin / 2), sy * 0.1, 0.375])
            fin_box.vertices[np.argmin(np.linalg.norm(fin_box.vertices - [sx * 0.5, sy * 0.5, -0.025], axis=1))] = \
                [sx * 0.5, sy * 0.5, -0.025]
            parts.append(fin_box)
    mesh = trimesh.util.concatenate(parts)
    mesh.merge_vertices()
    return mesh


def test_a_crossing_union_keeps_walls_a_few_cells_thick_and_refuses_thinner_ones(monkeypatch):
    plate = _plate_with_fins(0.05)
    assert plate.body_count == 1
    mesh, report = repair(plate)
    assert report.method == "kept + crossings resolved"
    assert mesh.volume == pytest.approx(report.union_volume, rel=0.02)
    assert union_volume(plate) < 0.97 * plate.volume  # the fins' feet inside the plate counted twice
    monkeypatch.setattr(repair_module, "WRAP_RESOLUTIONS", (12, 12))  # cells wider than the fins
    with pytest.raises(CoralmeterError, match="walls thinner than a cell"):
        repair(plate)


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


RED, BLUE = (200, 30, 30, 255), (30, 30, 200, 255)


def _coloured_box(extents, centre, colour) -> trimesh.Trimesh:
    box = trimesh.creation.box(extents).subdivide().subdivide().subdivide()  # vertices 1/8 of a side apart
    box.apply_translation(centre)
    box.visual.vertex_colors = np.tile(colour, (len(box.vertices), 1)).astype(np.uint8)
    return box


def test_each_repaired_vertex_takes_the_colour_of_the_body_it_lies_on():
    red = _coloured_box((2.0, 1.0, 1.0), (0.0, 0.0, 0.0), RED)
    blue = _coloured_box((1.0, 1.0, 2.0), (0.8, 0.0, 0.6), BLUE)
    # a single triangle far out: a body no fan closes, dropped from the union, so that the result's
    # box (and its normalisation) differs from the input's
    speck = trimesh.Trimesh([[2.5, 0.0, 0.0], [2.51, 0.0, 0.0], [2.5, 0.01, 0.0]], [[0, 1, 2]], process=False)
    speck.visual.vertex_colors = np.tile([0, 255, 0, 255], (3, 1)).astype(np.uint8)
    raw = trimesh.util.concatenate([red, blue, speck])
    mesh, report = repair(raw)
    assert report.method == "union (1 broken bodies dropped, 0.00 % of the area)"
    colours = vertex_colours_of(mesh)
    assert colours.shape == (len(mesh.vertices), 4) and colours.dtype == np.uint8
    # back to the input's units: the union spans x -1..1.3, y -0.5..0.5, z -0.5..1.6, longest side 2.3
    points = mesh.vertices * 2.3 + [0.15, 0.0, 0.55]

    def outside(point, centre, half):  # a box's distance function (exact on and near its faces)
        return np.max(np.abs(point - centre) - half, axis=1)

    on_red, on_blue = outside(points, [0, 0, 0], [1, 0.5, 0.5]), outside(points, [0.8, 0, 0.6], [0.5, 0.5, 1])
    # at least 0.2 from the other box's surface, farther than any point is from its own box's vertices
    red_only, blue_only = (np.abs(on_red) < 1e-6) & (on_blue > 0.2), (np.abs(on_blue) < 1e-6) & (on_red > 0.2)
    assert red_only.sum() >= 4 and blue_only.sum() >= 4  # at least the far corners (manifold3d 4 merges coplanar faces)
    assert (colours[red_only] == RED).all() and (colours[blue_only] == BLUE).all()
    assert {tuple(c) for c in colours} == {RED, BLUE}


def test_the_nearest_vertex_colours_equal_a_brute_force_search():
    rng = np.random.default_rng(0)
    vertices, points = rng.normal(size=(300, 3)), rng.normal(size=(200, 3))
    colours = rng.integers(0, 256, size=(300, 4)).astype(np.uint8)
    nearest = np.argmin(((points[:, None] - vertices[None]) ** 2).sum(axis=2), axis=1)
    np.testing.assert_array_equal(nearest_vertex_colours(vertices, colours, points), colours[nearest])


def test_a_mesh_without_colours_gives_a_repaired_mesh_without_colours():
    a = trimesh.creation.box((2.0, 1.0, 1.0))
    b = trimesh.creation.box((1.0, 1.0, 2.0))
    b.apply_translation([0.8, 0.0, 0.6])
    mesh, report = repair(trimesh.util.concatenate([a, b]))
    assert report.method == "union" and vertex_colours_of(mesh) is None
    assert (vertex_colors(mesh, RenderConfig().default_color) == RenderConfig().default_color).all()


@pytest.mark.parametrize("inward", [False, True])
def test_the_largest_shell_is_the_outer_one_whichever_way_the_faces_turn(inward):
    from coralmeter.generate.field import largest_shell

    outer = trimesh.creation.icosphere(subdivisions=3, radius=1.0)
    void = trimesh.creation.icosphere(subdivisions=1, radius=0.3)
    void.invert()  # a void inside the solid turns the other way
    speck = trimesh.creation.icosphere(subdivisions=1, radius=0.01)
    speck.apply_translation([3.0, 0.0, 0.0])
    parts = trimesh.util.concatenate([speck, void, outer])
    faces = parts.faces[:, ::-1] if inward else parts.faces  # marching cubes may orient every shell inwards
    vertices, kept = largest_shell(np.asarray(parts.vertices), np.asarray(faces))
    shell = trimesh.Trimesh(vertices, kept, process=False)
    assert len(kept) == len(outer.faces)
    assert abs(shell.volume) == pytest.approx(outer.volume)


def test_a_generated_coral_may_leave_out_more_broken_bodies_than_a_users_mesh():
    mesh = box_with_loose_sheets(20)  # the squares hold 5.6 % of the area
    kept, report = repair(mesh, max_dropped_area=0.25)
    assert report.method == "union (20 broken bodies dropped, 5.56 % of the area)"
    assert kept.is_volume and kept.volume == pytest.approx(0.3, rel=1e-6) and kept.area == pytest.approx(2.8, rel=1e-6)
    # a user's mesh: 5.6 % of its surface is not left out; the whole is wrapped instead
    _, wrapped = repair(mesh)
    assert wrapped.method == "wrap"


def _bumpy_thin_tube(wall: float) -> trimesh.Trimesh:
    """A tube whose wall is ``wall`` thick (of its 1.0 height), rippled so that reduction must deviate."""
    tube = manifold3d.Manifold.cylinder(1.0, 0.3, 0.3, 128) - manifold3d.Manifold.cylinder(
        1.2, 0.3 - wall, 0.3 - wall, 128).translate((0, 0, 0.05))

    def ripple(p):
        angle = np.arctan2(p[1], p[0])
        factor = 1 + 0.01 * np.sin(37 * angle + 11 * p[2]) * np.cos(23 * p[2] - 5 * angle)
        return p[0] * factor, p[1] * factor, p[2]

    out = tube.refine(12).warp(ripple).to_mesh()
    return trimesh.Trimesh(np.asarray(out.vert_properties)[:, :3], np.asarray(out.tri_verts), process=False)


def test_a_thin_wall_keeps_more_faces_rather_than_lose_volume_to_the_reduction():
    tube = _bumpy_thin_tube(0.008)
    solid = repair_module._to_manifold(tube.vertices, tube.faces)
    strict = repair_module._from_manifold(solid, 3_000, 2e-4, ceiling=3_000)  # the budget at any cost
    assert strict.volume < (1 - repair_module.MAX_REDUCTION_CHANGE) * tube.volume
    kept = repair_module._from_manifold(solid, 3_000, 2e-4)
    assert 3_000 < len(kept.faces) <= repair_module.CROSSING_FACE_FACTOR * 3_000
    assert kept.volume == pytest.approx(tube.volume, rel=repair_module.MAX_REDUCTION_CHANGE)
    mesh, report = repair(tube, max_faces=3_000)
    assert report.method == "kept" and mesh.is_volume and 3_000 < report.faces_out <= 4 * 3_000


def test_a_triangle_and_its_reverse_are_refused_not_raised():
    """Every edge has two faces, yet it encloses nothing: manifold3d raises on it (newer versions), the repair refuses it."""
    vertices = np.array([[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [1.0, 0.0, 0.0]])
    faces = np.array([[0, 1, 2], [0, 2, 1]])
    assert _to_manifold(vertices, faces) is None
    with pytest.raises(CoralmeterError):
        repair(trimesh.Trimesh(vertices, faces, process=False))
