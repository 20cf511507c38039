"""In how many photos of each capture the ArUco marker is found, and which captures `--target` refuses before
structure from motion (BENCHMARKS.md, "0.30.0").

    python benchmarks/marker_seen.py /work/data/pz_m1.05 /work/data/pz_m0.8 /work/data/pz_m0.6 [--target aruco:4x4:3cm]

Every coral's rendered scene is exported as a camera's JPEGs (`reconstruct.photos.export_photos`, into a
temporary folder), read as `reconstruct` reads them (`--max-image-size` 512) and searched for the marker as
`register_photos` does before the cameras are sought (`reconstruct.scale.require_marker`, at full size where
the photos as read show it in fewer than 2). Prints one Markdown row a dataset: captures, median photos showing
the marker, captures refused, and the seconds of the search (median and largest) a capture.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.io.dataset import Dataset
from coralmeter.reconstruct.photos import export_photos, read_photos
from coralmeter.reconstruct.pipeline import ReconstructOptions, _load_photos
from coralmeter.reconstruct.scale import marker_regions, parse_target, require_marker


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path, help="rendered datasets (photo-like, with a marker)")
    parser.add_argument("--target", default="aruco:4x4:3cm", help="the marker, as --target takes it")
    args = parser.parse_args()
    spec = parse_target(args.target)
    options = ReconstructOptions(target=args.target)
    print("| dataset | captures | photos showing the marker, median (range) | refused before SfM | search seconds, median (max) |")
    print("|---|---|---|---|---|")
    for root in args.datasets:
        shown, refused, seconds = [], 0, []
        for record in Dataset(root).records():
            with tempfile.TemporaryDirectory(prefix="coralmeter-marker-") as work:
                photos = Path(work) / "photos"
                export_photos(root / "corals" / record.id / "scene", photos)
                listed = read_photos(photos)
                images, _ = _load_photos(listed, options)
                started = time.perf_counter()
                try:
                    require_marker(images, spec, lambda index: listed[index].load())
                except CoralmeterError:
                    refused += 1
                seconds.append(time.perf_counter() - started)
                shown.append(sum(region is not None for region in marker_regions(images, spec)))
        print(f"| {root.name} | {len(shown)} | {np.median(shown):.0f} ({min(shown)}–{max(shown)}) | {refused} | "
              f"{np.median(seconds):.2f} ({max(seconds):.2f}) |", flush=True)


if __name__ == "__main__":
    main()
