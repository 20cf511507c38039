"""The paper's dataset-filtering step: flag the worst-predicted corals after a first training."""

from __future__ import annotations

import csv
import io
from pathlib import Path
from typing import Any

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.predictions import predict_split
from coralmeter.inference import load_model
from coralmeter.inputs import TARGETS
from coralmeter.io.atomic import write_text


def flag_worst(rows: list[dict[str, Any]], share: float = 0.03) -> list[dict[str, Any]]:
    """Rows in the worst ``share`` by absolute or by relative error of volume or area.

    Each flagged row gets a ``reasons`` field naming the rankings it fell into.
    """
    if not 0 < share < 1:
        raise CoralmeterError(f"--share must be between 0 and 1, got {share}")
    cut = max(1, int(round(share * len(rows))))
    reasons: dict[str, list[str]] = {}
    for target in TARGETS:
        absolute = np.array([abs(r[f"{target}_pred"] - r[target]) for r in rows])
        relative = np.array([r[f"{target}_rel_error"] for r in rows])
        for name, values in (("absolute", absolute), ("relative", relative)):
            for index in np.argsort(-values)[:cut]:
                reasons.setdefault(rows[index]["id"], []).append(f"{target} {name}")
    return [{**row, "reasons": "; ".join(reasons[row["id"]])} for row in rows if row["id"] in reasons]


def filter_dataset(run: str | Path, dataset_root: str | Path, out: str | Path, share: float = 0.03,
                   split: str = "train") -> tuple[list[str], list[dict[str, Any]]]:
    """Predict ``split`` with the run's model, flag the worst, write kept ids and flagged rows.

    The run's ``weights.pt`` is used, or its ``checkpoints/best.ckpt`` when training stopped
    before exporting (the ranking does not need σ's calibration).
    """
    run = Path(run)
    checkpoint = run / "weights.pt" if (run / "weights.pt").is_file() else run / "checkpoints" / "best.ckpt"
    if not checkpoint.is_file():
        raise CoralmeterError(f"{run} has neither weights.pt nor checkpoints/best.ckpt: give a training run folder")
    rows = predict_split(load_model(checkpoint), dataset_root, split)
    if not rows:
        raise CoralmeterError(f"no {split} corals with points in {dataset_root}")
    flagged = flag_worst(rows, share)
    flagged_ids = {row["id"] for row in flagged}
    kept = [row["id"] for row in rows if row["id"] not in flagged_ids]
    out = Path(out)
    write_text(out, "\n".join(kept) + "\n")
    buffer = io.StringIO()
    columns = ["id", "morphology", "reasons"] + [f"{t}{s}" for t in TARGETS for s in ("", "_pred", "_rel_error")]
    writer = csv.DictWriter(buffer, fieldnames=columns, extrasaction="ignore", lineterminator="\n")
    writer.writeheader()
    writer.writerows(flagged)
    write_text(out.with_suffix(".flagged.csv"), buffer.getvalue())
    return kept, flagged
