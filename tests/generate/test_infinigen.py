"""The infinigen backend: a clear error without its environment; corals that are closed volumes where it exists,
coloured like their Infinigen materials."""

import dataclasses
import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest
import trimesh
from scipy.spatial import cKDTree

from coralmeter.cli import main
from coralmeter.errors import CoralmeterError, RefusedCoral
from coralmeter.generate import GENERATORS, GenerateConfig, generate_dataset, infinigen
from coralmeter.generate import infinigen_worker as worker
from coralmeter.generate.base import Coral
from coralmeter.generate.repair import CROSSING_FACE_FACTOR, vertex_colours_of
from coralmeter.io.dataset import Dataset
from shapes import box_with_loose_sheets

ENVIRONMENT = Path(os.environ.get("CORALMETER_INFINIGEN_PYTHON", Path(__file__).parents[2] / ".venv-infinigen/bin/python"))
needs_infinigen = pytest.mark.skipif(not ENVIRONMENT.is_file(),
                                     reason="Infinigen's environment is not built ('make infinigen-env')")


@pytest.fixture
def in_process(monkeypatch):
    """Generation in this process: the backend's fresh (spawned) workers would not see the test's monkeypatches."""
    monkeypatch.setattr(infinigen.InfinigenGenerator, "fresh_workers", False)


def test_a_missing_environment_says_how_to_build_it(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("CORALMETER_INFINIGEN_PYTHON", str(tmp_path / "none" / "python"))
    with pytest.raises(CoralmeterError, match="make infinigen-env"):
        infinigen.infinigen_python()
    assert main(["generate", "--out", str(tmp_path / "d"), "--count", "1", "--generator", "infinigen"]) == 2
    assert "make infinigen-env" in capsys.readouterr().err


def test_training_corals_take_factory_seeds_above_the_evaluation_ones(monkeypatch):
    seen = []
    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen.InfinigenGenerator, "generate_factory_seed",
                        lambda self, morphology, seed: seen.append(seed))
    for seed in (0, 9_999, 123_456_789, 2**32 - 1):
        infinigen.InfinigenGenerator().generate(seed, "bush", 128)
    assert min(seen) >= infinigen.INFINIGEN_TRAINING_SEEDS and len(set(seen)) == 4


def test_every_factory_is_a_growth_form_and_unknown_ones_are_refused(monkeypatch):
    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    assert GENERATORS["infinigen"].morphologies == tuple(infinigen.FACTORIES)
    with pytest.raises(CoralmeterError, match="unknown Infinigen form 'kelp'"):
        infinigen.InfinigenGenerator().generate(0, "kelp", 128)


def test_refused_corals_are_listed_and_not_tried_again(tmp_path, monkeypatch, in_process):
    calls = []

    def refuse(self, seed, morphology, resolution):
        calls.append(morphology)
        raise RefusedCoral("thin sheets")

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen.InfinigenGenerator, "generate", refuse)
    config = GenerateConfig(count=2, generator="infinigen", morphologies=("table", "leather"))
    assert generate_dataset(tmp_path, config, progress=False) == []
    refused = json.loads((tmp_path / "refused.json").read_text())
    assert [(r["id"], r["morphology"], r["reason"]) for r in refused] == [
        ("coral_000000", "table", "thin sheets"), ("coral_000001", "leather", "thin sheets")]
    generate_dataset(tmp_path, config, progress=False)
    assert calls == ["table", "leather"]


def test_refused_corals_are_tried_again_when_asked(tmp_path, monkeypatch, in_process):
    fixed = {"leather": False}

    def make(self, seed, morphology, resolution):
        if not fixed[morphology]:
            raise RefusedCoral(f"{morphology} not a manifold")
        return Coral(trimesh.creation.box(), seed, morphology, {})

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen.InfinigenGenerator, "generate", make)
    config = GenerateConfig(count=1, generator="infinigen", morphologies=("leather",))
    assert generate_dataset(tmp_path, config, progress=False) == []
    fixed["leather"] = True  # a newer repair makes it
    assert generate_dataset(tmp_path, config, progress=False) == []  # still skipped without the flag
    made = generate_dataset(tmp_path, dataclasses.replace(config, retry_refused=True), progress=False)
    assert [r.id for r in made] == ["coral_000000"] and not (tmp_path / "refused.json").exists()
    assert "retry_refused" not in json.loads((tmp_path / "dataset.json").read_text())["generator"]


