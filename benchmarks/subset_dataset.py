"""A dataset of some corals of another, sharing their meshes and ground truth (for photo renders).

    python benchmarks/subset_dataset.py /work/data/train1250 /work/data/photo_train --splits train val --per-form 40

Takes the first ``--per-form`` corals (by id) of each growth form in the chosen splits, writes
their rows to ``OUT/corals.csv`` and links each ``mesh.ply``; rendering, reconstruction and
extraction then write only into OUT. Re-running adds nothing already there.
"""

from __future__ import annotations

import argparse
import os
from collections import defaultdict
from pathlib import Path

from coralmeter.io.dataset import Dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("source", type=Path)
    parser.add_argument("out", type=Path)
    parser.add_argument("--splits", nargs="+", default=["test"])
    parser.add_argument("--per-form", type=int, default=20)
    args = parser.parse_args()
    source = Dataset(args.source).require()
    chosen = []
    per_form: dict[str, int] = defaultdict(int)
    for record in source.records():
        if record.split in args.splits and per_form[record.morphology] < args.per_form:
            per_form[record.morphology] += 1
            chosen.append(record)
    out = Dataset(args.out)
    for record in chosen:
        folder = out.coral_dir(record.id)
        folder.mkdir(parents=True, exist_ok=True)
        link = out.mesh_path(record.id)
        if not link.exists():
            os.symlink(source.mesh_path(record.id).resolve(), link)
    out.write_records(chosen)
    out.write_info({"subset_of": str(source.root), "splits": args.splits, "per_form": args.per_form})
    print(f"{len(chosen)} corals in {out.root}: " + ", ".join(f"{form} {n}" for form, n in sorted(per_form.items())))


if __name__ == "__main__":
    main()
