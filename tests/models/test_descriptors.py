import numpy as np
import pytest
import torch
import trimesh

from coralmeter.models.descriptors import N_DESCRIPTORS, cloud_descriptors
from coralmeter.models.regressor import CoralRegressor
from coralmeter.models.dgcnn import DGCNNConfig


def _normalised(mesh):
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1 / mesh.extents.max())
    return mesh


def test_descriptors_estimate_area_and_volume_of_a_sphere():
    sphere = _normalised(trimesh.creation.icosphere(4))
    values = np.exp(cloud_descriptors(sphere.sample(100_000, seed=0)))
    assert values.shape == (N_DESCRIPTORS,)
    area_at_64 = values[2] / 1.32  # box counting over-counts a smooth surface by about a third
    assert area_at_64 == pytest.approx(sphere.area, rel=0.1)
    assert values[5] == pytest.approx(sphere.volume, rel=0.15)  # filled volume at 32³
    assert values[6] == pytest.approx(sphere.volume, rel=0.01)  # convex hull volume
    assert values[-3:] == pytest.approx([1, 1, 1], abs=0.01)


def test_descriptors_tell_a_thin_torus_from_a_sphere():
    sphere = cloud_descriptors(_normalised(trimesh.creation.icosphere(3)).sample(50_000, seed=0))
    torus = cloud_descriptors(_normalised(trimesh.creation.torus(0.4, 0.05)).sample(50_000, seed=0))
    assert torus[5] < sphere[5] - 1.0  # much less filled volume
    assert torus[-1] < np.log(0.3)  # flat


def test_regressor_reads_descriptors():
    config = DGCNNConfig(k=4, channels=(8, 8), embedding_dim=16, head_hidden=(8,), dropout=0.0)
    model = CoralRegressor("dgcnn", config, n_descriptors=N_DESCRIPTORS)
    model.set_target_prior(volume=0.05, surface_area=3.0)
    points = torch.rand(2, 32, 4)
    first = model(points, torch.zeros(2, N_DESCRIPTORS))["volume"][0]
    second = model(points, torch.ones(2, N_DESCRIPTORS))["volume"][0]
    assert not torch.allclose(first, second)
    with pytest.raises(ValueError, match="descriptors"):
        model(points)


def test_descriptors_far_outside_the_training_range_are_clamped():
    config = DGCNNConfig(k=4, channels=(8, 8), embedding_dim=16, head_hidden=(8,), dropout=0.0)
    model = CoralRegressor("dgcnn", config, n_descriptors=N_DESCRIPTORS).eval()
    model.set_target_prior(volume=0.05, surface_area=3.0)
    model.set_descriptor_stats(torch.zeros(N_DESCRIPTORS), torch.ones(N_DESCRIPTORS))
    points = torch.rand(1, 32, 4)
    with torch.no_grad():
        far = model(points, torch.full((1, N_DESCRIPTORS), 10.0))["volume"][0]
        farther = model(points, torch.full((1, N_DESCRIPTORS), 1000.0))["volume"][0]
        inside = model(points, torch.full((1, N_DESCRIPTORS), 1.0))["volume"][0]
    assert torch.equal(far, farther)
    assert not torch.equal(far, inside)
