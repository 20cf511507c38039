import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.train.data import cloud_to_input, normalise_confidence, select_points, symmetry_transform


def _cloud(n=1000, seed=0):
    rng = np.random.default_rng(seed)
    points = rng.uniform([-1, -2, 0], [3, 1, 1], size=(n, 3))
    return PointCloud(points=points, confidence=rng.uniform(0.1, 1, n), centre=[1, -0.5, 0.5], scale=4.0)


@pytest.mark.parametrize("code", range(8))
def test_symmetries_keep_the_bounding_box_extent(code):
    features = cloud_to_input(*select_points(_cloud(), "all"), 500, np.random.default_rng(1))
    moved = symmetry_transform(features, code)
    extent = np.ptp(features[:, :3], axis=0)
    moved_extent = np.ptp(moved[:, :3], axis=0)
    assert sorted(extent[:2]) == pytest.approx(sorted(moved_extent[:2]))
    assert extent[2] == pytest.approx(moved_extent[2])
    np.testing.assert_array_equal(moved[:, 3], features[:, 3])
    if code:
        assert not np.allclose(moved[:, :2], features[:, :2])


def test_top25_keeps_a_quarter_with_the_highest_confidence():
    cloud = _cloud(4000)
    points, confidence = select_points(cloud, "top25")
    assert len(points) == pytest.approx(1000, abs=2)
    assert confidence.min() >= np.quantile(cloud.confidence, 0.74)


def test_unknown_selection_is_a_user_error():
    with pytest.raises(CoralmeterError, match="top25"):
        select_points(_cloud(), "best")


def test_inputs_are_normalised_and_fixed_size():
    features = cloud_to_input(*select_points(_cloud(), "all"), 2048, np.random.default_rng(0))
    assert features.shape == (2048, 4) and features.dtype == np.float32
    assert np.ptp(features[:, :3], axis=0).max() <= 1.0 + 1e-6
    assert cloud_to_input(*select_points(_cloud(), "all"), 16, np.random.default_rng(0), use_confidence=False)[:, 3].tolist() == [1.0] * 16


def test_confidence_rescale_keeps_order_and_range():
    confidence = np.array([1.0, 5.0, 3.0, 50.0] * 50)
    scaled = normalise_confidence(confidence)
    assert scaled.max() <= 1 and scaled.min() > 0
    np.testing.assert_array_equal(np.argsort(scaled[:3]), np.argsort(confidence[:3]))
