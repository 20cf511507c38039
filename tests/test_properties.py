"""Property-based tests: readers of user files answer with a result or a one-line user error, never a crash."""

import json

import numpy as np
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from coralmeter.errors import CoralmeterError
from coralmeter.generate.importer import prepare_mesh
from coralmeter.io.scene import load_scene

NUMBERS = st.one_of(st.floats(allow_nan=True, allow_infinity=True), st.integers(-10**6, 10**6))
JSON = st.recursive(st.one_of(st.none(), st.booleans(), NUMBERS, st.text(max_size=8)),
                    lambda children: st.one_of(st.lists(children, max_size=5),
                                               st.dictionaries(st.text(max_size=8), children, max_size=5)),
                    max_leaves=20)
MATRIX = st.lists(st.lists(NUMBERS, min_size=4, max_size=4), min_size=4, max_size=4)
FRAME = st.fixed_dictionaries({"file_path": st.text(max_size=8), "transform_matrix": st.one_of(MATRIX, JSON)},
                              optional={"mask_path": st.text(max_size=8), "fl_x": NUMBERS, "w": NUMBERS})
TRANSFORMS = st.one_of(JSON, st.fixed_dictionaries(
    {"frames": st.lists(st.one_of(FRAME, JSON), max_size=4)},
    optional={k: NUMBERS for k in ("w", "h", "fl_x", "fl_y", "cx", "cy")} | {"camera_model": st.text(max_size=12),
                                                                            "scale": JSON}))


@settings(max_examples=300, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=TRANSFORMS)
def test_any_transforms_json_is_read_or_refused_in_one_line(tmp_path, data):
    (tmp_path / "transforms.json").write_text(json.dumps(data))
    try:
        scene = load_scene(tmp_path)
    except CoralmeterError as error:
        assert "\n" not in str(error)
    else:
        for frame in scene.frames:
            camera = frame.camera
            assert camera.fl_x > 0 and camera.fl_y > 0 and np.isfinite(camera.camera_to_world).all()
            assert 0 <= camera.cx <= camera.width and 0 <= camera.cy <= camera.height


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(vertices=st.lists(st.tuples(*[st.floats(-1, 1)] * 3), min_size=3, max_size=40),
       faces=st.lists(st.tuples(*[st.integers(0, 39)] * 3), min_size=1, max_size=60))
def test_any_triangle_soup_is_imported_as_a_volume_or_refused(tmp_path, vertices, faces):
    vertices = np.array(vertices)
    faces = np.array([f for f in faces if max(f) < len(vertices)] or [(0, 1, 2)])
    path = tmp_path / "soup.ply"
    trimesh.Trimesh(vertices, faces, process=False).export(path)
    try:
        mesh, info = prepare_mesh(path)
    except CoralmeterError as error:
        assert "\n" not in str(error)
    else:
        assert mesh.is_volume and mesh.volume > 0
        assert abs(mesh.extents.max() - 1.0) < 1e-6


@settings(max_examples=20, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(seed=st.integers(0, 10**6), shift=st.floats(0.2, 0.9))
def test_overlapping_spheres_import_as_their_union(tmp_path, seed, shift):
    rng = np.random.default_rng(seed)
    radii = rng.uniform(0.3, 0.6, 2)
    a, b = trimesh.creation.icosphere(3, radius=radii[0]), trimesh.creation.icosphere(3, radius=radii[1])
    b.apply_translation([shift, rng.uniform(-0.1, 0.1), 0.0])
    path = tmp_path / "two.ply"
    trimesh.util.concatenate([a, b]).export(path)
    union = trimesh.boolean.union([a, b], engine="manifold")
    try:
        mesh, info = prepare_mesh(path)
    except CoralmeterError as error:
        assert "overlap or cross" in str(error)  # vertices shared by chance: refused, never wrong
    else:
        scale = 1.0 / union.extents.max()
        assert abs(mesh.volume - union.volume * scale**3) < 0.01 * mesh.volume


def test_a_short_fuzz_of_predict_finds_no_traceback(tmp_path):
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).parents[1] / "benchmarks"))
    from fuzz_predict import fuzz

    counts = fuzz(tmp_path / "fuzz", cases=15, seed=1)
    assert counts["cases"] == 15 and counts["tracebacks"] == 0
    assert counts["clear errors"] > 0
