"""Model files: one loader for weights (.pt) and Lightning checkpoints (.ckpt), and its refusals."""

import dataclasses

import numpy as np
import pytest
import torch

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inference import (CHECKPOINT_KEY, LoadedModel, default_checkpoint, export_weights, load_model,
                                  model_record, predict_cloud)
from coralmeter.models.regressor import build_regressor
from coralmeter.models.settings import ModelSettings
from coralmeter.recipe import InputRecipe

SETTINGS = ModelSettings(k=4, channels=(8, 8), embedding=16, hidden=(8,), dropout=0.0, descriptors=True)
RECIPE = InputRecipe(extractor="depth", extractor_options={"noise": True, "selection": "all"}, n_points=64,
                     descriptors={"global": 1})


def _model(settings=SETTINGS, recipe=RECIPE, calibrated=True) -> LoadedModel:
    torch.manual_seed(0)
    network = build_regressor(settings)
    network.set_target_prior(volume=0.05, surface_area=2.0)
    network.eval()
    return LoadedModel(network=network, settings=settings, recipe=recipe,
                       calibration={"volume": 0.7, "surface_area": 1.3}, calibrated=calibrated,
                       trained_on={"train_corals": 3})


def _cloud(n=500, seed=0) -> PointCloud:
    rng = np.random.default_rng(seed)
    return PointCloud(points=rng.normal(size=(n, 3)), confidence=rng.uniform(0.2, 1, n), centre=np.zeros(3), scale=6.0,
                      meta={"extractor": "depth", "settings": {"noise": True, "selection": "all"}})


def _lightning_checkpoint(model: LoadedModel, path, calibration=None) -> None:
    """What Lightning writes for a CoralModule: prefixed weights, hyper-parameters and the record."""
    torch.save({
        "epoch": 0, "state_dict": {f"model.{k}": v for k, v in model.network.state_dict().items()},
        "hyper_parameters": {"config": {}},
        CHECKPOINT_KEY: model_record(model.settings, model.recipe, model.network.target_prior(), calibration),
    }, path)


def test_weights_round_trip_predicts_the_same(tmp_path):
    model = _model()
    export_weights(model, tmp_path / "weights.pt")
    loaded = load_model(tmp_path / "weights.pt")
    assert loaded.recipe == RECIPE and loaded.settings == SETTINGS and loaded.calibrated
    assert loaded.calibration == {"volume": 0.7, "surface_area": 1.3} and loaded.trained_on == {"train_corals": 3}
    first, second = predict_cloud(model, _cloud()), predict_cloud(loaded, _cloud())
    assert first == second
    assert first.volume > 0 and first.volume_std > 0 and first.n_points == 500


def test_checkpoints_and_weights_load_alike(tmp_path):
    model = _model()
    export_weights(model, tmp_path / "weights.pt")
    _lightning_checkpoint(model, tmp_path / "best.ckpt", calibration=model.calibration)
    from_ckpt, from_pt = load_model(tmp_path / "best.ckpt"), load_model(tmp_path / "weights.pt")
    assert from_ckpt.recipe == from_pt.recipe and from_ckpt.calibration == from_pt.calibration
    assert predict_cloud(from_ckpt, _cloud()) == predict_cloud(from_pt, _cloud())


def test_a_checkpoint_without_calibration_says_so(tmp_path):
    _lightning_checkpoint(_model(), tmp_path / "last.ckpt")
    loaded = load_model(tmp_path / "last.ckpt")
    assert not loaded.calibrated and loaded.calibration == {"volume": 1.0, "surface_area": 1.0}


def test_calibration_scales_sigma_only():
    model = _model()
    raw, calibrated = predict_cloud(model, _cloud(), calibrated=False), predict_cloud(model, _cloud())
    assert calibrated.volume == raw.volume
    assert calibrated.volume_std == pytest.approx(0.7 * raw.volume_std)
    assert calibrated.surface_area_std == pytest.approx(1.3 * raw.surface_area_std)


@pytest.mark.parametrize("content", [b"", b"not a checkpoint at all", b"PK\x03\x04 truncated zip"])
def test_corrupt_files_are_user_errors(tmp_path, content):
    path = tmp_path / "model.pt"
    path.write_bytes(content)
    with pytest.raises(CoralmeterError, match="is not a coralmeter checkpoint"):
        load_model(path)


