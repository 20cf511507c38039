"""Geometric baselines against closed forms on small rendered scenes, and ``coralmeter baseline``."""

from __future__ import annotations

import csv
import json
import math
import shutil
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import ConvexHull

from coralmeter.baselines import (ALPHA_GRID, METHODS, AlphaComplex, baseline_scene, baseline_split, estimate,
                                  inlier_points, orient_normals, pca_normals)
from coralmeter.cli import main
from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.evaluate.predictions import PREDICTION_COLUMNS
from coralmeter.extract import extract_dataset, extract_scene
from coralmeter.extract.base import PointCloud
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import load_scene
from coralmeter.render import RenderConfig, render_scene

RENDER = RenderConfig(width=128, height=96, views=20, layout="sphere", no_rgb=True)
"""20 views from all around (a Fibonacci sphere), small images: every side is seen."""
MAJOR, MINOR = 0.35, 0.15
"""The torus's radii: largest extent 2 (R + r) = 1, hole radius R - r = 0.2 > r."""


def _normalise(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / mesh.extents.max())
    return mesh


MESHES = {
    "sphere": lambda: _normalise(trimesh.creation.icosphere(subdivisions=4)),
    "box": lambda: _normalise(trimesh.creation.box(extents=(1.0, 0.7, 0.5))),
    "torus": lambda: _normalise(trimesh.creation.torus(MAJOR, MINOR, major_sections=64, minor_sections=32)),
}
SPHERE_VOLUME, SPHERE_AREA = 4.0 / 3.0 * math.pi * 0.5**3, 4.0 * math.pi * 0.5**2
TORUS_VOLUME, TORUS_AREA = 2.0 * math.pi**2 * MAJOR * MINOR**2, 4.0 * math.pi**2 * MAJOR * MINOR
BOX_VOLUME, BOX_AREA = 0.35, 2.0 * (0.7 + 0.5 + 0.35)


@pytest.fixture(scope="module")
def shapes(tmp_path_factory) -> dict[str, tuple[trimesh.Trimesh, Path, PointCloud]]:
    """Each test mesh rendered, with its depth cloud."""
    root = tmp_path_factory.mktemp("baseline_shapes")
    out = {}
    for name, make in MESHES.items():
        mesh = make()
        render_scene(mesh, root / name, RENDER, seed=0)
        out[name] = (mesh, root / name, extract_scene(root / name, "depth"))
    return out


def _relative(value: float, truth: float) -> float:
    return abs(value - truth) / truth


def test_every_method_is_registered_and_takes_its_options():
    assert METHODS.names() == ("convex_hull", "alpha_shape", "poisson", "visual_hull", "tsdf")
    with pytest.raises(CoralmeterError, match="unknown method 'marching': choose one of convex_hull, alpha_shape"):
        METHODS["marching"]


def test_convex_hull_of_a_sphere_is_its_volume_and_area(shapes):
    _, _, cloud = shapes["sphere"]
    volume, area = estimate("convex_hull", cloud)
    assert _relative(volume, SPHERE_VOLUME) < 0.03 and _relative(area, SPHERE_AREA) < 0.03


def test_convex_hull_overestimates_a_torus(shapes):
    _, _, cloud = shapes["torus"]
    volume, _ = estimate("convex_hull", cloud)
    assert volume > 1.2 * TORUS_VOLUME


def test_alpha_shape_with_infinite_alpha_is_the_convex_hull(shapes):
    _, _, cloud = shapes["torus"]
    points, _ = inlier_points(cloud)
    complex_ = AlphaComplex(points, max_points=5_000)
    hull = ConvexHull(complex_.points)
    volume, area = complex_.measure(np.inf)
    assert volume == pytest.approx(hull.volume, rel=1e-9) and area == pytest.approx(hull.area, rel=1e-9)
    large = estimate("alpha_shape", cloud, alpha=10.0)
    assert large == pytest.approx(estimate("convex_hull", cloud), rel=0.01)


def test_alpha_shape_recovers_a_torus_between_its_tube_and_its_hole(shapes):
    _, _, cloud = shapes["torus"]
    volume, area = estimate("alpha_shape", cloud, alpha=0.18)
    assert _relative(volume, TORUS_VOLUME) < 0.1 and _relative(area, TORUS_AREA) < 0.1
    hollow, _ = estimate("alpha_shape", cloud, alpha=0.1)
    assert hollow < 0.1 * TORUS_VOLUME


