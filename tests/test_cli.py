
import pytest

from coralmeter.cli import main
from coralmeter.units import parse_length_cm
from coralmeter.errors import CoralmeterError


@pytest.mark.parametrize("text, cm", [("12.5cm", 12.5), ("125mm", 12.5), ("0.125m", 12.5), ("12.5", 12.5), ("2in", 5.08)])
def test_lengths(text, cm):
    assert parse_length_cm(text) == pytest.approx(cm)


@pytest.mark.parametrize("text", ["12 furlongs", "-3cm", "cm", ""])
def test_bad_lengths(text):
    with pytest.raises(CoralmeterError):
        parse_length_cm(text)


def test_user_error_is_one_line_and_status_2(tmp_path, capsys):
    assert main(["predict", str(tmp_path / "nowhere")]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("coralmeter: error:") and "\n" not in err and "transforms.json" in err


def test_missing_dataset_is_a_user_error(tmp_path, capsys):
    assert main(["evaluate", "--dataset", str(tmp_path), "--out", str(tmp_path / "e")]) == 2
    assert "not a dataset folder" in capsys.readouterr().err


def test_help_documents_options(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["train", "--help"])
    assert exit_info.value.code == 0
    out = capsys.readouterr().out
    assert "--preset" in out and "--max-time-minutes" in out


def _help(capsys, *args) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main([*args, "--help"])
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_defaults_come_from_the_configs(capsys):
    from coralmeter.generate import GenerateConfig
    from coralmeter.render import RenderConfig

    assert f"(default: {GenerateConfig().count})" in _help(capsys, "generate").split("--count")[1].split("│\n")[0]
    render_help = _help(capsys, "render")
    for option in ("--width", "--fov-range-deg", "--margin", "--layout", "--no-rgb"):
        assert option in render_help
    assert f"(default: {RenderConfig().width})" in render_help.split("--width")[1].split("│\n")[0]


def test_train_options_are_the_presets_values_and_booleans_turn_off(capsys):
    cpu, paper = _help(capsys, "train"), _help(capsys, "train", "--preset", "paper")
    assert "--no-shared-backbone" in cpu and "--n-points" in cpu and "--backbone" in cpu
    assert "(default: 512)" in cpu.split("--n-points")[1][:200]
    assert "(default: 40000)" in paper.split("--n-points")[1][:200]


def test_extract_shows_the_chosen_extractors_options(capsys):
    depth, carve = _help(capsys, "extract"), _help(capsys, "extract", "--extractor", "carve")
    assert "--noise" in depth and "--noise-model.scale-std" in depth and "--photo-consistency" not in depth
    assert "--photo-consistency" in carve and "--noise" not in carve


def test_predict_lists_its_extractors(capsys):
    assert "{None,depth,carve,vggt}" in _help(capsys, "predict").replace(" ", "").replace("│\n│", "")


@pytest.mark.parametrize("args, message", [
    (["train", "--dataset", "d", "--out", "o", "--preset", "gpu"], "unknown preset 'gpu': choose one of paper, cpu, tiny"),
    (["extract", "--dataset", "d", "--extractor", "colmap"], "unknown extractor 'colmap': choose one of depth, carve, vggt"),
])
def test_unknown_backends_are_one_line_errors(capsys, args, message):
    assert main(args) == 2
    assert message in capsys.readouterr().err


def test_a_bad_length_is_refused_before_the_model_loads(tmp_path, capsys, monkeypatch):
    import coralmeter.inference

    def fail(*args, **kwargs):
        raise AssertionError("the model was loaded")

    monkeypatch.setattr(coralmeter.inference, "load_model", fail)
    assert main(["predict", str(tmp_path), "--max-dimension", "12 furlongs"]) == 2
    assert "cannot read the length '12 furlongs'" in capsys.readouterr().err
