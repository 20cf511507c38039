"""Structure from motion from few photos: which colonies register, how well, and which are refused.

    python benchmarks/sfm_views.py /work/data/photo_test --views 8

SOURCE is a dataset rendered with RGB images (as for ``benchmarks/photos.py``). Every coral's
photos are exported (EXIF focal lengths only), ``--views`` evenly spaced ones are registered
as ``reconstruct`` registers them (``register_photos``), and the cameras are compared with the
render's after a similarity alignment. Prints one row a coral and a summary: answered,
refused, and answered with a median rotation error above ``--wrong-deg`` (a wrong model that
the checks let through).
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from photos import registration_row

from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct.photos import export_photos
from coralmeter.reconstruct.pipeline import ReconstructOptions


def _register(scene: Path, views: int) -> dict:
    truth = [frame.camera for frame in load_scene(scene).frames]
    with tempfile.TemporaryDirectory() as scratch:
        photos = Path(scratch) / "photos"
        export_photos(scene, photos)
        return registration_row(photos, views, truth, Path(scratch), ReconstructOptions())


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("--views", type=int, default=8)
    parser.add_argument("--wrong-deg", type=float, default=5.0)
    args = parser.parse_args()
    dataset = Dataset(args.source).require()
    print(f"| coral | form | registered of {args.views} | rot ° (median) | refused because |")
    print("|---|---|---|---|---|")
    rows = []
    for record in dataset.records():
        row = _register(dataset.scene_dir(record.id), args.views)
        rows.append(row)
        rotation = f"{row['rotation_deg']:.2f}" if row.get("rotation_deg") is not None else "–"
        reason = row.get("refused", "").split("(", 1)[-1].split("): ")[0] if row.get("refused") else ""
        print(f"| {record.id} | {record.morphology} | {row['registered']} | {rotation} | {reason} |", flush=True)
    answered = [r for r in rows if not r.get("refused")]
    wrong = [r for r in answered if (r.get("rotation_deg") or 0.0) > args.wrong_deg]
    print(f"\n{len(rows)} colonies, {args.views} photos each: {len(answered)} answered "
          f"({len(wrong)} with a rotation error above {args.wrong_deg:g}°), {len(rows) - len(answered)} refused")


if __name__ == "__main__":
    main()
