"""docs/morphologies.png: four seeds of every procedural morphology, one rendered view each;
with ``--meshes DIR``, one view of each mesh in DIR beside one procedural coral of each form
(docs/infinigen.png, from the repaired meshes of benchmarks/infinigen.py).

    nice python benchmarks/morphology_sheet.py --out docs/morphologies.png
    nice python benchmarks/morphology_sheet.py --meshes /work/data/infinigen_eval --out docs/infinigen.png
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from coralmeter.generate import generate_coral
from coralmeter.generate.procedural import MORPHOLOGIES
from coralmeter.io.scene import load_scene
from coralmeter.render import RenderConfig, contact_sheet, render_scene


def morphology_sheet(out: Path, seeds: int = 4, width: int = 256, height: int = 192, resolution: int = 128) -> Path:
    """Render the first ring view of ``seeds`` corals of each morphology into one contact sheet."""
    config = RenderConfig(width=width, height=height, views=1)
    images, labels = [], []
    with tempfile.TemporaryDirectory(prefix="coralmeter_sheet_") as folder:
        for morphology in MORPHOLOGIES:
            for seed in range(seeds):
                coral = generate_coral(seed=seed, morphology=morphology, resolution=resolution)
                scene_dir = Path(folder) / f"{morphology}_{seed}"
                render_scene(coral.mesh, scene_dir, config, seed=seed)
                images.append(load_scene(scene_dir).frames[0].load_image())
                labels.append(f"{morphology} seed {seed}")
    return contact_sheet(images, labels, out, columns=seeds)


def mesh_sheet(folder: Path, out: Path, width: int = 256, height: int = 192, resolution: int = 128) -> Path:
    """One view of every ``*.ply`` in ``folder`` (by name), then one procedural coral of each form."""
    config = RenderConfig(width=width, height=height, views=1)
    images, labels = [], []
    with tempfile.TemporaryDirectory(prefix="coralmeter_sheet_") as work:
        meshes = [(path.stem, path) for path in sorted(Path(folder).glob("*.ply"))]
        meshes += [(f"procedural {m}", generate_coral(seed=0, morphology=m, resolution=resolution).mesh) for m in MORPHOLOGIES]
        for index, (label, mesh) in enumerate(meshes):
            scene_dir = Path(work) / f"{index:03d}"
            render_scene(mesh, scene_dir, config, seed=index)
            images.append(load_scene(scene_dir).frames[0].load_image())
            labels.append(label)
    return contact_sheet(images, labels, out, columns=5)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=Path("docs/morphologies.png"))
    parser.add_argument("--seeds", type=int, default=4)
    parser.add_argument("--width", type=int, default=256)
    parser.add_argument("--height", type=int, default=192)
    parser.add_argument("--meshes", type=Path, help="a folder of meshes to show beside the procedural forms")
    args = parser.parse_args()
    if args.meshes:
        print(mesh_sheet(args.meshes, args.out, args.width, args.height))
    else:
        print(morphology_sheet(args.out, args.seeds, args.width, args.height))


if __name__ == "__main__":
    main()
