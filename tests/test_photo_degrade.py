"""benchmarks/photo_degrade.py: the same cameras, the photos spoilt as asked, the same images on a rerun."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from PIL import Image

from coralmeter.io.dataset import CoralRecord, Dataset
from benchmark_scripts import BENCHMARKS, load

SCRIPT = BENCHMARKS / "photo_degrade.py"


def _photo_dataset(root: Path, forms: list[str]) -> Dataset:
    """A dataset whose scenes hold two textured 48x32 images, their masks and a transforms.json."""
    dataset = Dataset(root)
    records = [CoralRecord(id=f"coral_{i:06d}", morphology=form, seed=i, volume=0.1, surface_area=1.0, extent_x=1.0,
                           extent_y=1.0, extent_z=1.0, source="procedural", split="test") for i, form in enumerate(forms)]
    rng = np.random.default_rng(0)
    for record in records:
        scene = dataset.scene_dir(record.id)
        (scene / "images").mkdir(parents=True)
        (scene / "masks").mkdir()
        frames = []
        for view in range(2):
            Image.fromarray(rng.integers(40, 220, (32, 48, 3), dtype=np.uint8)).save(scene / "images" / f"{view:03d}.png")
            Image.fromarray(np.full((32, 48), 255, np.uint8)).save(scene / "masks" / f"{view:03d}.png")
            frames.append({"file_path": f"images/{view:03d}.png", "mask_path": f"masks/{view:03d}.png", "w": 48, "h": 32,
                           "fl_x": 50.0, "fl_y": 50.0, "cx": 24.0, "cy": 16.0, "transform_matrix": np.eye(4).tolist()})
        (scene / "transforms.json").write_text(json.dumps({"camera_model": "OPENCV", "frames": frames}))
        dataset.mesh_path(record.id).write_text("ply")
    dataset.write_records(records)
    dataset.write_info({})
    return dataset


def _run(*args) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, str(SCRIPT), *map(str, args)], capture_output=True, text=True)


def _image(root: Path, coral: str, view: int = 0) -> np.ndarray:
    return np.asarray(Image.open(root / "corals" / coral / "scene" / "images" / f"{view:03d}.png").convert("RGB"))


def test_spoilt_photos_keep_their_cameras_and_are_the_same_on_a_rerun(tmp_path):
    source = _photo_dataset(tmp_path / "src", ["fan", "fan", "massive"])
    done = _run(source.root, tmp_path / "water", "--variant", "water", "--per-form", "1")
    assert done.returncode == 0, done.stderr
    out = Dataset(tmp_path / "water")
    assert [r.id for r in out.records()] == ["coral_000000", "coral_000002"]
    original = _image(source.root, "coral_000000")
    spoilt = _image(out.root, "coral_000000")
    assert spoilt.shape == original.shape
    red, blue = (spoilt[..., c].astype(float).mean() / original[..., c].astype(float).mean() for c in (0, 2))
    assert red < 0.5 < blue
    written = json.loads((out.scene_dir("coral_000000") / "transforms.json").read_text())
    given = json.loads((source.scene_dir("coral_000000") / "transforms.json").read_text())
    assert written["frames"] == given["frames"]
    assert written["coralmeter_degrade"] == {"variant": "water"}
    assert (out.scene_dir("coral_000000") / "masks").resolve() == (source.scene_dir("coral_000000") / "masks").resolve()

    _run(source.root, tmp_path / "noise_a", "--variant", "noise", "--per-form", "1")
    (tmp_path / "noise_b").mkdir()
    _run(source.root, tmp_path / "noise_b", "--variant", "noise", "--per-form", "1")
    first, second = _image(tmp_path / "noise_a", "coral_000002", 1), _image(tmp_path / "noise_b", "coral_000002", 1)
    assert np.array_equal(first, second)
    assert not np.array_equal(first, _image(source.root, "coral_000002", 1))


def test_a_rerun_skips_written_colonies_and_clean_keeps_the_pixels(tmp_path):
    source = _photo_dataset(tmp_path / "src", ["fan"])
    assert _run(source.root, tmp_path / "clean", "--variant", "clean").returncode == 0
    assert np.array_equal(_image(tmp_path / "clean", "coral_000000"), _image(source.root, "coral_000000"))
    again = _run(source.root, tmp_path / "clean", "--variant", "clean")
    assert "0 written now" in again.stdout
    assert not list((tmp_path / "clean" / "corals" / "coral_000000").glob("*.partial"))


@pytest.mark.parametrize("variant", ["jpeg", "noise", "blur", "water", "exposure", "all"])
def test_every_variant_changes_a_photo_and_keeps_its_size(variant):
    degrade = load("photo_degrade")
    image = np.random.default_rng(1).integers(0, 256, (20, 30, 3), dtype=np.uint8)
    spoilt = degrade.degrade(image, variant, np.random.default_rng(2))
    assert spoilt.shape == image.shape and spoilt.dtype == np.uint8
    assert np.abs(spoilt.astype(int) - image).mean() > 1.0


def test_interior_holes_count_background_inside_the_mask_only():
    degrade = load("photo_degrade")
    mask = np.zeros((20, 30), bool)
    mask[2:18, 2:28] = True
    assert degrade.interior_holes(mask) == 0
    mask[5:7, 5:7] = False
    mask[10:12, 20:23] = False
    assert degrade.interior_holes(mask) == 2
    mask[0:20, 14] = False  # a gap from edge to edge opens onto the border: not a hole
    assert degrade.interior_holes(mask) == 2


def test_masks_mode_compares_reconstructed_masks_with_the_true_ones(tmp_path):
    source = _photo_dataset(tmp_path / "src", ["fan"])
    rec = Dataset(tmp_path / "rec")
    scene = rec.scene_dir("coral_000000")
    (scene / "masks").mkdir(parents=True)
    frames = json.loads((source.scene_dir("coral_000000") / "transforms.json").read_text())["frames"]
    holed = np.full((32, 48), 255, np.uint8)
    holed[10:13, 10:13] = 0
    for view, frame in enumerate(frames):
        Image.fromarray(holed if view == 0 else np.full((32, 48), 255, np.uint8)).save(scene / frame["mask_path"])
    (scene / "transforms.json").write_text(json.dumps({"frames": frames}))
    rec.write_records(source.records())
    rec.write_info({"photos_of": str(source.root)})
    done = _run("--masks", rec.root)
    assert done.returncode == 0, done.stderr
    row = [line for line in done.stdout.splitlines() if line.startswith("| rec | all |")][0]
    assert row.split("|")[3:7] == [" 2 ", f" {(1 - 9 / (32 * 48) / 2):.3f} ", " 0.5 (0.0) ",
                                   f" {(1 - 9 / (32 * 48) / 2):.3f} "]
