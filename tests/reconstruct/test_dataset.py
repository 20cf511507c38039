"""reconstruct_dataset: rendered corals through the photo path into a dataset of their own, resumable."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import load_scene
from coralmeter.recipe import capture_kind
from coralmeter.reconstruct.dataset import REFUSED_FILE, SCRATCH_PREFIX, reconstruct_dataset
from coralmeter.reconstruct.pipeline import ReconstructOptions
from coralmeter.render import RenderConfig, render_dataset
from shapes import lobed_blob

pytest.importorskip("cv2")
pytest.importorskip("pycolmap")


@pytest.fixture(scope="module")
def rendered(tmp_path_factory):
    """Two textured blobs on black, rendered with RGB; true cameras from the render."""
    dataset = Dataset(tmp_path_factory.mktemp("rgb") / "data")
    records = []
    for index in range(2):
        coral_id = f"c{index:03d}"
        mesh = lobed_blob(index, subdivisions=4)
        mesh.visual.vertex_colors = np.tile([150, 112, 84, 255], (len(mesh.vertices), 1)).astype(np.uint8)
        dataset.mesh_path(coral_id).parent.mkdir(parents=True)
        mesh.export(dataset.mesh_path(coral_id))
        records.append(CoralRecord(id=coral_id, morphology="blob", seed=7 + index, volume=float(mesh.volume),
                                   surface_area=float(mesh.area), extent_x=1.0, extent_y=1.0, extent_z=1.0,
                                   source="test", split="train"))
    dataset.write_records(records)
    render_dataset(dataset.root, RenderConfig(width=160, height=120, views=8, texture=1.0, light_intensity=0.1),
                   progress=False)
    return dataset


def test_every_coral_becomes_a_photo_scene_and_a_rerun_skips_them(rendered, tmp_path):
    out = tmp_path / "photos"
    options = ReconstructOptions(stereo="fast")
    counts = reconstruct_dataset(rendered.root, out, options, sfm_share=0.0, progress=False)
    assert counts == {"written": 2, "skipped": 0, "refused": 0, "refused_before": 0}
    target = Dataset(out)
    assert [r.id for r in target.records()] == ["c000", "c001"]
    assert target.records()[0].volume == rendered.records()[0].volume
    scene = load_scene(target.scene_dir("c000"))
    assert capture_kind(scene) == "photos" and len(scene.frames) == 8
    assert scene.meta["coralmeter_reconstruct"]["cameras"]["mapper"] == "transforms.json"
    assert json.loads(target.json_path.read_text())["photos_of"] == str(rendered.root)
    again = reconstruct_dataset(rendered.root, out, options, sfm_share=0.0, progress=False)
    assert again["written"] == 0 and again["skipped"] == 2


def test_refused_corals_are_recorded_and_not_retried(rendered, tmp_path):
    out = tmp_path / "photos"
    # SfM cannot register more photos than there are: both corals are refused, with the reason.
    counts = reconstruct_dataset(rendered.root, out, ReconstructOptions(stereo="fast", sfm=_impossible_sfm()),
                                 sfm_share=1.0, progress=False)
    assert counts["refused"] == 2 and counts["written"] == 0
    refused = json.loads((out / REFUSED_FILE).read_text())
    assert set(refused) == {"c000", "c001"} and all("structure from motion" in reason for reason in refused.values())
    assert Dataset(out).records() == []
    assert reconstruct_dataset(rendered.root, out, sfm_share=1.0, progress=False)["refused_before"] == 2


def test_scratch_stays_in_the_dataset_and_a_killed_runs_is_removed_by_the_next(rendered, tmp_path, monkeypatch):
    # Photos and SfM files once went to the system's temporary folder, where a killed run left them for good.
    from coralmeter.reconstruct import photos, pipeline

    written = []
    export, sfm = photos.export_photos, pipeline.run_sfm
    monkeypatch.setattr(photos, "export_photos", lambda scene, folder: written.append(folder) or export(scene, folder))
    monkeypatch.setattr(pipeline, "run_sfm", lambda *a, **k: written.append(a[3]) or sfm(*a, **k))
    out = tmp_path / "photos"
    reconstruct_dataset(rendered.root, out, ReconstructOptions(stereo="fast"), sfm_share=0.0, limit=1, progress=False)
    dead = _dead_pid()
    # What SIGKILL leaves: the scratch of a coral whose scene was written, and of one that was not.
    left = [out / "corals" / coral_id / f"{SCRATCH_PREFIX}{dead}.x" / "photos" for coral_id in ("c000", "c001")]
    for folder in left:
        folder.mkdir(parents=True)
        (folder / "000.jpg").write_bytes(b"half a photo")
    # c000 is skipped; c001 runs structure from motion and is refused.
    counts = reconstruct_dataset(rendered.root, out, ReconstructOptions(stereo="fast", sfm=_impossible_sfm()),
                                 sfm_share=1.0, progress=False)
    assert counts["skipped"] == 1 and counts["refused"] == 1
    assert len(written) == 3 and all(out in Path(folder).parents for folder in written), written
    assert [str(p) for p in out.rglob(".*")] == []
    assert (out / "corals" / "c000" / "scene" / "transforms.json").is_file()
    assert not (out / "corals" / "c001").exists()


def _dead_pid() -> int:
    """The id of a process that has exited."""
    return int(subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True,
                              text=True, check=True).stdout)


def _impossible_sfm():
    from coralmeter.reconstruct.sfm import SfmOptions

    return SfmOptions(min_registered=9)  # more photos than the 8 views: no model is usable


def test_bad_arguments_are_user_errors(rendered, tmp_path):
    with pytest.raises(CoralmeterError, match="--sfm-share must lie in"):
        reconstruct_dataset(rendered.root, tmp_path / "p", sfm_share=2.0, progress=False)
    with pytest.raises(CoralmeterError, match="not a dataset folder"):
        reconstruct_dataset(tmp_path / "nothing", tmp_path / "p", progress=False)
