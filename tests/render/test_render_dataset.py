"""render_dataset: renders what lacks a scene, skips the rest, per-coral seeds, workers."""

from __future__ import annotations

import shutil

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import load_scene
from coralmeter.render import RenderConfig, render_dataset

CONFIG = RenderConfig(width=32, height=24, views=3, no_rgb=True)


def _dataset(root, noisy_sphere, count: int = 3) -> Dataset:
    dataset = Dataset(root)
    records = []
    for index in range(count):
        coral_id = f"c{index:03d}"
        mesh = noisy_sphere(index, subdivisions=3)
        dataset.mesh_path(coral_id).parent.mkdir(parents=True)
        mesh.export(dataset.mesh_path(coral_id))
        records.append(CoralRecord(
            id=coral_id, morphology="blob", seed=100 + index, volume=float(mesh.volume), surface_area=float(mesh.area),
            extent_x=float(mesh.extents[0]), extent_y=float(mesh.extents[1]), extent_z=float(mesh.extents[2]),
            source="test", split="train",
        ))
    dataset.write_records(records)
    return dataset


def test_renders_missing_scenes_and_skips_the_rest(tmp_path, blob_factory):
    dataset = _dataset(tmp_path / "data", blob_factory)
    assert render_dataset(dataset.root, CONFIG, progress=False) == ["c000", "c001", "c002"]
    first = load_scene(dataset.scene_dir("c001")).frames[0].camera.camera_to_world
    assert render_dataset(dataset.root, CONFIG, progress=False) == []
    shutil.rmtree(dataset.scene_dir("c001"))
    assert render_dataset(dataset.root, CONFIG, workers=2, progress=False) == ["c001"]
    np.testing.assert_array_equal(load_scene(dataset.scene_dir("c001")).frames[0].camera.camera_to_world, first)
    seeds = {load_scene(dataset.scene_dir(i)).meta["coralmeter_render"]["coral_seed"] for i in ("c000", "c001", "c002")}
    assert seeds == {100, 101, 102}


def test_missing_mesh_and_missing_dataset_are_user_errors(tmp_path, blob_factory):
    dataset = _dataset(tmp_path / "data", blob_factory, count=1)
    dataset.mesh_path("c000").unlink()
    with pytest.raises(CoralmeterError, match="coral c000 has no mesh"):
        render_dataset(dataset.root, CONFIG, progress=False)
    with pytest.raises(CoralmeterError, match="is not a dataset folder"):
        render_dataset(tmp_path / "nothing", CONFIG, progress=False)
