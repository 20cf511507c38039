import numpy as np
import pytest

from coralmeter.evaluate.metrics import regression_metrics
from coralmeter.train.filter import flag_worst
from coralmeter.evaluate.predictions import calibration_factors


def test_metrics_by_hand():
    truth = np.array([1.0, 2.0, 4.0, 8.0])
    predicted = np.array([1.1, 1.8, 4.0, 10.0])
    metrics = regression_metrics(truth, predicted, std=np.array([0.2, 0.1, 0.1, 1.0]))
    assert metrics["mae"] == pytest.approx((0.1 + 0.2 + 0 + 2) / 4)
    assert metrics["mape_mean"] == pytest.approx((10 + 10 + 0 + 25) / 4)
    assert metrics["mape_median"] == pytest.approx(10)
    assert metrics["rmse"] == pytest.approx(np.sqrt((0.01 + 0.04 + 0 + 4) / 4))
    assert metrics["n"] == 4
    # |z| = 0.5, 2, 0, 2 -> within 1σ: 2 of 4; within 1.645σ: 2 of 4
    assert metrics["coverage_1sigma"] == pytest.approx(0.5)
    assert metrics["coverage_90"] == pytest.approx(0.5)


def _rows(errors):
    rows = []
    for index, error in enumerate(errors):
        row = {"id": f"c{index}", "morphology": "x"}
        for target in ("volume", "surface_area"):
            row[target] = 1.0
            row[f"{target}_pred"] = 1.0 + error
            row[f"{target}_std"] = 0.1
            row[f"{target}_rel_error"] = abs(error)
        rows.append(row)
    return rows


def test_calibration_brings_90_percent_inside():
    rng = np.random.default_rng(0)
    rows = _rows(rng.normal(0, 0.3, 2000))  # true σ 0.3, predicted 0.1: 3× too confident
    factors = calibration_factors(rows)
    assert factors["volume"] == pytest.approx(3.0, rel=0.1)
    z = np.array([abs(r["volume_pred"] - 1) / (0.1 * factors["volume"]) for r in rows])
    assert np.mean(z <= 1.6449) == pytest.approx(0.9, abs=0.01)


def test_flag_worst_picks_the_largest_errors():
    rows = _rows([0.01] * 97 + [0.5, -0.6, 0.9])
    flagged = flag_worst(rows, share=0.03)
    assert {r["id"] for r in flagged} == {"c97", "c98", "c99"}
    assert "relative" in flagged[0]["reasons"]
