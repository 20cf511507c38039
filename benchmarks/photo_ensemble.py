"""Two models on the same photo colonies: how alike their errors are, and what a weighted mean gives.

    python benchmarks/photo_ensemble.py RESULTS_A RESULTS_B [--calibration DATASET --model-a CK --model-b CK]

RESULTS_A and RESULTS_B are ``results.csv`` files of ``benchmarks/photos.py`` on the same
colonies, each with another ``--photo-model``. Prints each one's volume and area MAPE, the
correlation of their per-colony errors, the correlation of A's volume error with what the
reconstruction measured, B's paired change in |error| with its standard error, and the MAPE of a geometric mean weighted w toward B. With
``--calibration`` (a reconstructed, extracted dataset of other colonies), w is fitted there,
on both models' predictions, and only then applied to the results; without it, the best w on
the results themselves is printed, which is not a measurement of a model.
"""

from __future__ import annotations

import argparse
import csv
import math
import statistics
from pathlib import Path

WEIGHTS = [k / 20 for k in range(21)]
TARGETS = (("volume", "volume_err", "volume"), ("area", "area_err", "surface_area"))


def _rows(path: Path) -> dict[str, dict]:
    return {r["id"]: r for r in csv.DictReader(path.open()) if r["views"] == "30" and r["volume_err"]}


def _mape(ratios_a: list[float], ratios_b: list[float], w: float) -> float:
    """MAPE of exp((1 - w) log a + w log b) for predicted/true ratios a and b."""
    return 100 * statistics.mean(abs(math.exp((1 - w) * math.log(a) + w * math.log(b)) - 1)
                                 for a, b in zip(ratios_a, ratios_b))


def _calibration_ratios(dataset: Path, model_a: Path, model_b: Path) -> dict[str, tuple[list[float], list[float]]]:
    from coralmeter.io.dataset import Dataset
    from coralmeter.predict import predict_scene

    data = Dataset(dataset).require()
    ratios = {name: ([], []) for name, _, _ in TARGETS}
    for record in data.records("all"):
        for side, checkpoint in enumerate((model_a, model_b)):
            prediction, _ = predict_scene(data.scene_dir(record.id), checkpoint=checkpoint)
            ratios["volume"][side].append(prediction.volume / record.volume)
            ratios["area"][side].append(prediction.surface_area / record.surface_area)
    return ratios


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("results_a", type=Path)
    parser.add_argument("results_b", type=Path)
    parser.add_argument("--calibration", type=Path)
    parser.add_argument("--model-a", type=Path)
    parser.add_argument("--model-b", type=Path)
    args = parser.parse_args()
    a, b = _rows(args.results_a), _rows(args.results_b)
    ids = sorted(set(a) & set(b))
    print(f"{len(ids)} colonies in both")
    for name, column, _ in TARGETS:
        ea, eb = [float(a[i][column]) for i in ids], [float(b[i][column]) for i in ids]
        gains = [abs(y) - abs(x) for x, y in zip(ea, eb)]
        print(f"{name}: MAPE A {100 * statistics.mean(map(abs, ea)):.1f} %, B {100 * statistics.mean(map(abs, eb)):.1f} %, "
              f"correlation of their errors {statistics.correlation(ea, eb):.2f}, |B| − |A| paired "
              f"{100 * statistics.mean(gains):+.2f} ± {100 * statistics.stdev(gains) / math.sqrt(len(gains)):.2f} % (± 1 SE)")
    volume_a = [float(a[i]["volume_err"]) for i in ids]
    for column in ("depth_coverage", "mask_iou", "depth_err_median", "scale_err", "render_volume_err"):
        print(f"A's volume error against {column}: r = {statistics.correlation([float(a[i][column]) for i in ids], volume_a):.2f}")
    fitted = {}
    if args.calibration:
        calibration = _calibration_ratios(args.calibration, args.model_a, args.model_b)
        for name, (ra, rb) in calibration.items():
            fitted[name] = min(WEIGHTS, key=lambda w: _mape(ra, rb, w))
            print(f"{name}: on {len(ra)} calibration colonies MAPE A {_mape(ra, rb, 0):.1f} %, B {_mape(ra, rb, 1):.1f} %, "
                  f"fitted w {fitted[name]:.2f} ({_mape(ra, rb, fitted[name]):.1f} %)")
    for name, column, _ in TARGETS:
        ra, rb = [1 + float(a[i][column]) for i in ids], [1 + float(b[i][column]) for i in ids]
        if name in fitted:
            print(f"{name}: w {fitted[name]:.2f} fitted on the calibration colonies gives {_mape(ra, rb, fitted[name]):.1f} % here")
        best = min(WEIGHTS, key=lambda w: _mape(ra, rb, w))
        print(f"{name}: best w on these colonies themselves (not a measurement) {best:.2f}: {_mape(ra, rb, best):.1f} %")


if __name__ == "__main__":
    main()
