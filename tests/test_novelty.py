"""σ widening for inputs unlike the training set (coralmeter.novelty, coralmeter calibrate)."""

import dataclasses
import math

import numpy as np
import pytest
import torch

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.calibrate import calibrate, fit_novelty
from coralmeter.extract.base import PointCloud
from coralmeter.inference import (LoadedModel, Prediction, default_checkpoint, export_weights, load_model, predict_cloud,
                                  standardised_descriptors)
from coralmeter.inputs import Z_90
from coralmeter.models.descriptors import model_descriptors
from coralmeter.models.regressor import build_regressor
from coralmeter.models.settings import ModelSettings
from coralmeter.novelty import (FAR_DISAGREEMENT, FEATURES, RANGE_SLACK, STANDARD_CLIP, CalibrationRow, EmbeddingReference, Novelty, coverage,
                                disagreement, fit_alarm_widening, fit_blur_widening, fit_cut_widening, fit_shape_alarm,
                                fit_widening, one_sidedness)
from coralmeter.recipe import InputRecipe
from coralmeter.trust import novelty_warnings

SETTINGS = ModelSettings(k=4, channels=(8, 8), embedding=16, hidden=(8,), dropout=0.0, descriptors=True)
RECIPE = InputRecipe(extractor="depth", extractor_options={"noise": True, "selection": "all"}, n_points=64,
                     descriptors={"global": 1})


def _reference(n=200, dim=6, seed=0):
    return np.random.default_rng(seed).normal(size=(n, dim))


def test_a_training_like_input_has_no_novelty_and_a_far_one_has_much():
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    inside = novelty.features(np.zeros(6), views=30)
    far = novelty.features(np.full(6, 6.0), views=30)
    assert inside[0] == inside[1] == inside[2] == inside[3] == 0.0
    assert far[0] > 5 and novelty.descriptor_distance(np.full(6, 6.0)) > novelty.descriptor_distance(np.zeros(6))
    assert novelty.features(np.zeros(6), views=8)[1] == pytest.approx(math.log(30 / 8))
    assert novelty.features(np.zeros(6), views=60)[1] == 0.0
    assert novelty.features(np.zeros(6), views=30, one_sided=0.92)[2] == pytest.approx(0.92)
    assert novelty.features(np.zeros(6), views=30, forced=True)[3] == 1.0


def test_out_of_range_is_beyond_the_reference_corals_range_and_open_where_they_reach_the_clip():
    reference = _reference()
    reference[:, 5] = np.linspace(-STANDARD_CLIP - 3.0, 0.0, len(reference))  # the reference reaches the clip below
    novelty = Novelty.from_reference(reference, trained_views=30)
    low, high = novelty.reference.min(axis=0), novelty.reference.max(axis=0)
    slack = RANGE_SLACK * (high - low)
    assert novelty.out_of_range(np.zeros(6)) == 0 and novelty.out_of_range(low) == novelty.out_of_range(high) == 0
    assert novelty.out_of_range(low - 0.9 * slack) == 0
    beyond = np.zeros(6)
    beyond[:3] = high[:3] + 1.1 * slack[:3]
    beyond[3] = low[3] - 1.1 * slack[3]
    assert novelty.out_of_range(beyond) == 4
    # many σ below where the reference corals reached the clip is within their range; above them it is not
    assert novelty.out_of_range(np.array([0, 0, 0, 0, 0, -50.0])) == 0
    assert novelty.out_of_range(np.array([0, 0, 0, 0, 0, 1.1 * slack[5]])) == 1


def test_predict_counts_out_of_range_against_the_reference_not_the_clamp():
    model = _widened(_model())
    cloud = _cloud(seed=99)
    standard = standardised_descriptors(model, model_descriptors(SETTINGS, cloud))
    # a standardisation made on other corals: the reference corals lie far out, and so does this one, alike
    shift = np.zeros_like(standard)
    shift[0] = 8.0
    model.network.descriptor_mean -= torch.as_tensor(shift * model.network.descriptor_std.numpy())
    moved = standardised_descriptors(model, model_descriptors(SETTINGS, cloud))
    assert moved[0] == pytest.approx(standard[0] + 8.0, abs=1e-4)
    assert model.network.descriptors_out_of_range(torch.from_numpy(model_descriptors(SETTINGS, cloud))) >= 1
    model.novelty = Novelty.from_reference(model.novelty.reference + shift, trained_views=30)
    assert predict_cloud(model, cloud).descriptors_out_of_range == 0
    # and without a reference, the clamp's ±5 σ still counts
    model.novelty = None
    assert predict_cloud(model, cloud).descriptors_out_of_range >= 1


def test_one_sidedness_tells_a_ring_from_an_arc():
    def cameras(start_deg, span_deg, count, height=0.5):
        angles = np.radians(np.linspace(start_deg, start_deg + span_deg, count))
        return np.stack([3 * np.cos(angles) + 1, 3 * np.sin(angles) - 2, np.full(count, height)], axis=1)

    centre = np.array([1.0, -2.0, 0.0])
    assert one_sidedness(cameras(10, 360 - 12, 30), centre) < 0.01
    assert one_sidedness(cameras(-40, 80, 16), centre) == pytest.approx(math.sin(math.radians(40)) / math.radians(40) * 1.0,
                                                                      abs=0.03)
    assert one_sidedness(cameras(70, 0, 4), centre) == pytest.approx(1.0)
    assert one_sidedness(np.array([[1.0, -2.0, 5.0]]), centre) == 0.0  # straight above


def test_a_reference_set_too_small_is_refused():
    with pytest.raises(CoralmeterError, match="reference set"):
        Novelty.from_reference(_reference(n=5), trained_views=30)


def _rows(rng, source, n, feature, spread):
    """Relative errors ~ N(0, sqrt(0.1² + (spread·feature)²)) around μ = 1."""
    rows = []
    for _ in range(n):
        f = np.array([feature * rng.uniform(0.5, 1.5), 0.0, 0.0, 0.0])
        sd = math.sqrt(0.1**2 + (spread * f[0]) ** 2)
        mean = 1.0
        truth = mean * (1 - rng.normal(0, sd))
        rows.append(CalibrationRow(source=source, truth={"volume": truth, "surface_area": truth},
                                   mean={"volume": mean, "surface_area": mean},
                                   network_std={"volume": 0.05, "surface_area": 0.05}, features=f))
    return rows


