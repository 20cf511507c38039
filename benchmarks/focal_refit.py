"""Photos whose EXIF focal length is wrong, as an underwater camera's is: what `predict` answers, with the refit and
without it.

    python benchmarks/focal_refit.py --out /work/data/focal --target aruco:4x4:3cm \\
        --photos /tmp/demo/photos --truth /tmp/demo/predictions.csv --factors 1.0 0.75 --kept 0.75 \\
        --flat-port PINHOLE OPENCV --limit 300

Each colony folder of ``--photos`` (a folder of photo folders, as ``coralmeter demo`` writes them; or
``--rendered DATASET``: its photo-like scenes exported as photos with their EXIF focal lengths) is written
again with every photo's EXIF focal length times each of ``--factors`` (0.75: a camera behind a flat port under
water, whose in-air focal length is 1.33 times too short), and measured by ``coralmeter predict --json`` with the
photos' own focal length check (``--kept``: also with ``--photos.sfm.no-refit-focal``). ``--flat-port`` adds the
photos as a camera behind a flat port under water takes them: each rendered pinhole photo bent by refraction (Snell,
water's index 1.333), as a pinhole of focal length F / 1.333 in air sees the scene through the port, with that in-air
focal length in its EXIF: measured with the pinhole lens model (``--flat-port PINHOLE``: run ``flat``) and with
distortion refined (``OPENCV``: run ``flat_opencv``, ``--photos.sfm.camera-model OPENCV``). A colony not answered
within ``--limit`` seconds counts as not answered. Answers are kept as ``OUT/<run>/<colony>.json`` and reused by a
rerun. Prints, per run, how far the cameras' focal length lies
from the truth (the factor 1.0 photos' EXIF), the paired shift of each answer from the factor 1.0 answer, the errors
against ``--truth`` (a ``predictions.csv`` of the colonies in cm: ``coralmeter demo``'s), the warnings and the seconds.
"""

from __future__ import annotations

import argparse
import csv
import json
import shutil
import subprocess
import sys
import tempfile
import time
from collections import Counter
from pathlib import Path

import numpy as np
from PIL import Image

from coralmeter.io.atomic import write_text
from coralmeter.reconstruct.photos import _camera_exif, exif_focal_px, export_photos

TARGETS = ("volume", "surface_area")


def _colonies(args) -> dict[str, Path]:
    if args.photos is not None:
        return {folder.name: folder for folder in sorted(args.photos.iterdir()) if folder.is_dir()}
    from coralmeter.io.dataset import Dataset

    dataset = Dataset(args.rendered).require()
    exported = args.out / "photos"
    folders = {}
    for record in dataset.records():
        folder = exported / record.id
        if not folder.is_dir():
            export_photos(dataset.scene_dir(record.id), folder)
        folders[record.id] = folder
    return folders


WATER_INDEX = 1.333


def _rewritten(source: Path, out: Path, change) -> None:
    """``source``'s photos, each as ``change(image, EXIF focal px)`` gives it with the EXIF focal length it gives
    (written whole, then renamed)."""
    partial = out.with_name(out.name + ".partial")
    shutil.rmtree(partial, ignore_errors=True)
    partial.mkdir(parents=True)
    for path in sorted(source.iterdir()):
        if path.suffix.lower() not in (".jpg", ".jpeg", ".png"):
            continue
        image = Image.open(path)
        changed, focal = change(image, exif_focal_px(image.getexif(), *image.size))
        changed.convert("RGB").save(partial / f"{path.stem}.jpg", format="JPEG", quality=95,
                                    exif=_camera_exif(focal, *image.size))
    partial.rename(out)


