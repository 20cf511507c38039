import resource

import pytest
import torch

from coralmeter.models.dgcnn import DGCNN, DGCNNConfig
from coralmeter.models.edgeconv import EdgeConv, neighbour_argmax
from coralmeter.models.knn import knn
from reference_dgcnn import ReferenceDGCNN, ReferenceEdgeConv, copy_reference_weights


def _randomise_norms(module: torch.nn.Module) -> None:
    """Norm scales of both signs, so the min-branch of the efficient max is exercised."""
    with torch.no_grad():
        for name, parameter in module.named_parameters():
            if "norm" in name:
                parameter.normal_()


def _gradients(output: torch.Tensor, inputs: list[torch.Tensor]) -> list[torch.Tensor]:
    weights = torch.linspace(-1.0, 1.0, output.numel(), dtype=output.dtype).view_as(output)
    return torch.autograd.grad((output * weights).sum() + output.square().sum(), inputs)


def _assert_close(a: torch.Tensor, b: torch.Tensor) -> None:
    torch.testing.assert_close(a.reshape(-1), b.reshape(-1), rtol=1e-5, atol=1e-5)


def test_neighbour_argmax_in_chunks():
    torch.manual_seed(0)
    values = torch.randn(2, 40, 6)
    idx = knn(torch.rand(2, 40, 3), k=5)
    best = neighbour_argmax(values, idx, chunk_size=7)
    gathered = values.gather(1, idx.reshape(2, -1, 1).expand(-1, -1, 6)).view(2, 40, 5, 6)
    torch.testing.assert_close(values.gather(1, best), gathered.amax(2))


@pytest.mark.parametrize("dtype", [torch.float64, torch.float32])
def test_edgeconv_equals_reference_layer(dtype):
    torch.manual_seed(0)
    reference = ReferenceEdgeConv(6, 16).to(dtype)
    _randomise_norms(reference)
    layer = EdgeConv(6, 16, chunk_size=13).to(dtype)
    with torch.no_grad():
        layer.weight.copy_(reference.conv.weight.view_as(layer.weight))
        layer.norm_weight.copy_(reference.norm.weight)
        layer.norm_bias.copy_(reference.norm.bias)
    x = torch.randn(2, 120, 6, dtype=dtype, requires_grad=True)
    idx = knn(x, k=10)
    expected = reference(x.transpose(1, 2), k=10, idx=idx).transpose(1, 2)
    got = layer(x, idx)
    _assert_close(got, expected)
    for a, b in zip(_gradients(got, [x, layer.weight, layer.norm_weight, layer.norm_bias]),
                    _gradients(expected, [x, reference.conv.weight, reference.norm.weight, reference.norm.bias])):
        _assert_close(a, b)


def test_dgcnn_equals_reference_network():
    torch.manual_seed(0)
    config = DGCNNConfig(k=10, channels=(16, 16, 32), embedding_dim=64, knn_chunk_size=50)
    reference = ReferenceDGCNN(config).double()
    _randomise_norms(reference)
    model = DGCNN(config).double()
    copy_reference_weights(reference, model)
    x = torch.rand(2, 150, 4, dtype=torch.float64) - 0.5
    x.requires_grad_(True)
    expected, got = reference(x), model(x)
    _assert_close(got, expected)
    reference_grads = _gradients(expected, [x, *reference.parameters()])
    model_grads = _gradients(got, [x, *model.parameters()])
    assert len(reference_grads) == len(model_grads)
    for a, b in zip(model_grads, reference_grads):
        _assert_close(a, b)


def test_paper_defaults_and_shape():
    config = DGCNNConfig()
    assert (config.k, config.channels, config.head_hidden, config.dropout) == (30, (64, 64, 128, 256, 256), (512, 128), 0.3)
    model = DGCNN(DGCNNConfig(k=8, channels=(8, 8), embedding_dim=24))
    assert model(torch.rand(3, 64, 4)).shape == (3, 24)


def test_rejects_wrong_channels_and_tiny_clouds():
    model = DGCNN(DGCNNConfig(k=8, channels=(8,), embedding_dim=8))
    with pytest.raises(ValueError, match=r"expected a \(B, N, 4\) point batch"):
        model(torch.rand(1, 64, 3))
    with pytest.raises(ValueError, match="smaller than k = 8"):
        model(torch.rand(1, 5, 4))


@pytest.mark.slow
def test_40k_point_inference_is_memory_bounded():
    torch.manual_seed(0)
    model = DGCNN().eval()
    x = torch.rand(1, 40_000, 4) - 0.5
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    with torch.no_grad():
        feature = model(x)
    grown_mib = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before) / 1024
    assert feature.shape == (1, 1024) and torch.isfinite(feature).all()
    assert grown_mib < 3000  # the full distance matrix alone would be 6100 MiB
