"""Errors by growth form from an evaluate run's predictions.csv.

Prints, per morphology, the count, the mean absolute percentage error and the signed mean
percentage error (bias) of each target, as a Markdown table.

    python benchmarks/by_form.py runs/cpu/test/predictions.csv
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from coralmeter.inputs import TARGETS


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("predictions", type=Path, help="predictions.csv written by coralmeter evaluate")
    args = parser.parse_args()

    errors: dict[str, list[list[float]]] = defaultdict(list)
    with args.predictions.open(newline="") as handle:
        for row in csv.DictReader(handle):
            errors[row["morphology"]].append(
                [100.0 * (float(row[f"{t}_pred"]) / float(row[t]) - 1.0) for t in TARGETS])
    print("| form | n | volume MAPE | volume bias | area MAPE | area bias |")
    print("|---|---|---|---|---|---|")
    for form, values in sorted(errors.items(), key=lambda item: -np.abs(np.array(item[1])[:, 0]).mean()):
        e = np.array(values)
        print(f"| {form} | {len(e)} | {np.abs(e[:, 0]).mean():.1f} | {e[:, 0].mean():+.1f} | "
              f"{np.abs(e[:, 1]).mean():.1f} | {e[:, 1].mean():+.1f} |")


if __name__ == "__main__":
    main()
