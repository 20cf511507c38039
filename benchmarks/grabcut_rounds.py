"""GrabCut's settings side by side on the same seeds: its rounds (all at full size, the first ones at half
size) or its colour veto (off, on: probable colony coloured like the sure background all about it is
background).

Each colony's photos (OUT/<id>/photos of ``benchmarks/photos.py``) go through structure from
motion once; the same seeds (SfM points, the ground plane's agreement, marker cards) then feed
``grabcut_mask`` under each setting, and its masks are scored against the true masks of the
rendered scene (DATASET/corals/<id>/scene); photos not there yet are exported from that
scene first. Only GrabCut itself is timed.

    python benchmarks/grabcut_rounds.py /work/data/pa_test /work/data/ab_c3f2 --per-form 1
    python benchmarks/grabcut_rounds.py /work/data/photo_eval /work/data/colour_ab --per-form 2 --compare veto

Prints one line a colony (mean IoU and seconds for its photos per setting) and the means.
"""

from __future__ import annotations

import argparse
import time
from collections import defaultdict
from pathlib import Path

import numpy as np

from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct import masks
from coralmeter.reconstruct.photos import export_photos
from coralmeter.reconstruct.pipeline import ReconstructOptions, _undistort, align_to_scene, register_photos
from coralmeter.reconstruct.scale import marker_regions, parse_target

COMPARISONS = {  # name: {setting: {masks module constant: value}}
    "rounds": {
        "5 full": {"GRABCUT_COARSE_MIN_PIXELS": 10**12, "GRABCUT_FINE_ITERATIONS": masks.GRABCUT_ITERATIONS},
        "3 half + 2 full": {"GRABCUT_COARSE_MIN_PIXELS": 0, "GRABCUT_FINE_ITERATIONS": 2},
        "4 half + 1 full": {"GRABCUT_COARSE_MIN_PIXELS": 0, "GRABCUT_FINE_ITERATIONS": 1},
    },
    "veto": {
        "no veto": {"COLOUR_VETO": False},
        "colour veto": {"COLOUR_VETO": True},
    },
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", help="the rendered dataset (true masks)")
    parser.add_argument("photos", help="benchmarks/photos.py's OUT (OUT/<id>/photos)")
    parser.add_argument("--per-form", type=int, default=1)
    parser.add_argument("--target", default="aruco:4x4:3cm")
    parser.add_argument("--compare", choices=sorted(COMPARISONS), default="rounds")
    parser.add_argument("--ids", nargs="*", default=[], help="these colonies too, beyond --per-form")
    args = parser.parse_args()
    settings = COMPARISONS[args.compare]
    dataset = Dataset(args.dataset)
    options = ReconstructOptions(target=args.target, stereo="fast").validate()
    counts, totals, by_form = defaultdict(int), defaultdict(list), defaultdict(list)
    for record in dataset.records():
        photos = Path(args.photos) / record.id / "photos"
        if counts[record.morphology] >= args.per_form and record.id not in args.ids:
            continue
        if not photos.is_dir():
            export_photos(dataset.scene_dir(record.id), photos)
        counts[record.morphology] += 1
        registration = register_photos(photos, options, None)
        result = registration.result
        keep = [i for i, camera in enumerate(result.cameras) if camera is not None]
        cameras, points, _ = align_to_scene([result.cameras[i] for i in keep], result.points)
        images = [_undistort(registration.images[i], result.cameras[i], result.distortion[i]) for i in keep]
        cards = marker_regions(images, parse_target(args.target))
        truth = load_scene(dataset.scene_dir(record.id))
        used = [int(Path(registration.names[i]).stem) for i in keep]
        seeds = masks._Seeds(points, cameras)
        agreement = seeds.agreement(images, cameras)
        line = []
        for name, constants in settings.items():
            for constant, value in constants.items():
                setattr(masks, constant, value)
            seconds, ious = 0.0, []
            for index, (image, camera) in enumerate(zip(images, cameras)):
                started = time.perf_counter()
                mask = masks.grabcut_mask(image, *seeds.project(camera), exclude=cards[index], agreement=agreement[index])
                seconds += time.perf_counter() - started
                true_mask = truth.frames[used[index]].load_mask()
                ious.append((mask & true_mask).sum() / max(1, (mask | true_mask).sum()))
            totals[name].append((float(np.mean(ious)), seconds))
            by_form[record.morphology, name].append(float(np.mean(ious)))
            line.append(f"{name}: IoU {np.mean(ious):.4f}, {seconds:.1f} s")
        print(f"{record.id} {record.morphology:10s} " + " | ".join(line), flush=True)
    for form in sorted({form for form, _ in by_form}):
        print(f"{form:10s} ({len(by_form[form, next(iter(settings))])}): " + " | ".join(
            f"{name}: IoU {np.mean(by_form[form, name]):.4f}" for name in settings))
    print("mean over", len(totals[next(iter(settings))]), "colonies: " + " | ".join(
        f"{name}: IoU {np.mean([v[0] for v in values]):.4f}, {np.mean([v[1] for v in values]):.1f} s a colony"
        for name, values in totals.items()))


if __name__ == "__main__":
    main()
