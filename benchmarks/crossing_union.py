"""What making a self-crossing surface its union costs in volume, step by step, for one mesh.

    python benchmarks/crossing_union.py /work/data/raw_inf/tube_100.ply

Imports the mesh as ``import-mesh`` does and, where the repair meets a closed surface that
crosses itself, takes that surface and prints the union's volume against the volume lines cast
through it find (``geometry.union_volume``): on the winding-number grid (cells inside), as
marching cubes meshes it, and reduced to the union's face budget and to the budget of other
corals.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from scipy import ndimage
from skimage.measure import marching_cubes

from coralmeter.generate import repair as repair_module
from coralmeter.generate.field import MAX_FACES
from coralmeter.generate.geometry import union_volume, winding_occupancy
from coralmeter.generate.importer import prepare_mesh


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mesh", type=Path)
    parser.add_argument("--resolution", type=int, default=repair_module.WRAP_RESOLUTIONS[1])
    args = parser.parse_args()
    crossed = []
    resolve = repair_module.resolve_crossings
    repair_module.resolve_crossings = lambda mesh, resolution, seed=0: crossed.append(mesh) or resolve(mesh, resolution, seed)
    _, info = prepare_mesh(args.mesh)
    print(f"{args.mesh.name}: {info['repair']['method']}")
    if not crossed:
        return
    surface = crossed[-1]
    expected = union_volume(surface)
    pitch = float(surface.extents.max()) / args.resolution
    lower = surface.bounds[0] - (repair_module._PAD + 0.5) * pitch + 0.37 * pitch
    shape = tuple(int(n) for n in np.ceil((surface.bounds[1] + repair_module._PAD * pitch - lower) / pitch).astype(int) + 1)
    inside = winding_occupancy(surface, lower, pitch, shape)
    rows = [("cells inside the grid", None, float(inside.sum()) * pitch ** 3)]
    for sigma in (0.0, 0.35):
        level = ndimage.gaussian_filter(inside.astype(np.float32), sigma) if sigma else inside.astype(np.float32)
        vertices, faces, _, _ = marching_cubes(level, 0.5, spacing=(pitch,) * 3)
        a, b, c = (vertices[faces[:, k]] for k in range(3))
        rows.append((f"marching cubes, smoothed {sigma} cells, all shells", len(faces),
                     abs(float(np.einsum("ij,ij->i", a, np.cross(b, c)).sum())) / 6.0))
    union = resolve(surface, args.resolution)
    rows.append(("the union (marching cubes, vertices on the surface)", len(union.faces), float(union.volume)))
    solid = repair_module._to_manifold(union.vertices, union.faces)
    for budget in (repair_module.CROSSING_FACE_FACTOR * MAX_FACES, MAX_FACES):
        reduced = repair_module._from_manifold(solid, budget, 2e-4, largest_only=True)
        rows.append((f"reduced to {budget} faces", len(reduced.faces), float(reduced.volume)))
    print(f"{args.resolution} cells; lines through the surface find {expected:.5f}\n")
    print("| step | faces | volume | against the lines |")
    print("|---|---|---|---|")
    for name, faces, volume in rows:
        print(f"| {name} | {'' if faces is None else f'{faces:,}'} | {volume:.5f} | {100 * (volume / expected - 1):+.1f} % |")


if __name__ == "__main__":
    main()
