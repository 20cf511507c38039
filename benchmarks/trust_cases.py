"""Do the intervals hold the truth when the capture is poor? Few views and a forced extractor.

For the first ``--per-form`` test corals of each growth form of a dataset (rendered and
extracted as the models' training sets), measures with each checkpoint: the scene as
rendered, the scene cut to ``--views`` evenly spaced views (a new scene folder under
``--out`` whose frames point at the original files), and the whole scene through the
``carve`` extractor forced on a model trained on depth. Prints, per model and case, volume
and area MAPE, the 90 % coverage, the median |error| / σ and the warnings raised.

    python benchmarks/trust_cases.py /work/data/test1250 --out /work/data/trust_cases \\
        --checkpoint shipped=src/coralmeter/weights/default.pt widened=/work/data/widened.pt
"""

from __future__ import annotations

import argparse
import json
import os
from collections import Counter, defaultdict
from pathlib import Path

import numpy as np

from coralmeter.inference import load_model
from coralmeter.inputs import TARGETS, Z_90
from coralmeter.io.dataset import Dataset
from coralmeter.predict import predict_scene


def few_view_scene(scene: Path, out: Path, views: int) -> Path:
    """A scene of ``views`` evenly spaced frames of ``scene`` (files linked, not copied)."""
    data = json.loads((scene / "transforms.json").read_text())
    keep = np.linspace(0, len(data["frames"]), views, endpoint=False).astype(int)
    out.mkdir(parents=True, exist_ok=True)
    for name in ("masks", "depth", "images"):
        if (scene / name).is_dir() and not (out / name).exists():
            os.symlink((scene / name).resolve(), out / name)
    data["frames"] = [data["frames"][i] for i in keep]
    (out / "transforms.json").write_text(json.dumps(data))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--out", type=Path, required=True, help="folder for the few-view scenes")
    parser.add_argument("--checkpoint", nargs="+", required=True, help="PATH or LABEL=PATH")
    parser.add_argument("--per-form", type=int, default=2)
    parser.add_argument("--views", type=int, default=4)
    parser.add_argument("--split", default="test")
    args = parser.parse_args()

    dataset = Dataset(args.dataset).require()
    chosen, seen = [], Counter()
    for record in dataset.records(args.split):
        if seen[record.morphology] < args.per_form:
            seen[record.morphology] += 1
            chosen.append(record)
    print(f"| model | case | n | volume MAPE · cov90 · median |e|/σ | area MAPE · cov90 · median |e|/σ | warnings |")
    print("|---|---|---|---|---|---|")
    for item in args.checkpoint:
        label, _, path = item.rpartition("=") if "=" in item else (Path(item).stem, "", item)
        model = load_model(path)
        cases = {"as rendered": {}, f"{args.views} views": {}, "carve forced": {"extractor": "carve", "force": True}}
        for case, options in cases.items():
            errors, zs, warned = defaultdict(list), defaultdict(list), Counter()
            for record in chosen:
                scene = dataset.scene_dir(record.id)
                if case.endswith("views"):
                    scene = few_view_scene(scene, args.out / f"{record.id}_{args.views}", args.views)
                result, _ = predict_scene(scene, model=model, **options)
                warned.update(w["code"] for w in result.warnings)
                for target in TARGETS:
                    truth, mu, std = getattr(record, target), getattr(result, target), getattr(result, f"{target}_std")
                    errors[target].append(100 * abs(mu - truth) / truth)
                    zs[target].append(abs(mu - truth) / std)
            cells = [f"{np.mean(errors[t]):.1f} % · {np.mean(np.array(zs[t]) <= Z_90):.2f} · {np.median(zs[t]):.2f}"
                     for t in TARGETS]
            codes = ", ".join(f"{c} ×{n}" for c, n in sorted(warned.items()) if c != "scale_unknown")
            print(f"| {label} | {case} | {len(chosen)} | {cells[0]} | {cells[1]} | {codes} |")


if __name__ == "__main__":
    main()