def test_a_truncated_weights_file_is_a_user_error(tmp_path):
    export_weights(_model(), tmp_path / "weights.pt")
    data = (tmp_path / "weights.pt").read_bytes()
    (tmp_path / "cut.pt").write_bytes(data[: len(data) // 2])
    with pytest.raises(CoralmeterError, match="cannot be read"):
        load_model(tmp_path / "cut.pt")


def test_foreign_and_old_files_are_refused_with_what_to_do(tmp_path):
    torch.save({"weights": [1, 2, 3]}, tmp_path / "other.pt")
    with pytest.raises(CoralmeterError, match="not a coralmeter checkpoint"):
        load_model(tmp_path / "other.pt")
    torch.save({"state_dict": {}, "hyper_parameters": {"config": {}}}, tmp_path / "old.ckpt")
    with pytest.raises(CoralmeterError, match="without coralmeter's input recipe.*weights.pt"):
        load_model(tmp_path / "old.ckpt")
    with pytest.raises(CoralmeterError, match="does not exist"):
        load_model(tmp_path / "missing.pt")


def test_weights_of_another_architecture_are_refused(tmp_path):
    export_weights(_model(), tmp_path / "weights.pt")
    data = torch.load(tmp_path / "weights.pt", weights_only=False)
    data["model"]["channels"] = [16, 16]
    torch.save(data, tmp_path / "edited.pt")
    with pytest.raises(CoralmeterError, match="do not fit the architecture"):
        load_model(tmp_path / "edited.pt")


def test_a_recipe_this_version_cannot_honour_is_refused(tmp_path):
    export_weights(_model(recipe=dataclasses.replace(RECIPE, descriptors={"global": 0})), tmp_path / "old.pt")
    with pytest.raises(CoralmeterError, match=r"reads descriptor groups \{'global': 0\}.*retrain"):
        load_model(tmp_path / "old.pt")
    data = torch.load(tmp_path / "old.pt", weights_only=False)
    data["recipe"]["from_the_future"] = 1
    torch.save(data, tmp_path / "new.pt")
    with pytest.raises(CoralmeterError, match="newer coralmeter"):
        load_model(tmp_path / "new.pt")


def test_version_0_3_weights_load_with_their_recipe_reconstructed(tmp_path):
    model = _model()
    torch.save({"format": "coralmeter-weights/1",
                "config": {"extractor": "depth", "model": dataclasses.asdict(SETTINGS),
                           "sampling": {"n_points": 64, "selection": "all", "use_confidence": True}},
                "state_dict": model.network.state_dict(), "target_prior": model.network.target_prior(),
                "calibration": {"volume": 0.5, "surface_area": 0.6},
                "trained_on": {"extractor_options": {"noise": True}}}, tmp_path / "v03.pt")
    loaded = load_model(tmp_path / "v03.pt")
    assert loaded.recipe.extractor_options["noise"] is True and loaded.recipe.extractor_options["max_points"] == 200_000
    assert loaded.recipe.n_points == 64 and loaded.recipe.descriptors == {"global": 1}
    assert loaded.calibration == {"volume": 0.5, "surface_area": 0.6}


def test_the_shipped_model_records_its_whole_recipe():
    model = load_model(default_checkpoint())
    recipe = model.recipe
    assert model.calibrated and recipe.extractor == "depth" and recipe.extractor_options["noise"] is True
    assert recipe.n_points == 512 and recipe.capture == "rendered"
    assert recipe.descriptors == {"global": 1, "local_shape": 2, "silhouettes": 1}
    assert (recipe.render["width"], recipe.render["height"]) == (512, 384)
    # trained on many captures: what varied among its training scenes is not part of its recipe
    assert not {"views", "layout", "fov_range_deg", "margin"} & set(recipe.render)
    # σ widening for unlike inputs, fitted on held-out captures and sources
    from coralmeter.novelty import EARLIER_FEATURES, FEATURES

    novelty = model.novelty
    # σ widens below the fewest views it trained on (rings of 8), not below the typical 30
    assert novelty is not None and novelty.trained_views == 8 and len(novelty.reference) >= 100
    # a widening of this version or of one that still loads (its later features then weigh 0)
    known = {len(FEATURES)} | {len(features) for features in EARLIER_FEATURES.values()}
    assert all(len(novelty.weights[t]) in known for t in ("volume", "surface_area"))
    assert model.calibration == novelty.scale


def test_the_shipped_photo_model_reads_photo_path_clouds_and_is_calibrated_for_unlike_inputs():
    model = load_model(default_checkpoint("photos"))
    recipe = model.recipe
    # the photo path's stereo depth is noisy already: no synthetic noise on top
    assert recipe.capture == "photos" and recipe.extractor == "depth" and recipe.extractor_options["noise"] is False
    assert recipe.descriptors == load_model(default_checkpoint()).recipe.descriptors
    assert model.calibrated and model.novelty is not None and len(model.novelty.reference) >= 100
    assert model.calibration == model.novelty.scale
