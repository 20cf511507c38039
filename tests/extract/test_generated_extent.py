"""The normalisation of depth clouds of generated corals matches their meshes' (within 1 %)."""

import numpy as np
import pytest

from coralmeter.extract import extract_scene
from coralmeter.generate import generate_coral
from coralmeter.render import RenderConfig, render_scene


@pytest.mark.parametrize("morphology, seed", [("branching", 1), ("tabular", 2), ("massive", 3)])
def test_depth_cloud_extent_matches_generated_mesh(tmp_path, morphology, seed):
    mesh = generate_coral(seed, morphology, resolution=64).mesh
    render_scene(mesh, tmp_path / "scene", RenderConfig(width=160, height=120, views=16, no_rgb=True), seed=seed)
    cloud = extract_scene(tmp_path / "scene", "depth")
    assert cloud.scale == pytest.approx(float(mesh.extents.max()), rel=0.01)
    # Horizontally the colony is seen all round; its very bottom can hide under an overhang
    # from cameras above the ground, so z is not compared.
    np.testing.assert_allclose(cloud.centre[:2], mesh.bounds.mean(axis=0)[:2], atol=0.01)
