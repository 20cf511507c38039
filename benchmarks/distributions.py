"""Diversity and speed of the procedural generator: volume / area spans and seconds per coral.

Generates N corals (the morphologies cycled, seeds as in a dataset with --seed), prints the
per-morphology timings, face counts and ranges, the overall volume and area spans (the
paper's test corals span 67x in volume and 10x in area), and writes docs/distributions.png.

    nice python benchmarks/distributions.py --count 500 --workers 2
"""

from __future__ import annotations

import argparse
import io
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402

from coralmeter.generate import generate_coral  # noqa: E402
from coralmeter.generate.dataset import coral_seed  # noqa: E402
from coralmeter.generate.procedural import MORPHOLOGIES  # noqa: E402
from coralmeter.parallel import run_tasks  # noqa: E402


def measure(task: tuple[int, str, int]) -> tuple[str, float, float, float, int, bool]:
    """(morphology, seconds, volume, area, faces, is_volume) of one generated coral.

    is_volume is checked on the mesh as a user gets it: saved as PLY (float32) and read back
    with trimesh's defaults, which merge coincident vertices.
    """
    seed, morphology, resolution = task
    start = time.perf_counter()
    mesh = generate_coral(seed, morphology, resolution).mesh
    seconds = time.perf_counter() - start
    again = trimesh.load(io.BytesIO(mesh.export(file_type="ply")), file_type="ply")
    closed = bool(mesh.is_volume and again.is_volume)
    return morphology, seconds, float(mesh.volume), float(mesh.area), len(mesh.faces), closed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--count", type=int, default=500)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--resolution", type=int, default=128)
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--out", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "distributions.png")
    args = parser.parse_args()

    names = list(MORPHOLOGIES)
    tasks = [(coral_seed(args.seed, i), names[i % len(names)], args.resolution) for i in range(args.count)]
    start = time.perf_counter()
    results = run_tasks(measure, tasks, workers=args.workers, description="generate")
    wall = time.perf_counter() - start
    morphology = np.array([r[0] for r in results])
    seconds, volume, area, faces = (np.array([r[k] for r in results], float) for k in (1, 2, 3, 4))
    watertight = sum(r[5] for r in results)

    print(f"{args.count} corals at resolution {args.resolution}: {wall:.0f} s wall with {args.workers} worker(s), "
          f"{3600 * args.count / wall:.0f} corals/hour; {watertight}/{args.count} is_volume after a PLY round trip")
    print(f"{'morphology':12s} {'n':>4s} {'s/coral':>8s} {'max s':>6s} {'faces':>7s} {'max faces':>9s} "
          f"{'volume min-max':>16s} {'area min-max':>14s}")
    for name in names:
        pick = morphology == name
        print(f"{name:12s} {pick.sum():4d} {seconds[pick].mean():8.2f} {seconds[pick].max():6.2f} "
              f"{faces[pick].mean():7.0f} {faces[pick].max():9.0f} "
              f"{volume[pick].min():7.4f}-{volume[pick].max():.4f} {area[pick].min():6.3f}-{area[pick].max():.3f}")
    print(f"volume span {volume.max() / volume.min():.1f}x ({volume.min():.4f} to {volume.max():.4f}); "
          f"area span {area.max() / area.min():.1f}x ({area.min():.3f} to {area.max():.3f}); "
          f"mean {seconds.mean():.2f} s/coral")

    figure, axes = plt.subplots(1, 2, figsize=(11, 4))
    for ax, values, label in ((axes[0], volume, "normalised volume"), (axes[1], area, "normalised surface area")):
        bins = np.geomspace(values.min(), values.max(), 30)
        ax.hist([values[morphology == name] for name in names], bins=bins, stacked=True, label=names)
        ax.set_xscale("log")
        ax.set_xlabel(label)
        ax.set_ylabel("corals")
        ax.set_title(f"{label}: span {values.max() / values.min():.0f}x")
    axes[1].legend(fontsize=8)
    figure.suptitle(f"{args.count} procedural corals (seed {args.seed}, resolution {args.resolution})")
    figure.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
