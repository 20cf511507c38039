"""Where the photo path's depth maps reach on the colony: by height and by distance from the frame (BENCHMARKS.md, "0.31.0").

    python benchmarks/stereo_reach.py SOURCE RECONSTRUCTED [--ids coral_000001 …] [--forms corymbose …]

SOURCE is a rendered dataset (its true depth maps, masks and cameras: e.g. benchmarks/photo_closeup.sh's
DATA/pz_m0.6) and RECONSTRUCTED its photos through `reconstruct-dataset` (DATA/pz_m0.6_rec). For every colony,
the true colony pixels of each registered photo (read at the size the photo path read it) are split by the true
height of their surface point (tenths of the colony's height, lowest first) and by their distance from the
photo's border; a pixel is reached when the reconstructed depth map has a depth there, and is in the masks when
the reconstructed mask holds it (stereo looks only inside the masks). The last column is the
share of the colony's height that true surface points framed by at least two photos span (occlusion aside: what
any two-view stereo could reach), then how many photos' masks the ground plane spoke in (the masks' report
``ground_agreement_photos``: 0 when structure from motion gave no ground plane, and GrabCut alone drew the colony's
foot). Prints one Markdown row a colony.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import cv2
import numpy as np
import trimesh

from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene

BORDERS = ((0, 8), (8, 32), (32, None))
"""Distance from the photo's border, pixels of the photo as read."""


def _framed_height(mesh: trimesh.Trimesh, cameras: list, views: int = 2) -> float:
    """Share of the mesh's height spanned by surface samples inside at least ``views`` frames."""
    points = mesh.sample(20_000, seed=0)
    framed = np.zeros(len(points), dtype=int)
    for camera in cameras:
        uv, depth = camera.project(points)
        framed += (depth > 0) & (uv[:, 0] >= 0) & (uv[:, 0] < camera.width) & (uv[:, 1] >= 0) & (uv[:, 1] < camera.height)
    seen = points[framed >= views, 2]
    return float(np.ptp(seen) / np.ptp(points[:, 2])) if len(seen) else 0.0


def colony_row(source: Dataset, reconstructed: Dataset, coral_id: str) -> list[str] | None:
    rec_dir = reconstructed.scene_dir(coral_id)
    if not (rec_dir / "transforms.json").is_file():
        return None
    true_scene, rec_scene = load_scene(source.scene_dir(coral_id)), load_scene(rec_dir)
    truth = {Path(frame.image_path).stem: frame for frame in true_scene.frames}
    views = []
    for frame in rec_scene.frames:
        true_frame = truth[Path(frame.image_path).stem]
        true_depth = true_frame.load_depth()
        height = np.full(true_depth.shape, np.nan)
        rows, cols = np.nonzero(true_depth > 0)
        height[rows, cols] = np.asarray(true_frame.camera.unproject(true_depth))[:, 2]
        size = (frame.camera.width, frame.camera.height)
        mask = cv2.resize(true_frame.load_mask().astype(np.uint8), size, interpolation=cv2.INTER_NEAREST) > 0
        height = cv2.resize(height, size, interpolation=cv2.INTER_NEAREST)
        views.append((mask & np.isfinite(height), height, frame.load_depth() > 0, frame.load_mask()))
    heights = np.concatenate([height[colony] for colony, height, _, _ in views])
    low, high = float(heights.min()), float(heights.max())
    by_height, by_border, masked = np.zeros((10, 2)), np.zeros((len(BORDERS), 2)), np.zeros((10, 2))
    for colony, height, reached, mask in views:
        tenth = np.clip(((np.nan_to_num(height) - low) / max(high - low, 1e-12) * 10).astype(int), 0, 9)
        h, w = colony.shape
        rows, cols = np.mgrid[:h, :w]
        border = np.minimum.reduce([rows, cols, h - 1 - rows, w - 1 - cols])
        for k in range(10):
            pixels = colony & (tenth == k)
            by_height[k] += pixels.sum(), (pixels & reached).sum()
            masked[k] += pixels.sum(), (pixels & mask).sum()
        for k, (near, far) in enumerate(BORDERS):
            pixels = colony & (border >= near) & (border < (far or 10**9))
            by_border[k] += pixels.sum(), (pixels & reached).sum()
    share = lambda counts: "–" if counts[0] == 0 else f"{counts[1] / counts[0]:.2f}"  # noqa: E731
    total = by_height.sum(axis=0)
    cameras = [frame.camera for frame in true_scene.frames]
    framed = _framed_height(trimesh.load(source.mesh_path(coral_id), force="mesh"), cameras)
    report = rec_scene.meta.get("coralmeter_reconstruct", {}).get("masks", {})
    agreeing = report.get("ground_agreement_photos")
    return [coral_id, share(total), " ".join(share(c) for c in by_height), " ".join(share(c) for c in masked),
            " / ".join(share(c) for c in by_border), f"{framed:.2f}", "–" if agreeing is None else str(agreeing)]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path, help="the rendered dataset (true depth maps)")
    parser.add_argument("reconstructed", type=Path, help="its photos through reconstruct-dataset")
    parser.add_argument("--ids", nargs="*", default=None, help="only these colonies")
    parser.add_argument("--forms", nargs="*", default=None, help="only these growth forms")
    args = parser.parse_args()
    source, reconstructed = Dataset(args.source).require(), Dataset(args.reconstructed).require()
    print(f"{args.reconstructed} against {args.source}")
    print()
    print("| colony | form | reached | reached by height, lowest tenth first | in the masks, by height | reached by "
          "distance from the border, < 8 / 8–32 / ≥ 32 px | height framed by ≥ 2 photos | photos the ground plane "
          "spoke in |")
    print("|---|---|---|---|---|---|---|---|")
    for record in source.records():
        if (args.ids and record.id not in args.ids) or (args.forms and record.morphology not in args.forms):
            continue
        row = colony_row(source, reconstructed, record.id)
        if row is not None:
            print("| " + " | ".join([row[0], record.morphology, *row[1:]]) + " |")


if __name__ == "__main__":
    main()
