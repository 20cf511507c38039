"""Accuracy and speed of the extractors on generated corals.

For each coral (procedural generator, morphologies in turn) a 30-view ring scene at 512x384
is rendered once (masks and depth only: no extractor here needs RGB) and cached under
``--out``; each extractor then runs on it. Metrics, in % of the mesh's bbox (max side 1):
accuracy = mean distance from cloud points to the mesh surface (exact, on a random subset),
completeness = mean distance from mesh surface samples to the cloud, Chamfer = their mean,
coverage = share of surface samples within 1 % of the bbox of a cloud point; and seconds per
coral. For carve also the hull's volume and area relative to the mesh's.

    nice python benchmarks/extract.py --count 50 --out /tmp/extract_bench

or, on corals of an existing dataset rendered that way (its meshes and scenes are used as
they are; nothing is written into it):

    python benchmarks/extract.py --count 50 --dataset data/train1250 --out /tmp/extract_bench
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from coralmeter.extract import extract_scene
from coralmeter.generate import generate_coral
from coralmeter.generate.procedural import MORPHOLOGIES
from coralmeter.io.dataset import Dataset
from coralmeter.render.base import RenderConfig
from coralmeter.render import render_scene

RUNS = {
    "depth": ("depth", {}),
    "depth+noise": ("depth", {"noise": True}),
    "carve": ("carve", {}),
}


def prepare(index: int, out: Path, resolution: int) -> tuple[trimesh.Trimesh, Path]:
    """The coral's mesh and scene folder, generated and rendered unless cached."""
    folder = out / f"coral_{index:04d}"
    mesh_path, scene_dir = folder / "mesh.ply", folder / "scene"
    if not mesh_path.is_file():
        morphology = list(MORPHOLOGIES)[index % len(MORPHOLOGIES)]
        coral = generate_coral(seed=index, morphology=morphology, resolution=resolution)
        folder.mkdir(parents=True, exist_ok=True)
        coral.mesh.export(mesh_path)
    mesh = trimesh.load(mesh_path, force="mesh")
    if not (scene_dir / "transforms.json").is_file():
        render_scene(mesh, scene_dir, RenderConfig(width=512, height=384, views=30, no_rgb=True), seed=index)
    return mesh, scene_dir


def metrics(mesh: trimesh.Trimesh, points: np.ndarray, rng: np.random.Generator) -> dict[str, float]:
    """Accuracy, completeness, Chamfer and coverage in % of the mesh's largest bbox side."""
    side = float(mesh.extents.max())
    subset = points[rng.choice(len(points), min(4000, len(points)), replace=False)]
    accuracy = float(trimesh.proximity.closest_point(mesh, subset)[1].mean())
    surface, _ = trimesh.sample.sample_surface_even(mesh, 20_000, seed=int(rng.integers(1 << 31)))
    gaps, _ = cKDTree(points).query(surface, workers=1)
    completeness = float(gaps.mean())
    return {
        "accuracy_pct": 100 * accuracy / side, "completeness_pct": 100 * completeness / side,
        "chamfer_pct": 100 * (accuracy + completeness) / 2 / side, "coverage_pct": 100 * float((gaps <= 0.01 * side).mean()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=50)
    parser.add_argument("--out", type=Path, default=Path("/tmp/extract_bench"))
    parser.add_argument("--resolution", type=int, default=96, help="generator grid cells along the longest side")
    parser.add_argument("--dataset", type=Path, help="use the test corals of this dataset instead of generating")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    rows = []
    args.out.mkdir(parents=True, exist_ok=True)
    if args.dataset:
        dataset = Dataset(args.dataset)
        chosen = [r.id for r in dataset.records("test")][: args.count]
        corals = [(trimesh.load(dataset.mesh_path(i), force="mesh"), dataset.scene_dir(i)) for i in chosen]
    else:
        corals = [prepare(index, args.out, args.resolution) for index in range(args.count)]
    for index, (mesh, scene_dir) in enumerate(corals):
        for name, (extractor, options) in RUNS.items():
            started = time.perf_counter()
            cloud = extract_scene(scene_dir, extractor, **options)
            row = {"coral": index, "run": name, "seconds": time.perf_counter() - started, "points": len(cloud),
                   "scale_error_pct": 100 * (cloud.scale / float(mesh.extents.max()) - 1), **metrics(mesh, cloud.points, rng)}
            if extractor == "carve":
                row["hull_volume_ratio"] = cloud.meta["hull_volume"] / mesh.volume
                row["hull_area_ratio"] = cloud.meta["hull_area"] / mesh.area
            rows.append(row)
            print(json.dumps(row), flush=True)
    (args.out / "results.json").write_text(json.dumps(rows, indent=1))
    keys = ["chamfer_pct", "accuracy_pct", "coverage_pct", "scale_error_pct", "seconds"]
    print(f"\n{len(corals)} corals, 30 ring views, 512x384 — mean (median)")
    print("| run | " + " | ".join(keys) + " | hull V/true | hull A/true |")
    print("|---" * (len(keys) + 3) + "|")
    for name in RUNS:
        chosen = [row for row in rows if row["run"] == name]
        cells = [f"{np.mean([r[k] for r in chosen]):.3f} ({np.median([r[k] for r in chosen]):.3f})" for k in keys]
        hull = [f"{np.mean([r[k] for r in chosen]):.3f}" if k in chosen[0] else "" for k in ("hull_volume_ratio", "hull_area_ratio")]
        print(f"| {name} | " + " | ".join(cells + hull) + " |")


if __name__ == "__main__":
    main()
