"""One table of how models (and geometric baselines) hold up by source and capture.

Rows are evaluation sets, each a dataset folder (its name is the row's, or ``NAME=DIR``;
``DIR:SPLIT`` picks a split, default all); columns are, per model or baseline, volume and
area MAPE (median) and the share of truths inside μ ± 1.645σ (``--width``: and the median
half-width of those intervals, 1.645σ/μ, so that a coverage is read with what it costs). Every set must be extracted as
the models' recipes say (``benchmarks/trust_sets.sh`` builds the shipped model's).

    python benchmarks/generalisation.py --out /work/data/generalisation \\
        --model shipped=src/coralmeter/weights/default.pt widened=/work/data/widened.pt \\
        --baseline convex_hull tsdf alpha_shape:alpha=0.029 \\
        --sets /work/data/test1250 /work/data/test_ring8 /work/data/test_section80 \\
               /work/data/test_sphere /work/data/inf_eval /work/data/scans

Predictions are kept as ``OUT/<column>/<set>/predictions.csv`` and reused by a rerun (delete
one to redo it); ``--by-form`` adds one row per growth form of each set (for an imported mesh,
its file name's first word: ``table_100.ply`` is a table). ``--pool NAME=SET,SET…`` adds a row of
those sets' corals together (by their row names), e.g. one form over every capture:
``--pool procedural=test1250,test_ring8,test_section80 --by-form``.
"""

from __future__ import annotations

import argparse
import csv
import math
from pathlib import Path

import numpy as np

from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.evaluate.predictions import predict_split, write_predictions
from coralmeter.inference import load_model
from coralmeter.inputs import TARGETS, Z_90
from coralmeter.io.dataset import Dataset


def _parse(item: str) -> tuple[str, Path, str]:
    name, _, rest = item.rpartition("=") if "=" in item else ("", "", item)
    root, _, split = rest.partition(":")
    return name or Path(root).name, Path(root), split or "all"


def _form(row: dict) -> str:
    """The growth form of a row; an imported mesh's is its file name's first word (``import_table_100_…``: table)."""
    if row["morphology"] == "imported" and row["id"].count("_") >= 2:
        return row["id"].split("_")[1]
    return row["morphology"]


def _rows(path: Path) -> list[dict]:
    with path.open() as handle:
        return [{k: (float(v) if k not in ("id", "morphology", "warnings") and v not in ("", None) else v)
                 for k, v in row.items()} for row in csv.DictReader(handle)]


def _summary(rows: list[dict], target: str) -> tuple[float, float, float | None, float | None]:
    """MAPE, median APE, 90 % coverage and the median half-width 1.645σ/μ in % (None without σ) of one target."""
    def column(name: str) -> np.ndarray:
        return np.array([r[name] if isinstance(r[name], float) else math.nan for r in rows])

    predicted, std = column(f"{target}_pred"), column(f"{target}_std")
    metrics = regression_metrics(column(target), predicted, std)
    width = None if np.isnan(std).all() else float(np.nanmedian(100 * Z_90 * std / predicted))
    return metrics["mape_mean"], metrics["mape_median"], metrics["coverage_90"], width


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sets", nargs="+", required=True, help="evaluation datasets: DIR, NAME=DIR or DIR:SPLIT")
    parser.add_argument("--model", nargs="*", default=[], help="checkpoints: PATH or LABEL=PATH")
    parser.add_argument("--baseline", nargs="*", default=[],
                        help="geometric baselines (coralmeter baseline): NAME or NAME:option=value,...")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--by-form", action="store_true", help="one more row per growth form of each set")
    parser.add_argument("--width", action="store_true",
                        help="also the median half-width of the intervals, 1.645σ/μ in %% (how wide a coverage costs)")
    parser.add_argument("--warning", nargs="*", default=[], metavar="CODE",
                        help="also the share of corals given each of these warnings, per model")
    parser.add_argument("--pool", nargs="*", default=[], metavar="NAME=SET,SET",
                        help="one more row for these sets' corals together (named as their rows are)")
    args = parser.parse_args()

    columns: list[tuple[str, object]] = []
    for item in args.model:
        label, _, path = item.rpartition("=") if "=" in item else (Path(item).stem, "", item)
        columns.append((label, Path(path)))
    for item in args.baseline:
        name, _, given = item.partition(":")
        options = {k: float(v) for k, v in (pair.split("=") for pair in given.split(",") if pair)}
        columns.append((name, (name, options)))
    results: dict[str, dict[str, list[dict]]] = {}
    sets = []
    for item in args.sets:
        name, root, split = _parse(item)
        if not Dataset(root).records(split):
            print(f"{name}: {root} has no {split} corals; left out")
            continue
        sets.append(item)
    for label, what in columns:
        model = None
        for item in sets:
            name, root, split = _parse(item)
            path = args.out / label / name / "predictions.csv"
            if not path.is_file():
                if isinstance(what, Path):
                    model = model or load_model(what)
                    rows = predict_split(model, root, split, progress=True)
                else:
                    from coralmeter.baselines import baseline_split

                    rows = baseline_split(root, split, what[0], what[1], progress=True)
                path.parent.mkdir(parents=True, exist_ok=True)
                write_predictions(path, rows)
            results.setdefault(name, {})[label] = _rows(path)

    for item in args.pool:
        name, _, members = item.partition("=")
        missing = [m for m in members.split(",") if m not in results]
        if not name or not members or missing:
            parser.error(f"--pool {item}: give NAME=SET,SET with sets among {', '.join(results)}"
                         + (f" ({', '.join(missing)} is not)" if missing and members else ""))
        results[name] = {label: [r for m in members.split(",") for r in results[m][label]] for label, _ in columns}

    width = " · ±1.645σ/μ" if args.width else ""
    header = "| set | n | " + " | ".join(f"{label} volume MAPE (median) · cov90{width} | "
                                         f"{label} area MAPE (median) · cov90{width}" for label, _ in columns)
    header += "".join(f" | {label} {code}" for label, _ in columns for code in args.warning) + " |"
    print(header)
    print("|" + "---|" * (2 + (2 + len(args.warning)) * len(columns)))
    for name, by_column in results.items():
        groups = {name: None}
        if args.by_form:
            forms = sorted({_form(r) for r in next(iter(by_column.values()))})
            groups.update({f"{name} · {form}": form for form in forms})
        for row_name, form in groups.items():
            chosen = {label: [r for r in by_column[label] if form is None or _form(r) == form] for label, _ in columns}
            cells = []
            for rows in chosen.values():
                for target in TARGETS:
                    mape, median, covered, width = _summary(rows, target)
                    cov = "–" if covered is None else f"{covered:.2f}"
                    wide = f" · ±{width:.0f} %" if args.width and width is not None else ""
                    cells.append(f"{mape:.1f} ({median:.1f}) · {cov}{wide}")
            for rows in chosen.values():
                cells += [f"{np.mean([code in (r.get('warnings') or '').split() for r in rows]):.2f}"
                          for code in args.warning]
            n = len(next(reversed(chosen.values())))
            print(f"| {row_name} | {n} | " + " | ".join(cells) + " |")


if __name__ == "__main__":
    main()
