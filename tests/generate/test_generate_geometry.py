"""Ground truth and its independent cross-check on analytic shapes."""

import numpy as np
import pytest
import trimesh

from coralmeter.generate.field import separate_touching
from coralmeter.generate.geometry import ground_truth, normalise, scanline_estimates


def test_icosphere_matches_analytic_volume_and_area():
    radius = 0.7
    volume, area, extents = ground_truth(trimesh.creation.icosphere(subdivisions=4, radius=radius))
    np.testing.assert_allclose(volume, 4.0 / 3.0 * np.pi * radius**3, rtol=5e-3)
    np.testing.assert_allclose(area, 4.0 * np.pi * radius**2, rtol=5e-3)
    np.testing.assert_allclose(extents, 2 * radius, rtol=5e-3)


def test_box_is_exact():
    volume, area, extents = ground_truth(trimesh.creation.box((1.0, 0.5, 0.25)))
    assert volume == pytest.approx(0.125)
    assert area == pytest.approx(2 * (0.5 + 0.25 + 0.125))
    np.testing.assert_allclose(extents, [1.0, 0.5, 0.25])


def test_torus_matches_pappus():
    major, minor = 0.4, 0.1
    volume, area, _ = ground_truth(trimesh.creation.torus(major, minor, major_sections=128, minor_sections=64))
    np.testing.assert_allclose(volume, 2 * np.pi**2 * major * minor**2, rtol=5e-3)
    np.testing.assert_allclose(area, 4 * np.pi**2 * major * minor, rtol=5e-3)


def test_normalise_centres_the_box_and_scales_the_longest_side_to_one():
    mesh = trimesh.creation.box((2.0, 1.0, 4.0))
    mesh.apply_translation([3.0, -1.0, 7.0])
    normalise(mesh)
    np.testing.assert_allclose(mesh.bounds, [[-0.25, -0.125, -0.5], [0.25, 0.125, 0.5]], atol=1e-12)
    assert ground_truth(mesh)[0] == pytest.approx(0.5 * 0.25 * 1.0)


@pytest.mark.parametrize("mesh", [trimesh.creation.icosphere(3, radius=0.5), trimesh.creation.torus(0.4, 0.1)],
                         ids=["sphere", "torus"])
def test_scanline_estimates_agree_with_ground_truth(mesh):
    volume, area = scanline_estimates(mesh, directions=24, lines=160)
    assert volume == pytest.approx(mesh.volume, rel=5e-3)
    assert area == pytest.approx(mesh.area, rel=1e-2)


def test_scanline_volume_flips_sign_for_inward_winding():
    mesh = trimesh.creation.icosphere(3)
    mesh.invert()
    volume, _ = scanline_estimates(mesh, directions=8, lines=80)
    assert volume < 0


def test_separate_touching_opens_an_edge_contact():
    # Two cubes meeting along one edge, each with its own vertices there: a closed mesh whose
    # shared edge has four faces once the coincident vertices are merged (not a volume).
    a = trimesh.creation.box(bounds=[[0, 0, 0], [1, 1, 1]])
    b = trimesh.creation.box(bounds=[[1, 1, 0], [2, 2, 1]])
    touching = trimesh.util.concatenate([a, b])
    assert not trimesh.Trimesh(touching.vertices, touching.faces).is_volume
    vertices = separate_touching(touching.vertices, touching.faces, 1e-6)
    apart = trimesh.Trimesh(vertices, touching.faces)
    assert apart.is_volume and len(apart.vertices) == len(touching.vertices)
    assert 1.8 < apart.volume < 2.0  # each cube loses a sliver along the edge (a tenth of its faces there)
    on_edge = np.all(np.isclose(touching.vertices[:, :2], 1.0), axis=1)
    assert on_edge.sum() == 4
    np.testing.assert_array_equal(vertices[~on_edge], touching.vertices[~on_edge])
