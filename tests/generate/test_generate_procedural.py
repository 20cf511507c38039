"""Procedural corals: watertight, normalised, coloured, deterministic, with trustworthy ground truth."""

import io
import re
from pathlib import Path

import numpy as np
import pytest
import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.generate import GENERATORS, GenerateConfig, generate_coral, scanline_estimates
from coralmeter.generate.procedural import MORPHOLOGIES, realise

FORMS = list(MORPHOLOGIES)
DEFAULT_RESOLUTION = GenerateConfig().resolution


def test_at_least_seven_growth_forms_each_in_the_readme():
    assert len(set(FORMS)) >= 7
    readme = (Path(__file__).parents[2] / "README.md").read_text()
    documented = re.findall(r"^\| (\w+) \| ", readme.split("| form | what it is |")[1].split("\n\n")[0], flags=re.M)
    assert documented == FORMS


def reloaded(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The mesh as a user gets it back: saved as PLY (float32), read with trimesh's defaults,
    which merge coincident vertices."""
    return trimesh.load(io.BytesIO(mesh.export(file_type="ply")), file_type="ply")


@pytest.mark.parametrize("morphology", FORMS)
def test_watertight_on_many_seeds_at_low_resolution(morphology):
    for seed in range(8):
        mesh = generate_coral(seed, morphology, resolution=40).mesh
        assert mesh.is_volume, (morphology, seed)
        assert reloaded(mesh).is_volume, (morphology, seed)


@pytest.mark.parametrize("seed", [2119363240, 3891107939, 3195639817])
def test_saved_mesh_stays_a_volume_where_simplification_pinched_it(seed):
    # Massive colonies whose simplified surface touched itself at points: the split vertices
    # coincided, and trimesh.load merged them into non-manifold points.
    mesh = generate_coral(seed, "massive", resolution=128).mesh
    again = reloaded(mesh)
    assert again.is_volume
    assert len(again.vertices) == len(mesh.vertices)
    assert again.volume == pytest.approx(mesh.volume, rel=1e-6)


@pytest.mark.parametrize("morphology", FORMS)
def test_watertight_normalised_and_coloured_at_default_resolution(morphology):
    for seed in (100, 101):
        coral = generate_coral(seed, morphology, resolution=DEFAULT_RESOLUTION)
        mesh = coral.mesh
        assert mesh.is_volume and reloaded(mesh).is_volume, (morphology, seed)
        assert len(mesh.split(only_watertight=False)) == 1
        assert len(mesh.faces) <= 150_000
        np.testing.assert_allclose(mesh.extents.max(), 1.0, atol=1e-6)
        np.testing.assert_allclose(mesh.bounds.mean(axis=0), 0.0, atol=1e-6)
        colours = mesh.visual.vertex_colors
        assert colours.shape == (len(mesh.vertices), 4)
        assert colours[:, :3].std(axis=0).min() > 3, "colour should vary over the colony"
        assert coral.morphology == morphology and coral.seed == seed
        assert coral.params["resolution"] == DEFAULT_RESOLUTION


@pytest.mark.parametrize("morphology", FORMS)
def test_ground_truth_agrees_with_independent_estimate(morphology):
    mesh = generate_coral(7, morphology, resolution=64).mesh
    volume, area = scanline_estimates(mesh, directions=32, lines=240)
    assert volume == pytest.approx(mesh.volume, rel=5e-3)
    assert area == pytest.approx(mesh.area, rel=1e-2)


@pytest.mark.parametrize("morphology", FORMS)
def test_colony_stands_on_a_flat_base(morphology):
    mesh = generate_coral(3, morphology, resolution=64).mesh
    facing_down = mesh.face_normals[:, 2] < -0.999
    low = mesh.triangles_center[:, 2] < mesh.bounds[0, 2] + 1e-3
    assert mesh.area_faces[facing_down & low].sum() > 1e-3, "the base is a flat cut at the lowest z"


def test_same_seed_same_mesh_and_different_seed_different_mesh():
    a = generate_coral(5, "massive", resolution=40).mesh
    b = generate_coral(5, "massive", resolution=40).mesh
    c = generate_coral(6, "massive", resolution=40).mesh
    np.testing.assert_array_equal(a.vertices, b.vertices)
    np.testing.assert_array_equal(a.faces, b.faces)
    np.testing.assert_array_equal(a.visual.vertex_colors, b.visual.vertex_colors)
    assert a.volume != c.volume


def test_unknown_morphology_is_a_user_error():
    with pytest.raises(CoralmeterError, match="unknown morphology 'brainy': choose from branching"):
        generate_coral(0, "brainy")


def test_unknown_generator_is_a_user_error():
    with pytest.raises(CoralmeterError, match="unknown generator 'blender'"):
        generate_coral(0, "fan", generator="blender")


def test_the_generators_offered():
    assert GENERATORS.names() == ("procedural", "infinigen")


@pytest.mark.parametrize("seed", [0, 1])
def test_tubes_are_hollow_and_open_at_the_top(seed):
    # The cavity is part of the colony's outside: a path from halfway down each tube's axis to
    # beyond its rim stays outside the solid (an enclosed void would have been filled).
    plan, _ = MORPHOLOGIES["tubular"](np.random.default_rng(seed))
    assert plan.hollows
    mesh = realise(plan, DEFAULT_RESOLUTION).mesh()
    for path in plan.hollows:
        assert not mesh.contains(path).any(), seed
    assert mesh.volume < 0.5 * mesh.convex_hull.volume, "the walls, not the filled tubes"


@pytest.mark.parametrize("morphology, most", [("laminar", 0.02), ("palmate", 0.025)])
def test_plates_and_blades_are_thin(morphology, most):
    for seed in (0, 1):
        mesh = generate_coral(seed, morphology, resolution=DEFAULT_RESOLUTION).mesh
        assert mesh.volume / mesh.area < most, (morphology, seed)  # half the mean thickness


def test_meandroid_valleys_add_far_more_area_than_massive_grooves():
    for seed in (0, 1):
        rough = {m: (mesh := generate_coral(seed, m, resolution=DEFAULT_RESOLUTION).mesh).area / mesh.volume ** (2 / 3)
                 for m in ("meandroid", "massive")}
        assert rough["meandroid"] > 1.25 * rough["massive"], (seed, rough)


def test_encrusting_colony_is_a_low_crust():
    for seed in range(4):
        mesh = generate_coral(seed, "encrusting", resolution=64).mesh
        assert mesh.extents[2] <= 0.25 * mesh.extents[:2].max(), seed


def test_first_forms_lead_the_form_list():
    """Datasets of 0.1–0.6 cycled through these seven in this order: the list must keep them first."""
    from coralmeter.generate.procedural import FIRST_FORMS

    assert tuple(MORPHOLOGIES)[: len(FIRST_FORMS)] == FIRST_FORMS
