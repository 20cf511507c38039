"""Fill a dataset's descriptor caches for a preset in parallel, before ``coralmeter train``.

    python benchmarks/fill_descriptors.py /work/data/mix --preset cpu --workers 2

Training computes any descriptor group a coral's cache lacks in its one loading process
(about 1.5 s a coral for the cpu preset's groups); this fills the caches of the train and val
corals in several processes first. Corals without a cloud are skipped; a rerun computes only
what is missing.
"""

from __future__ import annotations

import argparse
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

from tqdm.auto import tqdm

from coralmeter.extract.base import PointCloud
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.models.descriptors import DescriptorCache, model_descriptors
from coralmeter.train.config import preset


def _fill(job: tuple[str, str, str, str]) -> str:
    root, coral_id, extractor, preset_name = job
    dataset = Dataset(root)
    cloud = PointCloud.load(dataset.points_path(coral_id, extractor))
    cache = DescriptorCache(dataset.descriptors_path(coral_id, extractor))
    model_descriptors(preset(preset_name).model, cloud, load_scene(dataset.scene_dir(coral_id)), cache)
    return coral_id


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", type=Path)
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--extractor", default="depth")
    parser.add_argument("--splits", nargs="+", default=["train", "val"])
    parser.add_argument("--workers", type=int, default=2)
    args = parser.parse_args()
    dataset = Dataset(args.dataset).require()
    jobs = [(str(dataset.root), r.id, args.extractor, args.preset) for r in dataset.records()
            if r.split in args.splits and dataset.points_path(r.id, args.extractor).is_file()]
    with ProcessPoolExecutor(max_workers=args.workers) as pool:
        for _ in tqdm(pool.map(_fill, jobs, chunksize=4), total=len(jobs), desc="descriptors", unit="coral"):
            pass
    print(f"descriptors of {len(jobs)} corals cached in {dataset.root}")


if __name__ == "__main__":
    main()
