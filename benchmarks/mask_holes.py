"""Holes in the masks of reconstructed scenes: how many a photo, and how large (BENCHMARKS.md, "0.30.0").

    python benchmarks/mask_holes.py /work/data/pz_m1.05_rec /work/data/pz_m0.8_rec /work/data/pz_m0.6_rec

A hole is background a mask encloses (not touching the image's border); a pinhole one of at most
`reconstruct.masks.PINHOLE_SHARE` of its mask, which the masks of 0.30.0 on fill (`fill_pinholes`). Prints one Markdown row a
dataset and growth form: holes a photo, pinholes a photo, and the pinholes' share of the mask (per mille).
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np
from scipy import ndimage

from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct.masks import fill_pinholes


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("datasets", nargs="+", type=Path, help="datasets of scenes with masks (e.g. reconstruct-dataset's)")
    args = parser.parse_args()
    print("| dataset | form | photos | holes a photo | pinholes a photo | pinholes, ‰ of the mask |")
    print("|---|---|---|---|---|---|")
    for root in args.datasets:
        rows: dict[str, list[tuple[int, int, float]]] = defaultdict(list)
        for record in Dataset(root).records():
            scene_dir = root / "corals" / record.id / "scene"
            if not (scene_dir / "transforms.json").is_file():
                continue
            for frame in load_scene(scene_dir).frames:
                mask = frame.load_mask()
                count = ndimage.label(ndimage.binary_fill_holes(mask) & ~mask)[1]
                filled, pinholes = fill_pinholes(mask)
                rows[record.morphology].append((count, pinholes, 1000 * (filled.sum() - mask.sum()) / max(1, mask.sum())))
        for form in [*sorted(rows), "all"]:
            values = np.array([row for key in (sorted(rows) if form == "all" else [form]) for row in rows[key]])
            print(f"| {root.name} | {form} | {len(values)} | {values[:, 0].mean():.1f} | {values[:, 1].mean():.1f} | "
                  f"{values[:, 2].mean():.2f} |", flush=True)


if __name__ == "__main__":
    main()
