"""benchmarks/merge_datasets.py: corals of several datasets linked into one, a growth form left out on request."""

import subprocess
import sys
from pathlib import Path

from coralmeter.io.dataset import CoralRecord, Dataset

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "merge_datasets.py"


def _dataset(root: Path, forms: list[str], split: str = "train") -> Dataset:
    dataset = Dataset(root)
    records = [CoralRecord(id=f"coral_{i:06d}", morphology=form, seed=i, volume=0.1, surface_area=1.0, extent_x=1.0,
                           extent_y=1.0, extent_z=1.0, source="procedural", split=split) for i, form in enumerate(forms)]
    for record in records:
        dataset.coral_dir(record.id).mkdir(parents=True)
    dataset.write_records(records)
    dataset.write_info({})
    return dataset


def _merge(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def test_merge_links_every_coral_and_leaves_out_a_form(tmp_path):
    _dataset(tmp_path / "a", ["tabular", "massive", "fan"])
    _dataset(tmp_path / "b", ["tabular", "branching"], split="test")
    done = _merge(tmp_path / "all", tmp_path / "a", f"{tmp_path / 'b'}:val")
    assert done.returncode == 0, done.stderr
    merged = Dataset(tmp_path / "all")
    assert {(r.id, r.split) for r in merged.records()} == {
        ("a__coral_000000", "train"), ("a__coral_000001", "train"), ("a__coral_000002", "train"),
        ("b__coral_000000", "val"), ("b__coral_000001", "val")}
    assert merged.coral_dir("b__coral_000001").resolve() == (tmp_path / "b" / "corals" / "coral_000001").resolve()

    done = _merge(tmp_path / "lofo", tmp_path / "a", tmp_path / "b", "--without", "tabular")
    assert done.returncode == 0, done.stderr
    lofo = Dataset(tmp_path / "lofo")
    assert sorted(r.morphology for r in lofo.records()) == ["branching", "fan", "massive"]
    assert not lofo.coral_dir("a__coral_000000").exists()
    assert lofo.read_info()["without"] == ["tabular"]


def test_merge_refuses_a_form_no_source_has(tmp_path):
    _dataset(tmp_path / "a", ["tabular", "massive"])
    done = _merge(tmp_path / "out", tmp_path / "a", "--without", "tabluar")
    assert done.returncode == 2
    assert "--without tabluar: no source has corals of that form (they have: massive, tabular)" in done.stderr
    assert not (tmp_path / "out").exists()