def test_the_fit_widens_sigma_where_inputs_are_unlike_and_keeps_it_where_they_are_not():
    rng = np.random.default_rng(1)
    like, unlike = _rows(rng, "val", 400, 0.0, 0.0), _rows(rng, "other", 100, 2.0, 0.25)
    c, w, _ = fit_widening(like + unlike, "volume")
    assert c == pytest.approx(2.0, rel=0.25)  # the network's 0.05 against the true 0.1
    assert w[0] == pytest.approx(0.25, rel=0.35) and w[1] == w[2] == w[3] == 0.0
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    novelty.scale["volume"], novelty.weights["volume"] = c, w
    # with the validation temperature alone (here 2.0), the unlike corals are mostly outside their intervals
    assert coverage(unlike, "volume", None, 2.0) < 0.6
    for rows in (like, unlike):
        assert 0.83 <= coverage(rows, "volume", novelty) <= 0.97


def test_too_few_calibration_corals_are_refused():
    rows = _rows(np.random.default_rng(0), "val", 3, 0.0, 0.0)
    with pytest.raises(CoralmeterError, match="at least 5"):
        fit_widening(rows, "volume")


def _model() -> LoadedModel:
    torch.manual_seed(0)
    network = build_regressor(SETTINGS)
    network.set_target_prior(volume=0.05, surface_area=2.0)
    network.eval()
    return LoadedModel(network=network, settings=SETTINGS, recipe=RECIPE,
                       calibration={"volume": 0.7, "surface_area": 1.3}, calibrated=True)


def _cloud(seed=0, stretch=1.0) -> PointCloud:
    rng = np.random.default_rng(seed)
    points = rng.normal(size=(500, 3)) * np.array([1.0, 1.0, stretch])
    return PointCloud(points=points, confidence=rng.uniform(0.2, 1, 500), centre=np.zeros(3), scale=6.0,
                      meta={"extractor": "depth", "settings": {"noise": True, "selection": "all"}})


def _widened(model: LoadedModel) -> LoadedModel:
    reference = np.stack([standardised_descriptors(model, model_descriptors(SETTINGS, _cloud(seed)))
                          for seed in range(12)])
    model.novelty = Novelty.from_reference(reference, trained_views=30)
    model.novelty.scale = {"volume": 0.7, "surface_area": 1.3}
    model.novelty.weights = {"volume": [0.3, 0.2, 0.5, 0.6], "surface_area": [0.1, 0.4, 0.5, 0.7]}
    return model


def test_predict_widens_sigma_with_the_distance_and_not_the_mean(tmp_path):
    plain, model = _model(), _widened(_model())
    like, unlike = _cloud(seed=99), _cloud(seed=99, stretch=0.05)
    for cloud in (like, unlike):
        before, after = predict_cloud(plain, cloud), predict_cloud(model, cloud)
        assert after.volume == before.volume and after.surface_area == before.surface_area
        assert after.volume_std >= before.volume_std * (1 - 1e-9)
    far = predict_cloud(model, unlike)
    assert far.novelty["descriptor_distance"] > 2 and far.novelty["widening"]["volume"] > 1.5
    assert far.volume_std / far.volume == pytest.approx(
        model.novelty.relative_std("volume", far.network_std["volume"] / far.volume,
                                   model.novelty.features(standardised_descriptors(
                                       model, model_descriptors(SETTINGS, unlike)), 30, None, False)))
    # a cloud of another extractor than the training clouds' (predict --force) counts as unlike too
    carved = _cloud(seed=99)
    carved.meta["extractor"] = "carve"
    assert predict_cloud(model, carved).novelty["extractor_forced"] is True
    assert predict_cloud(model, carved).volume_std > predict_cloud(model, like).volume_std
    # the uncalibrated σ is the network's own, never widened
    raw = predict_cloud(model, unlike, calibrated=False)
    assert raw.novelty is None and raw.volume_std == pytest.approx(far.network_std["volume"])

    export_weights(model, tmp_path / "widened.pt")
    loaded = load_model(tmp_path / "widened.pt")
    assert loaded.novelty is not None and loaded.novelty.weights == model.novelty.weights
    assert predict_cloud(loaded, unlike) == far


def test_a_widening_of_another_version_is_ignored_with_a_warning(tmp_path, caplog):
    model = _widened(_model())
    export_weights(model, tmp_path / "widened.pt")
    data = torch.load(tmp_path / "widened.pt", weights_only=False)
    data["novelty"]["version"] = 999
    torch.save(data, tmp_path / "future.pt")
    loaded = load_model(tmp_path / "future.pt")
    assert loaded.novelty is None and "another version" in caplog.text


def test_sigma_stops_widening_where_the_calibration_corals_end():
    rng = np.random.default_rng(2)
    rows = _rows(rng, "val", 200, 0.0, 0.0) + _rows(rng, "other", 100, 0.5, 0.4)
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    fit_novelty(novelty, rows, {"volume": 1.0, "surface_area": 1.0})
    top = max(r.features[0] for r in rows)
    assert novelty.feature_max[0] == pytest.approx(top) and novelty.feature_max[1] == 0.0
    edge = novelty.relative_std("volume", 0.05, np.array([top, 0, 0, 0]))
    assert novelty.relative_std("volume", 0.05, np.array([0.5 * top, 0, 0, 0])) < edge
    # 20× farther than any calibration coral: σ no wider than at the farthest one, and said so
    assert novelty.relative_std("volume", 0.05, np.array([20 * top, 0, 0, 0])) == pytest.approx(edge)
    assert novelty.beyond_calibration(np.array([20 * top, 0, 0, 0])) == ["descriptors"]
    assert novelty.beyond_calibration(np.array([top, 0, 0, 0])) == []
    # fewer views than any calibration coral had: but no σ widens with views here, so not named
    assert novelty.beyond_calibration(np.array([0, 1.0, 0, 0])) == []
    restored = Novelty.from_dict(novelty.to_dict())
    assert restored.feature_max == novelty.feature_max
    # a widening recorded without the range (older calibrations) is not capped
    legacy = novelty.to_dict()
    del legacy["feature_max"]
    uncapped = Novelty.from_dict(legacy)
    assert uncapped.beyond_calibration(np.array([20 * top, 0, 0, 0])) == []
    assert uncapped.relative_std("volume", 0.05, np.array([20 * top, 0, 0, 0])) > 5 * edge


