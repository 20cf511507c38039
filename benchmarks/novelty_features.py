"""Each coral's novelty features under a calibrated model, one CSV row per coral (for studying the σ widening).

    python benchmarks/novelty_features.py --model /work/data/recalibrated.pt --out /work/data/features.csv \\
        --sets /work/data/val_ring /work/data/val_ring4 /work/data/infn_r30 /work/data/val_carve@carve

Columns: set, id, morphology, per target the truth, μ and the network's σ, then the features of
:mod:`coralmeter.novelty` (distances to the model's reference set, as its widening sees them).
``DIR@EXTRACTOR`` forces that extractor's clouds on the model, as ``calibrate --fit`` does.
Then prints one row per set: mean of each feature, median and 90th percentile of the embedding
distance, MAPE per target, the share of its corals whose embedding distance lies above the
90th percentile of the first set's (how well that feature would single the set out), and the
share called an unfamiliar shape: by the model's own shape alarm, or by one fitted on the sets
named by ``--alarm-from`` (as ``calibrate`` would fit it on them). ``--reuse`` reads the CSV
already at ``--out`` instead of measuring again.
"""

from __future__ import annotations

import argparse
import csv
from pathlib import Path

import numpy as np

from coralmeter.evaluate.calibrate import calibration_rows, split_fit_entry
from coralmeter.inference import load_model
from coralmeter.inputs import TARGETS
from coralmeter.io.atomic import atomic_path
from coralmeter.io.dataset import Dataset
from coralmeter.novelty import FEATURES, CalibrationRow, Novelty, fit_shape_alarm


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--model", required=True, help="a calibrated model file (its novelty reference is used)")
    parser.add_argument("--sets", nargs="+", required=True, help="dataset folders, DIR@EXTRACTOR to force an extractor")
    parser.add_argument("--split", default="all")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--reuse", action="store_true", help="summarise the CSV already at --out")
    parser.add_argument("--alarm-from", nargs="*", default=None, metavar="SET",
                        help="fit the shape alarm on these sets' corals (their names as in the CSV's set column)")
    args = parser.parse_args()
    model = load_model(args.model)
    if model.novelty is None:
        parser.error(f"--model {args.model} has no fitted novelty reference: give a model written by 'coralmeter calibrate'")
    if args.reuse:
        if not args.out.is_file():
            parser.error(f"--reuse: {args.out} does not exist yet; run without --reuse first")
        with args.out.open() as handle:
            lines = [{k: v if k in ("set", "id", "morphology") else float(v) for k, v in row.items()}
                     for row in csv.DictReader(handle)]
        _summary(lines, model.novelty, args.alarm_from)
        return
    columns = ["set", "id", "morphology"] + [f"{t}_{k}" for t in TARGETS for k in ("truth", "mean", "network_std")] \
        + list(FEATURES)
    lines = []
    for entry in args.sets:
        root, extractor = split_fit_entry(entry)
        forms = {r.id: r.morphology for r in Dataset(root).records()}
        for row in calibration_rows(model, model.novelty, root, args.split, progress=True, extractor=extractor):
            lines.append({"set": row.source, "id": row.coral_id, "morphology": forms[row.coral_id],
                          **{f"{t}_{k}": getattr(row, attr)[t] for t in TARGETS
                             for k, attr in (("truth", "truth"), ("mean", "mean"), ("network_std", "network_std"))},
                          **dict(zip(FEATURES, row.features.tolist()))})
    with atomic_path(args.out) as tmp, tmp.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=columns)
        writer.writeheader()
        writer.writerows(lines)
    print(f"{len(lines)} corals written to {args.out}\n")
    _summary(lines, model.novelty, args.alarm_from)


def _row(line: dict) -> CalibrationRow:
    return CalibrationRow(source=line["set"], truth={t: line[f"{t}_truth"] for t in TARGETS},
                          mean={t: line[f"{t}_mean"] for t in TARGETS},
                          network_std={t: line[f"{t}_network_std"] for t in TARGETS},
                          features=np.array([line[f] for f in FEATURES]), coral_id=line["id"])


def _summary(lines: list[dict], novelty: Novelty, alarm_from: list[str] | None) -> None:
    sets = list(dict.fromkeys(line["set"] for line in lines))
    if alarm_from is not None:
        unknown = sorted(set(alarm_from) - set(sets))
        if unknown:
            raise SystemExit(f"--alarm-from {' '.join(unknown)}: not a set of {', '.join(sets)}")
        novelty.shape_alarm = fit_shape_alarm([_row(line) for line in lines if line["set"] in alarm_from])
    alarm = "not fitted" if novelty.shape_alarm is None else f"{novelty.shape_alarm:.2f}"
    print(f"shape alarm: embedding feature > {alarm}" + (f" (fitted on {', '.join(alarm_from)})" if alarm_from else ""))
    first = np.array([line["embedding"] for line in lines if line["set"] == sets[0]])
    bar = float(np.quantile(first, 0.9))
    print("| set | n | " + " | ".join(f"mean {f}" for f in FEATURES) + " | embedding median / p90 | "
          + " | ".join(f"{t} MAPE %" for t in TARGETS) + f" | embedding > {sets[0]}'s p90 ({bar:.2f}) | unfamiliar_shape |")
    print("|---" * (len(FEATURES) + len(TARGETS) + 5) + "|")
    for name in sets:
        part = [line for line in lines if line["set"] == name]
        embedding = np.array([line["embedding"] for line in part])
        mape = [100 * np.mean([abs(line[f"{t}_mean"] / line[f"{t}_truth"] - 1) for line in part]) for t in TARGETS]
        print(f"| {name} | {len(part)} | " + " | ".join(f"{np.mean([line[f] for line in part]):.2f}" for f in FEATURES)
              + f" | {np.median(embedding):.2f} / {np.quantile(embedding, 0.9):.2f} | "
              + " | ".join(f"{m:.1f}" for m in mape) + f" | {np.mean(embedding > bar):.2f} | "
              + f"{np.mean([novelty.unfamiliar_shape(_row(line).features) for line in part]):.2f} |")


if __name__ == "__main__":
    main()
