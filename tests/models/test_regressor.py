import math
from types import SimpleNamespace

import pytest
import torch

from coralmeter.errors import CoralmeterError
from coralmeter.models.base import RegressionHead
from coralmeter.models.dgcnn import DGCNNConfig
from coralmeter.models.regressor import CoralRegressor, build_regressor, soft_clamp

SMALL = DGCNNConfig(k=6, channels=(8, 8), embedding_dim=16, head_hidden=(8,), dropout=0.0)


@pytest.mark.parametrize("shared_backbone", [False, True])
def test_outputs_and_parametrisation(shared_backbone):
    torch.manual_seed(0)
    model = CoralRegressor("dgcnn", SMALL, shared_backbone=shared_backbone).eval()
    model.set_target_prior(volume=0.05, surface_area=2.0)
    assert model.target_prior() == pytest.approx({"volume": 0.05, "surface_area": 2.0})
    x = torch.rand(3, 40, 4)
    outputs = model(x)
    assert set(outputs) == {"volume", "surface_area"}
    backbone = model.backbone if shared_backbone else model.backbones["volume"]
    raw = model.heads["volume"](backbone(x))
    mu, log_var = outputs["volume"]
    assert mu.shape == log_var.shape == (3,) and (mu > 0).all()
    log_mean = soft_clamp(raw[:, 0], -10, 10) + math.log(0.05)
    torch.testing.assert_close(mu, torch.exp(log_mean))
    torch.testing.assert_close(log_var, soft_clamp(raw[:, 1], -12, 8) + 2 * log_mean)
    # An untrained regressor starts near its prior.
    assert torch.all((outputs["surface_area"][0] / 2.0 - 1).abs() < 0.5)


def test_separate_decoders_are_separate_networks():
    model = CoralRegressor("dgcnn", SMALL)
    assert model.backbones["volume"] is not model.backbones["surface_area"]
    shared = CoralRegressor("dgcnn", SMALL, shared_backbone=True)
    assert sum(p.numel() for p in shared.parameters()) < sum(p.numel() for p in model.parameters())


def test_xyz_only_model_ignores_confidence_column():
    torch.manual_seed(0)
    config = DGCNNConfig(in_channels=3, k=6, channels=(8,), embedding_dim=8, head_hidden=(8,))
    model = CoralRegressor("dgcnn", config).eval()
    x = torch.rand(1, 30, 4)
    other = x.clone()
    other[..., 3] = 7.0
    torch.testing.assert_close(model(x)["volume"][0], model(other)["volume"][0])


def test_soft_clamp_bounds_and_identity_inside():
    x = torch.tensor([-1e6, -3.0, 0.0, 2.0, 1e6])
    y = soft_clamp(x, -12.0, 8.0)
    assert y[0] >= -12 and y[-1] <= 8 and torch.isfinite(y).all()
    torch.testing.assert_close(y[1:4], x[1:4], atol=1e-2, rtol=0)


def test_prior_must_be_positive_and_backbone_known():
    with pytest.raises(ValueError, match="volume prior must be a positive number"):
        CoralRegressor("dgcnn", SMALL).set_target_prior(volume=0.0, surface_area=1.0)
    with pytest.raises(CoralmeterError, match="unknown backbone 'resnet': choose one of dgcnn"):
        CoralRegressor("resnet")


def test_prior_is_saved_with_the_weights():
    model = CoralRegressor("dgcnn", SMALL)
    model.set_target_prior(volume=0.1, surface_area=3.0)
    clone = CoralRegressor("dgcnn", SMALL)
    clone.load_state_dict(model.state_dict())
    assert clone.target_prior() == pytest.approx({"volume": 0.1, "surface_area": 3.0})


@pytest.mark.parametrize("backbone", ["dgcnn", "pointmlp", "sage"])
def test_build_regressor_from_flat_settings(backbone):
    settings = SimpleNamespace(backbone=backbone, k=6, channels=(8, 8), embedding=16, hidden=(8,), dropout=0.1,
                               shared_backbone=True)
    model = build_regressor(settings, in_channels=3)
    assert model.config.in_channels == 3 and model.config.embedding_dim == 16 and model.shared_backbone
    assert model(torch.rand(1, 32, 4))["surface_area"][0].shape == (1,)


def test_soft_clamp_gradcheck_float64():
    x = torch.linspace(-20.0, 20.0, 41, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda t: soft_clamp(t, -12.0, 8.0), (x,))


def test_regression_head_gradcheck_float64():
    torch.manual_seed(0)
    head = RegressionHead(6, hidden=(5, 4), dropout=0.0).double()
    feature = torch.rand(3, 6, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(head, (feature,))


def test_regressor_gradcheck_float64_through_the_descriptors():
    torch.manual_seed(0)
    model = CoralRegressor("dgcnn", SMALL, n_descriptors=3, descriptor_dim=4).double().eval()
    x = torch.rand(1, 12, 4, dtype=torch.float64)
    descriptors = torch.rand(1, 3, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(lambda d: model(x, d)["volume"][0], (descriptors,))


def test_regressor_needs_the_descriptors_it_was_built_for():
    model = CoralRegressor("dgcnn", SMALL, n_descriptors=3)
    with pytest.raises(ValueError, match="needs \\(B, 3\\) descriptors"):
        model(torch.rand(1, 12, 4))


def test_restandardising_keeps_the_function_where_neither_standardisation_clamps():
    torch.manual_seed(0)
    model = CoralRegressor("dgcnn", SMALL, n_descriptors=3, descriptor_dim=4).eval()
    model.set_descriptor_stats(torch.tensor([0.0, 1.0, -2.0]), torch.tensor([1.0, 0.5, 0.1]))
    x = torch.rand(2, 12, 4)
    inside = torch.tensor([[0.3, 1.2, -2.1], [-0.5, 0.8, -1.9]])  # within ±5 σ of both
    clamped = torch.tensor([[0.3, 1.2, -3.0]])  # -10 σ before, -1 σ after
    before = model(x, inside)
    before_clamped = model(x[:1], clamped)
    model.restandardise(torch.tensor([0.1, 1.1, -2.5]), torch.tensor([0.8, 0.6, 0.5]))
    assert torch.allclose(model.descriptor_mean, torch.tensor([0.1, 1.1, -2.5]))
    assert torch.allclose(model.descriptor_std, torch.tensor([0.8, 0.6, 0.5]))
    after = model(x, inside)
    for target in before:
        assert torch.allclose(before[target][0], after[target][0], rtol=1e-5)
        assert torch.allclose(before[target][1], after[target][1], rtol=1e-5, atol=1e-5)
    # a descriptor the old statistics clamped now reaches the network as it is
    assert not torch.allclose(before_clamped["volume"][0], model(x[:1], clamped)["volume"][0])
    assert model.descriptors_out_of_range(clamped[0]) == 0
