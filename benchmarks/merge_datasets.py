"""One dataset made of the corals of several, linked, not copied (a training set of mixed captures).

    python benchmarks/merge_datasets.py /work/data/mix /work/data/mix_ring30 /work/data/mix_ring8 \\
        /work/data/val_ring:val /work/data/val_section80:val

Each SOURCE[:SPLIT] adds every coral of SOURCE (its split kept, or set to SPLIT) as
``<source folder name>__<id>``, its folder a link to the source's: scenes, clouds and
descriptor caches are read (and caches written) where they are. A coral of one source in
several sources' subsets comes in once per source, so give sources that share no coral.
Re-running replaces ``corals.csv`` with the sources' current rows and adds missing links.
``--without FORM…`` leaves out the corals of those growth forms (a leave-one-form-out training set):

    python benchmarks/merge_datasets.py /work/data/lofo_tabular /work/data/mix0_ring30 … --without tabular
"""

from __future__ import annotations

import argparse
import dataclasses
import os
from collections import Counter
from pathlib import Path

from coralmeter.io.dataset import Dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", type=Path)
    parser.add_argument("sources", nargs="+", help="SOURCE or SOURCE:SPLIT (every coral of SOURCE put in SPLIT)")
    parser.add_argument("--without", nargs="+", default=[], metavar="FORM",
                        help="leave out the corals of these growth forms")
    args = parser.parse_args()
    out = Dataset(args.out)
    sources = [(Dataset(path).require(), split) for path, _, split in (spec.partition(":") for spec in args.sources)]
    seen = {record.morphology for source, _ in sources for record in source.records()}
    unknown = sorted(set(args.without) - seen)
    if unknown:
        parser.error(f"--without {' '.join(unknown)}: no source has corals of that form (they have: {', '.join(sorted(seen))})")
    rows, made = [], Counter()
    for source, split in sources:
        name = source.root.resolve().name
        for record in source.records():
            if not source.coral_dir(record.id).is_dir() or record.morphology in args.without:
                continue
            merged = dataclasses.replace(record, id=f"{name}__{record.id}", split=split or record.split)
            link = out.coral_dir(merged.id)
            link.parent.mkdir(parents=True, exist_ok=True)
            if not link.is_symlink():
                os.symlink(source.coral_dir(record.id).resolve(), link)
            rows.append(merged)
            made[(name, merged.split)] += 1
    ids = Counter(row.id for row in rows)
    repeated = sorted(i for i, n in ids.items() if n > 1)
    if repeated:
        parser.error(f"{len(repeated)} corals come in twice (e.g. {repeated[0]}): give each source once")
    out.write_records(rows)
    out.write_info({"merged_from": args.sources, **({"without": args.without} if args.without else {})})
    print(f"{len(rows)} corals in {out.root}: " + ", ".join(f"{n} {s} of {name}" for (name, s), n in sorted(made.items())))


if __name__ == "__main__":
    main()