def _flat_port(image: Image.Image, focal_px: float) -> tuple[Image.Image, float]:
    """What a camera of focal length ``focal_px`` / :data:`WATER_INDEX` in air (returned) sees through a flat port
    under water, given the pinhole photo of focal length ``focal_px`` of the same scene (principal point at the
    centre)."""
    import cv2

    pixels = np.asarray(image.convert("RGB"), np.float32)
    height, width = pixels.shape[:2]
    v, u = np.mgrid[0:height, 0:width].astype(np.float64) + 0.5
    dx, dy = u - width / 2, v - height / 2
    radius = np.hypot(dx, dy)
    in_air = np.arctan(radius * WATER_INDEX / focal_px)
    in_water = np.arcsin(np.sin(in_air) / WATER_INDEX)
    scale = np.where(radius > 0, focal_px * np.tan(in_water) / np.maximum(radius, 1e-9), 1.0)
    map_x = (width / 2 + dx * scale - 0.5).astype(np.float32)
    map_y = (height / 2 + dy * scale - 0.5).astype(np.float32)
    bent = cv2.remap(pixels, map_x, map_y, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REFLECT)
    return Image.fromarray(np.clip(bent + 0.5, 0, 255).astype(np.uint8)), focal_px / WATER_INDEX


def _measure(photos: Path, target: str, kept: bool, answer: Path, extra: tuple[str, ...] = (),
             limit: float = 600.0) -> dict:
    with tempfile.TemporaryDirectory(prefix="focal-") as scratch:
        command = [sys.executable, "-m", "coralmeter.cli", "predict", str(photos), "--photos.target", target, "--json",
                   "--no-cache", "--scene-out", str(Path(scratch) / "scene")]
        if kept:
            command.append("--photos.sfm.no-refit-focal")
        command += list(extra)
        started = time.perf_counter()
        try:
            run = subprocess.run(command, capture_output=True, text=True, timeout=limit)
        except subprocess.TimeoutExpired:
            run = None
        seconds = time.perf_counter() - started
        if run is None:
            result = {"error": f"no answer within {limit:g} s", "seconds": limit}
        elif run.returncode != 0:
            result = {"error": (run.stderr.strip().splitlines() or ["?"])[-1], "seconds": seconds}
        else:
            result = json.loads(run.stdout.strip().splitlines()[-1])
            result["seconds"] = seconds
            transforms = json.loads((Path(scratch) / "scene" / "transforms.json").read_text())
            result["focal_px"] = float(np.median([frame.get("fl_x", transforms.get("fl_x"))
                                                  for frame in transforms["frames"]]))
            result["read_width"] = int(transforms["frames"][0].get("w", transforms.get("w")))
            result["focal_check"] = transforms["coralmeter_reconstruct"]["cameras"].get("focal")
    write_text(answer, json.dumps(result) + "\n")
    return result


def _true_focal(folder: Path, width: int) -> float:
    """The median EXIF focal length of the unaltered photos, at a read width of ``width`` pixels."""
    values = []
    for path in sorted(folder.iterdir()):
        if path.suffix.lower() in (".jpg", ".jpeg", ".png"):
            image = Image.open(path)
            values.append(exif_focal_px(image.getexif(), *image.size) * width / image.size[0])
    return float(np.median(values))


