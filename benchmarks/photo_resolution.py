"""How thin a colony is against the pixels its cloud was made from, and its volume error.

    python benchmarks/photo_resolution.py the140=/work/data/pe_rec:/work/data/gen_second/alarm024/the140 \
        inf_check=/work/data/pu_check_rec:/work/data/gen_second/alarm024/inf_check
    python benchmarks/photo_resolution.py --compare 512=/work/data/gen_res/photos/inf_check \
        1024=/work/data/gen_res/photos/inf_check_1024 1024_fitted=/work/data/gen_res/photos/inf_check_1024_fit

Each set is NAME=DATASET:PREDICTIONS, a dataset whose scenes hold the cameras its clouds were
made from and a ``predictions.csv`` of ``coralmeter evaluate`` (or ``generalisation.py``) on it.
A cloud's *pixel* is how far apart, on the colony, two neighbouring pixels of its depth maps
lie: the camera's distance to the cloud's centre over the focal length, times the stereo's
downscale (its preset's: 2 for ``fast``, 1 for ``default`` or for rendered depth), median over the
views, in the cloud's normalised units. A plate's thickness is 2V / A. Prints, per set, the
true and the predicted thickness in pixels, and the volume errors over thickness bands.

``--spans DATASET …`` prints how many pixels the colony spans in each dataset's scenes
(``coralmeter.reconstruct.pipeline.colony_span``: median, 5th-95th percentile, range), which is
where ``reconstruct``'s ``--colony-pixels`` and ``capture_differs`` take the training photos' span from.

``--compare NAME=PREDICTIONS …`` instead takes ``predictions.csv`` files (or their folders) of one
model on the same colonies captured otherwise (e.g. photographed at other resolutions) and prints
each one's mean signed error and MAPE over the colonies all of them answered, with the paired
change from the first one's of each error and of each |error| (± 1 standard error), and the share
of truths inside μ ± 1.645σ.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np

from coralmeter.inputs import Z_90
from coralmeter.io.dataset import Dataset
from coralmeter.reconstruct.mvs import MVS_PRESETS

def cloud_pixel(scene: Path, points: Path) -> float:
    """Spacing of the cloud's depth pixels on the colony, in the cloud's normalised units."""
    transforms = json.loads((scene / "transforms.json").read_text())
    preset = MVS_PRESETS.get(transforms.get("coralmeter_reconstruct", {}).get("stereo", {}).get("preset"))
    downscale = preset.downscale if preset else 1  # rendered depth: the depth maps' own pixels
    cloud = np.load(points)
    centre, scale = cloud["centre"], float(cloud["scale"])
    spacing = [np.linalg.norm(np.asarray(frame["transform_matrix"])[:3, 3] - centre) / frame.get("fl_x", transforms.get("fl_x"))
               for frame in transforms["frames"]]
    return float(np.median(spacing)) * downscale / scale


def _predictions(path: Path) -> dict[str, dict]:
    path = path / "predictions.csv" if path.is_dir() else path
    with path.open(newline="") as handle:
        return {row["id"]: row for row in csv.DictReader(handle)}


def compare(specs: list[str]) -> None:
    """Signed error and MAPE of the same colonies under each capture, and the paired change from the first."""
    named = [(spec.split("=", 1)[0], _predictions(Path(spec.split("=", 1)[1]))) for spec in specs]
    ids = sorted(set.intersection(*(set(rows) for _, rows in named)))
    if not ids:
        raise SystemExit("the predictions share no colony")
    print("| capture | n | volume: mean signed / MAPE % | paired shift of the error · of the absolute error | "
          "area: mean signed / MAPE % | paired shift of the error · of the absolute error | μ ± 1.645σ covers, vol / area |")
    print("|---|---|---|---|---|---|---|")
    first = None
    for name, rows in named:
        errors = {target: 100 * np.array([float(rows[i][f"{target}_pred"]) / float(rows[i][target]) - 1 for i in ids])
                  for target in ("volume", "surface_area")}
        cells = []
        for target, error in errors.items():
            cells.append(f"{error.mean():+.1f} / {np.abs(error).mean():.1f}")
            if first is None:
                cells.append("")
            else:
                cells.append(" · ".join(f"{change.mean():+.1f} ± {change.std(ddof=1) / np.sqrt(len(change)):.1f}"
                                        for change in (error - first[target], np.abs(error) - np.abs(first[target]))))
        first = first or errors
        covered = [np.mean([abs(float(rows[i][f"{target}_pred"]) - float(rows[i][target]))
                            <= Z_90 * float(rows[i][f"{target}_std"]) for i in ids]) for target in errors]
        print(f"| {name} | {len(ids)} | " + " | ".join(cells) + f" | {covered[0]:.2f} / {covered[1]:.2f} |")


def spans(roots: list[str]) -> None:
    """How many pixels the colony spans in each dataset's scenes."""
    from coralmeter.io.scene import load_scene
    from coralmeter.reconstruct.pipeline import colony_span

    print("| dataset | n | colony span, pixels: median | 5–95 % | range |")
    print("|---|---|---|---|---|")
    for root in roots:
        dataset = Dataset(root).require()
        found = np.array([colony_span([frame.load_mask() for frame in load_scene(dataset.scene_dir(record.id)).frames])
                          for record in dataset.records("all")])
        low, high = np.percentile(found, [5, 95])
        print(f"| {root} | {len(found)} | {np.median(found):.0f} | {low:.0f}–{high:.0f} | {found.min():.0f}–{found.max():.0f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("sets", nargs="+", help="NAME=DATASET:PREDICTIONS_DIR_OR_CSV (--compare: NAME=PREDICTIONS; --spans: DATASET)")
    parser.add_argument("--bands", type=float, nargs="+", default=[2.0, 4.0, 8.0],
                        help="band edges of the predicted thickness, pixels")
    parser.add_argument("--compare", action="store_true", help="compare one model's predictions of the same colonies")
    parser.add_argument("--spans", action="store_true", help="how many pixels the colony spans in datasets' scenes")
    args = parser.parse_args()
    if args.spans:
        spans(args.sets)
        return
    if args.compare:
        compare(args.sets)
        return
    print("| set | n | true 2V/A, pixels: median (min–max) | predicted 2V/A, pixels: median (min–max) | "
          + " | ".join(f"pred < {b:g} px: n · vol MAPE %" for b in args.bands) + " | the rest |")
    print("|---|---|---|---|" + "---|" * (len(args.bands) + 1))
    for spec in args.sets:
        name, paths = spec.split("=", 1)
        root, predictions = (Path(part) for part in paths.split(":", 1))
        dataset = Dataset(root).require()
        rows = list(_predictions(predictions).values())
        true_px, pred_px, error = [], [], []
        for row in rows:
            pixel = cloud_pixel(dataset.scene_dir(row["id"]), dataset.points_path(row["id"], "depth"))
            true_px.append(2 * float(row["volume"]) / float(row["surface_area"]) / pixel)
            pred_px.append(2 * float(row["volume_pred"]) / float(row["surface_area_pred"]) / pixel)
            error.append(abs(float(row["volume_pred"]) / float(row["volume"]) - 1))
        true_px, pred_px, error = np.array(true_px), np.array(pred_px), 100 * np.array(error)
        cells, below = [], np.zeros(len(rows), bool)
        for band in args.bands:
            inside = (pred_px < band) & ~below
            cells.append(f"{inside.sum()} · {error[inside].mean():.1f}" if inside.any() else "0")
            below |= inside
        cells.append(f"{(~below).sum()} · {error[~below].mean():.1f}" if (~below).any() else "0")
        print(f"| {name} | {len(rows)} | {np.median(true_px):.2f} ({true_px.min():.2f}–{true_px.max():.2f}) | "
              f"{np.median(pred_px):.2f} ({pred_px.min():.2f}–{pred_px.max():.2f}) | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
