"""The input recipe: what a model reads, compared field by field with every cloud and scene."""

import dataclasses
import json

import numpy as np
import pytest

from coralmeter.errors import CoralmeterError
from coralmeter.extract import DepthNoise, DepthOptions, extract_scene
from coralmeter.inference import load_model
from coralmeter.io.scene import load_scene
from coralmeter.predict import predict_scene
from coralmeter.recipe import InputRecipe, common_settings, training_recipe
from coralmeter.render import RenderConfig, render_scene
from shapes import lobed_blob

SMALL_RENDER = RenderConfig(width=64, height=48, views=8, no_rgb=True)


@pytest.fixture(scope="module")
def blob_scene(tmp_path_factory):
    root = tmp_path_factory.mktemp("recipe")
    mesh_path = root / "mesh.ply"
    lobed_blob(3).export(mesh_path)
    render_scene(mesh_path, root / "scene", SMALL_RENDER, seed=5)
    return root / "scene"


def _recipe(**changes) -> InputRecipe:
    options = dataclasses.asdict(DepthOptions(noise=True))
    render = {k: v for k, v in SMALL_RENDER.to_dict().items() if k != "seed"} | {"views": 8}
    return dataclasses.replace(InputRecipe(extractor="depth", extractor_options=options, render=render), **changes)


def test_a_cloud_made_as_the_recipe_says_matches(blob_scene):
    cloud = extract_scene(blob_scene, "depth", noise=True)
    assert _recipe().cloud_differences(cloud) == []
    assert _recipe().scene_differences(load_scene(blob_scene)) == []


def test_differences_name_the_field_and_both_values(blob_scene):
    clean = extract_scene(blob_scene, "depth")
    assert _recipe().cloud_differences(clean) == ["extractor_options.noise: model True, input False"]
    top = extract_scene(blob_scene, "depth", noise=True, selection="top25",
                        noise_model={"scale_std": 0.01})
    assert _recipe().cloud_differences(top) == [
        "extractor_options.noise_model.scale_std: model 0.003, input 0.01",
        "extractor_options.selection: model 'all', input 'top25'",
    ]
    carved = extract_scene(blob_scene, "carve")
    assert _recipe().cloud_differences(carved) == ["extractor: model 'depth', input 'carve'"]


def test_runtime_options_are_not_compared():
    recipe = InputRecipe(extractor="vggt", extractor_options={"weights": "/a/model.pt", "device": "cuda", "max_views": 0})
    meta = {"extractor": "vggt", "settings": {"weights": "/b/other.pt", "device": "cpu", "max_views": 0}}
    assert recipe.cloud_differences(meta) == []


def test_check_cloud_refuses_or_warns(blob_scene, caplog):
    clean = extract_scene(blob_scene, "depth")
    with pytest.raises(CoralmeterError, match="noise: model True, input False.*--force"):
        _recipe().check_cloud(clean, "clean.npz")
    assert _recipe().check_cloud(clean, "clean.npz", force=True) == ["extractor_options.noise: model True, input False"]
    assert "clean.npz differs" in caplog.text


def test_scene_differences_compare_the_capture_geometry_only(blob_scene):
    recipe = _recipe(render=_recipe().render | {"width": 512, "no_rgb": False, "lights": 4})
    assert recipe.scene_differences(load_scene(blob_scene)) == ["render.width: model 512, input 64"]
    photos = json.loads((blob_scene / "transforms.json").read_text())
    photos.pop("coralmeter_render")
    assert _recipe().scene_differences(dataclasses.replace(load_scene(blob_scene), meta={})) == [
        "capture: model 'rendered', input 'photos'"]


def test_the_training_recipe_is_read_off_the_clouds(blob_scene):
    noisy = extract_scene(blob_scene, "depth", noise=True)
    scene = load_scene(blob_scene)
    recipe = training_recipe([("a", noisy.meta), ("b", noisy.meta)], [scene, scene], 128, True, {"global": 1})
    assert recipe.extractor_options == noisy.meta["settings"] and recipe.n_points == 128
    assert recipe.render["views"] == 8 and recipe.render["width"] == 64 and "seed" not in recipe.render
    clean = extract_scene(blob_scene, "depth")
    with pytest.raises(CoralmeterError, match="a and b were extracted differently.*noise"):
        training_recipe([("a", noisy.meta), ("b", clean.meta)], [scene], 128, True, {})
    with pytest.raises(CoralmeterError, match="no training clouds"):
        training_recipe([], [], 128, True, {})


def test_common_settings_keep_what_every_scene_shares():
    shared = common_settings([{"width": 64, "fov": [20, 40], "a": {"b": 1, "c": 2}},
                              {"width": 64, "fov": [20, 30], "a": {"b": 1, "c": 3}}])
    assert shared == {"width": 64, "a": {"b": 1}}


def test_the_recipe_round_trips_through_a_dict():
    recipe = _recipe()
    assert InputRecipe.from_dict(json.loads(json.dumps(recipe.to_dict()))) == dataclasses.replace(
        recipe, render=json.loads(json.dumps(recipe.render)))


def test_the_shipped_model_measures_a_small_scene_and_says_how_it_differs(blob_scene):
    result, _ = predict_scene(blob_scene, model=load_model(), max_dimension="10cm")
    assert result.units == "cm" and np.isfinite([result.volume, result.surface_area]).all()
    assert result.volume > 0 and result.volume_std > 0 and result.surface_area > 0
    codes = [w["code"] for w in result.warnings]
    # a 64x48 blob: its size differs from every training capture's; its 8 views do not (the
    # shipped model trained on rings of 8), so they neither differ nor widen σ; its shape lies
    # far from every training coral's, which widens σ beyond ×1.5, and what the network makes of
    # it lies beyond the shape alarm
    assert codes == ["few_views", "capture_differs", "out_of_range", "unfamiliar", "unfamiliar_shape"]
    assert result.novelty["views"] == 8 and result.novelty["descriptor_distance"] > 3
    assert "8 views: fewer than 12" in result.warnings[0]["message"]
    assert "render.width: model 512, input 64" in result.warnings[1]["message"]
    assert "render.views" not in result.warnings[1]["message"]


def test_an_option_newer_than_the_model_takes_its_default(blob_scene, tmp_path):
    from coralmeter.inference import export_weights

    model = load_model()
    options = {k: v for k, v in model.recipe.extractor_options.items() if k != "smooth_radius"}
    export_weights(dataclasses.replace(model, recipe=dataclasses.replace(model.recipe, extractor_options=options)),
                   tmp_path / "older.pt")
    older = load_model(tmp_path / "older.pt")
    assert "smooth_radius" not in older.recipe.extractor_options
    cloud = extract_scene(blob_scene, "depth", **{k: v for k, v in options.items() if k != "noise_model"},
                          noise_model=DepthNoise(**options["noise_model"]))
    assert older.recipe.cloud_differences(cloud) == []
    # and a cloud extracted before the option existed matches a model trained since
    cloud.meta["settings"].pop("smooth_radius")
    assert model.recipe.cloud_differences(cloud) == []
    cloud.meta["settings"]["smooth_radius"] = 0.02
    assert model.recipe.cloud_differences(cloud) == ["extractor_options.smooth_radius: model 0.0, input 0.02"]


def test_predict_refuses_another_extractor_unless_forced(blob_scene):
    with pytest.raises(CoralmeterError, match="trained on 'depth' clouds; 'carve'"):
        predict_scene(blob_scene, model=load_model(), extractor="carve")
    result, _ = predict_scene(blob_scene, model=load_model(), extractor="carve", force=True)
    assert "extractor_forced" in [w["code"] for w in result.warnings]
