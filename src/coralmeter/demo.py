"""``coralmeter demo``: fresh corals → render → extract → predict, against their ground truth."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image

from coralmeter.io.dataset import Dataset


def run_demo(out: str | Path, count: int = 7, seed: int = 900_000, width: int = 512, height: int = 384,
             views: int = 30, workers: int = 2, checkpoint: str | Path | None = None,
             colony_size: str = "12.5cm") -> str:
    """Run the main job on ``count`` new corals and return a printable report.

    Writes ``out/dataset`` (meshes, scenes, clouds), ``out/views.png`` (a contact sheet),
    ``out/predictions.png`` and ``out/predictions.csv``.
    """
    from coralmeter.evaluate.metrics import MAGNITUDE_THRESHOLDS
    from coralmeter.evaluate.plots import plot_all
    from coralmeter.evaluate.predictions import prediction_row, write_predictions
    from coralmeter.generate import GenerateConfig, generate_dataset
    from coralmeter.inference import load_model
    from coralmeter.predict import predict_scene
    from coralmeter.units import parse_length_cm
    from coralmeter.render import RenderConfig, contact_sheet, render_dataset

    out = Path(out)
    started = time.perf_counter()
    root = out / "dataset"
    generate_dataset(root, GenerateConfig(count=count, seed=seed, workers=workers))
    generated = time.perf_counter()
    render_dataset(root, RenderConfig(width=width, height=height, views=views), workers=workers)
    rendered = time.perf_counter()
    dataset = Dataset(root)
    records = dataset.records()
    sheet_images, sheet_labels = [], []
    for record in records:
        frames = sorted((dataset.scene_dir(record.id) / "images").glob("*.png"))
        for frame in frames[:: max(1, len(frames) // 4)][:4]:
            with Image.open(frame) as image:
                sheet_images.append(image.convert("RGB").resize((image.width // 2, image.height // 2)))
            sheet_labels.append(f"{record.id} {record.morphology}")
    contact_sheet(sheet_images, sheet_labels, out / "views.png", columns=4)

    model = load_model(checkpoint)
    # A generated coral's scene is in normalised units (bbox max side = 1): a colony of that
    # largest extent has volume × L³ and area × L².
    length_cm = parse_length_cm(colony_size)
    rows, lines = [], []
    lines.append(f"{'coral':12s} {'morphology':12s} {'volume: truth':>13s} {'predicted ± σ':>20s}   "
                 f"{'area: truth':>11s} {'predicted ± σ':>18s}   {f'at {colony_size}':>22s}")
    predict_seconds = []
    for record in records:
        prediction, timing = predict_scene(dataset.scene_dir(record.id), model=model)
        predict_seconds.append(timing["extract_s"] + timing["predict_s"])
        rows.append(prediction_row(record, prediction, prediction.warnings))
        lines.append(
            f"{record.id:12s} {record.morphology:12s} {record.volume:13.4f} "
            f"{prediction.volume:10.4f} ± {prediction.volume_std:7.4f}   {record.surface_area:11.3f} "
            f"{prediction.surface_area:8.3f} ± {prediction.surface_area_std:7.3f}   "
            f"{prediction.volume * length_cm**3:7.1f} cm³ {prediction.surface_area * length_cm**2:7.1f} cm²"
        )
        # the demo's corals are in normalised units by construction; the scale is the column above
        lines += [f"{'':12s} warning ({w['code']}): {w['message']}" for w in prediction.warnings
                  if w["code"] != "scale_unknown"]
    write_predictions(out / "predictions.csv", rows)
    plot_all(rows, out, MAGNITUDE_THRESHOLDS)
    volume_mape = 100 * np.mean([r["volume_rel_error"] for r in rows])
    area_mape = 100 * np.mean([r["surface_area_rel_error"] for r in rows])
    lines += [
        "",
        f"MAPE over these {len(rows)} corals: volume {volume_mape:.1f} %, surface area {area_mape:.1f} %",
        f"model: {model.source} (trained on {model.trained_on.get('train_corals', '?')} corals, "
        f"{model.recipe.extractor} clouds)",
        f"time: generate {generated - started:.0f} s, render {rendered - generated:.0f} s, "
        f"extract + predict {np.mean(predict_seconds):.1f} s a coral; total {time.perf_counter() - started:.0f} s",
        f"figures: {out / 'views.png'}, {out / 'pred_vs_truth.png'}; table: {out / 'predictions.csv'}",
    ]
    return "\n".join(lines)
