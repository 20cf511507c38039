"""docs/extractors.png: one generated coral's mesh beside each extractor's cloud, coloured by confidence.

    python benchmarks/extract_figure.py [--bench /tmp/extract_bench] [--coral 0]

Uses the scene cached by ``benchmarks/extract.py`` under ``--bench`` (rendering it if absent).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from coralmeter.extract import extract_scene

from extract import prepare

PANELS = [("depth", "depth", {}), ("depth + noise model", "depth", {"noise": True}), ("carve (visual hull)", "carve", {})]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--bench", type=Path, default=Path("/tmp/extract_bench"))
    parser.add_argument("--coral", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("docs/extractors.png"))
    parser.add_argument("--points", type=int, default=15_000, help="points drawn per panel")
    args = parser.parse_args()
    mesh, scene_dir = prepare(args.coral, args.bench, resolution=96)
    rng = np.random.default_rng(0)
    figure = plt.figure(figsize=(16, 4.8))
    axis = figure.add_subplot(1, len(PANELS) + 1, 1, projection="3d")
    axis.plot_trisurf(*mesh.vertices.T, triangles=mesh.faces, color=(0.9, 0.55, 0.45), linewidth=0, antialiased=False, shade=True)
    axis.set_title(f"mesh\n(generated coral {args.coral})")
    axes = [axis]
    for index, (title, extractor, options) in enumerate(PANELS, start=2):
        cloud = extract_scene(scene_dir, extractor, **options)
        shown = rng.choice(len(cloud), min(args.points, len(cloud)), replace=False)
        axis = figure.add_subplot(1, len(PANELS) + 1, index, projection="3d")
        scatter = axis.scatter(*cloud.points[shown].T, c=cloud.confidence[shown], cmap="viridis", s=0.6, vmin=0, vmax=1)
        axis.set_title(f"{title}\n{len(cloud):,} points, {cloud.meta['seconds']:.1f} s")
        axes.append(axis)
    lower, upper = mesh.bounds
    centre, half = (lower + upper) / 2, (upper - lower).max() / 2
    for axis in axes:
        axis.set_xlim(centre[0] - half, centre[0] + half)
        axis.set_ylim(centre[1] - half, centre[1] + half)
        axis.set_zlim(centre[2] - half, centre[2] + half)
        axis.set_box_aspect((1, 1, 1), zoom=1.5)
        axis.view_init(elev=20, azim=-60)
        axis.set_axis_off()
    figure.subplots_adjust(left=0.0, right=0.92, bottom=0.0, top=0.9, wspace=0.0)
    figure.colorbar(scatter, cax=figure.add_axes((0.94, 0.2, 0.01, 0.6)), label="confidence")
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=110)


if __name__ == "__main__":
    main()
