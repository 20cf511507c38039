"""benchmarks/cloud_box_truth.py: a photo-path dataset's truth put in its clouds' own units."""

import subprocess
import sys
from pathlib import Path

import numpy as np

from coralmeter.extract.base import PointCloud
from coralmeter.io.dataset import CoralRecord, Dataset
from coralmeter.io.scene import Camera, write_transforms

SCRIPT = Path(__file__).parents[1] / "benchmarks" / "cloud_box_truth.py"


def _rotation(rng: np.random.Generator) -> np.ndarray:
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q *= np.sign(np.diag(r))
    return q if np.linalg.det(q) > 0 else -q


def _write_scene(folder: Path, centres: dict[str, np.ndarray], rotation: np.ndarray) -> None:
    cameras = []
    for centre in centres.values():
        matrix = np.eye(4)
        matrix[:3, :3], matrix[:3, 3] = rotation, centre
        cameras.append(Camera(width=64, height=48, fl_x=60.0, fl_y=60.0, cx=32.0, cy=24.0, camera_to_world=matrix))
    folder.mkdir(parents=True, exist_ok=True)
    write_transforms(folder, [{"file_path": f"images/{stem}.png"} for stem in centres], cameras)


def test_truth_is_put_in_the_units_of_each_clouds_own_box(tmp_path):
    rng = np.random.default_rng(3)
    rendered, reconstructed = Dataset(tmp_path / "rendered"), Dataset(tmp_path / "rec")
    records = []
    # coral 0: true cameras, a cloud 10 % short of the mesh's box; coral 1: structure from motion's cameras in units
    # 2.5 times the render's (rotated, moved), its cloud's box 2.5 / 2.5 = 1 render unit across.
    for index, (sfm_units, cloud_scale) in enumerate([(1.0, 0.9), (2.5, 2.5)]):
        cid = f"coral_{index:06d}"
        records.append(CoralRecord(id=cid, morphology="massive", seed=index, volume=0.2, surface_area=3.0,
                                   extent_x=1.0, extent_y=1.0, extent_z=1.0, source="procedural", split="test"))
        true = {f"{k:03d}": rng.normal(size=3) * 3 for k in range(8)}
        _write_scene(rendered.scene_dir(cid), true, np.eye(3))
        rotation, shift = (np.eye(3), np.zeros(3)) if sfm_units == 1.0 else (_rotation(rng), rng.normal(size=3))
        found = {stem: sfm_units * rotation @ centre + shift for stem, centre in list(true.items())[1:]}
        _write_scene(reconstructed.scene_dir(cid), found, rotation)
        points = rng.uniform(-0.5, 0.5, size=(50, 3)) * cloud_scale
        PointCloud(points=points, confidence=np.ones(50), centre=np.zeros(3), scale=cloud_scale).save(
            reconstructed.points_path(cid, "depth"))
    # a coral without a cloud is left out
    records.append(CoralRecord(id="coral_000002", morphology="fan", seed=2, volume=0.1, surface_area=1.0, extent_x=1.0,
                               extent_y=1.0, extent_z=1.0, source="procedural", split="test"))
    for dataset in (rendered, reconstructed):
        dataset.write_records(records)
        dataset.write_info({})

    done = subprocess.run([sys.executable, str(SCRIPT), str(rendered.root), str(reconstructed.root),
                           str(tmp_path / "box")], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    box = Dataset(tmp_path / "box")
    truth = {r.id: r for r in box.records()}
    assert sorted(truth) == ["coral_000000", "coral_000001"]
    assert np.isclose(truth["coral_000000"].volume, 0.2 / 0.9**3)
    assert np.isclose(truth["coral_000000"].surface_area, 3.0 / 0.9**2)
    assert np.isclose(truth["coral_000001"].volume, 0.2, rtol=1e-6)
    assert np.isclose(truth["coral_000001"].surface_area, 3.0, rtol=1e-6)
    assert box.coral_dir("coral_000001").resolve() == reconstructed.coral_dir("coral_000001").resolve()
    ratios = (tmp_path / "box" / "box_ratio.csv").read_text().splitlines()
    assert ratios[0] == "id,morphology,box_ratio" and ratios[1].startswith("coral_000000,massive,0.9000")
