"""Evaluation figures: predicted vs truth, error histograms by magnitude, error vs σ."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.ticker import NullFormatter  # noqa: E402
import numpy as np  # noqa: E402

from coralmeter.io.atomic import atomic_path  # noqa: E402

LABELS = {"volume": "volume", "surface_area": "surface area"}
COLOURS = {"volume": "tab:orange", "surface_area": "tab:blue"}



def _save(figure: plt.Figure, path: Path) -> None:
    with atomic_path(path) as tmp:
        figure.savefig(tmp, dpi=110, format="png")
    plt.close(figure)


def _columns(rows: list[dict[str, Any]], target: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return (np.array([r[target] for r in rows]), np.array([r[f"{target}_pred"] for r in rows]),
            np.array([r[f"{target}_std"] for r in rows]))


def plot_all(rows: list[dict[str, Any]], out: Path, thresholds: dict[str, float]) -> list[Path]:
    """Write the three figures into ``out``; return their paths."""
    paths = [out / "pred_vs_truth.png", out / "error_histograms.png", out / "error_vs_sigma.png"]
    targets = list(LABELS)

    figure, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for axis, target in zip(axes, targets):
        truth, predicted, std = _columns(rows, target)
        axis.errorbar(truth, predicted, yerr=std, fmt="o", ms=3, alpha=0.6, color=COLOURS[target], elinewidth=0.6)
        low, high = min(truth.min(), predicted.min()) * 0.8, max(truth.max(), predicted.max()) * 1.25
        axis.plot([low, high], [low, high], "k--", lw=1)
        axis.set(xscale="log", yscale="log", xlabel=f"ground truth {LABELS[target]}", ylabel="predicted ± σ",
                 title=LABELS[target])
        # labels on every minor tick of a short log axis run into each other
        axis.xaxis.set_minor_formatter(NullFormatter())
        axis.yaxis.set_minor_formatter(NullFormatter())
    figure.tight_layout()
    _save(figure, paths[0])

    figure, axes = plt.subplots(2, 3, figsize=(13, 7))
    for row_axes, target in zip(axes, targets):
        truth, predicted, _ = _columns(rows, target)
        percent = 100 * np.abs(predicted - truth) / truth
        threshold = thresholds[target]
        subsets = [("all", np.ones_like(truth, bool)), (f"GT > {threshold:g}", truth > threshold),
                   (f"GT < {threshold:g}", truth <= threshold)]
        for axis, (name, keep) in zip(row_axes, subsets):
            values = percent[keep]
            if len(values):
                axis.hist(values, bins=30, color=COLOURS[target], alpha=0.8)
                axis.axvline(values.mean(), color="red", ls="--", label=f"mean {values.mean():.1f}%")
                axis.axvline(np.median(values), color="black", ls="--", label=f"median {np.median(values):.1f}%")
                axis.legend(fontsize=8)
            axis.set(title=f"{LABELS[target]}: {name} (n={keep.sum()})", xlabel="relative error, %")
    figure.tight_layout()
    _save(figure, paths[1])

    figure, axes = plt.subplots(1, 2, figsize=(10, 4.5))
    for axis, target in zip(axes, targets):
        truth, predicted, std = _columns(rows, target)
        error = 100 * np.abs(predicted - truth) / truth
        sigma = 100 * std / np.maximum(predicted, 1e-12)
        axis.scatter(sigma, error, s=8, alpha=0.6, color=COLOURS[target])
        top = max(sigma.max(), error.max()) * 1.05
        axis.plot([0, top], [0, top], "k--", lw=1, label="|error| = σ")
        axis.plot([0, top], [0, 1.645 * top], "k:", lw=1, label="|error| = 1.645σ")
        axis.set(xlabel="predicted σ, % of μ", ylabel="|error|, %", title=LABELS[target])
        axis.legend(fontsize=8)
    figure.tight_layout()
    _save(figure, paths[2])
    return paths