@pytest.mark.parametrize("name, volume, area", [("sphere", SPHERE_VOLUME, SPHERE_AREA), ("box", BOX_VOLUME, BOX_AREA),
                                                ("torus", TORUS_VOLUME, TORUS_AREA)])
def test_tsdf_recovers_volume_and_area(shapes, name, volume, area):
    _, scene, cloud = shapes[name]
    measured_volume, measured_area = estimate("tsdf", cloud, scene, resolution=48)
    assert _relative(measured_volume, volume) < 0.1 and _relative(measured_area, area) < 0.1


def test_poisson_recovers_a_sphere(shapes):
    _, scene, cloud = shapes["sphere"]
    volume, area = estimate("poisson", cloud, scene, resolution=48)
    assert _relative(volume, SPHERE_VOLUME) < 0.1 and _relative(area, SPHERE_AREA) < 0.1


def test_poisson_normals_point_out_of_the_sphere(shapes):
    _, scene, cloud = shapes["sphere"]
    points, _ = inlier_points(cloud)
    points = points[:: max(1, len(points) // 3000)]
    normals, index = pca_normals(points)
    frames = load_scene(scene).frames
    oriented = orient_normals(points, -normals, index, [f.camera for f in frames], [f.load_depth() for f in frames],
                              [None] * len(frames))
    outward = np.einsum("ij,ij->i", oriented, points - cloud.centre)
    assert np.mean(outward > 0) > 0.99


@pytest.mark.parametrize("name, volume", [("sphere", SPHERE_VOLUME), ("torus", TORUS_VOLUME)])
def test_visual_hull_bounds_the_volume_from_above(shapes, name, volume):
    _, scene, cloud = shapes[name]
    measured, _ = estimate("visual_hull", cloud, scene, resolution=48)
    assert volume <= measured < 1.5 * volume


def test_answers_are_normalised_by_the_clouds_scale(tmp_path):
    mesh = MESHES["box"]()
    moved = mesh.copy()
    moved.apply_scale(2.5)
    moved.apply_translation([1.0, -2.0, 0.5])
    render_scene(moved, tmp_path / "scene", RENDER, seed=1)
    cloud = extract_scene(tmp_path / "scene", "depth")
    assert cloud.scale == pytest.approx(2.5, rel=0.01)
    assert estimate("convex_hull", cloud) == pytest.approx((BOX_VOLUME, BOX_AREA), rel=0.03)
    assert estimate("tsdf", cloud, tmp_path / "scene", resolution=48) == pytest.approx((BOX_VOLUME, BOX_AREA), rel=0.1)
    assert baseline_scene(tmp_path / "scene", "tsdf", resolution=48) == pytest.approx((BOX_VOLUME, BOX_AREA), rel=0.1)


def test_bad_options_and_missing_scenes_are_user_errors(shapes):
    _, _, cloud = shapes["sphere"]
    with pytest.raises(CoralmeterError, match="the convex_hull baseline takes no option alpha"):
        estimate("convex_hull", cloud, alpha=0.1)
    with pytest.raises(CoralmeterError, match="needs the coral's scene folder"):
        estimate("tsdf", cloud)
    with pytest.raises(CoralmeterError, match="alpha must be a positive number"):
        estimate("alpha_shape", cloud, alpha=-1.0)


def test_coverage_is_none_without_sigma():
    metrics = regression_metrics(np.array([1.0, 2.0]), np.array([1.1, 1.8]), np.array([math.nan, math.nan]))
    assert metrics["coverage_1sigma"] is None and metrics["coverage_90"] is None and metrics["mean_std_percent"] is None
    assert metrics["mape_mean"] == pytest.approx(10.0)


@pytest.fixture(scope="module")
def dataset(shapes, tmp_path_factory) -> Path:
    """The torus in val, the sphere and the box in test, with depth clouds."""
    root = tmp_path_factory.mktemp("baseline_dataset")
    splits = {"torus": "val", "sphere": "test", "box": "test"}
    records = []
    for name, split in splits.items():
        mesh, scene, _ = shapes[name]
        shutil.copytree(scene, Dataset(root).scene_dir(name))
        records.append(CoralRecord(id=name, morphology=name, seed=0, volume=float(mesh.volume), surface_area=float(mesh.area),
                                   extent_x=float(mesh.extents[0]), extent_y=float(mesh.extents[1]),
                                   extent_z=float(mesh.extents[2]), source="test", split=split))
    Dataset(root).write_records(records)
    extract_dataset(root, "depth", progress=False)
    return root


def test_baseline_split_rows_are_prediction_rows(dataset):
    rows = baseline_split(dataset, "test", "convex_hull", progress=False)
    assert [row["id"] for row in rows] == ["box", "sphere"]
    assert all(set(PREDICTION_COLUMNS) <= set(row) and math.isnan(row["volume_std"]) for row in rows)
    assert all(row["volume_rel_error"] < 0.05 for row in rows)


def test_cli_writes_metrics_and_predictions(dataset, tmp_path, capsys):
    out = tmp_path / "hull"
    assert main(["baseline", "--dataset", str(dataset), "--method", "convex_hull", "--out", str(out)]) == 0
    assert "volume" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["method"] == "convex_hull" and metrics["options"] == {} and metrics["split"] == "test"
    assert metrics["volume"]["n"] == 2 and metrics["volume"]["coverage_90"] is None
    assert metrics["volume"]["mape_mean"] < 5.0 and metrics["extractor"] == "depth"
    with open(out / "predictions.csv", newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert reader.fieldnames == PREDICTION_COLUMNS and len(rows) == 2 and rows[0]["volume_std"] == "nan"


def test_cli_fits_alpha_on_val(dataset, tmp_path):
    out = tmp_path / "alpha"
    assert main(["baseline", "--dataset", str(dataset), "--method", "alpha_shape", "--fit-on", "val",
                 "--out", str(out)]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    fit = metrics["alpha_fit"]
    assert fit["split"] == "val" and fit["n"] == 1 and fit["grid"] == pytest.approx(list(ALPHA_GRID))
    best = int(np.argmin(fit["score"]))
    assert fit["alpha"] == metrics["options"]["alpha"] == fit["grid"][best]
    # the torus is filled between its tube radius (0.15) and its hole radius (0.2)
    assert 0.15 < fit["alpha"] < 0.2 and fit["score"][best] < 10.0


@pytest.mark.parametrize("args, message", [
    (["--method", "marching"], "unknown method 'marching': choose one of convex_hull, alpha_shape, poisson"),
    (["--method", "tsdf", "--fit-on", "val"], "--fit-on chooses the alpha of alpha_shape"),
    (["--method", "alpha_shape", "--fit-on", "val", "--alpha", "0.1"], "give --alpha or --fit-on, not both"),
    (["--method", "convex_hull", "--resolution", "64"], "the convex_hull baseline takes no option resolution"),
    (["--method", "convex_hull", "--split", "train"], "no train corals in"),
])
def test_cli_user_errors_are_one_line(dataset, tmp_path, capsys, args, message):
    assert main(["baseline", "--dataset", str(dataset), "--out", str(tmp_path / "out"), *args]) == 2
    error = capsys.readouterr().err.strip()
    assert message in error and "\n" not in error and error.startswith("coralmeter: error:")
    assert not (tmp_path / "out" / "metrics.json").exists()


def test_cli_refuses_a_dataset_without_clouds_or_without_corals_csv(tmp_path, capsys):
    Dataset(tmp_path / "empty").write_records([CoralRecord("c0", "sphere", 0, 0.5, 3.1, 1.0, 1.0, 1.0, "test", "test")])
    assert main(["baseline", "--dataset", str(tmp_path / "empty"), "--method", "tsdf", "--out", str(tmp_path / "o")]) == 2
    assert "no test corals in" in capsys.readouterr().err
    assert main(["baseline", "--dataset", str(tmp_path / "nowhere"), "--method", "tsdf", "--out", str(tmp_path / "o")]) == 2
    assert "not a dataset folder" in capsys.readouterr().err


def test_help_lists_every_method(capsys):
    with pytest.raises(SystemExit) as exit_info:
        main(["baseline", "--help"])
    assert exit_info.value.code == 0
    text = capsys.readouterr().out
    assert all(name in text for name in METHODS.names())