def test_predict_warns_when_the_input_lies_beyond_the_calibration_corals():
    model = _widened(_model())
    unlike = _cloud(seed=99, stretch=0.05)
    far = predict_cloud(model, unlike)
    model.novelty.feature_max = [0.5, 0.0, 0.0, 0.0]
    capped = predict_cloud(model, unlike)
    assert capped.volume == far.volume and capped.volume_std < far.volume_std
    assert capped.novelty["beyond_calibration"] == ["descriptors"]
    codes = [w["code"] for w in novelty_warnings(capped)]
    assert "beyond_calibration" in codes and "beyond_calibration" not in [w["code"] for w in novelty_warnings(far)]


def test_the_embedding_distance_is_one_for_a_training_like_embedding_and_large_for_an_unlike_one():
    rng = np.random.default_rng(3)
    # training embeddings on a low-dimensional subspace of 40 channels, with a little noise
    basis = rng.normal(size=(4, 40))
    train = rng.normal(size=(300, 4)) @ basis + 0.01 * rng.normal(size=(300, 40))
    reference = EmbeddingReference.from_embeddings(train)
    like = reference.distance(rng.normal(size=4) @ basis)
    off = reference.distance(rng.normal(size=4) @ basis + 0.5 * rng.normal(size=40))  # off the subspace
    assert 0.3 < like < 2.0 and off > 5 * like
    restored = EmbeddingReference.from_dict(reference.to_dict())
    assert restored.distance(train[0]) == pytest.approx(reference.distance(train[0]))
    with pytest.raises(CoralmeterError, match="another network"):
        reference.distance(np.zeros(39))
    with pytest.raises(CoralmeterError, match="more than"):
        EmbeddingReference.from_embeddings(train[:5])


def test_a_widening_of_the_previous_version_still_widens_without_the_embedding(tmp_path):
    model = _widened(_model())
    export_weights(model, tmp_path / "widened.pt")
    data = torch.load(tmp_path / "widened.pt", weights_only=False)
    previous = dict(data["novelty"], version=3, features=list(FEATURES[:4]))
    del previous["embedding"]
    torch.save({**data, "novelty": previous}, tmp_path / "previous.pt")
    loaded = load_model(tmp_path / "previous.pt")
    assert loaded.novelty is not None and loaded.novelty.embedding is None
    unlike = _cloud(seed=99, stretch=0.05)
    assert predict_cloud(loaded, unlike) == predict_cloud(model, unlike)
    assert predict_cloud(loaded, unlike).novelty["embedding_distance"] is None


def test_sigma_widens_with_the_network_embedding_of_an_unlike_cloud():
    model = _widened(_model())
    references = [predict_cloud(model, _cloud(seed), calibrated=False).embedding for seed in range(12)]
    model.novelty.embedding = EmbeddingReference.from_embeddings(np.stack(references))
    model.novelty.weights = {"volume": [0, 0, 0, 0, 0.5], "surface_area": [0, 0, 0, 0, 0.5]}
    like, unlike = predict_cloud(model, _cloud(seed=99)), predict_cloud(model, _cloud(seed=99, stretch=0.05))
    assert like.embedding.shape == (2 * (16 + 64),)  # both heads' inputs: backbone embedding + descriptor MLP
    assert unlike.novelty["embedding_distance"] > 2 * like.novelty["embedding_distance"]
    assert unlike.novelty["widening"]["volume"] > like.novelty["widening"]["volume"]
    assert unlike.volume == predict_cloud(_model(), _cloud(seed=99, stretch=0.05)).volume  # μ untouched
    model.novelty.weights = {"volume": [0, 0, 0, 0, 5.0], "surface_area": [0, 0, 0, 0, 5.0]}
    (unfamiliar,) = [w for w in novelty_warnings(predict_cloud(model, _cloud(seed=99, stretch=0.05)))
                     if w["code"] == "unfamiliar"]
    assert "what the network makes of it" in unfamiliar["message"]


def _alarm_row(views=0.0, one_sided=0.0, forced=0.0, embedding=0.0, error=0.0, source="val") -> CalibrationRow:
    """A coral measured with μ 1, network σ 0.1 and |μ - truth| / μ = ``error`` in both targets."""
    truth = 1.0 - error
    return CalibrationRow(source=source, truth={"volume": truth, "surface_area": truth},
                          mean={"volume": 1.0, "surface_area": 1.0}, network_std={"volume": 0.1, "surface_area": 0.1},
                          features=np.array([0.0, views, one_sided, forced, embedding]))


def test_the_shape_alarm_is_the_95th_percentile_of_corals_captured_like_the_training_scenes():
    alike = [_alarm_row(embedding=e) for e in np.linspace(0.0, 1.0, 101)]
    # corals of other captures lie far in embedding for their capture's sake: they do not move the alarm
    others = [_alarm_row(views=0.7, embedding=5.0)] * 30 + [_alarm_row(one_sided=0.9, embedding=5.0)] * 30 \
        + [_alarm_row(forced=1.0, embedding=9.0)] * 30
    assert fit_shape_alarm(alike + others) == pytest.approx(0.95)
    assert fit_shape_alarm(alike[:19] + others) is None  # too few captured alike
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    assert not novelty.unfamiliar_shape(np.array([0.0, 0.0, 0.0, 0.0, 3.0]))  # not fitted: never raised
    novelty.shape_alarm = 0.95
    assert novelty.unfamiliar_shape(np.array([0.0, 0.0, 0.05, 0.0, 1.2]))
    assert not novelty.unfamiliar_shape(np.array([0.0, 0.0, 0.0, 0.0, 0.9]))
    for other in ([0.0, 0.7, 0.0, 0.0, 3.0], [0.0, 0.0, 0.9, 0.0, 3.0], [0.0, 0.0, 0.0, 1.0, 3.0]):
        assert not novelty.unfamiliar_shape(np.array(other)), other  # another capture: the distance tells the capture
    assert not novelty.unfamiliar_shape(np.array([0.0, 0.0, 0.0, 0.0]))  # a widening without the embedding
    assert Novelty.from_dict(novelty.to_dict()).shape_alarm == pytest.approx(0.95)
    earlier = novelty.to_dict()
    del earlier["shape_alarm"]
    assert Novelty.from_dict(earlier).shape_alarm is None


