"""Run inside Infinigen's own environment (``make infinigen-env``), not coralmeter's: spawn one
coral from an Infinigen factory and write its raw mesh as PLY, with vertex colours where its
material allows.

    INFINIGEN_MINIMAL_INSTALL=True .venv-infinigen/bin/python infinigen_worker.py FACTORY SEED OUT.ply

Infinigen colours a coral in Blender shader nodes (``CoralFactory.shader_coral``): fBM noise of
the generated texture coordinates, mapped through a colour ramp (dark to bright) and mixed
with a light colour where a second noise is low, into the BSDF's Base Color. The nodes that
feed the Base Color are read into a plain-data recipe (:func:`base_colour_recipe`) and
evaluated at every vertex with a numpy value noise in place of Blender's Perlin noise, same
scales and octaves, seeded by the factory seed (:func:`evaluate`). A material whose Base Color
uses a node not imitated here gives no recipe; a coral with none gets no colours.

Imports nothing from coralmeter (whose dependencies clash with Infinigen's pins); the numpy
part runs in either environment. The file is written under a temporary name and renamed, so
OUT.ply is complete whenever it exists.
"""

import os
import sys
from pathlib import Path

import numpy as np

RAMP_SAMPLES = 257
"""Points at which a colour ramp or float curve is tabulated (Blender evaluates it, whatever its mode)."""
PERLIN_STD = 0.265
"""Standard deviation of Blender's signed 3-D Perlin noise (measured: mathutils.noise, PERLIN_NEW),
which the value noise is scaled to, so that ramps and curves see the spread they were made for."""
PERLIN_FREQUENCY = 1.4
"""Value-noise lattice cells per unit: with it, the value noise's correlation between points 0.2-0.7
apart is within 0.05 of Blender's Perlin noise's (measured), so its patches are as large."""
_LUMINANCE = np.array([0.2126, 0.7152, 0.0722])
_CHUNK = 500_000


def main(factory_name: str, seed: int, out: Path) -> None:
    import infinigen_examples

    # Infinigen's gin configs are found relative to the folder that holds infinigen_examples
    os.chdir(Path(infinigen_examples.__file__).parent.parent)
    from infinigen.core import init
    from infinigen.core.util.math import FixedSeed
    import infinigen.assets.objects.corals as corals
    from infinigen.assets.utils.object import obj2trimesh

    init.apply_gin_configs(["infinigen_examples/configs_indoor", "infinigen_examples/configs_nature"],
                           configs=[], overrides=[], skip_unknown=True)
    init.configure_blender()
    with FixedSeed(seed):
        factory = getattr(corals, factory_name)(seed)
        asset = factory.spawn_asset(0)
        factory.finalize_assets(asset)
    mesh = obj2trimesh(asset)
    try:
        colours = material_vertex_colours(asset, np.asarray(mesh.vertices), np.asarray(mesh.faces), seed)
    except Exception as error:  # colour is for the renders only: a material it misreads must not lose the coral
        print(f"warning: {factory_name} {seed}: no vertex colours ({type(error).__name__}: {error})", file=sys.stderr)
        colours = None
    if colours is not None:
        mesh.visual.vertex_colors = colours
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.tmp.ply")
    mesh.export(tmp)
    os.replace(tmp, out)


def material_vertex_colours(obj, vertices: np.ndarray, faces: np.ndarray, seed: int) -> np.ndarray | None:
    """RGBA sRGB colours (V, 4) uint8 imitating the Base Color of ``obj``'s materials, or None.

    Args:
        obj: the Blender mesh object whose (triangulated) polygons are ``faces``, in order.
        vertices: (V, 3) positions in the object's coordinates.
        faces: (F, 3) vertex indices; face i is polygon i, whose material index picks the
            material of its vertices (where materials meet, one of them).
        seed: the factory seed; the noise follows from it.

    Returns:
        None when no material slot has a Base Color this module can imitate; a slot without
        one takes the first slot's that has.
    """
    recipes = [base_colour_recipe(slot.material) if slot.material is not None else None for slot in obj.material_slots]
    usable = [recipe for recipe in recipes if recipe is not None]
    if not usable:
        return None
    recipes = [recipe if recipe is not None else usable[0] for recipe in recipes]
    vertex_material = np.zeros(len(vertices), dtype=np.int64)
    if len(obj.data.polygons) == len(faces):
        face_material = np.zeros(len(faces), dtype=np.int64)
        obj.data.polygons.foreach_get("material_index", face_material)
        vertex_material[faces.ravel()] = np.repeat(np.clip(face_material, 0, len(recipes) - 1), 3)
    location, size = np.array(obj.data.texspace_location), np.array(obj.data.texspace_size)
    generated = generated_coordinates(vertices, location, size)
    linear = np.zeros((len(vertices), 3))
    for index, recipe in enumerate(recipes):
        chosen = np.flatnonzero(vertex_material == index)
        for start in range(0, len(chosen), _CHUNK):
            part = chosen[start:start + _CHUNK]
            linear[part] = _as_colour(evaluate(recipe, generated[part], seed))
    return srgb_bytes(linear)


