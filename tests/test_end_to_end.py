"""generate → render → extract → train → evaluate → predict, shrunk to run in a minute on CPU."""

import csv
import dataclasses
import json
import shutil

import pytest

from coralmeter.cli import main
from coralmeter.extract import extract_dataset
from coralmeter.extract.base import PointCloud
from coralmeter.generate import GenerateConfig, generate_dataset
from coralmeter.io.dataset import Dataset
from coralmeter.render import RenderConfig, render_dataset
from coralmeter.train import preset
from coralmeter.train import train
from coralmeter.train.module import CoralModule

SPLITS = ["train"] * 4 + ["val", "test"]


@pytest.fixture(scope="module")
def small_dataset(tmp_path_factory):
    root = tmp_path_factory.mktemp("e2e") / "dataset"
    generate_dataset(root, GenerateConfig(count=len(SPLITS), seed=3, resolution=48), progress=False)
    dataset = Dataset(root)
    # Fix the split so that a six-coral dataset has train, val and test corals.
    records = [dataclasses.replace(r, split=s) for r, s in zip(dataset.records(), SPLITS)]
    dataset.write_records(records)
    render_dataset(root, RenderConfig(width=64, height=48, views=8, no_rgb=True), progress=False)
    extract_dataset(root, "depth", options={"noise": True}, progress=False)
    return root