def test_predict_warns_of_an_unfamiliar_shape_past_the_alarm_only():
    model = _widened(_model())
    references = [predict_cloud(model, _cloud(seed), calibrated=False).embedding for seed in range(12)]
    model.novelty.embedding = EmbeddingReference.from_embeddings(np.stack(references))
    unlike = _cloud(seed=99, stretch=0.05)
    distance = predict_cloud(model, unlike).novelty["embedding_distance"]
    model.novelty.shape_alarm = distance - 1.0 + 0.01
    quiet = predict_cloud(model, unlike)
    assert quiet.novelty["unfamiliar_shape"] is False
    assert "unfamiliar_shape" not in [w["code"] for w in novelty_warnings(quiet)]
    model.novelty.shape_alarm = distance - 1.0 - 0.01
    raised = predict_cloud(model, unlike)
    assert raised.novelty["unfamiliar_shape"] is True and raised.volume_std == quiet.volume_std  # σ untouched
    (shape,) = [w for w in novelty_warnings(raised) if w["code"] == "unfamiliar_shape"]
    assert f"({distance:.2f}× their spacing)" in shape["message"] and "never learnt" in shape["message"]
    model.novelty.alarm_widening = {"volume": 3.0, "surface_area": 2.0}
    widened = predict_cloud(model, unlike)
    assert widened.volume_std == pytest.approx(3.0 * quiet.volume_std)
    assert widened.surface_area_std == pytest.approx(2.0 * quiet.surface_area_std)
    assert widened.novelty["widening"]["volume"] == pytest.approx(3.0 * quiet.novelty["widening"]["volume"])
    assert widened.novelty["alarm_widening"] == {"volume": 3.0, "surface_area": 2.0} and raised.novelty["alarm_widening"] is None
    (shape,) = [w for w in novelty_warnings(widened) if w["code"] == "unfamiliar_shape"]
    assert "widened ×3.0 in volume and ×2.0 in area" in shape["message"]
    # the alarm's part of the widening is told by unfamiliar_shape alone, the rest by unfamiliar
    (unfamiliar,) = [w for w in novelty_warnings(widened) if w["code"] == "unfamiliar"]
    assert f"×{quiet.novelty['widening']['volume']:.1f} (volume)" in unfamiliar["message"]
    alone = Prediction(1.0, 0.3, 1.0, 0.2, 10, novelty=dict(widened.novelty, widening={"volume": 3.0, "surface_area": 2.0}))
    assert [w["code"] for w in novelty_warnings(alone)] == ["unfamiliar_shape"]
    model.novelty.shape_alarm = distance - 1.0 + 0.01
    assert predict_cloud(model, unlike).volume_std == pytest.approx(quiet.volume_std)  # within the alarm: not widened


def test_keeping_the_widening_fits_only_the_shape_alarm(tmp_path):
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    novelty.scale = {"volume": 0.6, "surface_area": 0.8}
    novelty.weights = {"volume": [0.3, 0.2, 0.5, 0.6], "surface_area": [0.1, 0.4, 0.5, 0.7]}  # an earlier version's four
    novelty.feature_max = [1.0, 1.0, 1.0, 1.0]
    novelty.embedding = EmbeddingReference.from_embeddings(np.random.default_rng(0).normal(size=(20, 8)))
    rows = [_alarm_row(embedding=e) for e in np.linspace(0.0, 1.0, 41)]
    report = fit_novelty(novelty, rows, {"volume": 0.6, "surface_area": 0.8}, keep_widening=True)
    assert novelty.scale == {"volume": 0.6, "surface_area": 0.8} and novelty.feature_max == [1.0, 1.0, 1.0, 1.0]
    assert novelty.weights["volume"] == [0.3, 0.2, 0.5, 0.6]
    assert novelty.shape_alarm == pytest.approx(0.95)
    assert report["val"]["unfamiliar_shape"] == pytest.approx(2 / 41)
    assert report["val"]["volume"]["coverage_before"] == report["val"]["volume"]["coverage_after"]

    export_weights(_model(), tmp_path / "plain.pt")
    with pytest.raises(CoralmeterError, match="no σ widening to keep"):
        calibrate(tmp_path / "plain.pt", tmp_path, [tmp_path], tmp_path / "out.pt", keep_widening=True)
    assert not (tmp_path / "out.pt").exists()


def test_the_shipped_model_carries_the_shape_alarm_beside_its_widening():
    shipped = load_model(None)
    assert shipped.novelty is not None and shipped.novelty.embedding is not None
    assert 0.0 < shipped.novelty.shape_alarm < 1.0
    assert all(w == 0.0 for w in np.asarray(shipped.novelty.weights["volume"])[len(FEATURES[:4]):])  # σ as fitted in 0.8.0
    assert shipped.novelty.alarm_widening["volume"] == 1.0 and shipped.novelty.alarm_widening["surface_area"] > 2.0


def test_the_shipped_model_widens_sigma_for_close_ups_with_an_alarm_of_their_own():
    novelty = load_model(None).novelty
    # fitted on 58 close-ups of fresh colonies rendered at margins 0.8 and 0.6 (0.28.0)
    assert novelty.cut_widening["volume"] > 1.1 and novelty.cut_widening["surface_area"] == 1.0
    assert novelty.cut_range == (0.1, 1.0) and novelty.cut_alarm > novelty.shape_alarm
    assert sum(novelty.fitted_on["cut_sources"].values()) == 58


def test_the_shipped_photo_model_carries_a_shape_alarm_of_its_own():
    photos = load_model(default_checkpoint("photos"))
    assert photos.source != load_model(None).source and photos.novelty.embedding is not None
    assert 0.0 < photos.novelty.shape_alarm < 1.0 and photos.novelty.trained_views == 30
    # widened where the alarm is raised, as far as Infinigen colonies given as photos beyond it needed (0.24.0)
    assert photos.novelty.alarm_widening["volume"] > 1.0 and photos.novelty.alarm_widening["surface_area"] > 1.0
    assert photos.novelty.second_opinion is None and photos.second is None
    # fine-tuned from default.pt, it standardises descriptors as that model does: a quarter of its own training
    # corals lie beyond ±5 σ there, so out_of_range is counted against their range instead (0.31.0)
    assert (np.abs(photos.novelty.reference) > 5).any(axis=1).mean() > 0.2
    # σ of volume widened for blurred photos, fitted on 28 fresh colonies photographed blurred (0.27.0)
    assert photos.novelty.blur_widening["volume"] > 1.2 and photos.novelty.blur_widening["surface_area"] == 1.0
    assert photos.novelty.blur_range[0] == 0.9 and photos.novelty.blur_range[1] > 1.3
    # and for close-ups, with their own shape alarm, fitted on 57 close-ups of 49 fresh colonies (0.28.0)
    assert photos.novelty.cut_widening["volume"] > 1.2 and photos.novelty.cut_widening["surface_area"] > 1.2
    assert photos.novelty.cut_alarm > photos.novelty.shape_alarm and sum(photos.novelty.fitted_on["cut_sources"].values()) == 57


