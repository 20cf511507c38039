"""How the photo path's volume errors follow how thin a colony is (its volume over its area).

    python benchmarks/photo_thickness.py /work/data/photo_eval_bench/results.csv /work/data/photo_eval

RESULTS is the ``results.csv`` of ``benchmarks/photos.py``; SOURCE is the dataset it measured
(its ``corals.csv`` holds the true volume V and area A). V / A is half a plate's thickness, in
the colony's normalised units (largest extent 1). Prints, per growth form, the correlation of
log V / A with the signed log volume error, both through photos and through rendered depth, and
the errors over thirds of the colonies by V / A. A correlation is also given for the
prediction's own V / A, which is what a warning could read: a signal in the truth's thickness
that the prediction's does not carry cannot be flagged from the answer.
"""

from __future__ import annotations

import argparse
import csv
from collections import defaultdict
from pathlib import Path

import numpy as np

from coralmeter.io.dataset import Dataset


def _correlation(a: np.ndarray, b: np.ndarray) -> str:
    return f"{np.corrcoef(a, b)[0, 1]:+.2f}" if len(a) > 2 and a.std() > 0 and b.std() > 0 else "–"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="results.csv of benchmarks/photos.py")
    parser.add_argument("source", type=Path, help="the dataset it measured")
    args = parser.parse_args()
    records = {record.id: record for record in Dataset(args.source).require().records()}
    with args.results.open(newline="") as handle:
        rows = [row for row in csv.DictReader(handle)
                if row["volume_err"] not in ("", None) and row["render_volume_err"] not in ("", None)]
    if not rows:
        raise SystemExit(f"{args.results}: no answered colony with both paths' errors")
    by_form: dict[str, list[tuple[float, float, float, float]]] = defaultdict(list)
    for row in rows:
        record = records[row["id"]]
        volume, area = float(row["volume_err"]), float(row["area_err"])
        by_form[row["morphology"]].append((record.volume / record.surface_area, volume, float(row["render_volume_err"]),
                                           record.volume * (1 + volume) / (record.surface_area * (1 + area))))
    by_form["all"] = [item for form in list(by_form) for item in by_form[form]]
    print("| form | n | corr(log V/A, log volume ratio) photos | rendered depth | photos, the prediction's own V/A |")
    print("|---|---|---|---|---|")
    for form, items in sorted(by_form.items(), key=lambda kv: (kv[0] == "all", kv[0])):
        thickness, photo, render, predicted = (np.array(column) for column in zip(*items))
        print(f"| {form} | {len(items)} | {_correlation(np.log(thickness), np.log1p(photo))} | "
              f"{_correlation(np.log(thickness), np.log1p(render))} | "
              f"{_correlation(np.log(predicted), np.log1p(photo))} |")
    thickness, photo, render, _ = (np.array(column) for column in zip(*by_form["all"]))
    edges = np.quantile(thickness, [0, 1 / 3, 2 / 3, 1])
    print("\n| V / A | n | photos: mean / MAPE % | rendered depth: mean / MAPE % |")
    print("|---|---|---|---|")
    for third, (low, high) in enumerate(zip(edges[:-1], edges[1:])):
        inside = (thickness >= low) & ((thickness < high) if third < 2 else (thickness <= high))
        print(f"| {low:.4f}–{high:.4f} | {inside.sum()} | {100 * photo[inside].mean():+.1f} / "
              f"{100 * np.abs(photo[inside]).mean():.1f} | {100 * render[inside].mean():+.1f} / "
              f"{100 * np.abs(render[inside]).mean():.1f} |")


if __name__ == "__main__":
    main()
