"""The photo path against the truth, per growth form: cameras, masks, depth, scale, volume and area.

    python benchmarks/photos.py /work/data/photo_test --out /work/data/photo_bench --views 30 16 8 \\
        --stereo fast --workers 2

SOURCE is a dataset rendered with RGB images (``coralmeter render --texture 1 --background
reef --marker 0.25``): its scenes hold the true cameras, masks and depth. Every coral's photos
are exported (EXIF focal lengths only) and:

1. registered by structure from motion from 30, 16 and 8 evenly spaced photos: photos
   registered, rotation and camera-centre errors after a similarity alignment;
2. reconstructed in full from all photos (SfM, masks, stereo, marker scale): mask IoU against
   the true masks, stereo depth error against the true depth (in the reconstruction's units,
   through the alignment's scale), scale error;
3. extracted and predicted (the photo model, chosen by capture kind, or ``--photo-model``)
   beside the rendered-depth path on the same colony's rendered scene (the shipped
   rendered-depth model).

Writes OUT/<id>/ (photos, scene) and OUT/results.csv (with the codes of the photo path's warnings); prints
per-form tables (markdown) and how often each warning was raised.
Steps 1-2 are one task per coral (OUT/<id>/rows.json): an interrupted run resumes, a rerun
with more ``--views`` adds only the registrations from those numbers of photos, and a
rerun redoes only step 3 (e.g. with another ``--photo-model``), reusing the descriptors kept in
OUT/descriptor_cache.
"""

from __future__ import annotations

import argparse
import csv
import json
import tempfile
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_path, write_json
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.parallel import run_tasks

FIELDS = ["id", "morphology", "views", "registered", "rotation_deg", "centre_err", "mask_iou", "depth_err_median",
          "depth_err_p90", "depth_coverage", "scale_err", "volume_err", "area_err", "volume_z", "area_z",
          "render_volume_err", "render_area_err", "model", "warnings", "refused", "seconds"]


def _subset(photos: Path, views: int, scratch: Path) -> tuple[Path, list[int]]:
    names = sorted(photos.iterdir())
    picked = np.unique(np.linspace(0, len(names), views, endpoint=False).astype(int))
    folder = scratch / f"views{views}"
    folder.mkdir(parents=True)
    for index in picked:
        (folder / names[index].name).symlink_to(names[index].resolve())
    return folder, list(picked)


def registration_row(photos: Path, views: int, true_cameras: list, scratch: Path, options) -> dict:
    """Structure from motion from ``views`` evenly spaced photos of a folder, against the true cameras:
    ``registered``, ``rotation_deg`` and ``centre_err`` (medians), or ``registered`` 0 and ``refused``."""
    from coralmeter.reconstruct.pipeline import register_photos
    from coralmeter.reconstruct.sfm import pose_errors

    folder, picked = _subset(photos, views, scratch)
    try:
        registration = register_photos(folder, options)
    except CoralmeterError as error:
        return {"registered": 0, "refused": str(error)}
    errors = pose_errors(registration.result.cameras, [true_cameras[i] for i in picked])
    return {"registered": errors["registered"], "rotation_deg": errors.get("rotation_deg_median"),
            "centre_err": errors.get("centre_median")}