def _alarmed_novelty() -> Novelty:
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    novelty.scale = {"volume": 1.0, "surface_area": 1.0}
    novelty.weights = {t: [0.0] * len(FEATURES) for t in ("volume", "surface_area")}
    novelty.shape_alarm = 0.5
    return novelty


def test_the_alarm_widening_covers_90_percent_of_the_corals_beyond_the_alarm_and_no_others():
    novelty = _alarmed_novelty()
    # eleven corals beyond the alarm, 1.0, 1.1, … 2.0 times 1.645 σ off: ×1.9 holds 10 of them (91 %);
    # the corals within the alarm or captured otherwise, farther off, do not count
    beyond = [_alarm_row(embedding=0.8, error=Z_90 * 0.01 * k, source="unlike") for k in range(10, 21)]
    within = [_alarm_row(embedding=0.2, error=0.9)] * 50 + [_alarm_row(views=0.7, embedding=3.0, error=0.9)] * 50
    assert fit_alarm_widening(beyond + within, novelty, "volume") == pytest.approx(1.9)
    assert fit_alarm_widening(beyond[:4] + within, novelty, "volume") is None  # too few beyond the alarm
    close = [_alarm_row(embedding=0.8, error=0.01)] * 10
    assert fit_alarm_widening(close, novelty, "volume") == 1.0  # never narrower

    novelty.alarm_widening = {"volume": 9.0, "surface_area": 2.0}
    plain = novelty.relative_std("volume", 0.1, np.array([0.0, 0.0, 0.0, 0.0, 0.2]))
    assert novelty.relative_std("volume", 0.1, np.array([0.0, 0.0, 0.0, 0.0, 0.8])) == pytest.approx(9.0 * plain)
    assert novelty.relative_std("volume", 0.1, np.array([0.0, 0.0, 0.0, 0.0, 0.8]), alarm=False) == pytest.approx(plain)
    assert novelty.relative_std("surface_area", 0.1, np.array([0.0, 0.7, 0.0, 0.0, 3.0])) == pytest.approx(plain)  # not alike
    assert Novelty.from_dict(novelty.to_dict()).alarm_widening == {"volume": 9.0, "surface_area": 2.0}
    earlier = novelty.to_dict()
    del earlier["alarm_widening"]
    assert Novelty.from_dict(earlier).alarm_widening is None


def test_unlike_sources_fit_the_alarm_widening_and_nothing_else():
    novelty = _alarmed_novelty()
    novelty.embedding = EmbeddingReference.from_embeddings(np.random.default_rng(0).normal(size=(20, 8)))
    rows = [_alarm_row(embedding=e, error=0.05) for e in np.linspace(0.0, 1.0, 41)]
    unlike = [_alarm_row(embedding=2.0, error=0.5, source="infinigen")] * 6
    report = fit_novelty(novelty, rows, {"volume": 1.0, "surface_area": 1.0}, keep_widening=True, unlike=unlike)
    assert novelty.shape_alarm == pytest.approx(0.95)  # fitted on --fit alone
    assert novelty.scale == {"volume": 1.0, "surface_area": 1.0}
    assert novelty.alarm_widening["volume"] > 1.0 and report["infinigen"]["unfamiliar_shape"] == 1.0
    assert report["infinigen"]["volume"]["coverage_before"] == 0.0 and report["infinigen"]["volume"]["coverage_after"] == 1.0
    assert report["val"]["volume"]["coverage_before"] == report["val"]["volume"]["coverage_after"] == 1.0
    fit_novelty(novelty, rows, {"volume": 1.0, "surface_area": 1.0}, keep_widening=True)
    assert novelty.alarm_widening is None  # without unlike sources σ does not widen with the alarm


def test_the_disagreement_is_the_distance_of_the_log_answers():
    far = disagreement({"volume": 2.0, "surface_area": 3.0}, {"volume": 1.0, "surface_area": 3.0 * math.e})
    assert far["volume"] == pytest.approx(math.log(2.0)) and far["surface_area"] == pytest.approx(1.0)
    assert disagreement({"volume": 1.0, "surface_area": 1.0}, {"volume": -0.1, "surface_area": 1.0})["volume"] == FAR_DISAGREEMENT
    novelty = Novelty.from_reference(_reference(), trained_views=30)
    features = novelty.features(np.zeros(6), 30, disagreement={"volume": 0.3, "surface_area": 0.2})
    assert list(features[FEATURES.index("second_volume"):]) == pytest.approx([0.3, 0.2])
    assert list(novelty.features(np.zeros(6), 30)[FEATURES.index("second_volume"):]) == [0.0, 0.0]


def _second_model() -> LoadedModel:
    """Another network, its prior twice the volume: it reads every cloud otherwise."""
    torch.manual_seed(5)
    network = build_regressor(SETTINGS)
    network.set_target_prior(volume=0.1, surface_area=1.5)
    network.eval()
    return LoadedModel(network=network, settings=SETTINGS, recipe=RECIPE, calibrated=True)


