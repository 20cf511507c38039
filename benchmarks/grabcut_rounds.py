"""GrabCut's rounds all at full size against the first ones at half size, on the same seeds.

Each colony's photos (OUT/<id>/photos of ``benchmarks/photos.py``) go through structure from
motion once; the same seeds (SfM points, the ground plane's agreement, marker cards) then feed
``grabcut_mask`` under each setting, and its masks are scored against the true masks of the
rendered scene (DATASET/corals/<id>/scene). Only GrabCut itself is timed.

    python benchmarks/grabcut_rounds.py /work/data/pa_test /work/data/ab_c3f2 --per-form 1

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
from coralmeter.reconstruct.pipeline import ReconstructOptions, _undistort, align_to_scene, register_photos
from coralmeter.reconstruct.scale import marker_regions, parse_target

SETTINGS = {  # name: (GRABCUT_COARSE_MIN_PIXELS, GRABCUT_FINE_ITERATIONS)
    "5 full": (10**12, masks.GRABCUT_ITERATIONS),
    "3 half + 2 full": (0, 2),
    "4 half + 1 full": (0, 1),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("dataset", help="the rendered dataset (true masks)")
    parser.add_argument("photos", help="benchmarks/photos.py's OUT (OUT/<id>/photos)")
    parser.add_argument("--per-form", type=int, default=1)
    parser.add_argument("--target", default="aruco:4x4:3cm")
    args = parser.parse_args()
    dataset = Dataset(args.dataset)
    options = ReconstructOptions(target=args.target, stereo="fast").validate()
    counts, totals = defaultdict(int), defaultdict(list)
    for record in dataset.records():
        photos = Path(args.photos) / record.id / "photos"
        if counts[record.morphology] >= args.per_form or not photos.is_dir():
            continue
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
        for name, (min_pixels, fine) in SETTINGS.items():
            masks.GRABCUT_COARSE_MIN_PIXELS, masks.GRABCUT_FINE_ITERATIONS = min_pixels, fine
            seconds, ious = 0.0, []
            for index, (image, camera) in enumerate(zip(images, cameras)):
                started = time.perf_counter()
                mask = masks.grabcut_mask(image, *seeds.project(camera), exclude=cards[index], agreement=agreement[index])
                seconds += time.perf_counter() - started
                true_mask = truth.frames[used[index]].load_mask()
                ious.append((mask & true_mask).sum() / max(1, (mask | true_mask).sum()))
            totals[name].append((float(np.mean(ious)), seconds))
            line.append(f"{name}: IoU {np.mean(ious):.4f}, {seconds:.1f} s")
        print(f"{record.id} {record.morphology:10s} " + " | ".join(line), flush=True)
    print("mean over", len(totals[next(iter(SETTINGS))]), "colonies: " + " | ".join(
        f"{name}: IoU {np.mean([v[0] for v in values]):.4f}, {np.mean([v[1] for v in values]):.1f} s a colony"
        for name, values in totals.items()))


if __name__ == "__main__":
    main()
