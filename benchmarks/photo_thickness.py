"""How the photo path's volume errors follow how thin a colony is (its volume over its area).

    python benchmarks/photo_thickness.py /work/data/photo_eval_bench/results.csv /work/data/photo_eval
    python benchmarks/photo_thickness.py EVAL/predictions.csv /work/data/photo_train_rec --form foliose

RESULTS is the ``results.csv`` of ``benchmarks/photos.py``; SOURCE is the dataset it measured
(its ``corals.csv`` holds the true volume V and area A). V / A is half a plate's thickness, in
the colony's normalised units (largest extent 1). Prints, per growth form, the correlation of
log V / A with the signed log volume error, both through photos and through rendered depth, and
the errors over thirds of the colonies by V / A. A correlation is also given for the
prediction's own V / A, which is what a warning could read: a signal in the truth's thickness
that the prediction's does not carry cannot be flagged from the answer.

RESULTS may also be the ``predictions.csv`` of ``coralmeter evaluate`` (one model on a dataset's
own clouds: no rendered-depth column, shown as –). ``--form`` takes the thirds over one growth
form only.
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


def _as_result(row: dict) -> dict:
    """A row of ``benchmarks/photos.py``'s results, or one made from an ``evaluate`` prediction."""
    if "volume_err" in row:
        return row
    ratio = {target: float(row[f"{target}_pred"]) / float(row[target]) - 1 for target in ("volume", "surface_area")}
    return {"id": row["id"], "morphology": row["morphology"], "volume_err": ratio["volume"],
            "area_err": ratio["surface_area"], "render_volume_err": "nan"}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results", type=Path, help="results.csv of benchmarks/photos.py, or predictions.csv of evaluate")
    parser.add_argument("source", type=Path, help="the dataset it measured")
    parser.add_argument("--form", help="take the thirds over this growth form only")
    args = parser.parse_args()
    records = {record.id: record for record in Dataset(args.source).require().records()}
    with args.results.open(newline="") as handle:
        rows = [_as_result(row) for row in csv.DictReader(handle)]
    rows = [row for row in rows if row["volume_err"] not in ("", None) and row["render_volume_err"] not in ("", None)]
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
    if args.form and args.form not in by_form:
        raise SystemExit(f"{args.results}: no {args.form} colony")
    thickness, photo, render, _ = (np.array(column) for column in zip(*by_form[args.form or "all"]))
    print(f"\n{args.form or 'all forms'}:")
    edges = np.quantile(thickness, [0, 1 / 3, 2 / 3, 1])
    print("\n| V / A | n | photos: mean / MAPE % | rendered depth: mean / MAPE % |")
    print("|---|---|---|---|")
    for third, (low, high) in enumerate(zip(edges[:-1], edges[1:])):
        inside = (thickness >= low) & ((thickness < high) if third < 2 else (thickness <= high))
        rendered = (f"{100 * render[inside].mean():+.1f} / {100 * np.abs(render[inside]).mean():.1f}"
                    if np.isfinite(render[inside]).all() else "–")
        print(f"| {low:.4f}–{high:.4f} | {inside.sum()} | {100 * photo[inside].mean():+.1f} / "
              f"{100 * np.abs(photo[inside]).mean():.1f} | {rendered} |")


if __name__ == "__main__":
    main()