def test_sigma_widens_with_a_second_models_disagreement_and_travels_with_the_file(tmp_path):
    model, second = _widened(_model()), _second_model()
    cloud = _cloud(seed=99)
    alone = predict_cloud(model, cloud)
    weights = {t: [0.0] * 5 + [0.8, 0.4] for t in ("volume", "surface_area")}
    model.novelty.weights = weights
    model.novelty.second_opinion = "second.pt"
    model.second = second
    paired = predict_cloud(model, cloud)
    theirs = predict_cloud(second, cloud, calibrated=False)
    assert paired.volume == alone.volume and paired.surface_area == alone.surface_area  # μ untouched
    assert paired.novelty["second_opinion"]["volume"] == pytest.approx(theirs.volume)
    expected = disagreement({"volume": paired.volume, "surface_area": paired.surface_area},
                            {"volume": theirs.volume, "surface_area": theirs.surface_area})
    assert expected["volume"] > 0.05
    features = model.novelty.features(standardised_descriptors(model, model_descriptors(SETTINGS, cloud)), 30,
                                      disagreement=expected)
    for target in ("volume", "surface_area"):
        relative = model.novelty.relative_std(target, paired.network_std[target] / getattr(paired, target), features)
        assert getattr(paired, f"{target}_std") == pytest.approx(relative * getattr(paired, target))
    assert paired.volume_std > alone.volume_std * 0.999 and alone.novelty["second_opinion"] is None

    # the second model is found beside the file (and, failing that, among the shipped weights), under its name
    export_weights(second, tmp_path / "second.pt")
    export_weights(model, tmp_path / "paired.pt")
    loaded = load_model(tmp_path / "paired.pt")
    assert loaded.second is not None and loaded.second.second is None
    reloaded = predict_cloud(loaded, cloud)
    assert (reloaded.volume_std, reloaded.surface_area_std) == pytest.approx((paired.volume_std, paired.surface_area_std))
    assert reloaded.novelty["second_opinion"]["checkpoint"] == str(tmp_path / "second.pt")
    (tmp_path / "second.pt").unlink()
    with pytest.raises(CoralmeterError, match="second model, second.pt, which is neither beside it"):
        load_model(tmp_path / "paired.pt")
    # a widening of the previous version reads no second model: its two features weigh nothing
    model.novelty.weights = {t: [0.3, 0.2, 0.5, 0.6, 0.1] for t in ("volume", "surface_area")}
    assert model.novelty.relative_std("volume", 0.1, features) == pytest.approx(
        model.novelty.relative_std("volume", 0.1, np.concatenate([features[:5], [0.0, 0.0]])))


def test_calibrate_refuses_a_second_opinion_it_would_not_find_or_not_fit(tmp_path):
    export_weights(_widened(_model()), tmp_path / "model.pt")
    (tmp_path / "elsewhere").mkdir()
    export_weights(_second_model(), tmp_path / "elsewhere" / "other.pt")
    with pytest.raises(CoralmeterError, match="give one of them"):
        calibrate(tmp_path / "model.pt", tmp_path, [tmp_path], tmp_path / "out.pt", keep_widening=True,
                  second_opinion=tmp_path / "elsewhere" / "other.pt")
    with pytest.raises(CoralmeterError, match="neither beside it"):
        calibrate(tmp_path / "model.pt", tmp_path, [tmp_path], tmp_path / "out.pt",
                  second_opinion=tmp_path / "elsewhere" / "other.pt")
    assert not (tmp_path / "out.pt").exists()


def _blur_row(texture_scale, error, source="blurred") -> CalibrationRow:
    row = _alarm_row(error=error, source=source)
    row.texture_scale = texture_scale
    return row


def test_the_blur_widening_covers_90_percent_of_the_blurred_captures_and_no_others():
    novelty = _alarmed_novelty()
    # eleven blurred captures, 1.0, 1.1, … 2.0 times 1.645 σ off: ×1.9 holds 10 of them (91 %); sharp captures
    # and those not measured (not photos), farther off, do not count
    blurred = [_blur_row(1.2 + 0.01 * k, Z_90 * 0.01 * k) for k in range(10, 21)]
    others = [_blur_row(0.7, 0.9)] * 30 + [_blur_row(None, 0.9)] * 30
    fit_blur_widening(blurred + others, novelty, 0.9)
    assert novelty.blur_widening == pytest.approx({"volume": 1.9, "surface_area": 1.9})
    assert novelty.blur_range == pytest.approx((0.9, 1.4))
    plain = novelty.relative_std("volume", 0.1, np.zeros(5))
    assert novelty.relative_std("volume", 0.1, np.zeros(5), texture_scale=1.3) == pytest.approx(1.9 * plain)
    for sharp in (0.9, 0.7, None):
        assert novelty.relative_std("volume", 0.1, np.zeros(5), texture_scale=sharp) == pytest.approx(plain)
    assert coverage(blurred, "volume", novelty) == pytest.approx(10 / 11)
    # blurrier than any blurred calibration capture: named, as a feature beyond the calibration corals is
    assert novelty.beyond_calibration(np.zeros(5), 1.5) == ["texture_scale"]
    assert novelty.beyond_calibration(np.zeros(5), 1.3) == novelty.beyond_calibration(np.zeros(5)) == []
    restored = Novelty.from_dict(novelty.to_dict())
    assert restored.blur_widening == novelty.blur_widening and restored.blur_range == novelty.blur_range
    earlier = novelty.to_dict()
    del earlier["blur_widening"], earlier["blur_range"]
    assert Novelty.from_dict(earlier).blur_widening is None and not Novelty.from_dict(earlier).blurred(1.3)
    # never narrower; too few blurred captures are refused
    fit_blur_widening([_blur_row(1.3, 0.001)] * 5, novelty, 0.9)
    assert novelty.blur_widening == {"volume": 1.0, "surface_area": 1.0}
    with pytest.raises(CoralmeterError, match="at least 5 captures whose photos' texture spans more than 0.9"):
        fit_blur_widening(blurred[:4] + others, novelty, 0.9)


def _cut_row(cut_share, error, source="close", texture_scale=None) -> CalibrationRow:
    row = _alarm_row(error=error, source=source)
    row.cut_share, row.texture_scale = cut_share, texture_scale
    return row