def generated_coordinates(vertices: np.ndarray, location: np.ndarray, size: np.ndarray) -> np.ndarray:
    """Blender's generated texture coordinates: positions in the texture space box, 0 to 1 along each axis.

    Shape:
        vertices: (V, 3); location, size: (3,) the box's centre and half extents; returns (V, 3).
    """
    return (np.asarray(vertices, float) - location) / (2.0 * np.maximum(size, 1e-6)) + 0.5


def base_colour_recipe(material) -> dict | None:
    """The nodes that feed ``material``'s Base Color as plain data for :func:`evaluate`, or None.

    The surface shader is followed from the active material output through mix and add
    shaders (their first shader); its ``Base Color`` (or ``Color``) input is read back through
    constants, RGB, colour ramp, mix (MIX blend), map range (linear), float curve and fBM noise
    nodes (unlinked vector: generated coordinates; distortion ignored). Any other node gives None.
    """
    if material is None or not material.use_nodes or material.node_tree is None:
        return None
    outputs = [node for node in material.node_tree.nodes if node.type == "OUTPUT_MATERIAL"]
    outputs.sort(key=lambda node: not node.is_active_output)
    if not outputs:
        return None
    shader = _linked_node(outputs[0].inputs["Surface"])
    while shader is not None and shader.type in ("MIX_SHADER", "ADD_SHADER"):
        shaders = [socket for socket in shader.inputs if socket.type == "SHADER"]
        shader = next((_linked_node(s) for s in shaders if _linked_node(s) is not None), None)
    if shader is None:
        return None
    colour = shader.inputs.get("Base Color", shader.inputs.get("Color"))
    if colour is None:
        return None
    try:
        return _socket_recipe(colour, {})
    except _Unsupported:
        return None


class _Unsupported(Exception):
    """A node or setting that :func:`evaluate` does not imitate."""


def _linked_node(socket):
    links = [link for link in socket.links if link.is_valid and not link.is_muted]
    if not links:
        return None
    node = links[0].from_node
    while node.type == "REROUTE":
        node = _linked_node(node.inputs[0])
        if node is None:
            return None
    return node


def _socket_recipe(socket, noises: dict) -> dict:
    """The recipe of an input socket: its constant, or the node linked to it (``noises``: noise node name → key)."""
    links = [link for link in socket.links if link.is_valid and not link.is_muted]
    if not links:
        value = socket.default_value
        if socket.type == "RGBA":
            return {"node": "constant", "value": [float(v) for v in value[:3]]}
        if socket.type == "VALUE":
            return {"node": "constant", "value": float(value)}
        raise _Unsupported(f"unlinked {socket.type} input {socket.name}")
    link = links[0]
    node, output = link.from_node, link.from_socket
    if node.type == "REROUTE":
        return _socket_recipe(node.inputs[0], noises)
    if node.mute:
        raise _Unsupported(f"muted node {node.name}")
    if node.type == "RGB":
        return {"node": "constant", "value": [float(v) for v in output.default_value[:3]]}
    if node.type == "VALUE":
        return {"node": "constant", "value": float(output.default_value)}
    if node.type == "VALTORGB" and output.name == "Color":
        positions = np.linspace(0.0, 1.0, RAMP_SAMPLES)
        colours = [list(node.color_ramp.evaluate(float(p)))[:3] for p in positions]
        return {"node": "ramp", "positions": positions.tolist(), "colours": colours,
                "factor": _socket_recipe(node.inputs["Fac"], noises)}
    if node.type == "MIX" and node.blend_type == "MIX" and node.data_type in ("RGBA", "FLOAT") \
            and node.factor_mode == "UNIFORM":
        a, b = (6, 7) if node.data_type == "RGBA" else (2, 3)
        return {"node": "mix", "clamp": bool(node.clamp_factor), "factor": _socket_recipe(node.inputs[0], noises),
                "a": _socket_recipe(node.inputs[a], noises), "b": _socket_recipe(node.inputs[b], noises)}
    if node.type == "MIX_RGB" and node.blend_type == "MIX":
        return {"node": "mix", "clamp": True, "factor": _socket_recipe(node.inputs["Fac"], noises),
                "a": _socket_recipe(node.inputs["Color1"], noises), "b": _socket_recipe(node.inputs["Color2"], noises)}
    if node.type == "MAP_RANGE" and node.data_type == "FLOAT" and node.interpolation_type == "LINEAR":
        bounds = [_constant(node.inputs[i]) for i in (1, 2, 3, 4)]
        return {"node": "map_range", "value": _socket_recipe(node.inputs[0], noises), "from": bounds[:2],
                "to": bounds[2:], "clamp": bool(node.clamp)}
    if node.type == "CURVE_FLOAT":
        mapping = node.mapping
        xs = np.linspace(min(0.0, mapping.clip_min_x), max(1.0, mapping.clip_max_x), RAMP_SAMPLES)
        ys = [float(mapping.evaluate(mapping.curves[0], float(x))) for x in xs]
        return {"node": "curve", "xs": xs.tolist(), "ys": ys,
                "factor": _socket_recipe(node.inputs["Factor"], noises),
                "value": _socket_recipe(node.inputs["Value"], noises)}
    if node.type == "TEX_NOISE" and output.name == "Fac" and node.noise_type == "FBM" \
            and node.noise_dimensions in ("3D", "4D") and not node.inputs["Vector"].is_linked:
        key = noises.setdefault(node.name, len(noises))
        return {"node": "noise", "key": key, "scale": _constant(node.inputs["Scale"]),
                "detail": _constant(node.inputs["Detail"]), "roughness": _constant(node.inputs["Roughness"]),
                "lacunarity": _constant(node.inputs["Lacunarity"]), "normalize": bool(node.normalize)}
    raise _Unsupported(f"{node.type} node {node.name}")


