"""Learning curve: test-split accuracy against the number of training corals.

Trains one model per size on the first N corals of a fixed random order of the dataset's
train split (so each subset contains the smaller ones), with the same preset, the whole val
split for early stopping and calibration, and evaluates each on the whole test split. Runs
that already have test/metrics.json are kept, so an interrupted curve resumes. ``--full``
adds an existing run trained on the whole train split (its test/metrics.json).

    python benchmarks/learning_curve.py --dataset data/train1250 --out runs/curve \\
        --sizes 100 200 400 800 --full runs/cpu/test/metrics.json
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from coralmeter.evaluate import evaluate  # noqa: E402
from coralmeter.io.dataset import Dataset  # noqa: E402
from coralmeter.train import preset, train  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--dataset", type=Path, required=True)
    parser.add_argument("--out", type=Path, required=True, help="folder for one run per size")
    parser.add_argument("--sizes", type=int, nargs="+", default=[100, 200, 400, 800])
    parser.add_argument("--preset", default="cpu")
    parser.add_argument("--seed", type=int, default=0, help="seed of the order the subsets are taken from")
    parser.add_argument("--full", type=Path, help="test metrics.json of a run on the whole train split")
    parser.add_argument("--plot", type=Path, default=Path(__file__).resolve().parents[1] / "docs" / "learning_curve.png")
    args = parser.parse_args()

    ids = [r.id for r in Dataset(args.dataset).require().records("train")]
    order = [ids[i] for i in np.random.default_rng(args.seed).permutation(len(ids))]
    rows = []
    for size in sorted(args.sizes):
        if size > len(order):
            raise SystemExit(f"--sizes {size}: the train split has only {len(order)} corals")
        run = args.out / f"n{size:04d}"
        metrics_path = run / "test" / "metrics.json"
        if not metrics_path.is_file():
            train(args.dataset, run, preset(args.preset), train_ids=order[:size], progress=False)
            evaluate(args.dataset, run / "test", checkpoint=run / "weights.pt", split="test", plots=False,
                     progress=False)
        summary = json.loads((run / "summary.json").read_text())
        rows.append((size, json.loads(metrics_path.read_text()), summary["seconds"], summary["epochs"]))
        print(f"n={size}: trained in {summary['seconds'] / 60:.1f} min", flush=True)
    if args.full:
        full = json.loads(args.full.read_text())
        summary_path = args.full.parent.parent / "summary.json"
        summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
        rows.append((summary.get("train_corals", len(ids)), full, summary.get("seconds", float("nan")),
                     summary.get("epochs", -1)))

    print(f"\n{'train corals':>12s} {'volume MAPE %':>14s} {'median':>7s} {'area MAPE %':>12s} {'median':>7s} "
          f"{'vol cov90':>9s} {'area cov90':>10s} {'train min':>9s} {'epochs':>6s}")
    for size, metrics, seconds, epochs in rows:
        v, a = metrics["volume"], metrics["surface_area"]
        print(f"{size:12d} {v['mape_mean']:14.2f} {v['mape_median']:7.2f} {a['mape_mean']:12.2f} {a['mape_median']:7.2f} "
              f"{v.get('coverage_90', float('nan')):9.2f} {a.get('coverage_90', float('nan')):10.2f} "
              f"{seconds / 60:9.1f} {epochs:6d}")

    figure, ax = plt.subplots(figsize=(5.5, 4))
    sizes = [r[0] for r in rows]
    for target, label in (("volume", "volume"), ("surface_area", "surface area")):
        ax.plot(sizes, [r[1][target]["mape_mean"] for r in rows], "o-", label=f"{label} MAPE")
        ax.plot(sizes, [r[1][target]["mape_median"] for r in rows], "o--", alpha=0.6, label=f"{label} median APE")
    ax.set_xscale("log")
    ax.set_xticks(sizes, [str(s) for s in sizes])
    ax.minorticks_off()
    ax.set_xlabel("training corals")
    ax.set_ylabel("test error, %")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(f"learning curve ({args.preset} preset, test split of {args.dataset.name})")
    figure.tight_layout()
    args.plot.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(args.plot, dpi=110)
    print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