def test_the_cut_widening_covers_90_percent_of_the_close_ups_on_top_of_the_blur_widening():
    novelty = _alarmed_novelty()
    # eleven close-ups, 1.0 … 2.0 times 1.645 σ off: ×1.9 holds 10 of them; captures seen whole, or with a
    # twentieth of their views cut, or not measured, farther off, do not count
    cut = [_cut_row(0.3 + 0.01 * k, Z_90 * 0.01 * k) for k in range(10, 21)]
    others = [_cut_row(0.0, 0.9)] * 30 + [_cut_row(0.05, 0.9)] * 10 + [_cut_row(None, 0.9)] * 30
    fit_cut_widening(cut + others, novelty, 0.1)
    assert novelty.cut_widening == pytest.approx({"volume": 1.9, "surface_area": 1.9})
    assert novelty.cut_range == pytest.approx((0.1, 0.5))
    plain = novelty.relative_std("volume", 0.1, np.zeros(5))
    assert novelty.relative_std("volume", 0.1, np.zeros(5), cut_share=0.1) == pytest.approx(1.9 * plain)
    for whole in (0.09, 0.0, None):
        assert novelty.relative_std("volume", 0.1, np.zeros(5), cut_share=whole) == pytest.approx(plain)
    assert coverage(cut, "volume", novelty) == pytest.approx(10 / 11)
    assert novelty.beyond_calibration(np.zeros(5), cut_share=0.6) == ["cut_share"]
    assert novelty.beyond_calibration(np.zeros(5), cut_share=0.4) == []
    restored = Novelty.from_dict(novelty.to_dict())
    assert restored.cut_widening == novelty.cut_widening and restored.cut_range == novelty.cut_range
    earlier = novelty.to_dict()
    del earlier["cut_widening"], earlier["cut_range"]
    assert Novelty.from_dict(earlier).cut_widening is None and not Novelty.from_dict(earlier).cut(0.5)
    # refitted, the old cut widening is not compounded; a blurred close-up's blur widening is counted first
    fit_cut_widening(cut, novelty, 0.1)
    assert novelty.cut_widening == pytest.approx({"volume": 1.9, "surface_area": 1.9})
    novelty.blur_widening, novelty.blur_range = {"volume": 1.9, "surface_area": 1.0}, (0.9, 1.4)
    fit_cut_widening([_cut_row(r.cut_share, 1 - r.truth["volume"], texture_scale=1.2) for r in cut], novelty, 0.1)
    assert novelty.cut_widening == pytest.approx({"volume": 1.0, "surface_area": 1.9})
    with pytest.raises(CoralmeterError, match="at least 5 captures with 10% or more of their views cut"):
        fit_cut_widening(cut[:4] + others, novelty, 0.1)


def test_close_ups_have_a_shape_alarm_of_their_own():
    novelty = _alarmed_novelty()
    novelty.alarm_widening = {"volume": 9.0, "surface_area": 9.0}
    # 21 close-ups, all beyond the whole colonies' alarm (0.5) in embedding, 1.0 … 2.0 times 1.645 σ off: their own
    # alarm is the 95th percentile of their embeddings, and only the one beyond it gets the alarm's ×9
    embeddings = np.linspace(0.6, 1.6, 21)
    cut = [_cut_row(0.3, Z_90 * 0.01 * (10 + i / 2)) for i in range(21)]
    for row, embedding in zip(cut, embeddings):
        row.features = np.array([0.0, 0.0, 0.0, 0.0, embedding])
    fit_cut_widening(cut, novelty, 0.1)
    assert novelty.cut_alarm == pytest.approx(1.55) and novelty.alarm_for(0.3) == novelty.cut_alarm
    assert novelty.alarm_for(0.05) == novelty.alarm_for(None) == 0.5
    assert novelty.cut_widening == pytest.approx({"volume": 1.85, "surface_area": 1.85})  # 19 of the 21 within
    within, beyond = np.array([0.0, 0.0, 0.0, 0.0, 1.0]), np.array([0.0, 0.0, 0.0, 0.0, 1.6])
    assert not novelty.unfamiliar_shape(within, cut_share=0.3) and novelty.unfamiliar_shape(within)
    assert novelty.unfamiliar_shape(beyond, cut_share=0.3)
    plain = novelty.relative_std("volume", 0.1, within, alarm=False)
    assert novelty.relative_std("volume", 0.1, within, cut_share=0.3) == pytest.approx(1.85 * plain)
    assert novelty.relative_std("volume", 0.1, within) == pytest.approx(9.0 * plain)  # seen whole, the alarm's
    assert novelty.relative_std("volume", 0.1, beyond, cut_share=0.3) == pytest.approx(9.0 * 1.85 * plain)
    assert Novelty.from_dict(novelty.to_dict()).cut_alarm == novelty.cut_alarm
    earlier = novelty.to_dict()
    del earlier["cut_alarm"]
    assert Novelty.from_dict(earlier).cut_alarm is None and Novelty.from_dict(earlier).alarm_for(0.3) == 0.5
    # too few close-ups for an alarm of their own: the whole colonies' serves them
    fit_cut_widening(cut[:19], novelty, 0.1)
    assert novelty.cut_alarm is None and novelty.unfamiliar_shape(within, cut_share=0.3)


def test_calibrate_with_close_ups_alone_keeps_the_rest_of_the_calibration(tmp_path, monkeypatch):
    from coralmeter.evaluate import calibrate as calibration

    model = _widened(_model())
    model.novelty.blur_widening, model.novelty.blur_range = {"volume": 1.5, "surface_area": 1.2}, (0.9, 1.4)
    export_weights(model, tmp_path / "rendered.pt")  # a model of rendered scenes takes close-ups too
    measured = []

    def rows(model, novelty, root, split="all", source=None, progress=False, extractor=None, texture=False):
        measured.append((root.name, texture))
        return [_cut_row(0.3, Z_90 * 0.01 * k * 3.0, source=root.name) for k in range(10, 21)] + \
            [_cut_row(0.0, 0.5, source=root.name)] * 3

    monkeypatch.setattr(calibration, "calibration_rows", rows)
    report = calibrate(tmp_path / "rendered.pt", None, [], tmp_path / "cut.pt", cut=[tmp_path / "pc_m0.8_rec",
                                                                                      tmp_path / "pc_m0.6_rec"])
    assert measured == [("pc_m0.8_rec", True), ("pc_m0.6_rec", True)]
    before, after = load_model(tmp_path / "rendered.pt").novelty, load_model(tmp_path / "cut.pt").novelty
    assert after.scale == before.scale and after.weights == before.weights and before.cut_widening is None
    assert after.blur_widening == before.blur_widening
    assert after.cut_widening["volume"] > 1.0 and after.cut_range == pytest.approx((0.1, 0.3))
    assert after.fitted_on["cut_sources"] == {"pc_m0.8_rec": 11, "pc_m0.6_rec": 11}
    entry = report["pc_m0.8_rec (cut)"]
    assert entry["n"] == 11 and entry["volume"]["coverage_before"] < 0.9 <= entry["volume"]["coverage_after"]


