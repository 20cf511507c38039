"""The same photos registered several times: do the runs give the same model?

    python benchmarks/sfm_repeat.py /work/data/photo_eval_bench/coral_000041/photos --runs 3

Registers PHOTOS ``--runs`` times in this process, as ``reconstruct`` does (COLMAP on
``COLMAP_THREADS`` threads), and prints each run's
sparse points and how far its cameras lie from the first run's (largest difference of any
entry of any camera-to-world matrix, scene units).
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from coralmeter.reconstruct.pipeline import ReconstructOptions, register_photos


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("photos", type=Path)
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    first = None
    print("| run | registered | points | largest camera difference from run 1 | seconds |")
    print("|---|---|---|---|---|")
    for run in range(1, args.runs + 1):
        started = time.perf_counter()
        result = register_photos(args.photos, ReconstructOptions()).result
        seconds = time.perf_counter() - started
        cameras = [camera for camera in result.cameras if camera is not None]
        if first is None:
            first, difference = result, "–"
        else:
            same = [(a, b) for a, b in zip(result.cameras, first.cameras) if a is not None and b is not None]
            gap = max((float(np.abs(a.camera_to_world - b.camera_to_world).max()) for a, b in same), default=float("nan"))
            difference = f"{gap:.2g}"
        print(f"| {run} | {len(cameras)} | {result.report['points']} | {difference} | {seconds:.1f} |", flush=True)


if __name__ == "__main__":
    main()
