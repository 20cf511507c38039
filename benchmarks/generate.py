"""Throughput of generate + render: corals per hour on this machine, with the per-stage split.

Each setting generates ``--count`` procedural corals (morphologies in turn) and renders each
into a 30-view ring scene, ``--workers`` processes in parallel. Corals per hour is measured on
the wall clock of the whole setting; the stage columns are mean seconds per coral inside one
worker (generate = building the mesh; raycast = masks and depth; rgb = plotter and colour
images; write = encoding and writing all files). "render/h" is the render-only rate the stage
times imply for the same number of workers: workers * 3600 / (raycast + rgb + write). The
machine's load average is printed too: other jobs on the same cores slow every column.

    nice python benchmarks/generate.py --count 6 --workers 2
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from coralmeter.generate import generate_coral
from coralmeter.generate.procedural import MORPHOLOGIES
from coralmeter.parallel import run_tasks
from coralmeter.render import RenderConfig, render_scene

SETTINGS = {
    "512x384 rgb": RenderConfig(width=512, height=384),
    "512x384 no-rgb": RenderConfig(width=512, height=384, no_rgb=True),
    "1024x768 rgb": RenderConfig(width=1024, height=768),
    "1024x768 no-rgb": RenderConfig(width=1024, height=768, no_rgb=True),
}
STAGES = ("generate", "raycast", "rgb", "write")


def one_coral(task: tuple[int, RenderConfig, int, str]) -> dict[str, float]:
    """Generate and render one coral; returns seconds per stage."""
    index, config, resolution, out = task
    morphology = list(MORPHOLOGIES)[index % len(MORPHOLOGIES)]
    start = time.perf_counter()
    coral = generate_coral(seed=index, morphology=morphology, resolution=resolution)
    generate = time.perf_counter() - start
    scene_dir = Path(out) / f"{index:04d}"
    timings = render_scene(coral.mesh, scene_dir, config, seed=index)
    shutil.rmtree(scene_dir)
    return {"generate": generate, "raycast": timings.raycast, "rgb": timings.rgb, "write": timings.write}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--count", type=int, default=6, help="corals per setting")
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--resolution", type=int, default=128, help="generator grid resolution")
    parser.add_argument("--views", type=int, default=30)
    parser.add_argument("--settings", nargs="*", default=list(SETTINGS), choices=list(SETTINGS))
    args = parser.parse_args()
    rows = []
    with tempfile.TemporaryDirectory(prefix="coralmeter_bench_") as out:
        for name in args.settings:
            config = replace(SETTINGS[name], views=args.views)
            tasks = [(index, config, args.resolution, out) for index in range(args.count)]
            start = time.perf_counter()
            results = run_tasks(one_coral, tasks, workers=args.workers, progress=False)
            wall = time.perf_counter() - start
            means = {stage: float(np.mean([result[stage] for result in results])) for stage in STAGES}
            rows.append((name, args.count / wall * 3600.0, wall / args.count, means))
    print(f"{args.count} corals per setting, {args.workers} workers, {args.views} views, "
          f"generator resolution {args.resolution}, {os.cpu_count()} CPUs, "
          f"load average {os.getloadavg()[0]:.1f} at the end")
    header = "| setting | corals/h | render/h | wall s/coral | " + " | ".join(f"{stage} s" for stage in STAGES) + " |"
    print(header)
    print("|" + "---|" * (4 + len(STAGES)))
    for name, per_hour, per_coral, means in rows:
        stages = " | ".join(f"{means[stage]:.2f}" for stage in STAGES)
        render_per_hour = args.workers * 3600.0 / (means["raycast"] + means["rgb"] + means["write"])
        print(f"| {name} | {per_hour:.0f} | {render_per_hour:.0f} | {per_coral:.2f} | {stages} |")


if __name__ == "__main__":
    main()
