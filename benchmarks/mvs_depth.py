"""Accuracy and speed of multi-view stereo depth on rendered scenes with their true cameras.

For each scene folder (images, masks and true depth, as ``coralmeter render`` writes them) and
each preset, `coralmeter.reconstruct.mvs.stereo_depths` runs on all views with the true cameras
and masks, depth ranges from the masks' visual hull. Printed per scene and overall: seconds
(ranges included), completeness (share of masked pixels that keep a depth), median and 90th
percentile of |depth error| / true depth over the pixels that keep one, and the median error
among the pixels of the top half of confidence.

    python benchmarks/mvs_depth.py /tmp/exp/* --preset default fast
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from coralmeter.io.scene import load_scene
from coralmeter.reconstruct.mvs import (
    MVS_PRESETS,
    MvsOptions,
    depth_range,
    stereo_depths,
)


def run(scene_dir: Path, options: MvsOptions) -> dict[str, object]:
    """Stereo on one scene; errors pooled over its views."""
    scene = load_scene(scene_dir)
    cameras = [frame.camera for frame in scene.frames]
    images = [frame.load_image() for frame in scene.frames]
    masks = [frame.load_mask() for frame in scene.frames]
    truths = [frame.load_depth() for frame in scene.frames]
    start = time.perf_counter()
    ranges = depth_range(cameras, masks)
    maps = stereo_depths(cameras, images, masks, options, ranges=ranges)
    seconds = time.perf_counter() - start
    errors, confidences, masked = [], [], 0
    for (depth, confidence), truth, mask in zip(maps, truths, masks):
        kept = (depth > 0) & (truth > 0)
        errors.append(np.abs(depth[kept] - truth[kept]) / truth[kept])
        confidences.append(confidence[kept])
        masked += int(mask.sum())
    return {"seconds": seconds, "errors": np.concatenate(errors), "confidences": np.concatenate(confidences),
            "masked": masked}


def summary(name: str, seconds: float, errors: np.ndarray, confidences: np.ndarray, masked: int) -> str:
    """One table row."""
    if not len(errors):
        return f"| {name} | {seconds:.1f} | 0.000 | - | - | - |"
    confident = errors[confidences >= np.median(confidences)]
    return (f"| {name} | {seconds:.1f} | {len(errors) / masked:.3f} | {100 * np.median(errors):.3f} | "
            f"{100 * np.percentile(errors, 90):.3f} | {100 * np.median(confident):.3f} |")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenes", nargs="+", type=Path, help="scene folders with images, masks and depth")
    parser.add_argument("--preset", nargs="+", default=["default", "fast"], choices=sorted(MVS_PRESETS),
                        help="MVS presets to run, in turn")
    parser.add_argument("--threads", type=int, help="torch CPU threads (default: the preset's)")
    args = parser.parse_args()
    for preset in args.preset:
        options = MVS_PRESETS[preset] if args.threads is None else replace(MVS_PRESETS[preset], threads=args.threads)
        print(f"\npreset {preset}: {options}")
        print("| scene | seconds | completeness | median error % | p90 error % | median error %, top-half confidence |")
        print("|---|---|---|---|---|---|")
        results = []
        for scene_dir in args.scenes:
            result = run(scene_dir, options)
            results.append(result)
            print(summary(scene_dir.name, result["seconds"], result["errors"], result["confidences"], result["masked"]),
                  flush=True)
        print(summary(f"all ({len(results)})", float(np.mean([r["seconds"] for r in results])),
                      np.concatenate([r["errors"] for r in results]),
                      np.concatenate([r["confidences"] for r in results]), sum(r["masked"] for r in results))
              + "  (seconds: mean per scene)")


if __name__ == "__main__":
    main()