@needs_infinigen
@pytest.mark.slow
def test_an_infinigen_coral_is_a_closed_volume_that_agrees_with_its_estimates():
    coral = infinigen.InfinigenGenerator().generate_factory_seed("elkhorn", 100)
    report = coral.params["repair"]
    assert coral.mesh.is_volume and coral.mesh.extents.max() == pytest.approx(1.0)
    assert coral.params["factory"] == "ElkhornCoralFactory" and report["method"].startswith("union")
    # reduced towards the 150 000-face budget; a pass that would thin its walls is not taken (up to 4x the budget)
    assert report["faces_out"] <= CROSSING_FACE_FACTOR * 150_000 and report["faces_out"] < report["faces_in"]
    assert report["volume_after"] == pytest.approx(report["scanline_volume"], rel=0.03)
    # The points-inside estimate is random: within three of its standard errors (about 2 % on this thin coral).
    assert abs(report["volume_after"] - report["inside_volume"]) <= 3 * report["inside_error"] + 0.01 * report["volume_after"]
    colours = vertex_colours_of(coral.mesh)  # from its material: mottled, not one colour
    assert colours.shape == (len(coral.mesh.vertices), 4) and len(np.unique(colours, axis=0)) > 100


RED, BLUE = (200, 30, 30, 255), (30, 30, 200, 255)
DARK, BRIGHT, LIGHT = (0.10, 0.03, 0.02), (0.20, 0.12, 0.02), (0.35, 0.30, 0.25)
"""Linear RGB of a shader_coral-like palette: the ramp's two colours and the mixed-in light colour."""


def _noise(key: int, scale: float) -> dict:
    """As Infinigen's ``nw.musgrave``: unnormalised fBM (detail 1, roughness 0.25) mapped from -1..1 to 0..1."""
    fbm = {"node": "noise", "key": key, "scale": scale, "detail": 1.0, "roughness": 0.25, "lacunarity": 2.0,
           "normalize": False}
    return {"node": "map_range", "value": fbm, "from": [-1.0, 1.0], "to": [0.0, 1.0], "clamp": True}


CORAL_RECIPE = {
    "node": "mix", "clamp": True,
    "factor": {"node": "curve", "xs": [0.0, 0.35, 1.0], "ys": [1.0, 0.0, 0.0],
               "factor": {"node": "constant", "value": 1.0}, "value": _noise(1, 16.0)},
    "a": {"node": "ramp", "positions": [0.0, 0.3, 0.7, 1.0], "colours": [DARK, DARK, BRIGHT, BRIGHT],
          "factor": _noise(0, 12.0)},
    "b": {"node": "constant", "value": list(LIGHT)},
}
"""What :func:`worker.base_colour_recipe` reads from Infinigen's ``shader_coral``, with fixed scales and colours."""


def _sphere_coordinates() -> np.ndarray:
    sphere = trimesh.creation.icosphere(4, radius=1.0)  # about a coral's 2 units
    return worker.generated_coordinates(sphere.vertices, np.zeros(3), np.ones(3))


def test_the_worker_imitates_a_ramp_of_noise_mixed_with_a_light_colour():
    colours = worker.srgb_bytes(worker.evaluate(CORAL_RECIPE, _sphere_coordinates(), seed=100))
    palette = worker.srgb_bytes(np.array([DARK, BRIGHT, LIGHT]))
    assert colours.dtype == np.uint8 and (colours[:, 3] == 255).all()
    assert (colours >= palette.min(axis=0)).all() and (colours <= palette.max(axis=0)).all()
    assert len(np.unique(colours, axis=0)) > 200
    # both ends of the ramp appear, and light patches: bluer than either end of the ramp
    assert (colours == palette[0]).all(axis=1).any() and (colours == palette[1]).all(axis=1).any()
    assert 0.01 < (colours[:, 2] > palette[:2, 2].max() + 10).mean() < 0.5
    again = worker.srgb_bytes(worker.evaluate(CORAL_RECIPE, _sphere_coordinates(), seed=100))
    other = worker.srgb_bytes(worker.evaluate(CORAL_RECIPE, _sphere_coordinates(), seed=101))
    np.testing.assert_array_equal(colours, again)
    assert (colours != other).any(axis=1).mean() > 0.5


