"""Mask IoU with and without the ground plane's agreement, on the same SfM registration.

For each colony of a photo benchmark (``benchmarks/photos.py`` wrote its ``photos/``; the
rendered dataset holds the true masks), the photos are registered once (structure from motion,
marker cards found as ``reconstruct`` finds them), then cut out twice by ``auto_masks``: as
shipped, and with the ground-plane agreement switched off (GrabCut from the SfM seeds and
colour alone). Prints one line per colony and the means.

    python benchmarks/mask_agreement.py /work/data/photo_eval /work/data/photo_eval_bench coral_000000 coral_000072
"""

from __future__ import annotations

import argparse
from pathlib import Path
from unittest import mock

import numpy as np

from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct import masks
from coralmeter.reconstruct.pipeline import ReconstructOptions, _undistort, register_photos
from coralmeter.reconstruct.scale import marker_regions, parse_target
from coralmeter.reconstruct.sfm import align_to_scene


def _iou(found: list[np.ndarray], truth_scene, used: list[int]) -> float:
    scores = []
    for mask, index in zip(found, used):
        truth = truth_scene.frames[index].load_mask()
        scores.append((mask & truth).sum() / max(1, (mask | truth).sum()))
    return float(np.mean(scores))


def compare(dataset: Path, bench: Path, coral_id: str, target: str) -> tuple[float, float]:
    """Mean IoU over the colony's registered photos: with the agreement, and without."""
    options = ReconstructOptions(target=target, stereo="fast")
    registration = register_photos(bench / coral_id / "photos", options)
    result = registration.result
    keep = [i for i, camera in enumerate(result.cameras) if camera is not None]
    cameras, points, _ = align_to_scene([result.cameras[i] for i in keep], result.points)
    images = [_undistort(registration.images[i], result.cameras[i], result.distortion[i]) for i in keep]
    used = [int(Path(registration.names[i]).stem) for i in keep]
    cards = marker_regions(images, parse_target(target))
    truth = load_scene(Dataset(dataset).scene_dir(coral_id))
    with_agreement, _ = masks.auto_masks(images, cameras, points, exclude=cards)
    with mock.patch.object(masks._Seeds, "agreement", lambda self, photos, _: [None] * len(photos)):
        colour_only, _ = masks.auto_masks(images, cameras, points, exclude=cards)
    return _iou(with_agreement, truth, used), _iou(colour_only, truth, used)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path, help="the rendered dataset (true masks)")
    parser.add_argument("bench", type=Path, help="the photo benchmark's output (its photos/ folders)")
    parser.add_argument("ids", nargs="+")
    parser.add_argument("--target", default="aruco:4x4:3cm")
    args = parser.parse_args()
    rows = []
    for coral_id in args.ids:
        rows.append(compare(args.dataset, args.bench, coral_id, args.target))
        print(f"{coral_id}: IoU {rows[-1][1]:.3f} colour only -> {rows[-1][0]:.3f} with the agreement", flush=True)
    both = np.array(rows)
    print(f"{len(rows)} colonies: mean IoU {both[:, 1].mean():.3f} -> {both[:, 0].mean():.3f}, "
          f"median {np.median(both[:, 1]):.3f} -> {np.median(both[:, 0]):.3f}, "
          f"worse {int((both[:, 0] < both[:, 1] - 0.005).sum())}")


if __name__ == "__main__":
    main()