def _constant(socket) -> float:
    if socket.is_linked:
        raise _Unsupported(f"linked {socket.name} input")
    return float(socket.default_value)


def evaluate(recipe: dict, generated: np.ndarray, seed: int) -> np.ndarray:
    """A recipe's value at points: (N,) for a value, (N, 3) for a colour (linear RGB).

    Args:
        recipe: from :func:`base_colour_recipe`.
        generated: (N, 3) generated texture coordinates (see :func:`generated_coordinates`).
        seed: the noise's seed (a noise node's own pattern also follows from its key).
    """
    node = recipe["node"]
    if node == "constant":
        value = np.asarray(recipe["value"], float)
        return np.tile(value, (len(generated), 1)) if value.ndim else np.full(len(generated), float(value))
    if node == "noise":
        return fbm(generated * recipe["scale"], recipe["detail"], recipe["roughness"], recipe["lacunarity"],
                   recipe["normalize"], _noise_key(seed, recipe["key"]))
    if node == "map_range":
        value = _as_value(evaluate(recipe["value"], generated, seed))
        (from_min, from_max), (to_min, to_max) = recipe["from"], recipe["to"]
        t = (value - from_min) / (from_max - from_min) if from_max != from_min else np.zeros_like(value)
        result = to_min + t * (to_max - to_min)
        return np.clip(result, min(to_min, to_max), max(to_min, to_max)) if recipe["clamp"] else result
    if node == "curve":
        value = _as_value(evaluate(recipe["value"], generated, seed))
        factor = _as_value(evaluate(recipe["factor"], generated, seed))
        return (1.0 - factor) * value + factor * np.interp(value, recipe["xs"], recipe["ys"])
    if node == "ramp":
        factor = np.clip(_as_value(evaluate(recipe["factor"], generated, seed)), 0.0, 1.0)
        colours = np.asarray(recipe["colours"], float)
        return np.stack([np.interp(factor, recipe["positions"], colours[:, k]) for k in range(3)], axis=-1)
    if node == "mix":
        factor = _as_value(evaluate(recipe["factor"], generated, seed))
        if recipe["clamp"]:
            factor = np.clip(factor, 0.0, 1.0)
        a, b = evaluate(recipe["a"], generated, seed), evaluate(recipe["b"], generated, seed)
        if a.ndim == 2 or b.ndim == 2:
            a, b, factor = _as_colour(a), _as_colour(b), factor[:, None]
        return a + factor * (b - a)
    raise ValueError(f"unknown recipe node {node!r}")


def _as_value(value: np.ndarray) -> np.ndarray:
    """(N,): a colour (N, 3) used as a value is its luminance, as in Blender."""
    return value @ _LUMINANCE if value.ndim == 2 else value


def _as_colour(value: np.ndarray) -> np.ndarray:
    """(N, 3): a value (N,) used as a colour is a grey."""
    return value if value.ndim == 2 else np.repeat(value[:, None], 3, axis=1)


