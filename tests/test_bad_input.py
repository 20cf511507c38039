"""The bad-input corpus: every case is refused by the CLI with one line that names the problem,
exit status 2 and no traceback, and leaves no half-written output.

Each case starts from a small valid scene (a rendered blob), dataset, mesh or checkpoint,
breaks one thing, and runs the subcommand a user would.
"""

from __future__ import annotations

import json
import shutil
from pathlib import Path
from typing import Callable

import numpy as np
import pytest
import torch
import trimesh
from PIL import Image

from coralmeter.cli import main
from coralmeter.extract import extract_dataset
from coralmeter.generate import GenerateConfig, generate_dataset
from coralmeter.inference import default_checkpoint
from coralmeter.io.dataset import Dataset
from coralmeter.render import RenderConfig, render_dataset, render_scene
from shapes import lobed_blob


@pytest.fixture(scope="module")
def good(tmp_path_factory):
    """A valid scene (12 views, with depth and masks), a small dataset and a mesh."""
    root = tmp_path_factory.mktemp("good")
    mesh_path = root / "blob.ply"
    lobed_blob(2).export(mesh_path)
    render_scene(mesh_path, root / "scene", RenderConfig(width=64, height=48, views=12, no_rgb=True), seed=1)
    dataset = root / "dataset"
    generate_dataset(dataset, GenerateConfig(count=2, seed=7, resolution=32), progress=False)
    render_dataset(dataset, RenderConfig(width=48, height=36, views=6, no_rgb=True), progress=False)
    extract_dataset(dataset, "depth", options={"noise": True}, progress=False)
    return {"scene": root / "scene", "dataset": dataset, "mesh": mesh_path}


def _transforms(scene: Path) -> dict:
    return json.loads((scene / "transforms.json").read_text())


def _write_transforms(scene: Path, data: dict) -> None:
    (scene / "transforms.json").write_text(json.dumps(data))


def _edit_frame(key: str, value) -> Callable[[Path], None]:
    def edit(scene: Path) -> None:
        data = _transforms(scene)
        data["frames"][0][key] = value
        _write_transforms(scene, data)
    return edit


def _edit_top(key: str, value) -> Callable[[Path], None]:
    def edit(scene: Path) -> None:
        data = _transforms(scene)
        for frame in data["frames"]:
            frame.pop(key, None)
        data[key] = value
        if value is None:
            del data[key]
        _write_transforms(scene, data)
    return edit


def _scaled_matrix(scene: Path) -> None:
    data = _transforms(scene)
    matrix = np.array(data["frames"][0]["transform_matrix"])
    matrix[:3, :3] *= 2.0
    data["frames"][0]["transform_matrix"] = matrix.tolist()
    _write_transforms(scene, data)


def _keep_frames(count: int) -> Callable[[Path], None]:
    def edit(scene: Path) -> None:
        data = _transforms(scene)
        data["frames"] = data["frames"][:count]
        _write_transforms(scene, data)
    return edit


def _first(scene: Path, key: str) -> Path:
    return scene / _transforms(scene)["frames"][0][key]


def _truncate(key: str) -> Callable[[Path], None]:
    def edit(scene: Path) -> None:
        path = _first(scene, key)
        path.write_bytes(path.read_bytes()[:40])
    return edit


def _replace_mask(array: Callable[[int, int], np.ndarray] | None = None, every: bool = False, text: bool = False):
    def edit(scene: Path) -> None:
        data = _transforms(scene)
        frames = data["frames"] if every else data["frames"][:1]
        for frame in frames:
            path = scene / frame["mask_path"]
            if text:
                path.write_text("this is not an image")
            else:
                Image.fromarray(array(data.get("h", 48), data.get("w", 64))).save(path)
    return edit


def _replace_depth(make: Callable[[np.ndarray], np.ndarray]):
    def edit(scene: Path) -> None:
        path = _first(scene, "depth_file_path")
        np.save(path, make(np.load(path)))
    return edit


def _nan_depth(depth):
    depth = depth.copy()
    depth[3, 3] = np.nan
    return depth


def _inf_depth(depth):
    depth = depth.copy()
    depth[3, 3] = np.inf
    return depth


def _negative_depth(depth):
    return depth - 10.0


def _remove(key: str) -> Callable[[Path], None]:
    return lambda scene: _first(scene, key).unlink()


