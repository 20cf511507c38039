"""Which descriptors measure the extractor's noise rather than the coral, and what each group is worth.

For up to ``--per-set`` corals of each set (``NAME=DIR:SPLIT`` as in ``generalisation.py``), the
scene's depth maps are extracted three ways: without the noise model (clean), with it (as the
model was trained), and with it doubled (every noise parameter ×2). Then:

* **noise shift** per descriptor: the median over corals of |z(noisy) − z(clean)| and of
  |z(2× noise) − z(noisy)|, z in the model's training standard deviations. A descriptor that
  moves by a large part of its training spread when only the noise changes measures the noise.
* **the model at each noise level**: volume and area MAPE of the model on the clean, the
  as-trained and the 2×-noise clouds (the model must not depend on a noise setting).
* **inference ablation** per descriptor group: MAPE on the as-trained clouds with that group set
  to its training mean (z = 0). Not a retraining: it says how much the trained heads lean on
  the group on each source, not what a model trained without it would reach.

    python benchmarks/descriptor_noise.py --checkpoint src/coralmeter/weights/default.pt --per-set 15 \\
        --sets /work/data/test1250:test /work/data/inf_eval inf_test=/work/data/inf_r30:test /work/data/scans
"""

from __future__ import annotations

import argparse
import copy
from pathlib import Path

import numpy as np
import torch
from tqdm.auto import tqdm

from coralmeter.extract import extract_scene
from coralmeter.extract.base import PointCloud
from coralmeter.inference import load_model, standardised_descriptors
from coralmeter.inputs import TARGETS, cloud_to_input, model_points, symmetry_transform
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.models.descriptors import (FILL_GRIDS, GRIDS, GROUPS, LOCAL_RADII, THICKNESS_PERCENTILES,
                                           FLATNESS_PERCENTILES, DescriptorCache, model_descriptors)

PASSES = 8


def descriptor_names(groups: list[str]) -> list[str]:
    """One name per descriptor, in the order the model's vector holds them."""
    names: list[str] = []
    for group in groups:
        if group == "global":
            names += [f"voxels{g}" for g in GRIDS] + [f"filled{g}" for g in FILL_GRIDS] + ["hull_volume", "hull_area",
                                                                                           "extent_x", "extent_y", "extent_z"]
        elif group == "local_shape":
            names += [f"{kind}{p}@r{r}" for r in LOCAL_RADII
                      for kind, ps in (("thickness_p", THICKNESS_PERCENTILES), ("flatness_p", FLATNESS_PERCENTILES))
                      for p in ps]
        else:
            names += [f"{group}{i}" for i in range(GROUPS[group].size)]
    return names


def _noisier(options: dict, factor: float) -> dict:
    scaled = copy.deepcopy(options)
    model = scaled.get("noise_model") or {}
    for key in ("scale_std", "offset_std", "relative_std", "flying_fraction", "flying_extent"):
        if key in model:
            model[key] = min(model[key] * factor, 1.0) if key == "flying_fraction" else model[key] * factor
    scaled["noise_model"] = model
    return scaled


@torch.no_grad()
def _predict(model, cloud: PointCloud, descriptors: np.ndarray) -> dict[str, float]:
    points, confidence = model_points(cloud)
    rng = np.random.default_rng(0)
    recipe = model.recipe
    batch = np.stack([symmetry_transform(cloud_to_input(points, confidence, recipe.n_points, rng, recipe.use_confidence),
                                         code % 8) for code in range(PASSES)])
    stacked = torch.from_numpy(np.repeat(descriptors[None].astype(np.float32), PASSES, axis=0))
    outputs = model.network(torch.from_numpy(batch), stacked)
    return {target: float(outputs[target][0].double().mean()) for target in TARGETS}


def _parse(item: str) -> tuple[str, Path, str]:
    name, _, rest = item.rpartition("=") if "=" in item else ("", "", item)
    root, _, split = rest.partition(":")
    return name or Path(root).name, Path(root), split or "all"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--checkpoint", type=Path, default=None)
    parser.add_argument("--sets", nargs="+", required=True)
    parser.add_argument("--per-set", type=int, default=15)
    args = parser.parse_args()
    model = load_model(args.checkpoint)
    groups = list(model.recipe.descriptors)
    names = descriptor_names(groups)
    sizes = [GROUPS[g].size for g in groups]
    starts = np.cumsum([0] + sizes)
    mean = model.network.descriptor_mean.numpy()
    options = dict(model.recipe.extractor_options)
    levels = {"clean": {**options, "noise": False}, "as trained": options, "2x noise": _noisier(options, 2.0)}

    shifts: dict[str, list[np.ndarray]] = {"clean→trained": [], "trained→2x": []}
    errors: dict[str, dict[str, dict[str, list[float]]]] = {}
    for item in args.sets:
        name, root, split = _parse(item)
        dataset = Dataset(root).require()
        records = [r for r in dataset.records(None if split == "all" else split)
                   if dataset.points_path(r.id, "depth").is_file()][: args.per_set]
        per_set = errors.setdefault(name, {})
        for record in tqdm(records, desc=name, unit="coral"):
            scene_dir = dataset.scene_dir(record.id)
            scene = load_scene(scene_dir)
            clouds = {level: extract_scene(scene_dir, "depth", **level_options) for level, level_options in levels.items()}
            # the stored cloud and its cached descriptors are the as-trained extraction's
            clouds["as trained"] = PointCloud.load(dataset.points_path(record.id, "depth"))
            cache = DescriptorCache(dataset.descriptors_path(record.id, "depth"))
            raw = {level: model_descriptors(model.settings, cloud, scene, cache if level == "as trained" else None)
                   for level, cloud in clouds.items()}
            z = {level: standardised_descriptors(model, values) for level, values in raw.items()}
            shifts["clean→trained"].append(np.abs(z["as trained"] - z["clean"]))
            shifts["trained→2x"].append(np.abs(z["2x noise"] - z["as trained"]))
            truth = {target: getattr(record, target) for target in TARGETS}
            runs = {level: (clouds[level], raw[level]) for level in levels}
            for group, start, size in zip(groups, starts, sizes):
                ablated = raw["as trained"].copy()
                ablated[start:start + size] = mean[start:start + size]
                runs[f"without {group}"] = (clouds["as trained"], ablated)
            for label, (cloud, values) in runs.items():
                predicted = _predict(model, cloud, values)
                for target in TARGETS:
                    per_set.setdefault(label, {}).setdefault(target, []).append(
                        abs(predicted[target] - truth[target]) / truth[target])

    print("| descriptor | group | noise off → on (median \\|Δz\\|) | noise ×1 → ×2 (median \\|Δz\\|) |")
    print("|---|---|---|---|")
    owner = [g for g, size in zip(groups, sizes) for _ in range(size)]
    off_on, on_two = (np.median(np.stack(v), axis=0) for v in (shifts["clean→trained"], shifts["trained→2x"]))
    for index in np.argsort(-off_on):
        print(f"| {names[index]} | {owner[index]} | {off_on[index]:.2f} | {on_two[index]:.2f} |")
    labels = list(next(iter(errors.values())))
    print("\n| set | n | " + " | ".join(f"{label} volume / area MAPE" for label in labels) + " |")
    print("|" + "---|" * (2 + len(labels)))
    for name, per_set in errors.items():
        n = len(per_set[labels[0]][TARGETS[0]])
        cells = [f"{100 * np.mean(per_set[label][TARGETS[0]]):.1f} / {100 * np.mean(per_set[label][TARGETS[1]]):.1f}"
                 for label in labels]
        print(f"| {name} | {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