def test_pipeline_end_to_end(small_dataset, tmp_path, capsys):
    config = preset("tiny")
    result = train(small_dataset, tmp_path / "run", config, progress=False)
    assert result.best_checkpoint.is_file() and result.weights.is_file()
    assert (tmp_path / "run" / "metrics.csv").is_file()
    assert (tmp_path / "run" / "predictions_val.csv").is_file()
    assert set(result.calibration) == {"volume", "surface_area"}
    from coralmeter.inference import load_model

    # the descriptor groups the tiny preset reads are cached beside each cloud, not in it
    dataset = Dataset(small_dataset)
    cache = json.loads(dataset.descriptors_path("coral_000000", "depth").read_text())
    assert set(cache) == {"global", "local_shape", "silhouettes"}
    assert "descriptors" not in PointCloud.load(dataset.points_path("coral_000000", "depth")).meta

    # the recipe says the clouds were noisy depth clouds of 8-view 64x48 renders; both files carry it
    weights, checkpoint = load_model(result.weights), load_model(result.best_checkpoint)
    assert weights.recipe == checkpoint.recipe
    assert weights.recipe.extractor == "depth" and weights.recipe.extractor_options["noise"] is True
    assert weights.recipe.render["views"] == 8 and weights.recipe.render["width"] == 64
    assert weights.recipe.descriptors == {"global": 1, "local_shape": 2, "silhouettes": 1}
    assert weights.calibrated and checkpoint.calibrated and weights.calibration == checkpoint.calibration

    assert main(["evaluate", "--dataset", str(small_dataset), "--checkpoint", str(result.weights),
                 "--out", str(tmp_path / "eval")]) == 0
    metrics = json.loads((tmp_path / "eval" / "metrics.json").read_text())
    for target in ("volume", "surface_area"):
        assert set(metrics[target]) >= {"mae", "mape_mean", "mape_median", "rmse", "n"}
        assert metrics[target]["n"] == 1
    assert (tmp_path / "eval" / "predictions.csv").read_text().startswith("id,")
    assert (tmp_path / "eval" / "pred_vs_truth.png").is_file()
    capsys.readouterr()

    scene = Dataset(small_dataset).scene_dir("coral_000005")
    assert main(["predict", str(scene), "--checkpoint", str(result.weights), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert set(answer) == {"volume", "volume_std", "surface_area", "surface_area_std", "units", "extractor",
                           "n_points", "checkpoint", "warnings", "steps", "photos", "novelty"}
    assert answer["steps"] == ["extract", "predict"] and answer["photos"] is None and answer["novelty"] is None
    assert "scale_unknown" in [w["code"] for w in answer["warnings"]]
    assert answer["units"] == "normalized" and answer["volume"] > 0 and answer["surface_area_std"] > 0

    assert main(["predict", str(scene), "--checkpoint", str(result.weights), "--json", "--max-dimension", "10cm"]) == 0
    absolute = json.loads(capsys.readouterr().out)
    assert absolute["units"] == "cm" and "scale_unknown" not in [w["code"] for w in absolute["warnings"]]
    assert absolute["volume"] == pytest.approx(answer["volume"] * 1000, rel=1e-6)
    assert absolute["surface_area"] == pytest.approx(answer["surface_area"] * 100, rel=1e-6)

    assert main(["predict", str(scene), "--checkpoint", str(result.weights), "--extractor", "carve"]) == 2
    assert "trained on 'depth'" in capsys.readouterr().err

    # the paper's filtering step on the train split: worst corals flagged, the rest kept
    kept_path = tmp_path / "kept.txt"
    assert main(["filter", "--run", str(tmp_path / "run"), "--dataset", str(small_dataset), "--out", str(kept_path)]) == 0
    kept = kept_path.read_text().split()
    flagged = (tmp_path / "kept.flagged.csv").read_text().splitlines()[1:]
    assert len(kept) + len(flagged) == SPLITS.count("train") and 1 <= len(flagged) < 4
    assert all("relative" in line or "absolute" in line for line in flagged)

    # σ widening for unlike inputs, fitted on held-out corals, travels in the calibrated model
    calibrated = tmp_path / "calibrated.pt"
    assert main(["calibrate", "--fit", str(small_dataset), "--reference", str(small_dataset), "--reference-split", "all",
                 "--checkpoint", str(result.weights), "--out", str(calibrated)]) == 0
    assert "unfamiliar_shape" in capsys.readouterr().out
    widened = load_model(calibrated)
    assert widened.novelty.shape_alarm is None  # 6 calibration corals: too few for the shape alarm
    assert widened.novelty is not None and widened.novelty.fitted_on["sources"]["dataset"]["n"] == len(SPLITS)
    assert widened.novelty.embedding is not None and len(widened.novelty.embedding.points) == len(SPLITS)
    assert main(["predict", str(scene), "--checkpoint", str(calibrated), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["novelty"]["views"] == 8 and answer["novelty"]["descriptor_distance"] >= 0
    assert answer["novelty"]["embedding_distance"] >= 0 and answer["novelty"]["unfamiliar_shape"] is False
    assert main(["evaluate", "--dataset", str(small_dataset), "--checkpoint", str(calibrated),
                 "--out", str(tmp_path / "eval_widened")]) == 0
    with open(tmp_path / "eval_widened" / "predictions.csv", newline="") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == SPLITS.count("test")
    assert all(float(row["novelty"]) >= 0 and float(row["shape_novelty"]) >= 0 for row in rows)
    # a second model's disagreement as two more features: it travels by name and predict runs it
    shutil.copy(result.weights, tmp_path / "other.pt")
    assert main(["calibrate", "--fit", str(small_dataset), "--reference", str(small_dataset), "--reference-split", "all",
                 "--checkpoint", str(result.weights), "--second-opinion", str(tmp_path / "other.pt"),
                 "--out", str(tmp_path / "paired.pt")]) == 0
    capsys.readouterr()
    assert main(["predict", str(scene), "--checkpoint", str(tmp_path / "paired.pt"), "--json"]) == 0
    answer = json.loads(capsys.readouterr().out)
    assert answer["units"] == "normalized" and answer["novelty"]["second_opinion"]["volume"] == pytest.approx(answer["volume"])
    (tmp_path / "other.pt").unlink()
    assert main(["predict", str(scene), "--checkpoint", str(tmp_path / "paired.pt")]) == 2
    assert "neither beside it nor among the shipped weights" in capsys.readouterr().err
    assert main(["calibrate", "--fit", str(small_dataset), "--reference", str(small_dataset),
                 "--checkpoint", str(result.weights), "--out", str(tmp_path / "few.pt")]) == 2
    assert "reference set needs more than" in capsys.readouterr().err

    # clouds made without the noise model are refused by name, and measured with --force
    clean = tmp_path / "clean"
    shutil.copytree(small_dataset, clean, ignore=shutil.ignore_patterns("points", "descriptors"))
    extract_dataset(clean, "depth", progress=False)
    capsys.readouterr()
    assert main(["evaluate", "--dataset", str(clean), "--checkpoint", str(result.weights), "--out", str(tmp_path / "e2")]) == 2
    assert "extractor_options.noise: model True, input False" in capsys.readouterr().err
    assert main(["evaluate", "--dataset", str(clean), "--checkpoint", str(result.weights), "--out", str(tmp_path / "e2"),
                 "--force"]) == 0


class _WorseningModule(CoralModule):
    """Validation that gets worse every epoch, so only the first epoch is ever the best one."""

    def on_validation_epoch_end(self) -> None:
        self._val_outputs.clear()
        self.log("val_mape", float(self.current_epoch))


def test_last_checkpoint_is_the_epoch_that_ended_last_even_when_it_is_not_the_best(small_dataset, tmp_path,
                                                                                     monkeypatch):
    import torch

    monkeypatch.setattr("coralmeter.train.run.CoralModule", _WorseningModule)
    config = preset("tiny")
    config.max_epochs, config.monitor, config.patience = 3, "val_mape", 10
    result = train(small_dataset, tmp_path / "run", config, progress=False)
    checkpoints = result.best_checkpoint.parent
    assert torch.load(checkpoints / "best.ckpt", weights_only=False)["epoch"] == 0
    assert torch.load(checkpoints / "last.ckpt", weights_only=False)["epoch"] == 2
    assert sorted(p.name for p in checkpoints.iterdir()) == ["best.ckpt", "last.ckpt"]


def test_training_resumes_from_a_checkpoint(small_dataset, tmp_path):
    config = preset("tiny")
    config.max_epochs = 1
    first = train(small_dataset, tmp_path / "first", config, progress=False)
    config.max_epochs = 2
    second = train(small_dataset, tmp_path / "second", config, resume=tmp_path / "first" / "checkpoints" / "last.ckpt",
                   progress=False)
    import torch

    assert torch.load(second.best_checkpoint.parent / "last.ckpt", weights_only=False)["epoch"] == 1
    assert first.weights.is_file()


def test_fine_tuning_starts_from_the_given_weights(small_dataset, tmp_path):
    import torch

    from coralmeter.errors import CoralmeterError
    from coralmeter.inference import load_model

    config = preset("tiny")
    config.max_epochs = 1
    first = train(small_dataset, tmp_path / "first", config, progress=False)
    config.lr = 0.0  # no step moves the weights: the fine-tuned model is the starting one
    config.weight_decay = 0.0
    tuned = train(small_dataset, tmp_path / "tuned", config, progress=False, init_weights=first.weights)
    start, end = load_model(first.weights).network.state_dict(), load_model(tuned.weights).network.state_dict()
    assert all(torch.equal(start[name], end[name]) for name in start if "running" not in name and "batches" not in name)
    with pytest.raises(CoralmeterError, match="of other settings than this preset's model"):
        train(small_dataset, tmp_path / "other", preset("cpu"), progress=False, init_weights=first.weights)
    with pytest.raises(CoralmeterError, match="--restandardise .* give --init-weights"):
        train(small_dataset, tmp_path / "fresh", config, progress=False, restandardise=True)


def test_a_restandardised_fine_tune_standardises_on_its_own_training_set(small_dataset, tmp_path):
    import json

    import numpy as np
    import torch

    from coralmeter.inference import load_model

    config = preset("tiny")  # it reads descriptors
    config.max_epochs = 1
    first = train(small_dataset, tmp_path / "first", config, progress=False)
    start = load_model(first.weights).network
    # standardised as if on other inputs, so that this training set's statistics differ from the start's
    start.set_descriptor_stats(start.descriptor_mean + 3 * start.descriptor_std, 2 * start.descriptor_std)
    moved = tmp_path / "moved.pt"
    data = torch.load(first.weights, map_location="cpu", weights_only=False)
    data["state_dict"] = {**data["state_dict"], "descriptor_mean": start.descriptor_mean.clone(),
                          "descriptor_std": start.descriptor_std.clone()}
    torch.save(data, moved)
    config.lr = 0.0
    config.weight_decay = 0.0
    kept = load_model(train(small_dataset, tmp_path / "kept", config, progress=False, init_weights=moved).weights)
    own = load_model(train(small_dataset, tmp_path / "own", config, progress=False, init_weights=moved,
                           restandardise=True).weights)
    assert torch.equal(kept.network.descriptor_mean, start.descriptor_mean)
    assert not torch.allclose(own.network.descriptor_mean, start.descriptor_mean)
    fresh = load_model(first.weights).network  # standardised on this training set when trained from scratch
    assert torch.allclose(own.network.descriptor_mean, fresh.descriptor_mean)
    assert torch.allclose(own.network.descriptor_std, fresh.descriptor_std)
    assert json.loads((tmp_path / "own" / "config.json").read_text())["restandardise"] is True
    first_layer = own.network.descriptor_mlps["volume"][0].weight
    assert not np.allclose(first_layer.detach().numpy(), kept.network.descriptor_mlps["volume"][0].weight.detach().numpy())


@pytest.mark.slow
def test_ddp_on_two_cpu_processes(small_dataset, tmp_path):
    config = preset("tiny")
    config.devices, config.accelerator, config.strategy, config.max_epochs = 2, "cpu", "ddp_spawn", 1
    result = train(small_dataset, tmp_path / "ddp", config, progress=False)
    assert result.weights.is_file()


def test_train_ids_listed_twice_are_drawn_twice_an_epoch(small_dataset):
    from coralmeter.inputs import PointSampling
    from coralmeter.train.data import CoralPointDataset

    ids = [r.id for r in Dataset(small_dataset).records("train")]
    once = CoralPointDataset(small_dataset, "train", "depth", PointSampling(n_points=64), ids=ids[:2])
    twice = CoralPointDataset(small_dataset, "train", "depth", PointSampling(n_points=64),
                              ids=[ids[0], ids[1], ids[1], ids[1]])
    assert len(once) == 2 and len(twice) == 4 and len(twice.records) == 2
    drawn = [twice[i] for i in range(4)]
    assert [item["id"] for item in drawn] == [ids[0], ids[1], ids[1], ids[1]]
    assert not (drawn[1]["points"] == drawn[2]["points"]).all()  # each draw its own points
    assert twice.target_medians() == once.target_medians()  # the prior is the corals', not the draws'


def test_the_best_checkpoint_can_watch_the_validation_error(small_dataset, tmp_path):
    import torch

    from coralmeter.errors import CoralmeterError

    config = preset("tiny")
    config.max_epochs, config.monitor = 2, "val_mape"
    result = train(small_dataset, tmp_path / "mape", config, progress=False)
    logged = (tmp_path / "mape" / "metrics.csv").read_text().splitlines()
    header = logged[0].split(",")
    rows = [dict(zip(header, line.split(","))) for line in logged[1:]]
    errors = {int(r["epoch"]): float(r["val_mape"]) for r in rows if r.get("val_mape")}
    assert len(errors) == 2
    saved = torch.load(result.best_checkpoint, weights_only=False)
    assert errors[saved["epoch"]] == min(errors.values())
    assert any("'monitor': 'val_mape'" in name for name in saved["callbacks"])
    config.monitor = "val_nll"
    with pytest.raises(CoralmeterError, match="--monitor val_nll: choose one of val_loss, val_mape"):
        train(small_dataset, tmp_path / "bad", config, progress=False)
