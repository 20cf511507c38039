"""How thick a colony's sheets are, measured from its cloud across the sheet, against the truth.

    python benchmarks/sheet_thickness.py /work/data/photo_eval /work/data/photo_eval_bench/results.csv \\
        --scenes /work/data/photo_eval_bench --forms foliose tabular fan
    python benchmarks/sheet_thickness.py /work/data/photo_eval /work/data/photo_eval_bench/results.csv --rendered [--clean]

SOURCE is a dataset with its true volume V and area A (``corals.csv``); RESULTS the
``results.csv`` of ``benchmarks/photos.py`` on it (the models' answers). Each colony's cloud is
extracted as its model's recipe says: from the photo path's scene (``--scenes``: SCENES/<id>/scene,
the photo model) or from the rendered scene (``--rendered``: SOURCE's own, the rendered-depth
model with its noise model; ``--clean`` without it).

The cloud is thinned to 20 000 points; each gets a PCA normal, turned towards the cameras that
see it (:func:`coralmeter.baselines.orient_normals`). From 3 000 of them a ray goes inward along
the normal: the points within 1 % of the extent of the ray, more than 0.2 % and at most 8 % deep,
whose normals face the other way (cosine < −0.5), are the sheet's far side. The thickness there
is their mean depth below the start's own face (its points within 0.4 % of the start), so that
noise on both faces averages out instead of widening it. The colony's thickness is the median
over the rays that found a far side (``found``: their share). On a bulky colony a ray finds
none, on a thin plate only the plate's other face. For a plate of thickness t, 2V / A = t; for a branch of radius r,
2V / A = r while the ray crosses the diameter.

Prints, per form: the measured thickness over 2V / A (mean signed and absolute error), the
model's volume MAPE, the MAPE of a *sheet volume* A_model · t / 2 (the model's own area times
half the measured thickness), the correlation of the two in log, and the MAPE of their geometric
means weighted w toward the sheet volume.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy.spatial import cKDTree

from coralmeter.baselines import inlier_points, orient_normals, pca_normals
from coralmeter.extract import extract_scene, make_options
from coralmeter.extract.base import downsample
from coralmeter.inference import default_checkpoint, load_model
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene

RADIUS, WIDTH, SAME_FACE, FIRST_GAP = 0.08, 0.01, 0.004, 0.002
WEIGHTS = (0.0, 0.25, 0.5, 0.75, 1.0)


def sheet_thickness(scene_dir: Path, options, rays: int = 3000, seed: int = 0) -> tuple[float, float]:
    """(median thickness across the sheet in the cloud's normalised units, share of rays that found one)."""
    cloud = extract_scene(scene_dir, "depth", options=options)
    points, confidence = inlier_points(cloud)
    points = points[downsample(points.astype(np.float32), confidence, 20_000, "voxel")].astype(np.float64)
    normals, index = pca_normals(points, 16)
    scene = load_scene(scene_dir)
    depths = [frame.load_depth() if frame.depth_path is not None else None for frame in scene.frames]
    masks = [frame.load_mask() if depth is None else None for frame, depth in zip(scene.frames, depths)]
    normals = orient_normals(points, normals, index, [frame.camera for frame in scene.frames], depths, masks)
    points = (points - cloud.centre) / cloud.scale
    tree = cKDTree(points)
    starts = np.random.default_rng(seed).choice(len(points), min(rays, len(points)), replace=False)
    found = []
    for start in starts:
        near = np.asarray(tree.query_ball_point(points[start], RADIUS))
        offset = points[near] - points[start]
        along = offset @ normals[start]
        lateral = np.linalg.norm(offset - along[:, None] * normals[start], axis=1)
        facing = normals[near] @ normals[start]
        far = (along < -FIRST_GAP) & (lateral < WIDTH) & (facing < -0.5)
        if not far.any():
            continue
        same = (lateral < WIDTH) & (facing > 0.5) & (np.abs(along) < SAME_FACE)
        found.append(along[same].mean() - along[far].mean())
    share = len(found) / len(starts)
    return (float(np.median(found)) if found else math.nan), share


def _mape(model: list[float], sheet: list[float], w: float) -> float:
    return 100 * statistics.mean(abs(math.exp((1 - w) * math.log(a) + w * math.log(b)) - 1) for a, b in zip(model, sheet))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("results", type=Path)
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--scenes", type=Path, help="the photo path's scenes: SCENES/<id>/scene")
    where.add_argument("--rendered", action="store_true", help="SOURCE's rendered scenes, the rendered-depth model")
    parser.add_argument("--clean", action="store_true",
                        help="with --rendered: depth without the noise model (the answers are still the noisy path's)")
    parser.add_argument("--forms", nargs="*", default=["foliose", "tabular", "fan"])
    parser.add_argument("--per-form", type=int, default=20)
    args = parser.parse_args()
    dataset = Dataset(args.source).require()
    results = {row["id"]: row for row in csv.DictReader(args.results.open()) if row["views"] == "30" and row["volume_err"]}
    capture = "rendered" if args.rendered else "photos"
    model = load_model(default_checkpoint(capture))
    options = make_options("depth", {**model.recipe.extractor_options, **({"noise": False} if args.clean else {})})
    prefix = "render_" if args.rendered else ""
    rows, taken = defaultdict(list), defaultdict(int)
    for record in dataset.records("all"):
        result = results.get(record.id)
        if record.morphology not in args.forms or taken[record.morphology] >= args.per_form or result is None:
            continue
        scene = dataset.scene_dir(record.id) if args.rendered else args.scenes / record.id / "scene"
        thickness, share = sheet_thickness(scene, options)
        if not math.isfinite(thickness):
            continue
        taken[record.morphology] += 1
        truth = 2 * record.volume / record.surface_area
        ratio = thickness / truth
        rows[record.morphology].append((1 + float(result[f"{prefix}volume_err"]),
                                        (1 + float(result[f"{prefix}area_err"])) * ratio, ratio, share))
        print(f"{record.id} {record.morphology}: 2V/A {truth:.4f}, measured {thickness:.4f} ({ratio - 1:+.0%}), "
              f"found {share:.2f}", flush=True)
    print(f"\n{capture} clouds{' without the noise model' if args.clean else ''}, {model.source}")
    print("| form | n | thickness error, signed / abs % | rays found | model's volume MAPE % | sheet volume MAPE % | "
          "correlation (log) | " + " | ".join(f"w {w:g}" for w in WEIGHTS) + " |")
    print("|---" * (7 + len(WEIGHTS)) + "|")
    for form, values in rows.items():
        model_ratio, sheet_ratio = [v[0] for v in values], [v[1] for v in values]
        error = [v[2] - 1 for v in values]
        correlation = statistics.correlation([math.log(x) for x in model_ratio], [math.log(x) for x in sheet_ratio])
        print(f"| {form} | {len(values)} | {100 * statistics.mean(error):+.1f} / {100 * statistics.mean(map(abs, error)):.1f} | "
              f"{statistics.mean(v[3] for v in values):.2f} | {_mape(model_ratio, sheet_ratio, 0):.1f} | "
              f"{_mape(model_ratio, sheet_ratio, 1):.1f} | {correlation:.2f} | "
              + " | ".join(f"{_mape(model_ratio, sheet_ratio, w):.1f}" for w in WEIGHTS) + " |")


if __name__ == "__main__":
    main()
