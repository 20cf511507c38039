"""How often `out_of_range` is raised, by the clamp's rule and by the training range's (BENCHMARKS.md, "0.31.0").

    python benchmarks/descriptor_range.py --model src/coralmeter/weights/photos.pt \
        --sets whole=/work/data/pz_m1.05_rec:/work/data/gen_closeup/photos/m1.05/predictions.csv …

Each set is NAME=DATASET[:PREDICTIONS], a dataset of extracted colonies (their descriptors are read from its
descriptor caches, or computed) and, optionally, a model's `predictions.csv` of them (`benchmarks/generalisation.py`'s).
For every colony the descriptors are standardised as the model's heads standardise them, and counted two ways:
beyond ±`DESCRIPTOR_CLAMP` σ (the rule of 0.30.0 and before: where the heads clamp them) and beyond the range of the
model's reference corals, its own training corals (`Novelty.out_of_range`, the rule since 0.31.0). Prints one Markdown
row a set: colonies raised by each rule, the descriptors beyond a raised colony (median), and, with predictions, volume
and area MAPE of the raised and the other colonies. The first row is the model's reference corals themselves.
"""

from __future__ import annotations

import argparse
import csv
import statistics
from pathlib import Path

import numpy as np

from coralmeter.extract.base import PointCloud
from coralmeter.inference import load_model, standardised_descriptors
from coralmeter.io.dataset import Dataset
from coralmeter.models.descriptors import DescriptorCache, model_descriptors
from coralmeter.models.regressor import DESCRIPTOR_CLAMP


def _errors(path: Path | None) -> dict[str, tuple[float, float]]:
    if path is None:
        return {}
    out = {}
    for row in csv.DictReader(path.open()):
        if row.get("volume_rel_error") and row.get("surface_area_rel_error"):
            out[row["id"]] = (abs(float(row["volume_rel_error"])), abs(float(row["surface_area_rel_error"])))
    return out


def _standardised(model, root: Path) -> dict[str, np.ndarray]:
    dataset = Dataset(root)
    extractor = model.recipe.extractor
    out = {}
    for record in dataset.records():
        cloud_path = dataset.points_path(record.id, extractor)
        if not cloud_path.is_file():
            continue
        cache = DescriptorCache(dataset.descriptors_path(record.id, extractor))
        descriptors = model_descriptors(model.settings, PointCloud.load(cloud_path), dataset.scene_dir(record.id), cache)
        out[record.id] = standardised_descriptors(model, descriptors)
    return out


def _mape(errors: list[tuple[float, float]]) -> str:
    if not errors:
        return "–"
    return f"{100 * statistics.mean(e[0] for e in errors):.1f} / {100 * statistics.mean(e[1] for e in errors):.1f}"


def _row(name: str, standard: dict[str, np.ndarray], model, errors: dict[str, tuple[float, float]]) -> str:
    clamp = {cid: int(np.sum(np.abs(s) > DESCRIPTOR_CLAMP)) for cid, s in standard.items()}
    ranged = {cid: model.novelty.out_of_range(s) for cid, s in standard.items()}
    cells = [name, str(len(standard))]
    for counts in (clamp, ranged):
        raised = [cid for cid, count in counts.items() if count]
        median = statistics.median(counts[cid] for cid in raised) if raised else 0
        cells.append(f"{len(raised)} ({100 * len(raised) / max(1, len(standard)):.0f} %) · {median:g}")
        cells.append(_mape([errors[c] for c in raised if c in errors]) + " vs "
                     + _mape([errors[c] for c in standard if c in errors and c not in raised]))
    return "| " + " | ".join(cells) + " |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", type=Path, required=True, help="a model file with a reference (calibrated)")
    parser.add_argument("--sets", nargs="+", required=True, help="NAME=DATASET[:PREDICTIONS_CSV]")
    args = parser.parse_args()
    model = load_model(args.model)
    if model.novelty is None:
        parser.error(f"{args.model} carries no reference corals: calibrate it first (coralmeter calibrate)")
    print(f"model: {args.model}; reference: {len(model.novelty.reference)} training corals")
    print()
    print("| set | n | beyond ±5 σ: raised (share) · descriptors | MAPE vol / area, raised vs not | beyond the training "
          "range: raised · descriptors | MAPE, raised vs not |")
    print("|---|---|---|---|---|---|")
    print(_row("the reference corals", dict(enumerate(model.novelty.reference)), model, {}))
    for spec in args.sets:
        name, _, rest = spec.partition("=")
        root, _, predictions = rest.partition(":")
        print(_row(name, _standardised(model, Path(root)), model, _errors(Path(predictions) if predictions else None)))


if __name__ == "__main__":
    main()