def _noise_key(seed: int, key: int) -> np.uint64:
    return np.random.SeedSequence([int(seed) % 2**63, int(key)]).generate_state(1, np.uint64)[0]


def fbm(points: np.ndarray, detail: float, roughness: float, lacunarity: float, normalize: bool,
        key: np.uint64) -> np.ndarray:
    """Blender's fBM (Noise Texture, type fBM) with :func:`value_noise` for its Perlin noise.

    Octaves 0 to floor(detail), each ``roughness`` times the last's amplitude at ``lacunarity``
    times its frequency, the fraction of ``detail`` blending in one more; normalised to 0-1
    when ``normalize``, else signed.

    Shape:
        points: (N, 3); returns (N,).
    """
    frequency, amplitude, total, peak = 1.0, 1.0, np.zeros(len(points)), 0.0
    for _ in range(int(np.floor(detail)) + 1):
        total = total + amplitude * value_noise(frequency * points, key)
        peak += amplitude
        amplitude *= roughness
        frequency *= lacunarity
    rest = detail - np.floor(detail)
    if rest == 0.0:
        return 0.5 * total / peak + 0.5 if normalize else total
    more = total + amplitude * value_noise(frequency * points, key)
    if normalize:
        return (1.0 - rest) * (0.5 * total / peak + 0.5) + rest * (0.5 * more / (peak + amplitude) + 0.5)
    return (1.0 - rest) * total + rest * more


def value_noise(points: np.ndarray, key: np.uint64) -> np.ndarray:
    """Smooth signed 3-D value noise: hashed lattice values, quintic interpolation; spread and patch size
    as Blender's Perlin noise before its Scale (``PERLIN_STD``, ``PERLIN_FREQUENCY``).

    The same points and key give the same values on any machine.

    Shape:
        points: (N, 3); returns (N,).
    """
    points = PERLIN_FREQUENCY * np.asarray(points, float)
    cell = np.floor(points)
    t = points - cell
    fade = t * t * t * (t * (6.0 * t - 15.0) + 10.0)
    cell = cell.astype(np.int64)
    total = np.zeros(len(points))
    for corner in range(8):
        offset = np.array([(corner >> axis) & 1 for axis in range(3)])
        weight = np.prod(np.where(offset == 1, fade, 1.0 - fade), axis=1)
        total += weight * _lattice_values(cell + offset, key)
    return total * (PERLIN_STD / _VALUE_NOISE_STD)


def _lattice_values(cells: np.ndarray, key: np.uint64) -> np.ndarray:
    """Uniform values in [-1, 1) at integer lattice points (N, 3), a hash (splitmix64's finaliser) of point and key."""
    cells = cells.astype(np.uint64)  # negative coordinates wrap, which a hash does not mind
    h = (cells[:, 0] * np.uint64(0x9E3779B97F4A7C15)) ^ (cells[:, 1] * np.uint64(0xC2B2AE3D27D4EB4F)) \
        ^ (cells[:, 2] * np.uint64(0x165667B19E3779F9)) ^ np.uint64(key)
    for multiplier in (np.uint64(0xBF58476D1CE4E5B9), np.uint64(0x94D049BB133111EB)):
        h = (h ^ (h >> np.uint64(30))) * multiplier
    h = h ^ (h >> np.uint64(31))
    return (h >> np.uint64(11)).astype(np.float64) * 2.0**-52 - 1.0


def _value_noise_std() -> float:
    """Spread of the unscaled value noise: lattice values of variance 1/3, each axis's quintic
    weights shrinking it by the mean of (1 - w)² + w² over the cell."""
    t = (np.arange(100_000) + 0.5) / 100_000
    w = t * t * t * (t * (6.0 * t - 15.0) + 10.0)
    return float(np.sqrt(np.mean((1.0 - w) ** 2 + w**2) ** 3 / 3.0))


_VALUE_NOISE_STD = _value_noise_std()


def srgb_bytes(linear: np.ndarray) -> np.ndarray:
    """Blender's scene-linear RGB (N, 3), 0-1, as opaque sRGB RGBA (N, 4) uint8."""
    linear = np.clip(np.asarray(linear, float), 0.0, 1.0)
    srgb = np.where(linear <= 0.0031308, 12.92 * linear, 1.055 * linear ** (1.0 / 2.4) - 0.055)
    rgb = np.round(255.0 * srgb).astype(np.uint8)
    return np.concatenate([rgb, np.full((len(rgb), 1), 255, np.uint8)], axis=1)


if __name__ == "__main__":
    main(sys.argv[1], int(sys.argv[2]), Path(sys.argv[3]))