def _evaluate(task: tuple[str, str, str, dict, list[int], str]) -> list[dict]:
    import torch

    from coralmeter.reconstruct.photos import export_photos
    from coralmeter.reconstruct.pipeline import ReconstructOptions, reconstruct
    from coralmeter.reconstruct.sfm import SfmOptions, pose_errors

    torch.set_num_threads(1)
    coral_id, morphology, source_scene, truth, view_counts, out = task
    out_dir = Path(out) / coral_id
    truth_scene = load_scene(source_scene)
    true_cameras = [frame.camera for frame in truth_scene.frames]
    render = truth_scene.meta.get("coralmeter_render", {})
    marker = float(render.get("marker", 0.0))
    saved = out_dir / "rows.json"
    rows = json.loads(saved.read_text()) if saved.is_file() else []
    have = {int(row["views"]) for row in rows}
    photos = out_dir / "photos"
    if not photos.is_dir():
        export_photos(source_scene, photos)
    base = ReconstructOptions(target=f"aruco:4x4:{truth['marker_cm']:g}cm" if marker else None,
                              stereo=truth["stereo"], sfm=SfmOptions(upsample=truth["upsample"]))
    with tempfile.TemporaryDirectory() as scratch:
        for views in view_counts:
            if views >= len(true_cameras) or views in have:
                continue
            row = {"id": coral_id, "morphology": morphology, "views": views,
                   **registration_row(photos, views, true_cameras, Path(scratch), base)}
            if row.get("refused"):
                row["refused"] = row["refused"][:200]
            rows.append(row)
    if len(true_cameras) in have:  # reconstructed before: only registrations from fewer photos were missing
        write_json(saved, rows)
        return rows
    row = {"id": coral_id, "morphology": morphology, "views": len(true_cameras)}
    started = time.perf_counter()
    scene_dir = out_dir / "scene"
    try:
        report = reconstruct(photos, scene_dir, base)
    except CoralmeterError as error:
        row.update(registered=0, refused=str(error)[:200], seconds=time.perf_counter() - started)
        rows.append(row)
        write_json(saved, rows)
        return rows
    row["seconds"] = time.perf_counter() - started
    scene = load_scene(scene_dir)
    used = [int(Path(name).stem) for name in report["used_photos"]]
    truth_used = [true_cameras[i] for i in used]
    errors = pose_errors([frame.camera for frame in scene.frames], truth_used)
    row.update(registered=errors["registered"], rotation_deg=errors.get("rotation_deg_median"),
               centre_err=errors.get("centre_median"))
    # Reconstruction units per true unit, from the camera centres (rotation-free).
    estimated_centres = np.array([frame.camera.position for frame in scene.frames])
    true_centres = np.array([camera.position for camera in truth_used])
    units_per_true = (np.linalg.norm(estimated_centres - estimated_centres.mean(0), axis=1).sum()
                      / np.linalg.norm(true_centres - true_centres.mean(0), axis=1).sum())
    ious, relative = [], []
    covered = masked = 0
    for frame, index in zip(scene.frames, used):
        true_frame = truth_scene.frames[index]
        true_mask = true_frame.load_mask()
        mask = frame.load_mask()
        ious.append((mask & true_mask).sum() / max(1, (mask | true_mask).sum()))
        depth = frame.load_depth()
        true_depth = true_frame.load_depth() * units_per_true
        both = (depth > 0) & (true_depth > 0) & true_mask
        relative.append(np.abs(depth[both] - true_depth[both]) / true_depth[both])
        covered += int(((depth > 0) & true_mask).sum())
        masked += int(true_mask.sum())
    relative = np.concatenate(relative) if relative else np.zeros(0)
    row.update(mask_iou=float(np.mean(ious)), depth_err_median=float(np.median(relative)) if len(relative) else None,
               depth_err_p90=float(np.quantile(relative, 0.9)) if len(relative) else None,
               depth_coverage=covered / max(1, masked))
    cm_per_true_unit = truth["marker_cm"] / marker if marker else None
    if scene.unit_cm is not None and cm_per_true_unit:
        row["scale_err"] = scene.unit_cm * units_per_true / cm_per_true_unit - 1.0
    rows.append(row)
    write_json(saved, rows)
    return rows


def _predict(rows: list[dict], dataset: Dataset, out: Path, marker_cm: float, photo_checkpoint: Path | None = None) -> None:
    """Volume and area of every reconstructed colony (the model its capture kind picks, or the one given),
    beside the rendered-depth path."""
    from coralmeter.inference import default_checkpoint, load_model
    from coralmeter.predict import predict_scene

    photo_model = load_model(photo_checkpoint or default_checkpoint("photos"))
    render_model = load_model(default_checkpoint("rendered"))
    records = {record.id: record for record in dataset.records()}
    for row in rows:
        scene_dir = out / row["id"] / "scene"
        if not (scene_dir / "transforms.json").is_file() or row["views"] != max(r["views"] for r in rows):
            continue
        record = records[row["id"]]
        source = dataset.scene_dir(record.id)
        marker = float(load_scene(source).meta.get("coralmeter_render", {}).get("marker", 0.0))
        try:
            prediction, _ = predict_scene(scene_dir, model=photo_model, cache_dir=out / "descriptor_cache")
        except CoralmeterError as error:
            row["refused"] = str(error)[:200]
            continue
        scale = marker_cm / marker if prediction.units == "cm" and marker else 1.0
        for target, key, power in (("volume", "volume", 3), ("surface_area", "area", 2)):
            truth = getattr(record, target) * scale**power
            error = getattr(prediction, target) - truth
            row[f"{key}_err"] = error / truth
            row[f"{key}_z"] = error / getattr(prediction, f"{target}_std")
        rendered, _ = predict_scene(source, model=render_model, cache_dir=out / "descriptor_cache")
        row["render_volume_err"] = rendered.volume / record.volume - 1.0
        row["render_area_err"] = rendered.surface_area / record.surface_area - 1.0
        row["model"] = Path(photo_model.source).name
        row["warnings"] = " ".join(entry["code"] for entry in prediction.warnings)


