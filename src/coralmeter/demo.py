"""``coralmeter demo``: fresh corals → photo-like renders → photos only → predict, against their ground truth.

``predict`` gets nothing but each colony's photos (EXIF focal lengths, a 4x4 ArUco marker of
known size on the ground beside it): it runs structure from motion, masks, stereo and the
marker scale itself, as for a user's folder of photos, and answers in cm³ and cm².
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from PIL import Image

from coralmeter.io.dataset import Dataset

MARKER_SIDE = 0.25
"""Side of the rendered ArUco marker in the generated corals' units (bbox max side = 1)."""
MARKER_CM = 3.0
"""What that side is said to measure: so one unit is 12 cm, a colony's largest extent 12 cm."""


def run_demo(out: str | Path, count: int = 7, seed: int = 900_000, width: int = 512, height: int = 384,
             views: int = 30, workers: int = 2, checkpoint: str | Path | None = None, stereo: str = "fast") -> str:
    """Run the main job on ``count`` new corals and return a printable report.

    Writes ``out/dataset`` (meshes and the renders the photos come from), ``out/photos/<id>``
    (what predict is given), ``out/scenes/<id>`` (what reconstruct made of them),
    ``out/views.png`` (a contact sheet of the photos), ``out/pred_vs_truth.png`` and
    ``out/predictions.csv``.
    """
    from coralmeter.evaluate.metrics import MAGNITUDE_THRESHOLDS
    from coralmeter.evaluate.plots import plot_all
    from coralmeter.evaluate.predictions import prediction_row, write_predictions
    from coralmeter.generate import GenerateConfig, generate_dataset
    from coralmeter.generate.procedural import FIRST_FORMS
    from coralmeter.inference import default_checkpoint, load_model
    from coralmeter.reconstruct.photos import export_photos
    from coralmeter.reconstruct.pipeline import ReconstructOptions
    from coralmeter.render import RenderConfig, contact_sheet, render_dataset

    out = Path(out)
    started = time.perf_counter()
    root = out / "dataset"
    generate_dataset(root, GenerateConfig(count=count, seed=seed, workers=workers, morphologies=FIRST_FORMS))
    generated = time.perf_counter()
    # Dimmer lights than the rendered-depth default keep pale colonies' texture from saturating.
    render_dataset(root, RenderConfig(width=width, height=height, views=views, texture=1.0, background="reef",
                                      marker=MARKER_SIDE, light_intensity=0.1, anti_aliasing=False), workers=workers)
    dataset = Dataset(root)
    records = dataset.records()
    photo_dirs = {record.id: out / "photos" / record.id for record in records}
    for record in records:
        export_photos(dataset.scene_dir(record.id), photo_dirs[record.id])
    rendered = time.perf_counter()
    sheet_images, sheet_labels = [], []
    for record in records:
        frames = sorted(photo_dirs[record.id].iterdir())
        for frame in frames[:: max(1, len(frames) // 4)][:4]:
            with Image.open(frame) as image:
                sheet_images.append(image.convert("RGB").resize((image.width // 2, image.height // 2)))
            sheet_labels.append(f"{record.id} {record.morphology}")
    contact_sheet(sheet_images, sheet_labels, out / "views.png", columns=4)

    from coralmeter.parallel import run_tasks

    model = load_model(checkpoint if checkpoint is not None else default_checkpoint("photos"))
    cm_per_unit = MARKER_CM / MARKER_SIDE
    options = ReconstructOptions(target=f"aruco:4x4:{MARKER_CM:g}cm", stereo=stereo)
    rows, lines = [], []
    lines.append(f"{'coral':12s} {'morphology':12s} {'photos':>6s} {'volume cm³: truth':>17s} {'predicted ± σ':>18s}   "
                 f"{'area cm²: truth':>15s} {'predicted ± σ':>18s}")
    tasks = [(str(photo_dirs[r.id]), str(out / "scenes" / r.id), options, model.source) for r in records]
    results = run_tasks(_predict_task, tasks, workers=workers, description="photos → predict")
    photo_seconds = []
    for record, (prediction, timing) in zip(records, results):
        photo_seconds.append(timing["reconstruct_s"] + timing["extract_s"] + timing["predict_s"])
        # The truth in cm, at the scale the marker stands for; the prediction found that scale itself.
        truth_volume, truth_area = record.volume * cm_per_unit**3, record.surface_area * cm_per_unit**2
        rows.append(prediction_row(record, prediction, prediction.warnings, truth_scale=cm_per_unit))
        lines.append(
            f"{record.id:12s} {record.morphology:12s} {prediction.photos['used']:>3d}/{prediction.photos['found']:<2d} "
            f"{truth_volume:17.1f} {prediction.volume:9.1f} ± {prediction.volume_std:6.1f}   {truth_area:15.1f} "
            f"{prediction.surface_area:9.1f} ± {prediction.surface_area_std:6.1f}"
        )
        lines += [f"{'':12s} warning ({w['code']}): {w['message']}" for w in prediction.warnings]
    write_predictions(out / "predictions.csv", rows)
    plot_all(rows, out, MAGNITUDE_THRESHOLDS)
    volume_mape = 100 * np.mean([r["volume_rel_error"] for r in rows])
    area_mape = 100 * np.mean([r["surface_area_rel_error"] for r in rows])
    lines += [
        "",
        f"MAPE over these {len(rows)} corals: volume {volume_mape:.1f} %, surface area {area_mape:.1f} %",
        f"model: {model.source} (trained on {model.trained_on.get('train_corals', '?')} corals, "
        f"{model.recipe.extractor} clouds)",
        f"time: generate {generated - started:.0f} s, render photos {rendered - generated:.0f} s, "
        f"photos → prediction {np.mean(photo_seconds):.1f} s a colony; total {time.perf_counter() - started:.0f} s",
        f"photos: {out / 'photos'}; scenes reconstructed from them: {out / 'scenes'}",
        f"figures: {out / 'views.png'}, {out / 'pred_vs_truth.png'}; table: {out / 'predictions.csv'}",
    ]
    return "\n".join(lines)


def _predict_task(task: tuple[str, str, object, str]) -> tuple[object, dict]:
    """Worker: one colony's photos → prediction (the model loaded once per process)."""
    from coralmeter.predict import predict_photos

    photos, scene_out, options, checkpoint = task
    prediction, timing = predict_photos(photos, scene_out=scene_out, options=options, checkpoint=checkpoint)
    timing.pop("reconstruct", None)
    return prediction, timing