SCENE_CASES = {
    "no transforms.json": (lambda s: (s / "transforms.json").unlink(), "transforms.json is missing"),
    "transforms.json not JSON": (lambda s: (s / "transforms.json").write_text("{frames: ["), "is not valid JSON"),
    "transforms.json not text": (lambda s: (s / "transforms.json").write_bytes(b"\xff\xfe\x00garbage"), "is not valid JSON"),
    "transforms.json a list": (lambda s: (s / "transforms.json").write_text("[1, 2]"), "an object with a list of frames"),
    "no frames": (_keep_frames(0), "has no frames"),
    "frame not an object": (lambda s: _write_transforms(s, {**_transforms(s), "frames": [3] * 12}), "frame 0 is not an object"),
    "matrix 3x4": (_edit_frame("transform_matrix", [[1, 0, 0, 0]] * 3), "not 4x4"),
    "matrix of text": (_edit_frame("transform_matrix", [["a"] * 4] * 4), "not a 4x4 matrix of numbers"),
    "matrix with NaN": (_edit_frame("transform_matrix", [[float("nan")] * 4] * 4), "NaN or infinite"),
    "matrix not rigid": (_scaled_matrix, "not a rigid camera-to-world transform"),
    "no transform_matrix": (lambda s: _write_transforms(s, {**_transforms(s), "frames": [
        {k: v for k, v in f.items() if k != "transform_matrix"} for f in _transforms(s)["frames"]]}), "has no transform_matrix"),
    "focal zero": (_edit_top("fl_x", 0.0), "focal lengths must be positive"),
    "focal negative": (_edit_top("fl_y", -50.0), "focal lengths must be positive"),
    "focal NaN": (_edit_top("fl_x", float("nan")), "NaN or infinite intrinsic"),
    "focal text": (_edit_top("fl_x", "long"), "'fl_x' is 'long', not a number"),
    "principal point outside": (_edit_top("cx", 500.0), "principal point (500, 24) lies outside"),
    "width zero": (_edit_top("w", 0), "not a positive whole number of pixels"),
    "intrinsic missing": (_edit_top("fl_y", None), "has no 'fl_y'"),
    "fisheye camera": (lambda s: _write_transforms(s, {**_transforms(s), "camera_model": "OPENCV_FISHEYE"}),
                       "is not supported: undistort"),
    "scale not positive": (lambda s: _write_transforms(s, {**_transforms(s), "scale": {"unit_cm": -2}}),
                           "scale.unit_cm is -2"),
    "one view": (_keep_frames(1), "has 1 view(s): a measurement needs at least 3"),
    "two views": (_keep_frames(2), "has 2 view(s)"),
    "mask missing": (_remove("mask_path"), "the mask is missing"),
    "mask truncated": (_truncate("mask_path"), "is not a readable mask"),
    "mask not an image": (_replace_mask(text=True), "is not a readable mask"),
    "mask of another size": (_replace_mask(lambda h, w: np.zeros((h // 2, w), np.uint8)), "not the camera's 64x48"),
    "every mask empty": (_replace_mask(lambda h, w: np.zeros((h, w), np.uint8), every=True),
                         "no view's mask shows the colony"),
    "depth missing": (_remove("depth_file_path"), "the depth map is missing"),
    "depth truncated": (_truncate("depth_file_path"), "is not a readable .npy depth map"),
    "depth with NaN": (_replace_depth(_nan_depth), "holds NaN, infinite or negative depths"),
    "depth with inf": (_replace_depth(_inf_depth), "holds NaN, infinite or negative depths"),
    "depth negative": (_replace_depth(_negative_depth), "holds NaN, infinite or negative depths"),
    "depth of another size": (_replace_depth(lambda d: d[:10]), "not the camera's 64x48"),
}


def _broken_copy(source: Path, target: Path, cases: dict, name: str) -> tuple[Path, str]:
    """A copy of ``source`` broken as case ``name`` says, and the message expected."""
    shutil.copytree(source, target)
    break_it, message = cases[name]
    break_it(target)
    return target, message


def _last_error_line(capsys) -> str:
    """The CLI's error line (after any progress bar), checked to be its one-line form."""
    err = capsys.readouterr().err
    last = err.strip().splitlines()[-1]
    assert last.startswith("coralmeter: error:") and "Traceback" not in err, err
    return last


@pytest.mark.parametrize("name", list(SCENE_CASES))
def test_broken_scenes_are_refused_in_one_line(good, tmp_path, capsys, name):
    scene, message = _broken_copy(good["scene"], tmp_path / "scene", SCENE_CASES, name)
    before = sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*"))
    assert main(["predict", str(scene), "--max-dimension", "10cm", "--no-cache"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coralmeter: error:") and err.count("\n") == 1 and "Traceback" not in err, err
    assert message in err, err
    assert sorted(p.relative_to(tmp_path) for p in tmp_path.rglob("*")) == before  # nothing written


def test_the_unbroken_scene_is_measured(good, capsys):
    assert main(["predict", str(good["scene"]), "--max-dimension", "10cm", "--no-cache", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["volume"] > 0


def _bad_checkpoint(kind: str, tmp_path: Path) -> Path:
    path = tmp_path / "model.pt"
    data = default_checkpoint().read_bytes()
    if kind == "corrupt":
        path.write_bytes(b"\x00" * 100)
    elif kind == "truncated":
        path.write_bytes(data[: len(data) // 3])
    elif kind == "foreign":
        torch.save({"weights": 1}, path)
    elif kind == "architecture":
        payload = torch.load(default_checkpoint(), weights_only=False)
        payload["model"]["k"] = 8
        payload["model"]["channels"] = [16, 16]
        torch.save(payload, path)
    elif kind == "recipe":
        payload = torch.load(default_checkpoint(), weights_only=False)
        payload["recipe"]["descriptors"]["silhouettes"] = 0
        torch.save(payload, path)
    return path


@pytest.mark.parametrize("kind, message", [
    ("corrupt", "is not a coralmeter checkpoint"), ("truncated", "is not a coralmeter checkpoint"),
    ("foreign", "is not a coralmeter checkpoint"), ("architecture", "do not fit the architecture"),
    ("recipe", "reads descriptor groups"), ("missing", "does not exist"),
])
def test_bad_checkpoints_are_refused_in_one_line(good, tmp_path, capsys, kind, message):
    path = _bad_checkpoint(kind, tmp_path) if kind != "missing" else tmp_path / "none.pt"
    assert main(["predict", str(good["scene"]), "--checkpoint", str(path), "--no-cache"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coralmeter: error:") and err.count("\n") == 1 and message in err, err


def _cloud_file(dataset: Path) -> Path:
    return Dataset(dataset).points_path(Dataset(dataset).records()[0].id, "depth")


def _nan_cloud(path: Path) -> None:
    with np.load(path) as data:
        arrays = dict(data)
    arrays["points"][0] = np.nan
    np.savez(path, **arrays)


def _csv_without_column(dataset: Path) -> None:
    csv = dataset / "corals.csv"
    lines = csv.read_text().splitlines()
    csv.write_text("\n".join(",".join(line.split(",")[:-1]) for line in lines) + "\n")


def _every_cloud_gone(dataset: Path) -> None:
    for path in dataset.rglob("points"):
        shutil.rmtree(path)


DATASET_CASES = {
    "no corals.csv": (lambda d: (d / "corals.csv").unlink(), "is not a dataset folder"),
    "corals.csv lacks a column": (_csv_without_column, "lacks columns ['split']"),
    "cloud truncated": (lambda d: _cloud_file(d).write_bytes(_cloud_file(d).read_bytes()[:50]), "is not a readable point cloud"),
    "cloud with NaN points": (lambda d: _nan_cloud(_cloud_file(d)), "holds NaN or infinite points"),
    "cloud not an npz": (lambda d: _cloud_file(d).write_text("points"), "is not a readable point cloud"),
    "no clouds at all": (_every_cloud_gone, "have depth points: run 'coralmeter extract' first"),
}


@pytest.mark.parametrize("name", list(DATASET_CASES))
def test_broken_datasets_are_refused_in_one_line(good, tmp_path, capsys, name):
    dataset, message = _broken_copy(good["dataset"], tmp_path / "dataset", DATASET_CASES, name)
    assert main(["evaluate", "--dataset", str(dataset), "--split", "all", "--out", str(tmp_path / "eval")]) == 2
    assert message in _last_error_line(capsys)
    assert not (tmp_path / "eval").exists()


def test_an_output_that_is_a_file_or_under_one_is_refused(good, tmp_path, capsys):
    blocker = tmp_path / "taken"
    blocker.write_text("x")
    assert main(["evaluate", "--dataset", str(good["dataset"]), "--split", "all", "--out", str(blocker)]) == 2
    assert "is a file" in capsys.readouterr().err
    assert main(["generate", "--out", str(blocker / "sub"), "--count", "1"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coralmeter: error:") and err.count("\n") == 1, err


def _mesh_case(tmp_path: Path, kind: str) -> Path:
    path = tmp_path / f"{kind}.ply"
    if kind == "empty":
        trimesh.Trimesh(np.zeros((3, 3)), np.zeros((0, 3), int)).export(path)
    elif kind == "text":
        path = tmp_path / "text.obj"
        path.write_text("hello, not a mesh\n")
    elif kind == "degenerate":
        trimesh.Trimesh(np.zeros((3, 3)), np.array([[0, 1, 2]]), process=False).export(path)
    elif kind == "open":
        sphere = trimesh.creation.icosphere(2)
        sphere.update_faces(np.arange(len(sphere.faces) - 5))
        sphere.export(path)
    return path


@pytest.mark.parametrize("kind, message", [
    ("empty", "holds no mesh"), ("text", "holds no mesh"), ("degenerate", "degenerate"), ("open", "is not one closed volume"),
    ("missing", "does not exist"),
])
def test_bad_meshes_are_refused_in_one_line(tmp_path, capsys, kind, message):
    path = _mesh_case(tmp_path, kind) if kind != "missing" else tmp_path / "none.ply"
    refuse_repair = ["--no-repair"] if kind == "open" else []
    assert main(["import-mesh", str(path), "--dataset", str(tmp_path / "dataset"), *refuse_repair]) == 2
    err = capsys.readouterr().err
    assert err.startswith("coralmeter: error:") and err.count("\n") == 1 and message in err, err
    assert not (tmp_path / "dataset" / "corals.csv").exists()


def test_an_inverted_mesh_is_turned_outward(tmp_path):
    sphere = trimesh.creation.icosphere(3)
    sphere.invert()
    path = tmp_path / "inverted.ply"
    sphere.export(path)
    assert main(["import-mesh", str(path), "--dataset", str(tmp_path / "dataset")]) == 0
    record = Dataset(tmp_path / "dataset").records()[0]
    assert record.volume == pytest.approx(np.pi / 6, rel=0.01)  # a unit-diameter ball