def _table(rows: list[dict], views: int) -> str:
    by_form: dict[str, list[dict]] = defaultdict(list)
    for row in rows:
        if row["views"] == views:
            by_form[row["morphology"]].append(row)
    by_form["all"] = [row for form in list(by_form) for row in by_form[form]]

    def stat(items, key, scale=1.0, absolute=False, fmt="{:.2f}"):
        values = [float(r[key]) for r in items if r.get(key) not in (None, "")]
        if not values:
            return "–"
        values = np.abs(values) if absolute else np.asarray(values)
        return fmt.format(scale * float(np.median(values) if not absolute else np.mean(values)))

    lines = []
    full = views == max(int(r["views"]) for r in rows)
    if full:
        lines.append("| form | n | registered | refused | rot ° (median) | centre % | mask IoU | depth err % (median / p90) "
                     "| coverage | scale err % | volume MAPE % | area MAPE % | μ ± 1.645σ covers vol / area | "
                     "rendered-depth path MAPE % vol / area |")
        lines.append("|---|" + "---|" * 13)
    else:
        lines.append(f"| form | n | registered of {views} (mean) | refused | rot ° (median) | centre % (median) |")
        lines.append("|---|---|---|---|---|---|")
    for form, items in sorted(by_form.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        refused = sum(bool(r.get("refused")) for r in items)
        registered = np.mean([float(r.get("registered") or 0) for r in items])
        if not full:
            lines.append(f"| {form} | {len(items)} | {registered:.1f} | {refused} | {stat(items, 'rotation_deg')} | "
                         f"{stat(items, 'centre_err', 100)} |")
            continue
        answered = [r for r in items if r.get("volume_err") not in (None, "")]
        cover = lambda key: (f"{np.mean([abs(float(r[key])) <= 1.645 for r in answered]):.2f}" if answered else "–")
        lines.append(
            f"| {form} | {len(items)} | {registered:.1f} | {refused} | {stat(items, 'rotation_deg')} | "
            f"{stat(items, 'centre_err', 100)} | {stat(items, 'mask_iou', fmt='{:.3f}')} | "
            f"{stat(items, 'depth_err_median', 100)} / {stat(items, 'depth_err_p90', 100)} | "
            f"{stat(items, 'depth_coverage', fmt='{:.2f}')} | {stat(items, 'scale_err', 100, absolute=True)} | "
            f"{stat(answered, 'volume_err', 100, absolute=True, fmt='{:.1f}')} | "
            f"{stat(answered, 'area_err', 100, absolute=True, fmt='{:.1f}')} | {cover('volume_z')} / {cover('area_z')} | "
            f"{stat(items, 'render_volume_err', 100, absolute=True, fmt='{:.1f}')} / "
            f"{stat(items, 'render_area_err', 100, absolute=True, fmt='{:.1f}')} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--views", type=int, nargs="+", default=[30, 16, 8])
    parser.add_argument("--stereo", default="fast")
    parser.add_argument("--sfm-upsample", default="auto", help="SIFT on photos doubled in size: auto, always, never")
    parser.add_argument("--marker-cm", type=float, default=3.0, help="what the rendered marker's side stands for")
    parser.add_argument("--limit", type=int, default=0)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--photo-model", type=Path, help="the photo model to measure (default: the shipped photos.pt)")
    args = parser.parse_args()
    dataset = Dataset(args.source).require()
    args.out.mkdir(parents=True, exist_ok=True)
    results_path = args.out / "results.csv"
    records = dataset.records()[: args.limit or None]
    done, finished = [], set()
    for record in records:
        saved = args.out / record.id / "rows.json"
        if saved.is_file():
            rows = json.loads(saved.read_text())
            counts = {int(row["views"]) for row in rows}
            if all(views in counts or views >= max(counts) for views in args.views):
                done += rows
                finished.add(record.id)
    tasks = [(r.id, r.morphology, str(dataset.scene_dir(r.id)),
              {"volume": r.volume, "surface_area": r.surface_area, "marker_cm": args.marker_cm, "stereo": args.stereo,
               "upsample": args.sfm_upsample},
              args.views, str(args.out)) for r in records if r.id not in finished]
    started = time.perf_counter()
    for rows in run_tasks(_evaluate, tasks, workers=args.workers, description="photos", progress=True):
        done += rows
    for row in done:
        row["views"] = int(row["views"])
    _predict(done, dataset, args.out, args.marker_cm, args.photo_model)
    with atomic_path(results_path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=FIELDS)
        writer.writeheader()
        writer.writerows(done)
    models = sorted({r.get("model") for r in done if r.get("model")})
    print(f"{len(records)} corals, stereo {args.stereo}, SIFT upsampling {args.sfm_upsample}, "
          f"photo model {', '.join(models) or '-'}, "
          f"{time.perf_counter() - started:.0f} s this run\n")
    for views in sorted({int(r["views"]) for r in done}, reverse=True):
        print(f"### {views} views\n")
        print(_table([{**r, "views": int(r["views"])} for r in done], views))
        print()
    print(_warning_counts(done))


def _warning_counts(rows: list[dict]) -> str:
    """How often each warning was raised on the photo path's answers, and the mean |volume error| with and without it."""
    answered = [r for r in rows if r.get("volume_err") not in (None, "")]
    codes = sorted({code for r in answered for code in (r.get("warnings") or "").split()})
    lines = ["| warning | colonies | mean volume error % with / without it |", "|---|---|---|"]
    for code in codes:
        flagged = [abs(float(r["volume_err"])) for r in answered if code in (r.get("warnings") or "").split()]
        others = [abs(float(r["volume_err"])) for r in answered if code not in (r.get("warnings") or "").split()]
        lines.append(f"| {code} | {len(flagged)} of {len(answered)} | {100 * np.mean(flagged):.1f} / "
                     f"{100 * np.mean(others) if others else float('nan'):.1f} |")
    return "\n".join(lines) if codes else f"no warnings on {len(answered)} answers"


if __name__ == "__main__":
    main()
