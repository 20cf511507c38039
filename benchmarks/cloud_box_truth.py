"""The truth of a photo-path dataset in its clouds' own units: what `predict` answers in cm, up to the scale.

    python benchmarks/cloud_box_truth.py RENDERED RECONSTRUCTED OUT

A model reads a cloud scaled to its own box (largest side 1) and `predict` multiplies its answers by the cube
(volume) and square (area) of that box's side in cm. The ground truth in corals.csv is the mesh's, scaled to the
mesh's box. Where the cloud's box is not the mesh's (the frame cut the colony's top, the masks lost its foot,
stereo reached past its tips), a model right in the mesh's units is wrong in cm by (cloud box / mesh box)³, and
a model right in cm is "wrong" in the mesh's units. OUT is RECONSTRUCTED with every coral's truth put in its
cloud's units (volume / r³, area / r², r = cloud box / mesh box), its coral folders linked, not copied; `coralmeter
evaluate` on OUT then measures a model as a user with an exact scale would, and `coralmeter train` on OUT teaches
it that.

The cloud's box is measured in the render's units, where the mesh's box is 1: RECONSTRUCTED's cameras (true ones,
or structure from motion's in units of its own) are matched to RENDERED's true cameras by photo name, and the
similarity that maps the one set of camera centres onto the other (Umeyama) gives the scale. OUT/box_ratio.csv
lists r per coral. Corals without a cloud are left out.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from pathlib import Path

import numpy as np

from coralmeter.extract.base import PointCloud
from coralmeter.io.atomic import write_text
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct.sfm import similarity_between


def box_ratio(rendered_scene: Path, scene: Path, cloud: PointCloud) -> float:
    """The cloud's box over the mesh's (1 in the render's units)."""
    true = {frame.image_path.stem: frame.camera for frame in load_scene(rendered_scene).frames}
    pairs = [(frame.camera, true[frame.image_path.stem]) for frame in load_scene(scene).frames
             if frame.image_path.stem in true]
    if len(pairs) < 3:
        raise SystemExit(f"{scene}: fewer than 3 photos named as in {rendered_scene}; cannot put its cloud in the "
                         "render's units")
    scale, _, _, _ = similarity_between([found for found, _ in pairs], [given for _, given in pairs])
    return scale * cloud.scale


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rendered", type=Path, help="the dataset the photos were rendered in (true cameras)")
    parser.add_argument("reconstructed", type=Path, help="its photo-path reconstruction, extracted")
    parser.add_argument("out", type=Path)
    parser.add_argument("--extractor", default="depth")
    args = parser.parse_args()
    rendered, source = Dataset(args.rendered).require(), Dataset(args.reconstructed).require()
    out = Dataset(args.out)
    rows, ratios = [], []
    for record in source.records():
        cloud_path = source.points_path(record.id, args.extractor)
        if not cloud_path.is_file():
            continue
        r = box_ratio(rendered.scene_dir(record.id), source.scene_dir(record.id), PointCloud.load(cloud_path))
        rows.append(dataclasses.replace(record, volume=record.volume / r**3, surface_area=record.surface_area / r**2))
        ratios.append((record.id, record.morphology, r))
        link = out.coral_dir(record.id)
        if not link.exists():
            link.parent.mkdir(parents=True, exist_ok=True)
            os.symlink(source.coral_dir(record.id).resolve(), link)
    out.write_records(rows)
    out.write_info({"cloud_box_truth_of": str(source.root), "rendered": str(rendered.root),
                    "extractor": args.extractor})
    lines = ["id,morphology,box_ratio"] + [f"{cid},{form},{r:.6f}" for cid, form, r in ratios]
    write_text(out.root / "box_ratio.csv", "\n".join(lines) + "\n")
    values = np.array([r for _, _, r in ratios])
    print(f"{len(rows)} corals in {out.root}: cloud box / mesh box median {np.median(values):.3f} "
          f"(5–95 % {np.quantile(values, 0.05):.3f}–{np.quantile(values, 0.95):.3f}), mean |r − 1| "
          f"{np.mean(np.abs(values - 1)):.3f}")


if __name__ == "__main__":
    main()
