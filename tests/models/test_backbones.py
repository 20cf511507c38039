import pytest
import torch

from coralmeter.models import BACKBONES


@pytest.mark.parametrize("name", sorted(BACKBONES))
@pytest.mark.parametrize("in_channels", [3, 4])
def test_backbone_shapes_and_gradients(name, in_channels):
    torch.manual_seed(0)
    backbone_class = BACKBONES[name]
    config_class = backbone_class.config_class
    config = config_class(in_channels=in_channels, k=6, channels=(8, 16), embedding_dim=20)
    model = backbone_class(config)
    x = torch.rand(2, 64, in_channels, requires_grad=True)
    feature = model(x)
    assert feature.shape == (2, model.out_dim) == (2, 20)
    feature.square().sum().backward()
    assert x.grad is not None and torch.isfinite(x.grad).all()


@pytest.mark.parametrize("name", sorted(BACKBONES))
def test_clouds_of_a_batch_are_independent(name):
    torch.manual_seed(0)
    backbone_class = BACKBONES[name]
    config_class = backbone_class.config_class
    model = backbone_class(config_class(k=6, channels=(8, 16), embedding_dim=20)).eval()
    x = torch.rand(2, 64, 4)
    torch.testing.assert_close(model(x)[1:], model(x[1:]), rtol=1e-4, atol=1e-5)


def test_config_rejects_bad_input_channels():
    with pytest.raises(ValueError, match="in_channels must be 3"):
        BACKBONES["dgcnn"].config_class(in_channels=5)
