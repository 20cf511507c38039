"""How models hold up when corals are captured unlike their training set's.

Re-renders held-out corals of a dataset with other camera set-ups (the training set's own
settings as the baseline, cameras further away, a Fibonacci sphere of views, the paper's
80° section of 16 views), extracts and predicts each with every checkpoint given (each
with its own extractor settings, as ``coralmeter predict`` does), and prints volume and area
MAPE per model and capture.

    python benchmarks/capture_shift.py --dataset data/train1250 --per-form 5 \\
        --checkpoint runs/a/weights.pt runs/b/weights.pt --out runs/shift
"""

from __future__ import annotations

import argparse
import dataclasses
import time
from collections import defaultdict
from pathlib import Path

import numpy as np
from tqdm.auto import tqdm

from coralmeter.inference import load_model
from coralmeter.io.dataset import Dataset
from coralmeter.predict import predict_scene
from coralmeter.render import RenderConfig, render_scene

BASE = RenderConfig(width=512, height=384, no_rgb=True)
CAPTURES = {
    "as trained (ring 30)": BASE,
    "cameras 1.6x further": dataclasses.replace(BASE, margin=1.6),
    "sphere of 30 views": dataclasses.replace(BASE, layout="sphere"),
    "section80, 16 views": dataclasses.replace(BASE, layout="section80"),
}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--split", default="test")
    parser.add_argument("--per-form", type=int, default=5, help="corals of each growth form")
    parser.add_argument("--checkpoint", type=Path, nargs="+", required=True)
    parser.add_argument("--out", type=Path, required=True, help="folder for the re-rendered scenes")
    args = parser.parse_args()

    dataset = Dataset(args.dataset).require()
    chosen, seen = [], defaultdict(int)
    for record in dataset.records(args.split):
        if seen[record.morphology] < args.per_form:
            seen[record.morphology] += 1
            chosen.append(record)
    models = {str(path): load_model(path) for path in args.checkpoint}
    errors = defaultdict(list)
    started = time.time()
    for capture, config in CAPTURES.items():
        for record in tqdm(chosen, desc=capture, unit="coral"):
            scene = args.out / capture.replace(" ", "_").replace(",", "") / record.id
            if not (scene / "transforms.json").is_file():
                render_scene(dataset.mesh_path(record.id), scene, config, seed=record.seed)
            for name, model in models.items():
                prediction, _ = predict_scene(scene, model=model)
                errors[name, capture, "volume"].append(abs(prediction.volume / record.volume - 1))
                errors[name, capture, "area"].append(abs(prediction.surface_area / record.surface_area - 1))
    print(f"{len(chosen)} {args.split} corals ({args.per_form} per form), {time.time() - started:.0f} s\n")
    print("| model | capture | volume MAPE % | area MAPE % |")
    print("|---|---|---|---|")
    for name in models:
        for capture in CAPTURES:
            volume = 100 * np.mean(errors[name, capture, "volume"])
            area = 100 * np.mean(errors[name, capture, "area"])
            print(f"| {name} | {capture} | {volume:.1f} | {area:.1f} |")


if __name__ == "__main__":
    main()
