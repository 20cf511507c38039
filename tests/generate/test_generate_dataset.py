"""Dataset writing: layout, determinism, resume after interruption, extension, bad input."""

import hashlib
import json
from pathlib import Path

import pytest
import trimesh

from coralmeter.errors import CoralmeterError
from coralmeter.generate import GenerateConfig, generate_dataset
import coralmeter.generate as generate_module
from coralmeter.generate.dataset import coral_id, coral_seed, coral_split
from coralmeter.io.dataset import CoralRecord, Dataset

FAST = dict(resolution=24, morphologies=("massive", "fan", "tabular"))


def digest(root: Path) -> dict[str, str]:
    """sha256 of corals.csv and every mesh, by relative path."""
    files = [root / "corals.csv", *sorted((root / "corals").glob("*/mesh.ply"))]
    return {str(f.relative_to(root)): hashlib.sha256(f.read_bytes()).hexdigest() for f in files}


def test_writes_the_dataset_folder(tmp_path):
    records = generate_dataset(tmp_path / "ds", GenerateConfig(count=4, seed=3, **FAST), progress=False)
    dataset = Dataset(tmp_path / "ds")
    assert [r.id for r in records] == ["coral_000000", "coral_000001", "coral_000002", "coral_000003"]
    assert dataset.records() == records
    assert [r.morphology for r in records] == ["massive", "fan", "tabular", "massive"]
    info = json.loads(dataset.json_path.read_text())
    assert info["generator"]["seed"] == 3 and info["generator"]["count"] == 4
    assert sorted(p.name for p in (tmp_path / "ds").iterdir()) == ["corals", "corals.csv", "dataset.json"]
    for record in records:
        assert sorted(p.name for p in dataset.coral_dir(record.id).iterdir()) == ["mesh.ply"]
        mesh = trimesh.load(dataset.mesh_path(record.id), process=False)
        assert mesh.is_volume
        assert mesh.visual.vertex_colors.shape == (len(mesh.vertices), 4)
        assert record.volume == mesh.volume and record.surface_area == mesh.area
        assert max(record.extent_x, record.extent_y, record.extent_z) == pytest.approx(1.0, abs=1e-6)
        assert record.source == "procedural" and record.seed == coral_seed(3, int(record.id[-6:]))


def test_same_seed_gives_identical_bytes_and_another_seed_does_not(tmp_path):
    generate_dataset(tmp_path / "a", GenerateConfig(count=3, seed=11, **FAST), progress=False)
    generate_dataset(tmp_path / "b", GenerateConfig(count=3, seed=11, **FAST), progress=False)
    generate_dataset(tmp_path / "c", GenerateConfig(count=3, seed=12, **FAST), progress=False)
    assert digest(tmp_path / "a") == digest(tmp_path / "b")
    assert digest(tmp_path / "a")["corals.csv"] != digest(tmp_path / "c")["corals.csv"]


def test_interrupted_run_leaves_no_partial_mesh_and_resumes(tmp_path, monkeypatch):
    reference = tmp_path / "reference"
    generate_dataset(reference, GenerateConfig(count=4, seed=5, **FAST), progress=False)

    real_export = trimesh.Trimesh.export
    calls = []

    def crash_on_third(self, file_obj=None, *args, **kwargs):
        calls.append(file_obj)
        if len(calls) == 3:
            Path(file_obj).write_bytes(b"ply\nhalf a mesh")
            raise KeyboardInterrupt
        return real_export(self, file_obj, *args, **kwargs)

    monkeypatch.setattr(trimesh.Trimesh, "export", crash_on_third)
    out = tmp_path / "ds"
    with pytest.raises(KeyboardInterrupt):
        generate_dataset(out, GenerateConfig(count=4, seed=5, **FAST), progress=False)
    monkeypatch.setattr(trimesh.Trimesh, "export", real_export)
    meshes = sorted(p.parent.name for p in (out / "corals").glob("*/mesh.ply"))
    assert meshes == ["coral_000000", "coral_000001"]
    assert not list((out / "corals").glob("*/.*")), "no temporary file is left behind"

    kept = (out / "corals" / "coral_000000" / "mesh.ply").stat().st_mtime_ns
    generate_dataset(out, GenerateConfig(count=4, seed=5, **FAST), progress=False)
    assert (out / "corals" / "coral_000000" / "mesh.ply").stat().st_mtime_ns == kept
    assert digest(out) == digest(reference)


def test_larger_count_extends_and_keeps_other_rows(tmp_path):
    out = tmp_path / "ds"
    generate_dataset(out, GenerateConfig(count=2, seed=1, **FAST), progress=False)
    dataset = Dataset(out)
    imported = CoralRecord("scan_0001", "unknown", 0, 0.1, 2.0, 1.0, 0.5, 0.5, "import", "test")
    dataset.write_records([*dataset.records(), imported])
    records = generate_dataset(out, GenerateConfig(count=3, seed=1, **FAST), progress=False)
    assert [r.id for r in records] == ["coral_000000", "coral_000001", "coral_000002"]
    assert imported in dataset.records()
    fresh = tmp_path / "fresh"
    generate_dataset(fresh, GenerateConfig(count=3, seed=1, **FAST), progress=False)
    assert {k: v for k, v in digest(out).items() if k != "corals.csv"} == {
        k: v for k, v in digest(fresh).items() if k != "corals.csv"}


