import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inputs import cloud_to_input, model_points, normalise_confidence, symmetry_transform


def _cloud(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    points = rng.uniform([-1, -2, 0], [3, 1, 1], size=(n, 3))
    return PointCloud(points=points, confidence=rng.uniform(0.1, 1, n), centre=[1, -0.5, 0.5], scale=4.0)


@pytest.mark.parametrize("code", range(8))
def test_symmetries_keep_the_bounding_box_extent(code):
    features = cloud_to_input(*model_points(_cloud()), 500, np.random.default_rng(1))
    moved = symmetry_transform(features, code)
    extent = np.ptp(features[:, :3], axis=0)
    moved_extent = np.ptp(moved[:, :3], axis=0)
    assert sorted(extent[:2]) == pytest.approx(sorted(moved_extent[:2]))
    assert extent[2] == pytest.approx(moved_extent[2])
    np.testing.assert_array_equal(moved[:, 3], features[:, 3])
    if code:
        assert not np.allclose(moved[:, :2], features[:, :2])


def test_the_eight_symmetries_are_distinct_and_a_quarter_turn_is_exact():
    features = np.array([[0.3, 0.1, 0.2, 1.0]], dtype=np.float32)
    moved = {tuple(symmetry_transform(features, code)[0, :2].round(6)) for code in range(8)}
    assert len(moved) == 8
    np.testing.assert_allclose(symmetry_transform(features, 1)[0, :3], [-0.1, 0.3, 0.2])


def test_model_points_are_the_normalised_cloud():
    cloud = _cloud()
    points, confidence = model_points(cloud)
    np.testing.assert_allclose(points, (cloud.points - cloud.centre) / cloud.scale, atol=1e-6)
    assert confidence.max() == pytest.approx(1.0) and confidence.shape == (len(cloud),)


def test_an_empty_cloud_is_a_user_error():
    empty = PointCloud(points=np.zeros((0, 3)), confidence=np.zeros(0), centre=np.zeros(3), scale=1.0)
    with pytest.raises(CoralmeterError, match="empty"):
        model_points(empty)
    with pytest.raises(CoralmeterError, match="empty"):
        cloud_to_input(np.zeros((0, 3)), np.zeros(0), 8, np.random.default_rng(0))


def test_inputs_are_normalised_and_fixed_size():
    features = cloud_to_input(*model_points(_cloud()), 2048, np.random.default_rng(0))
    assert features.shape == (2048, 4) and features.dtype == np.float32
    assert np.ptp(features[:, :3], axis=0).max() <= 1.0 + 1e-6
    assert cloud_to_input(*model_points(_cloud()), 16, np.random.default_rng(0), use_confidence=False)[:, 3].tolist() == [1.0] * 16


def test_confidence_rescale_keeps_order_and_range():
    confidence = np.array([1.0, 5.0, 3.0, 50.0] * 50)
    scaled = normalise_confidence(confidence)
    assert scaled.max() <= 1 and scaled.min() > 0
    np.testing.assert_array_equal(np.argsort(scaled[:3]), np.argsort(confidence[:3]))