def test_predict_widens_sigma_for_a_close_up_and_leaves_mu(tmp_path):
    from coralmeter.io.scene import load_scene
    from coralmeter.render import RenderConfig, render_scene
    from shapes import lobed_blob

    lobed_blob(4).export(tmp_path / "blob.ply")
    for name, margin in (("whole", 1.05), ("close", 0.6)):
        render_scene(tmp_path / "blob.ply", tmp_path / name,
                     RenderConfig(width=64, height=48, views=10, no_rgb=True, margin=margin), seed=2)
    whole, close = load_scene(tmp_path / "whole"), load_scene(tmp_path / "close")
    model = _widened(_model())
    model.novelty.cut_widening, model.novelty.cut_range = {"volume": 2.0, "surface_area": 1.5}, (0.1, 1.0)
    cloud = _cloud(seed=99)
    plain, widened = predict_cloud(model, cloud, scene=whole), predict_cloud(model, cloud, scene=close)
    assert plain.novelty["cut_share"] == 0.0 and widened.novelty["cut_share"] >= 0.2
    assert (widened.volume, widened.surface_area) == (plain.volume, plain.surface_area)
    assert widened.volume_std == pytest.approx(2.0 * plain.volume_std, rel=0.05)  # the views' spread differs a little
    assert widened.novelty["cut_widening"] == {"volume": 2.0, "surface_area": 1.5}
    assert plain.novelty["cut_widening"] is None
    # the cut's part of the widening is told by colony_cut, not by unfamiliar
    assert "unfamiliar" not in [w["code"] for w in novelty_warnings(widened)]
    model.novelty.cut_widening = None
    assert predict_cloud(model, cloud, scene=close).novelty["cut_share"] is None


def _photo_model() -> LoadedModel:
    model = _widened(_model())
    model.recipe = dataclasses.replace(RECIPE, capture="photos")
    return model


def test_calibrate_with_blurred_photos_alone_keeps_the_rest_of_the_calibration(tmp_path, monkeypatch):
    from coralmeter.evaluate import calibrate as calibration

    export_weights(_photo_model(), tmp_path / "photos.pt")
    measured = []

    def rows(model, novelty, root, split="all", source=None, progress=False, extractor=None, texture=False):
        measured.append((root, texture))
        return [_blur_row(1.2 + 0.01 * k, Z_90 * 0.01 * k * 3.0, source=root.name) for k in range(10, 21)]

    monkeypatch.setattr(calibration, "calibration_rows", rows)
    report = calibrate(tmp_path / "photos.pt", None, [], tmp_path / "blur.pt", blurred=[tmp_path / "pb_blur_rec"])
    assert measured == [(tmp_path / "pb_blur_rec", True)]
    before, after = load_model(tmp_path / "photos.pt").novelty, load_model(tmp_path / "blur.pt").novelty
    assert after.scale == before.scale and after.weights == before.weights and before.blur_widening is None
    assert after.blur_widening["volume"] > 1.0 and after.blur_range == pytest.approx((0.9, 1.4))
    assert after.fitted_on["blur_sources"] == {"pb_blur_rec": 11}
    entry = report["pb_blur_rec (blurred)"]
    assert entry["n"] == 11 and entry["volume"]["coverage_before"] < 0.9 <= entry["volume"]["coverage_after"]
    # a model of rendered scenes, or one without a widening, is refused before anything is written
    export_weights(_widened(_model()), tmp_path / "rendered.pt")
    with pytest.raises(CoralmeterError, match="only a photo model's σ widens for blurred photos"):
        calibrate(tmp_path / "rendered.pt", None, [], tmp_path / "out.pt", blurred=[tmp_path / "pb_blur_rec"])
    plain = _model()
    plain.recipe = dataclasses.replace(RECIPE, capture="photos")
    export_weights(plain, tmp_path / "plain.pt")
    with pytest.raises(CoralmeterError, match="no σ widening to add a capture's to"):
        calibrate(tmp_path / "plain.pt", None, [], tmp_path / "out.pt", blurred=[tmp_path / "pb_blur_rec"])
    with pytest.raises(CoralmeterError, match="--reference"):
        calibrate(tmp_path / "photos.pt", None, [tmp_path], tmp_path / "out.pt")
    assert not (tmp_path / "out.pt").exists()


def test_predict_widens_sigma_for_a_scene_of_blurred_photos_and_leaves_mu(tmp_path):
    pytest.importorskip("cv2")
    from captures import sharp_and_blurred_reef
    from coralmeter.io.scene import load_scene
    from coralmeter.reconstruct.pipeline import RECONSTRUCT_KEY, photo_texture_scale

    sharp_and_blurred_reef(tmp_path)
    sharp, blurred = (dataclasses.replace(load_scene(tmp_path / name), meta={RECONSTRUCT_KEY: {}})
                      for name in ("sharp", "blurred"))
    sharp_scale, blurred_scale = photo_texture_scale(sharp), photo_texture_scale(blurred)
    assert blurred_scale > sharp_scale + 0.3
    assert photo_texture_scale(load_scene(tmp_path / "blurred")) is None  # not a scene reconstruct made

    model = _photo_model()
    model.novelty.blur_widening = {"volume": 2.0, "surface_area": 1.5}
    model.novelty.blur_range = ((sharp_scale + blurred_scale) / 2, blurred_scale + 0.1)
    cloud = _cloud(seed=99)
    plain, widened = predict_cloud(model, cloud, scene=sharp), predict_cloud(model, cloud, scene=blurred)
    assert (widened.volume, widened.surface_area) == (plain.volume, plain.surface_area)
    assert widened.volume_std == pytest.approx(2.0 * plain.volume_std)
    assert widened.surface_area_std == pytest.approx(1.5 * plain.surface_area_std)
    assert widened.novelty["texture_scale"] == pytest.approx(blurred_scale)
    assert widened.novelty["blur_widening"] == {"volume": 2.0, "surface_area": 1.5}
    assert plain.novelty["blur_widening"] is None and plain.novelty["texture_scale"] == pytest.approx(sharp_scale)
    # the blur's part of the widening is told by capture_differs, not by unfamiliar
    assert novelty_warnings(widened) == novelty_warnings(plain)
    model.novelty.blur_range = (model.novelty.blur_range[0], blurred_scale - 0.05)
    assert predict_cloud(model, cloud, scene=blurred).novelty["beyond_calibration"] == ["texture_scale"]
    # without a blur widening the photos are not read at all
    model.novelty.blur_widening = None
    assert predict_cloud(model, cloud, scene=blurred).novelty["texture_scale"] is None
