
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