def test_mesh_without_a_row_gets_its_row_back(tmp_path):
    out = tmp_path / "ds"
    first = generate_dataset(out, GenerateConfig(count=2, seed=2, **FAST), progress=False)
    Dataset(out).write_records(first[:1])
    assert generate_dataset(out, GenerateConfig(count=2, seed=2, **FAST), progress=False) == first


def test_split_is_deterministic_and_about_80_10_10():
    splits = [coral_split(0, index) for index in range(2000)]
    assert splits == [coral_split(0, index) for index in range(2000)]
    assert abs(splits.count("train") / 2000 - 0.8) < 0.03
    assert abs(splits.count("val") / 2000 - 0.1) < 0.02
    assert splits != [coral_split(1, index) for index in range(2000)]
    assert coral_id(123) == "coral_000123"


def test_submitit_local_launcher(tmp_path):
    pytest.importorskip("submitit")
    out = tmp_path / "ds"
    records = generate_dataset(out, GenerateConfig(count=2, seed=4, launcher="submitit-local", **FAST), progress=False)
    local = generate_dataset(tmp_path / "local", GenerateConfig(count=2, seed=4, **FAST), progress=False)
    assert records == local


def test_two_workers_give_the_same_dataset(tmp_path):
    generate_dataset(tmp_path / "one", GenerateConfig(count=3, seed=8, **FAST), progress=False)
    generate_dataset(tmp_path / "two", GenerateConfig(count=3, seed=8, workers=2, **FAST), progress=False)
    assert digest(tmp_path / "one") == digest(tmp_path / "two")


@pytest.mark.parametrize(
    "config, message",
    [
        (GenerateConfig(count=0), "--count must be at least 1, got 0"),
        (GenerateConfig(morphologies=("staghorn",)), "unknown morphology 'staghorn' for generator procedural: choose from"),
        (GenerateConfig(generator="blender"), "unknown generator 'blender': choose one of procedural, infinigen$"),
        (GenerateConfig(resolution=8), "--resolution must be at least 16"),
        (GenerateConfig(launcher="cloud"), "unknown launcher 'cloud'"),
    ],
)
def test_bad_config_is_a_one_line_user_error(tmp_path, config, message):
    with pytest.raises(CoralmeterError, match=message) as error:
        generate_dataset(tmp_path / "ds", config, progress=False)
    assert "\n" not in str(error.value)
    assert not (tmp_path / "ds").exists()


def test_output_path_that_is_a_file_is_a_user_error(tmp_path):
    path = tmp_path / "notes.txt"
    path.write_text("hello")
    with pytest.raises(CoralmeterError, match="is a file: give a folder path"):
        generate_dataset(path, GenerateConfig(count=1, **FAST), progress=False)


def test_resuming_with_another_seed_is_a_user_error(tmp_path):
    generate_dataset(tmp_path / "ds", GenerateConfig(count=1, seed=0, **FAST), progress=False)
    with pytest.raises(CoralmeterError, match="was generated with seed=0, not 1: use the same seed"):
        generate_dataset(tmp_path / "ds", GenerateConfig(count=1, seed=1, **FAST), progress=False)


def test_a_time_limit_lists_the_corals_made_and_a_rerun_goes_on(tmp_path, caplog, monkeypatch):
    reference = tmp_path / "reference"
    generate_dataset(reference, GenerateConfig(count=5, seed=8, **FAST), progress=False)
    out = tmp_path / "limited"
    generate_dataset(out, GenerateConfig(count=2, seed=8, **FAST), progress=False)
    # 0 minutes: nothing new is started (not even a worker), the corals already made are listed
    with monkeypatch.context() as patched:
        patched.setattr(generate_module, "run_tasks", lambda *args, **kwargs: pytest.fail("a worker was started"))
        records = generate_dataset(out, GenerateConfig(count=5, seed=8, max_minutes=0, **FAST), progress=False)
    assert [r.id for r in records] == ["coral_000000", "coral_000001"]
    assert [r.id for r in Dataset(out).records()] == ["coral_000000", "coral_000001"]
    assert not (out / "refused.json").exists() and not Dataset(out).mesh_path("coral_000002").exists()
    assert "3 of 5 corals not made yet" in caplog.text
    assert "max_minutes" not in json.loads(Dataset(out).json_path.read_text())["generator"]
    # the rerun without a limit makes the rest, as an uninterrupted run would have
    generate_dataset(out, GenerateConfig(count=5, seed=8, **FAST), progress=False)
    assert digest(out) == digest(reference)


@pytest.mark.parametrize("minutes", [-1.0, float("nan")])
def test_a_negative_time_limit_is_refused(tmp_path, minutes):
    with pytest.raises(CoralmeterError, match="--max-minutes must be 0 or more"):
        generate_dataset(tmp_path / "ds", GenerateConfig(count=2, max_minutes=minutes, **FAST), progress=False)
    assert not (tmp_path / "ds").exists()