def _mean_se(values: list[float]) -> str:
    values = np.asarray(values, float)
    if not len(values):
        return "—"
    se = values.std(ddof=1) / np.sqrt(len(values)) if len(values) > 1 else 0.0
    return f"{values.mean():+.1f} ± {se:.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    source = parser.add_mutually_exclusive_group(required=True)
    source.add_argument("--photos", type=Path, help="a folder of colony photo folders")
    source.add_argument("--rendered", type=Path, help="a dataset of photo-like renders, exported as photos")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--target", required=True, help="the scale target, as predict's --photos.target")
    parser.add_argument("--factors", type=float, nargs="+", default=[1.0, 0.75])
    parser.add_argument("--kept", type=float, nargs="*", default=[], help="factors also measured without the refit")
    parser.add_argument("--truth", type=Path, help="predictions.csv with the colonies' true volume and area in cm")
    parser.add_argument("--limit", type=float, default=600.0, help="seconds a colony may take before it counts as "
                        "not answered")
    parser.add_argument("--flat-port", nargs="*", choices=("PINHOLE", "OPENCV"), default=[],
                        help="also the photos as a camera behind a flat port under water takes them, measured with "
                             "these lens models")
    args = parser.parse_args()
    if 1.0 not in args.factors:
        parser.error("--factors must include 1.0, the photos as taken, which every other run is paired with")
    colonies = _colonies(args)
    truth = {}
    if args.truth is not None:
        with args.truth.open() as handle:
            truth = {row["id"]: {t: float(row[t]) for t in TARGETS} for row in csv.DictReader(handle)}
    # Each run: its label, the photos it reads (a folder under OUT and how they are rewritten; None: as taken),
    # whether the refit is turned off, and predict's further options.
    def scaled(factor: float):
        return None if factor == 1.0 else (f"photos_focal/{factor:g}", lambda image, focal: (image, focal * factor))

    runs = [(f"{factor:g}", scaled(factor), False, ()) for factor in args.factors]
    runs += [(f"{factor:g}_kept", scaled(factor), True, ()) for factor in args.kept]
    if "PINHOLE" in args.flat_port:
        runs.append(("flat", ("photos_flat_port", _flat_port), False, ()))
    if "OPENCV" in args.flat_port:
        runs.append(("flat_opencv", ("photos_flat_port", _flat_port), False, ("--photos.sfm.camera-model", "OPENCV")))
    answers: dict[str, dict[str, dict]] = {}
    for label, rewrite, kept, extra in runs:
        answers[label] = {}
        for name, folder in colonies.items():
            answer = args.out / label / f"{name}.json"
            if answer.is_file():
                answers[label][name] = json.loads(answer.read_text())
                continue
            photos = folder
            if rewrite is not None:
                photos = args.out / rewrite[0] / name
                if not photos.is_dir():
                    _rewritten(folder, photos, rewrite[1])
            print(f"{label} {name} …", file=sys.stderr, flush=True)
            answers[label][name] = _measure(photos, args.target, kept, answer, extra, args.limit)
    base = answers["1"]
    print(f"{len(colonies)} colonies; shifts are paired with the photos as taken (± 1 standard error), in %")
    print("| photos | refit | answered | cameras' focal / true: median (range) | refitted | volume shift · "
          "mean abs | area shift · mean abs | volume / area MAPE vs truth | warnings | seconds (median) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, found in answers.items():
        kept = label.endswith("_kept")
        good = {n: a for n, a in found.items() if "error" not in a}
        ratios = [a["focal_px"] / _true_focal(colonies[n], a["read_width"]) for n, a in good.items()]
        refitted = sum(bool((a.get("focal_check") or {}).get("refitted")) for a in good.values())
        shifts = {t: [100 * (a[t] / base[n][t] - 1) for n, a in good.items() if "error" not in base.get(n, {"error": 1})]
                  for t in TARGETS}
        errors = {t: [100 * abs(a[t] / truth[n][t] - 1) for n, a in good.items() if n in truth] for t in TARGETS}
        codes = Counter(w["code"] for a in good.values() for w in a["warnings"])
        mape = " / ".join(f"{np.mean(errors[t]):.1f}" for t in TARGETS) if errors["volume"] else "—"
        ratio = f"{np.median(ratios):.3f} ({min(ratios):.3f}–{max(ratios):.3f})" if ratios else "—"
        photos = {"flat": "flat port", "flat_opencv": "flat port, OPENCV"}.get(label) or \
            f"EXIF focal ×{label.removesuffix('_kept')}"
        print(f"| {photos} | {'no' if kept else 'yes'} | {len(good)}/{len(found)} | {ratio} | {refitted} | "
              + " | ".join(f"{_mean_se(shifts[t])} · {np.mean(np.abs(shifts[t])):.1f}" if shifts[t] else "—"
                           for t in TARGETS)
              + f" | {mape} | {', '.join(f'{c} ×{k}' for c, k in sorted(codes.items())) or 'none'} | "
              f"{np.median([a['seconds'] for a in found.values()]):.0f} |")
    for label, found in answers.items():
        for name, answer in found.items():
            if "error" in answer:
                print(f"{label} {name}: refused: {answer['error']}")


if __name__ == "__main__":
    main()