def test_the_worker_noise_is_smooth_and_spread_like_blenders():
    points = np.random.default_rng(0).uniform(-20.0, 20.0, size=(100_000, 3))
    key = worker._noise_key(100, 0)
    values = worker.value_noise(points, key)
    assert values.std() == pytest.approx(worker.PERLIN_STD, rel=0.03) and abs(values.mean()) < 0.01
    # along each axis at most 2 (values in [-1, 1]) times the quintic's steepest slope, 1.875, per cell
    step = 1e-3
    slope = 2 * 1.875 * worker.PERLIN_FREQUENCY * worker.PERLIN_STD / worker._VALUE_NOISE_STD
    assert np.abs(worker.value_noise(points + step, key) - values).max() < 3 * slope * step
    # patches as large as Perlin's, whose correlation 0.35 and 0.7 apart is 0.65 and 0.12 (mathutils.noise)
    directions = np.random.default_rng(1).normal(size=points.shape)
    directions /= np.linalg.norm(directions, axis=1, keepdims=True)
    for distance, perlin in ((0.35, 0.65), (0.7, 0.12)):
        moved = worker.value_noise(points + distance * directions, key)
        assert np.corrcoef(values, moved)[0, 1] == pytest.approx(perlin, abs=0.06)


def test_the_worker_writes_blenders_linear_colours_as_srgb_bytes():
    linear = np.array([[0.0, 0.0031308, 0.1], [0.2, 0.5, 1.0], [-0.1, 1.5, 0.35]])
    np.testing.assert_array_equal(worker.srgb_bytes(linear),
                                  [[0, 10, 89, 255], [124, 188, 255, 255], [0, 255, 160, 255]])


def test_the_raw_meshs_colours_reach_the_datasets_mesh(tmp_path, monkeypatch, in_process):
    def spawn(factory, factory_seed, out, timeout_s=0):
        red = trimesh.creation.box((2.0, 1.0, 1.0)).subdivide().subdivide()
        blue = trimesh.creation.box((1.0, 1.0, 2.0)).subdivide().subdivide()
        blue.apply_translation([0.8, 0.0, 0.6])
        for box, colour in ((red, RED), (blue, BLUE)):
            box.visual.vertex_colors = np.tile(colour, (len(box.vertices), 1)).astype(np.uint8)
        trimesh.util.concatenate([red, blue]).export(out)
        return out

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen, "spawn_raw", spawn)
    config = GenerateConfig(count=1, generator="infinigen", morphologies=("elkhorn",))
    generate_dataset(tmp_path, config, progress=False)
    mesh = trimesh.load(Dataset(tmp_path).mesh_path("coral_000000"), process=False)
    colours = vertex_colours_of(mesh)
    assert mesh.is_volume and colours.shape == (len(mesh.vertices), 4)
    assert {tuple(c) for c in colours} == {RED, BLUE}


def test_a_raw_mesh_without_colours_gives_a_coral_without_colours(monkeypatch):
    def spawn(factory, factory_seed, out, timeout_s=0):
        trimesh.creation.box().export(out)
        return out

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen, "spawn_raw", spawn)
    coral = infinigen.InfinigenGenerator().generate_factory_seed("elkhorn", 1)
    assert coral.mesh.is_volume and vertex_colours_of(coral.mesh) is None


