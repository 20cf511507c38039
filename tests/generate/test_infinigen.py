"""The infinigen backend: a clear error without its environment; corals that are closed volumes where it exists."""

import json
import os
from pathlib import Path

import pytest

from coralmeter.cli import main
from coralmeter.errors import CoralmeterError, RefusedCoral
from coralmeter.generate import GENERATORS, GenerateConfig, generate_dataset
from coralmeter.generate import infinigen

ENVIRONMENT = Path(os.environ.get("CORALMETER_INFINIGEN_PYTHON", Path(__file__).parents[2] / ".venv-infinigen/bin/python"))
needs_infinigen = pytest.mark.skipif(not ENVIRONMENT.is_file(),
                                     reason="Infinigen's environment is not built ('make infinigen-env')")


def test_a_missing_environment_says_how_to_build_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CORALMETER_INFINIGEN_PYTHON", str(tmp_path / "none" / "python"))
    with pytest.raises(CoralmeterError, match="make infinigen-env"):
        infinigen.infinigen_python()
    assert main(["generate", "--out", str(tmp_path / "d"), "--count", "1", "--generator", "infinigen"]) == 2
    assert "make infinigen-env" in capsys.readouterr().err


def test_training_corals_take_factory_seeds_above_the_evaluation_ones(monkeypatch):
    seen = []
    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen.InfinigenGenerator, "generate_factory_seed",
                        lambda self, morphology, seed: seen.append(seed))
    for seed in (0, 9_999, 123_456_789, 2**32 - 1):
        infinigen.InfinigenGenerator().generate(seed, "bush", 128)
    assert min(seen) >= infinigen.INFINIGEN_TRAINING_SEEDS and len(set(seen)) == 4


def test_every_factory_is_a_growth_form_and_unknown_ones_are_refused(monkeypatch):
    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    assert GENERATORS["infinigen"].morphologies == tuple(infinigen.FACTORIES)
    with pytest.raises(CoralmeterError, match="unknown Infinigen form 'kelp'"):
        infinigen.InfinigenGenerator().generate(0, "kelp", 128)


def test_refused_corals_are_listed_and_not_tried_again(tmp_path, monkeypatch):
    calls = []

    def refuse(self, seed, morphology, resolution):
        calls.append(morphology)
        raise RefusedCoral("thin sheets")

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen.InfinigenGenerator, "generate", refuse)
    config = GenerateConfig(count=2, generator="infinigen", morphologies=("table", "leather"))
    assert generate_dataset(tmp_path, config, progress=False) == []
    refused = json.loads((tmp_path / "refused.json").read_text())
    assert [(r["id"], r["morphology"], r["reason"]) for r in refused] == [
        ("coral_000000", "table", "thin sheets"), ("coral_000001", "leather", "thin sheets")]
    generate_dataset(tmp_path, config, progress=False)
    assert calls == ["table", "leather"]


@needs_infinigen
@pytest.mark.slow
def test_an_infinigen_coral_is_a_closed_volume_that_agrees_with_its_estimates():
    coral = infinigen.InfinigenGenerator().generate_factory_seed("elkhorn", 100)
    report = coral.params["repair"]
    assert coral.mesh.is_volume and coral.mesh.extents.max() == pytest.approx(1.0)
    assert coral.params["factory"] == "ElkhornCoralFactory" and report["method"].startswith("union")
    assert report["faces_out"] <= 150_000 < report["faces_in"]
    assert report["volume_after"] == pytest.approx(report["scanline_volume"], rel=0.03)
    # The points-inside estimate is random: within three of its standard errors (about 2 % on this thin coral).
    assert abs(report["volume_after"] - report["inside_volume"]) <= 3 * report["inside_error"] + 0.01 * report["volume_after"]
