"""What close-ups spoil, the cloud or the silhouettes: a photo model's errors with the two swapped between a
colony's whole capture and its close-up (BENCHMARKS.md, "0.30.0").

    python benchmarks/closeup_swap.py /work/data/pz_m1.05_rec /work/data/pz_m0.8_rec /work/data/pz_m0.6_rec

The first dataset is the colonies photographed whole, each further one the same colonies (same ids) from nearer
(`benchmarks/photo_closeup.sh`). For each close-up set, every colony is predicted four ways: the whole capture's
cloud with its own masks, the close-up's cloud with its own masks, the close-up's cloud with the whole capture's
masks, and the whole capture's cloud with the close-up's masks. The silhouette descriptors are measured on the
masks' own scene with its own cloud (they are in the normalised units of the cloud's box, and each capture's scene
has a frame of its own), the rest on the cloud given. Prints a Markdown table of volume
and area MAPE and mean signed error, and per growth form the volume's mean signed error.
"""

from __future__ import annotations

import argparse
from collections import defaultdict
from pathlib import Path

import numpy as np

import coralmeter.models.descriptors as descriptors
from coralmeter.extract.base import PointCloud
from coralmeter.inference import load_model, predict_cloud
from coralmeter.io.dataset import Dataset
from coralmeter.models.silhouettes import silhouette_descriptors

WAYS = (("whole", "whole", "whole cloud, whole masks"), ("near", "near", "close-up cloud, close-up masks"),
        ("near", "whole", "close-up cloud, whole masks"), ("whole", "near", "whole cloud, close-up masks"))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("whole", type=Path, help="the colonies photographed whole (a reconstructed, extracted dataset)")
    parser.add_argument("closeups", nargs="+", type=Path, help="the same colonies from nearer")
    parser.add_argument("--model", type=Path, default=Path("src/coralmeter/weights/photos.pt"))
    parser.add_argument("--extractor", default="depth")
    args = parser.parse_args()

    def own_cloud_silhouettes(scene, cloud, seed=0):
        # The scene's cameras measure its own cloud's depth: another capture's cloud lies in another frame.
        return silhouette_descriptors(scene, PointCloud.load(Path(scene.root).parent / "points" / f"{args.extractor}.npz"))

    descriptors.silhouette_descriptors = own_cloud_silhouettes
    model = load_model(args.model)
    records = {record.id: record for record in Dataset(args.whole).records()}
    print("| close-ups | n | inputs | volume MAPE % | volume mean signed % | area MAPE % | area mean signed % | "
          "volume mean signed % by form |")
    print("|---|---|---|---|---|---|---|---|")
    for near in args.closeups:
        roots = {"whole": args.whole, "near": near}
        ids = [cid for cid in sorted(records) if all(
            (root / "corals" / cid / "points" / f"{args.extractor}.npz").is_file() for root in roots.values())]
        for cloud_from, masks_from, label in WAYS:
            errors: dict[str, list[float]] = {"volume": [], "surface_area": []}
            by_form: dict[str, list[float]] = defaultdict(list)
            for cid in ids:
                cloud = PointCloud.load(roots[cloud_from] / "corals" / cid / "points" / f"{args.extractor}.npz")
                result = predict_cloud(model, cloud, scene=roots[masks_from] / "corals" / cid / "scene")
                for target in errors:
                    errors[target].append(100 * (getattr(result, target) / getattr(records[cid], target) - 1))
                by_form[records[cid].morphology].append(errors["volume"][-1])
            volume, area = np.array(errors["volume"]), np.array(errors["surface_area"])
            forms = ", ".join(f"{form} {np.mean(values):+.0f}" for form, values in sorted(by_form.items()))
            print(f"| {near.name} | {len(ids)} | {label} | {np.abs(volume).mean():.1f} | {volume.mean():+.1f} | "
                  f"{np.abs(area).mean():.1f} | {area.mean():+.1f} | {forms} |", flush=True)


if __name__ == "__main__":
    main()
