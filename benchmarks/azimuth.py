"""How much a prediction depends on the scene's azimuth: the same scenes turned about the vertical.

Structure from motion leaves a photo scene's turn about +Z arbitrary, while rendered scenes
(and the true-camera share of the photo model's training) keep the mesh's own axes, in which its
largest bounding-box side is 1. Each scene is copied with every camera turned by each angle
(images, masks and depth linked, not copied): the colony is the same, only its frame turns, so
the cloud's box, its normalisation and the descriptors follow. Volume and area are read in the
scene's units (normalised prediction times the cloud's scale to the power 3 / 2) against the truth.

    python benchmarks/azimuth.py /work/data/test1250 --per-form 3 --angles 0 15 30 45

Prints, per angle and form: MAPE, mean signed error, the mean of |log(prediction at angle /
prediction at the first angle)| and the cloud's mean scale; then the same for the mean of every
angle's prediction ("mean": a test-time average over turns).
"""

from __future__ import annotations

import argparse
import json
import tempfile
from collections import defaultdict
from pathlib import Path

import numpy as np

from coralmeter.extract import extract_scene
from coralmeter.inference import default_checkpoint, load_model, predict_cloud
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene


def turned_scene(scene: Path, angle_deg: float, out: Path) -> Path:
    """A copy of ``scene`` whose cameras are turned by ``angle_deg`` about +Z (files linked)."""
    out.mkdir(parents=True)
    for child in scene.iterdir():
        if child.name != "transforms.json":
            (out / child.name).symlink_to(child.resolve())
    data = json.loads((scene / "transforms.json").read_text())
    angle = np.radians(angle_deg)
    turn = np.eye(4)
    turn[:2, :2] = [[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]]
    for frame in data["frames"]:
        frame["transform_matrix"] = (turn @ np.asarray(frame["transform_matrix"])).tolist()
    (out / "transforms.json").write_text(json.dumps(data))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset")
    parser.add_argument("--per-form", type=int, default=3)
    parser.add_argument("--split", default="test")
    parser.add_argument("--angles", type=float, nargs="+", default=[0.0, 15.0, 30.0, 45.0])
    parser.add_argument("--checkpoint", default=None, help="default: the shipped rendered-depth model")
    args = parser.parse_args()
    dataset = Dataset(args.dataset)
    model = load_model(args.checkpoint or default_checkpoint("rendered"))
    picked, counts = [], defaultdict(int)
    for record in dataset.records():
        if record.split == args.split and counts[record.morphology] < args.per_form:
            counts[record.morphology] += 1
            picked.append(record)
    rows = []
    with tempfile.TemporaryDirectory() as scratch:
        for number, record in enumerate(picked):
            base = {}
            for angle in args.angles:
                scene_dir = turned_scene(dataset.scene_dir(record.id), angle, Path(scratch) / f"{record.id}_{angle:g}")
                options = dict(model.recipe.extractor_options)
                cloud = extract_scene(scene_dir, model.recipe.extractor, **options)
                prediction = predict_cloud(model, cloud, scene=load_scene(scene_dir))
                volume = prediction.volume * cloud.scale**3
                area = prediction.surface_area * cloud.scale**2
                if angle == args.angles[0]:
                    base = {"volume": volume, "area": area}
                rows.append({"id": record.id, "form": record.morphology, "angle": angle, "scale": cloud.scale,
                             "volume": volume, "area": area, "truth": (record.volume, record.surface_area),
                             "volume_err": volume / record.volume - 1, "area_err": area / record.surface_area - 1,
                             "volume_shift": abs(np.log(volume / base["volume"])),
                             "area_shift": abs(np.log(area / base["area"]))})
            print(f"{number + 1}/{len(picked)} {record.id} {record.morphology}", flush=True)
    # the mean over every angle's prediction (a test-time average over turns)
    for record in picked:
        items = [row for row in rows if row["id"] == record.id]
        volume, area = np.mean([row["volume"] for row in items]), np.mean([row["area"] for row in items])
        base = items[0]
        rows.append({"id": record.id, "form": record.morphology, "angle": "mean", "scale": np.mean([r["scale"] for r in items]),
                     "volume_err": volume / record.volume - 1, "area_err": area / record.surface_area - 1,
                     "volume_shift": abs(np.log(volume / base["volume"])), "area_shift": abs(np.log(area / base["area"]))})
    print("| angle ° | form | n | scale (mean) | volume MAPE % (signed) | area MAPE % (signed) "
          "| volume shift % | area shift % |")
    print("|---|---|---|---|---|---|---|---|")
    for angle in [*args.angles, "mean"]:
        at = [row for row in rows if row["angle"] == angle]
        for form in [*sorted({row["form"] for row in at}), "all"]:
            items = at if form == "all" else [row for row in at if row["form"] == form]
            mean = lambda key, f=lambda v: v: 100 * float(np.mean([f(row[key]) for row in items]))  # noqa: E731
            print(f"| {angle if angle == 'mean' else f'{angle:g}'} | {form} | {len(items)} | {np.mean([row['scale'] for row in items]):.3f} "
                  f"| {mean('volume_err', abs):.1f} ({mean('volume_err'):+.1f}) "
                  f"| {mean('area_err', abs):.1f} ({mean('area_err'):+.1f}) "
                  f"| {mean('volume_shift'):.1f} | {mean('area_shift'):.1f} |")


if __name__ == "__main__":
    main()