BLENDER_MATERIALS = """
import importlib.util, json, sys
import bpy
import numpy as np
import trimesh

spec = importlib.util.spec_from_file_location("worker", sys.argv[1])
worker = importlib.util.module_from_spec(spec)
spec.loader.exec_module(worker)
dark, bright, light = (tuple(c) + (1.0,) for c in json.loads(sys.argv[3]))


def coral_material():
    # Infinigen's shader_coral (Blender 4.2 nodes, as its compatibility layer makes them)
    material = bpy.data.materials.new("coral")
    material.use_nodes = True
    nodes, links = material.node_tree.nodes, material.node_tree.links

    def musgrave(scale):
        noise = nodes.new("ShaderNodeTexNoise")
        noise.normalize = False
        for name, value in (("Scale", scale), ("Detail", 1.0), ("Roughness", 0.25)):
            noise.inputs[name].default_value = value
        remap = nodes.new("ShaderNodeMapRange")
        for index, value in zip((1, 2, 3, 4), (-1.0, 1.0, 0.0, 1.0)):
            remap.inputs[index].default_value = value
        links.new(noise.outputs["Fac"], remap.inputs[0])
        return remap.outputs[0]

    ramp = nodes.new("ShaderNodeValToRGB")
    links.new(musgrave(15.0), ramp.inputs["Fac"])
    elements = ramp.color_ramp.elements
    elements.new(0.3)
    elements.new(0.7)
    for element, position, colour in zip(elements, (0.0, 0.3, 0.7, 1.0), (dark, dark, bright, bright)):
        element.position, element.color = position, colour
    curve = nodes.new("ShaderNodeFloatCurve")
    points = curve.mapping.curves[0].points
    points[0].location, points[1].location = (0.0, 1.0), (0.35, 0.0)
    points.new(1.0, 0.0)
    for point in points:
        point.handle_type = "VECTOR"
    links.new(musgrave(12.0), curve.inputs["Value"])
    mix = nodes.new("ShaderNodeMix")
    mix.data_type = "RGBA"
    links.new(curve.outputs[0], mix.inputs[0])
    links.new(ramp.outputs["Color"], mix.inputs[6])
    mix.inputs[7].default_value = light
    links.new(mix.outputs[2], nodes["Principled BSDF"].inputs["Base Color"])
    return material


def constant_material():
    material = bpy.data.materials.new("tentacles")
    material.use_nodes = True
    material.node_tree.nodes["Principled BSDF"].inputs["Base Color"].default_value = (0.5, 0.2, 0.1, 1.0)
    return material


def unsupported_material():
    material = bpy.data.materials.new("voronoi")
    material.use_nodes = True
    nodes = material.node_tree.nodes
    material.node_tree.links.new(nodes.new("ShaderNodeTexVoronoi").outputs["Color"], nodes["Principled BSDF"].inputs[0])
    return material


sphere = trimesh.creation.icosphere(5, radius=1.0)
coral, tentacles, voronoi = coral_material(), constant_material(), unsupported_material()


def baked(material):
    # Cycles' own evaluation of the material's colour, baked into the vertices
    for other in list(bpy.data.objects):
        bpy.data.objects.remove(other)
    mesh = bpy.data.meshes.new("baked")
    mesh.from_pydata(sphere.vertices.tolist(), [], sphere.faces.tolist())
    obj = bpy.data.objects.new("baked", mesh)
    bpy.context.scene.collection.objects.link(obj)
    obj.data.materials.append(material)
    mesh.color_attributes.active_color = mesh.color_attributes.new("baked", "FLOAT_COLOR", "POINT")
    bpy.context.view_layer.objects.active = obj
    obj.select_set(True)
    scene = bpy.context.scene
    scene.render.engine, scene.cycles.device, scene.cycles.samples = "CYCLES", "CPU", 1
    bpy.ops.object.bake(type="DIFFUSE", pass_filter={"COLOR"}, target="VERTEX_COLORS")
    colours = np.zeros(len(mesh.vertices) * 4)
    mesh.color_attributes["baked"].data.foreach_get("color", colours)
    return worker.srgb_bytes(colours.reshape(-1, 4)[:, :3]).tolist()


def colours(materials, face_material, seed=100):
    mesh = bpy.data.meshes.new("coral")
    mesh.from_pydata(sphere.vertices.tolist(), [], sphere.faces.tolist())
    mesh.polygons.foreach_set("material_index", face_material)
    obj = bpy.data.objects.new("coral", mesh)
    for material in materials:
        obj.data.materials.append(material)
    found = worker.material_vertex_colours(obj, sphere.vertices, sphere.faces, seed)
    return None if found is None else found.tolist()


upper = (sphere.triangles_center[:, 2] > 0).astype(int)
none = np.zeros(len(sphere.faces), int)
only = {material: np.setdiff1d(sphere.faces[upper == material], sphere.faces[upper != material]).tolist()
        for material in (0, 1)}
result = {"coral": colours([coral], none), "again": colours([coral], none), "seed 101": colours([coral], none, 101),
          "tentacles": colours([tentacles], none), "both": colours([coral, tentacles], upper),
          "voronoi": colours([voronoi], none), "voronoi and coral": colours([voronoi, coral], none),
          "lower vertices": only[0], "upper vertices": only[1],
          "recipe": worker.base_colour_recipe(coral), "baked": baked(coral), "vertices": sphere.vertices.tolist()}
with open(sys.argv[2], "w") as file:
    json.dump(result, file)
"""


