"""A dataset of some corals of another, sharing their meshes and ground truth (for photo renders).

    python benchmarks/subset_dataset.py /work/data/train1250 /work/data/photo_train --splits train val --per-form 40
    python benchmarks/subset_dataset.py /work/data/train1250 /work/data/mix_ring8 --splits train --part 4/8

Takes the first ``--per-form`` corals (by id) of each growth form in the chosen splits, writes
their rows to ``OUT/corals.csv`` and links each ``mesh.ply``; rendering, reconstruction and
extraction then write only into OUT. Re-running adds nothing already there. ``--part K/N``
first keeps only the corals whose place among their form's corals (by id) is K modulo N, so
that N subsets with K = 0 … N-1 share no coral (each can then be rendered another way);
``--exclude DIR…`` leaves out the corals of other datasets (a calibration set beside a training set);
``--ids ID…`` keeps only the corals named; ``--link-scenes`` links each coral's scene folder
too, so that a rendered or reconstructed set can be extracted again with other options without
copying its images and depth maps; ``--scenes-from BENCH`` links ``BENCH/<id>/scene`` instead (the
scenes ``benchmarks/photos.py`` reconstructed from the colonies' photos; corals without one are left out).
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
    parser.add_argument("--part", default="0/1", help="K/N: only corals whose place in their form is K mod N")
    parser.add_argument("--exclude", type=Path, nargs="*", default=[], help="datasets whose corals are left out")
    parser.add_argument("--ids", nargs="*", help="only these corals")
    parser.add_argument("--link-scenes", action="store_true", help="link each coral's scene folder as well")
    parser.add_argument("--scenes-from", type=Path, help="link BENCH/<id>/scene (a photos.py output) as each coral's scene")
    args = parser.parse_args()
    try:
        part, parts = (int(v) for v in args.part.split("/"))
        if not 0 <= part < parts:
            raise ValueError
    except ValueError:
        parser.error(f"--part {args.part!r}: give K/N with 0 <= K < N, e.g. 2/8")
    source = Dataset(args.source).require()
    chosen = []
    per_form: dict[str, int] = defaultdict(int)
    place: dict[str, int] = defaultdict(int)
    excluded = {record.id for folder in args.exclude for record in Dataset(folder).require().records()}
    for record in source.records():
        if record.split not in args.splits or record.id in excluded or (args.ids and record.id not in args.ids):
            continue
        if args.scenes_from and not (args.scenes_from / record.id / "scene" / "transforms.json").is_file():
            continue
        place[record.morphology] += 1
        if (place[record.morphology] - 1) % parts != part:
            continue
        if per_form[record.morphology] < args.per_form:
            per_form[record.morphology] += 1
            chosen.append(record)
    out = Dataset(args.out)
    for record in chosen:
        folder = out.coral_dir(record.id)
        folder.mkdir(parents=True, exist_ok=True)
        link = out.mesh_path(record.id)
        if not link.exists():
            os.symlink(source.mesh_path(record.id).resolve(), link)
        scene = out.scene_dir(record.id)
        if args.scenes_from and not scene.exists():
            os.symlink((args.scenes_from / record.id / "scene").resolve(), scene)
        elif args.link_scenes and not scene.exists():
            if not source.scene_dir(record.id).is_dir():
                raise SystemExit(f"{record.id} has no scene in {source.root}: render or reconstruct it first")
            os.symlink(source.scene_dir(record.id).resolve(), scene)
    out.write_records(chosen)
    out.write_info({"subset_of": str(source.root), "splits": args.splits, "per_form": args.per_form,
                    "part": args.part, "scenes_linked": args.link_scenes,
                    "scenes_from": None if args.scenes_from is None else str(args.scenes_from)})
    print(f"{len(chosen)} corals in {out.root}: " + ", ".join(f"{form} {n}" for form, n in sorted(per_form.items())))


if __name__ == "__main__":
    main()
