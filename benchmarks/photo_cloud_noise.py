"""How far a photo-path cloud lies from the colony, what that does to the descriptors, and what the
photo model makes of a clean cloud of the same colony.

    python benchmarks/photo_cloud_noise.py /work/data/photo_eval_bench /work/data/photo_eval \\
        --ids coral_000019 coral_000124 --smooth-radius 0.015

BENCH is an ``--out`` of ``benchmarks/photos.py`` (BENCH/<id>/scene: the reconstructed scene);
SOURCE is the dataset it measured (its scenes hold the true cameras and depth, its meshes the
truth). Per colony:

- the plate thickness 2 V / A, in % of the colony's largest extent;
- the photo cloud's distance to the mesh (median / p90, % of the extent), after a similarity
  fitted on the camera centres and then ICP (with scale), so that what is left is the cloud's
  own noise, not the reconstruction's pose; the same for the cloud smoothed along its normals;
- occupied voxels at the descriptors' 64 and 128 grids, over the clean rendered-depth cloud's,
  in the rendered cloud's frame (raw and smoothed);
- the photo model's volume error on the photo cloud and on the clean rendered-depth cloud
  (its own recipe's extraction of each scene).
"""

from __future__ import annotations

import argparse
import csv
import dataclasses
from pathlib import Path

import numpy as np
import trimesh

from coralmeter.extract import extract_scene, make_options
from coralmeter.inference import default_checkpoint, load_model, predict_cloud
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.reconstruct.sfm import similarity_between


def _occupied(points: np.ndarray, lower: np.ndarray, extent: float, grid: int) -> int:
    return len(np.unique(np.floor((points - lower) / extent * grid).astype(np.int64), axis=0))


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("bench", type=Path)
    parser.add_argument("source", type=Path)
    parser.add_argument("--ids", nargs="+", required=True)
    parser.add_argument("--smooth-radius", type=float, default=0.015)
    parser.add_argument("--photo-model", type=Path, help="default: the shipped photos.pt")
    parser.add_argument("--sample", type=int, default=20_000, help="points measured against the mesh")
    args = parser.parse_args()
    source = Dataset(args.source).require()
    model = load_model(args.photo_model or default_checkpoint("photos"))
    options = make_options("depth", model.recipe.extractor_options)
    smoothed_options = dataclasses.replace(options, smooth_radius=args.smooth_radius)
    print("| colony | form | 2V/A % | photo cloud to mesh, median / p90 % | smoothed | voxels 64 / 128 over the "
          "rendered cloud's | smoothed | photo model's volume error: photo cloud | clean rendered cloud |")
    print("|---|---|---|---|---|---|---|---|---|")
    records = {record.id: record for record in source.records()}
    for coral in args.ids:
        if coral not in records:
            raise SystemExit(f"{coral} is not a coral of {args.source}")
        mesh = trimesh.load(source.mesh_path(coral), force="mesh")
        extent = float(np.ptp(mesh.vertices, axis=0).max())
        truth_dir, photo_dir = source.scene_dir(coral), args.bench / coral / "scene"
        truth, photo = load_scene(truth_dir), load_scene(photo_dir)
        true_cameras = {frame.image_path.name: frame.camera for frame in truth.frames}
        pairs = [(frame.camera, true_cameras[frame.image_path.name])
                 for frame in photo.frames if frame.image_path.name in true_cameras]
        scale, rotation, shift, _ = similarity_between([p for p, _ in pairs], [t for _, t in pairs])
        rendered = extract_scene(truth_dir, "depth", options=options)
        lower = rendered.points.min(axis=0)
        rng = np.random.default_rng(0)
        distances, voxels, clouds = [], [], {}
        for name, chosen in (("raw", options), ("smoothed", smoothed_options)):
            cloud = extract_scene(photo_dir, "depth", options=chosen)
            clouds[name] = cloud
            points = (scale * (rotation @ cloud.points.astype(np.float64).T)).T + shift
            sample = points[rng.choice(len(points), min(args.sample, len(points)), replace=False)]
            matrix, _, _ = trimesh.registration.icp(sample[::4], mesh, scale=True, max_iterations=30)
            points = points @ matrix[:3, :3].T + matrix[:3, 3]
            sample = sample @ matrix[:3, :3].T + matrix[:3, 3]
            distance = trimesh.proximity.closest_point(mesh, sample)[1] / extent * 100
            distances.append(f"{np.median(distance):.2f} / {np.percentile(distance, 90):.2f}")
            voxels.append(" / ".join(
                f"{_occupied(points, lower, extent, grid) / _occupied(rendered.points, lower, extent, grid):.2f}"
                for grid in (64, 128)))
        record = records[coral]
        # the model answers in units of each cloud's robust extent: the photo cloud's is in the
        # reconstruction's units, taken to the truth's by the similarity
        photo_volume = predict_cloud(model, clouds["raw"], scene=photo_dir).volume * (clouds["raw"].scale * scale) ** 3
        clean_volume = predict_cloud(model, rendered, scene=truth_dir).volume * rendered.scale ** 3
        photo_ratio, clean_ratio = photo_volume / mesh.volume - 1, clean_volume / mesh.volume - 1
        print(f"| {coral} | {record.morphology} | {200 * record.volume / record.surface_area:.2f} | {distances[0]} | "
              f"{distances[1]} | {voxels[0]} | {voxels[1]} | {100 * photo_ratio:+.0f} % | {100 * clean_ratio:+.0f} % |",
              flush=True)


if __name__ == "__main__":
    main()
