"""``predict`` given a length for a scene that carries its own: --max-dimension wins, a disagreement is a warning."""

import json
import shutil

import pytest

from coralmeter.inference import load_model
from coralmeter.predict import SCALE_CONFLICT_SHARE, predict_scene
from coralmeter.render import RenderConfig, render_scene
from shapes import lobed_blob

UNIT_CM = 4.0
"""The metric scene's length of one unit, cm."""


@pytest.fixture(scope="module")
def metric_scene(tmp_path_factory):
    """A small rendered blob whose transforms.json says how long a unit is (as a marker or marked points would)."""
    root = tmp_path_factory.mktemp("predict_scale")
    lobed_blob(3).export(root / "mesh.ply")
    render_scene(root / "mesh.ply", root / "rendered", RenderConfig(width=64, height=48, views=8, no_rgb=True), seed=5)
    shutil.copytree(root / "rendered", root / "scene")
    transforms = root / "scene" / "transforms.json"
    data = json.loads(transforms.read_text())
    data["scale"] = {"unit_cm": UNIT_CM}
    transforms.write_text(json.dumps(data))
    return root


@pytest.fixture(scope="module")
def model():
    return load_model()


@pytest.fixture(scope="module")
def own_scale(metric_scene, model):
    """The prediction from the scene's own scale alone, and the colony's length it used (cm)."""
    result, timings = predict_scene(metric_scene / "scene", model=model)
    return result, timings["length_cm"]


def _codes(result):
    return [w["code"] for w in result.warnings]


def test_the_scene_s_own_scale_is_used_without_a_length(metric_scene, own_scale, model):
    result, length_cm = own_scale
    assert result.units == "cm" and not {"scale_unknown", "scale_conflict"} & set(_codes(result))
    unscaled, _ = predict_scene(metric_scene / "rendered", model=model)
    assert unscaled.units == "normalized" and "scale_unknown" in _codes(unscaled)
    assert result.volume == pytest.approx(unscaled.volume * length_cm**3, rel=1e-6)


def test_a_max_dimension_that_agrees_within_2_percent_raises_nothing(metric_scene, own_scale, model):
    result, length_cm = own_scale
    for factor in (1 - 0.9 * SCALE_CONFLICT_SHARE, 1 + 0.9 * SCALE_CONFLICT_SHARE):
        given, timings = predict_scene(metric_scene / "scene", model=model, max_dimension=f"{length_cm * factor}cm")
        assert _codes(given) == _codes(result)
        assert timings["length_cm"] == pytest.approx(length_cm * factor)


@pytest.mark.parametrize("factor", [1.25, 0.8, 1 + 1.1 * SCALE_CONFLICT_SHARE])
def test_a_max_dimension_that_disagrees_wins_with_a_scale_conflict_warning(metric_scene, own_scale, model, factor):
    result, length_cm = own_scale
    given_cm = round(length_cm * factor, 4)
    given, timings = predict_scene(metric_scene / "scene", model=model, max_dimension=f"{given_cm}cm")
    assert _codes(given) == _codes(result) + ["scale_conflict"]
    message = given.warnings[-1]["message"]
    assert message == (f"--max-dimension {given_cm:g} cm disagrees with the scene's own scale "
                       f"(colony {length_cm:.3g} cm across): the numbers use --max-dimension")
    # the numbers use --max-dimension
    assert timings["length_cm"] == pytest.approx(given_cm)
    assert given.units == "cm"
    assert given.volume == pytest.approx(result.volume * (given_cm / length_cm) ** 3, rel=1e-6)
    assert given.surface_area == pytest.approx(result.surface_area * (given_cm / length_cm) ** 2, rel=1e-6)