@needs_infinigen
def test_the_worker_reads_infinigen_materials_in_blender(tmp_path):
    """A shader_coral-like material built in bpy (fast: no factory runs), a constant one and one it cannot read;
    the first also baked by Cycles, to compare."""
    script, out = tmp_path / "materials.py", tmp_path / "colours.json"
    script.write_text(BLENDER_MATERIALS)
    done = subprocess.run([str(ENVIRONMENT), "-I", str(script), str(infinigen._WORKER), str(out),
                           json.dumps([DARK, BRIGHT, LIGHT])], capture_output=True, text=True, timeout=300,
                           check=False)
    assert done.returncode == 0, done.stderr[-2000:]
    result = json.loads(out.read_text())
    coral = np.array(result["coral"])
    palette = worker.srgb_bytes(np.array([DARK, BRIGHT, LIGHT]))
    assert coral.shape == (10242, 4) and len(np.unique(coral, axis=0)) > 200
    assert (coral >= palette.min(axis=0)).all() and (coral <= palette.max(axis=0)).all()
    assert result["again"] == result["coral"] and result["seed 101"] != result["coral"]
    recipe = result["recipe"]
    assert recipe["node"] == "mix" and recipe["a"]["node"] == "ramp" and recipe["b"]["value"] == pytest.approx(LIGHT)
    assert recipe["a"]["factor"]["value"]["scale"] == 15.0 and recipe["factor"]["node"] == "curve"
    assert {tuple(c) for c in result["tentacles"]} == {(188, 124, 89, 255)}
    both = np.array(result["both"])  # upper faces take the second material (where both meet, either)
    lower, upper = result["lower vertices"], result["upper vertices"]
    assert len(lower) > 1000 and len(upper) > 1000
    assert (both[upper] == (188, 124, 89, 255)).all() and (both[lower] == coral[lower]).all()
    assert result["voronoi"] is None and result["voronoi and coral"] == result["coral"]
    # another noise, so other colours at each vertex, but as spread and as patchy as Blender's own
    blender = np.array(result["baked"])
    np.testing.assert_allclose(coral.mean(axis=0), blender.mean(axis=0), atol=4)
    np.testing.assert_allclose(coral.std(axis=0), blender.std(axis=0), atol=2)
    assert (coral[:, 2] > 60).mean() == pytest.approx((blender[:, 2] > 60).mean(), abs=0.03)  # light patches
    vertices = np.array(result["vertices"])
    for distance in (0.06, 0.12):
        pairs = cKDTree(vertices).query_pairs(distance, output_type="ndarray")
        pairs = pairs[np.linalg.norm(vertices[pairs[:, 0]] - vertices[pairs[:, 1]], axis=1) > 0.6 * distance]
        correlation = [np.corrcoef(c[pairs[:, 0], 1], c[pairs[:, 1], 1])[0, 1] for c in (coral, blender)]
        assert correlation[0] == pytest.approx(correlation[1], abs=0.1)


def test_a_coral_whose_loose_polyps_no_repair_closes_is_made_without_them(monkeypatch):
    def spawn(factory, seed, out, timeout_s=0):
        box_with_loose_sheets(20).export(out)
        return out

    monkeypatch.setattr(infinigen.InfinigenGenerator, "__init__", lambda self: None)
    monkeypatch.setattr(infinigen, "spawn_raw", spawn)
    coral = infinigen.InfinigenGenerator().generate_factory_seed("bush", 100)
    assert coral.params["repair"]["method"] == "union (20 broken bodies dropped, 5.56 % of the area)"
    assert coral.mesh.volume == pytest.approx(0.3, rel=1e-6)
