"""SIFT on photos as they are against photos doubled first: features a photo and the time to extract and match them.

    python benchmarks/sift_features.py demo_out/photos/coral_000006

PHOTOS is a folder of photos (e.g. one of the demo's ``photos/<id>``). For COLMAP's first octave
-1 (photos doubled, COLMAP's default) and 0 (as they are), each with ``max_num_features`` 8192
and 2048, features are extracted and matched exhaustively on one thread into a scratch
database; prints the seconds of each and the median and largest keypoint count a photo.
"""

from __future__ import annotations

import argparse
import sqlite3
import tempfile
import time
from pathlib import Path


def main() -> None:
    import pycolmap

    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("photos", type=Path)
    args = parser.parse_args()
    print("| first octave | max features | extract s | match s | keypoints a photo (median / max) |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as scratch:
        for first_octave in (-1, 0):
            for max_features in (8192, 2048):
                database = Path(scratch) / f"{first_octave}_{max_features}.db"
                extraction = pycolmap.FeatureExtractionOptions()
                extraction.sift.first_octave, extraction.sift.max_num_features = first_octave, max_features
                extraction.num_threads = 1
                started = time.perf_counter()
                pycolmap.extract_features(database, args.photos, extraction_options=extraction,
                                          device=pycolmap.Device.cpu)
                extracted = time.perf_counter()
                matching = pycolmap.FeatureMatchingOptions()
                matching.num_threads = 1
                pycolmap.match_exhaustive(database, matching_options=matching, device=pycolmap.Device.cpu)
                matched = time.perf_counter()
                with sqlite3.connect(database) as connection:
                    counts = sorted(row[0] for row in connection.execute("SELECT rows FROM keypoints"))
                print(f"| {first_octave} | {max_features} | {extracted - started:.1f} | {matched - extracted:.1f} | "
                      f"{counts[len(counts) // 2]} / {counts[-1]} |")


if __name__ == "__main__":
    main()
