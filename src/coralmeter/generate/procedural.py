"""Procedural corals: seven growth forms as implicit fields, watertight by construction.

Each form draws its parameters, lays out primitives in colony units (about 1 across, base at
z = 0) — branch tubes grown by ``skeleton.grow``, or analytic solids for domes, plates and
leaves — and a displacement for the surface detail that dominates a real colony's area
(corallite pits, radial corallites, meandering grooves, knobs). ``realise`` samples the field
on a grid fitted to the colony, cuts a flat attachment at z = 0, and meshes it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.generate.base import Coral
from coralmeter.generate.colour import PALETTES, vertex_colours
from coralmeter.generate.field import Distance, Field, Grid, WaveNoise
from coralmeter.generate.geometry import normalise
from coralmeter.generate.skeleton import Growth, grow

Tube = tuple[np.ndarray, np.ndarray]
Displacement = Callable[[np.ndarray], np.ndarray]

MIN_RADIUS = 0.013
"""Thinnest branch, in colony units: 1.7 cells at the default resolution, so tubes stay connected."""


@dataclass
class Plan:
    """The primitives of one colony, in colony units, before sampling."""

    tubes: list[Tube] = field(default_factory=list)
    """Branch polylines (centres (M, 3), radii (M,))."""
    solids: list[tuple[np.ndarray, np.ndarray, Distance]] = field(default_factory=list)
    """Analytic solids: (lower corner, upper corner, signed distance)."""
    detail: Displacement | None = None
    """Surface displacement of points (N, 3); positive carves in."""
    amplitude: float = 0.0
    """Bound on |detail|."""
    blend: float = 0.02
    """Fillet size where primitives meet."""

    def bounds(self) -> tuple[np.ndarray, np.ndarray]:
        corners = [(c.min(0) - r.max(), c.max(0) + r.max()) for c, r in self.tubes]
        corners += [(lower, upper) for lower, upper, _ in self.solids]
        lower = np.min([c[0] for c in corners], axis=0) - self.amplitude
        upper = np.max([c[1] for c in corners], axis=0) + self.amplitude
        lower[2] = 0.0
        return lower, upper


def realise(plan: Plan, resolution: int) -> Field:
    """Sample ``plan`` on a grid of ``resolution`` cells along its longest side; flat base at z = 0."""
    grid = Grid.around(*plan.bounds(), resolution)
    result = Field(grid, plan.blend, plan.amplitude)
    for lower, upper, distance in plan.solids:
        result.union(lower, upper, distance)
    for centres, radii in plan.tubes:
        result.union_tube(centres, radii)
    if plan.detail is not None:
        result.displace(plan.detail)
    result.intersect(lambda x, y, z: -z)
    return result


def fit_tubes(tubes: list[Tube], size: float = 1.0) -> list[Tube]:
    """Scale grown tubes about the origin (where the base pad goes) so their longest extent is ``size``.

    Tubes thinner than ``MIN_RADIUS`` after scaling are thickened to it.
    """
    lower = np.min([c.min(0) - r.max() for c, r in tubes], axis=0)
    upper = np.max([c.max(0) + r.max() for c, r in tubes], axis=0)
    scale = size / float((upper - lower).max())
    return [(c * scale, np.maximum(r * scale, MIN_RADIUS)) for c, r in tubes]


def ellipsoid(centre: np.ndarray, axes: np.ndarray, exponent: float = 2.0) -> tuple[np.ndarray, np.ndarray, Distance]:
    """A superellipsoid solid; its distance is scaled by the shortest semi-axis (≈ Euclidean near it)."""
    centre, axes = np.asarray(centre, float), np.asarray(axes, float)

    def distance(x, y, z):
        rho = (np.abs((x - centre[0]) / axes[0]) ** exponent + np.abs((y - centre[1]) / axes[1]) ** exponent
               + np.abs((z - centre[2]) / axes[2]) ** exponent) ** (1.0 / exponent)
        return (rho - 1.0) * axes.min()

    return centre - axes, centre + axes, distance


def base_pad(rng: np.random.Generator, radius: float, height: float) -> tuple[np.ndarray, np.ndarray, Distance]:
    """The encrusting foot by which a colony holds on to the substrate."""
    axes = np.array([radius * rng.uniform(0.8, 1.2), radius * rng.uniform(0.8, 1.2), height])
    return ellipsoid(np.zeros(3), axes)


class Detail:
    """A sum of displacement layers, each bounded, so that their total bound is known."""

    def __init__(self) -> None:
        self.layers: list[Displacement] = []
        self.amplitude = 0.0

    def add(self, amplitude: float, layer: Callable[[np.ndarray], np.ndarray]) -> None:
        """Add ``amplitude * layer(points)``; ``layer`` returns values in [-1, 1]."""
        self.layers.append(lambda points, a=amplitude, f=layer: a * f(points))
        self.amplitude += amplitude

    def bumps(self, rng: np.random.Generator, amplitude: float, wavelength: float) -> None:
        """Knobs and swellings (signed smooth noise)."""
        noise = WaveNoise(rng, wavelength, waves=16, spread=0.5)
        self.add(amplitude, lambda p: np.tanh(0.6 * noise(p)))

    def spots(self, rng: np.random.Generator, amplitude: float, spacing: float, coverage: float) -> None:
        """Evenly spaced round spots: pits for amplitude > 0, corallite bumps (verrucae) for < 0.

        Args:
            spacing: distance between spot centres.
            coverage: threshold of the unit-variance noise above which a spot is (about 1 to 2).
        """
        noise = WaveNoise(rng, spacing, waves=24)
        self.add(abs(amplitude), lambda p: np.sign(amplitude) * _smoothstep(coverage, coverage + 0.8, noise(p)))

    def grooves(self, rng: np.random.Generator, depth: float, wavelength: float, width: float) -> None:
        """Meandering valleys between ridges, as on brain corals (zero set of a one-wavelength noise)."""
        noise = WaveNoise(rng, wavelength, waves=32)
        self.add(depth, lambda p: 2.0 * np.exp(-((noise(p) / width) ** 2)) - 1.0)

    def __call__(self, points: np.ndarray) -> np.ndarray:
        return sum(layer(points) for layer in self.layers)

    def into(self, plan: Plan) -> Plan:
        plan.detail, plan.amplitude = self, self.amplitude
        return plan


def branching(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Arborescent staghorn (Acropora cervicornis-like): long, open, tapering cylindrical branches."""
    params = {
        "trunks": int(rng.integers(1, 4)),
        "radius": rng.uniform(0.035, 0.06),
        "internode": rng.uniform(0.14, 0.26),
        "branch_angle": rng.uniform(0.45, 0.95),
        "taper": rng.uniform(0.02, 0.07),
        "bending": rng.uniform(0.04, 0.14),
        "tropism": rng.uniform(0.03, 0.14),
        "orders": int(rng.integers(3, 6)),
        "corallite_spacing": rng.uniform(0.035, 0.055),
    }
    growth = Growth(radius=params["radius"], internode=params["internode"], internode_decay=0.9, step=0.04,
                    taper=params["taper"], branch_angle=params["branch_angle"], child_ratio=rng.uniform(0.7, 0.85),
                    tropism=params["tropism"], wander=params["bending"], max_order=params["orders"],
                    min_radius=0.01, monopodial=True, max_tubes=150 // params["trunks"])
    tubes = _trunks(rng, params["trunks"], growth, tilt=0.6)
    plan = Plan(tubes=fit_tubes(tubes), blend=0.02)
    plan.solids.append(base_pad(rng, rng.uniform(0.06, 0.14), 0.03))
    detail = Detail()
    detail.spots(rng, -0.009, params["corallite_spacing"], 1.0)
    detail.spots(rng, 0.004, 0.025, 1.2)
    detail.bumps(rng, 0.004, 0.15)
    return detail.into(plan), params


def corymbose(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Corymbose bush (Pocillopora-like): dense, short, forking branches, flat-topped, with warts."""
    params = {
        "trunks": int(rng.integers(1, 4)),
        "radius": rng.uniform(0.03, 0.05),
        "internode": rng.uniform(0.08, 0.14),
        "branch_angle": rng.uniform(0.6, 1.0),
        "tropism": rng.uniform(0.05, 0.15),
        "spreading": rng.uniform(0.03, 0.1),
        "bending": rng.uniform(0.03, 0.08),
        "orders": int(rng.integers(5, 7)),
        "verruca_height": rng.uniform(0.006, 0.014),
    }
    growth = Growth(radius=params["radius"], internode=params["internode"], internode_decay=rng.uniform(0.85, 0.95),
                    step=0.03, taper=0.0, branch_angle=params["branch_angle"],
                    child_ratio=rng.uniform(0.85, 0.92), tropism=params["tropism"], wander=params["bending"],
                    max_order=params["orders"], min_radius=0.02, spreading=params["spreading"],
                    max_tubes=200 // params["trunks"])
    tubes = _trunks(rng, params["trunks"], growth, tilt=0.5, spread=0.05)
    plan = Plan(tubes=fit_tubes(tubes), blend=0.02)
    plan.solids.append(base_pad(rng, rng.uniform(0.08, 0.16), 0.04))
    detail = Detail()
    detail.spots(rng, -params["verruca_height"], rng.uniform(0.05, 0.08), 0.9)
    detail.spots(rng, 0.004, 0.022, 1.2)
    detail.bumps(rng, 0.003, 0.1)
    return detail.into(plan), params


def fan(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Sea fan (gorgonian-like): a planar, reticulate net of thin branches on a short stalk."""
    params = {
        "radius": rng.uniform(0.014, 0.028),
        "internode": rng.uniform(0.07, 0.14),
        "branch_angle": rng.uniform(0.6, 1.1),
        "spreading": rng.uniform(0.1, 0.3),
        "bending": rng.uniform(0.05, 0.15),
        "orders": int(rng.integers(4, 9)),
        "anastomosis": rng.uniform(0.0, 0.8),
        "curvature": rng.uniform(-0.3, 0.3),
    }
    growth = Growth(radius=params["radius"], internode=params["internode"], internode_decay=rng.uniform(0.88, 0.97),
                    step=0.025, taper=0.01, branch_angle=params["branch_angle"], child_ratio=0.85,
                    tropism=rng.uniform(0.0, 0.05), wander=params["bending"], max_order=params["orders"],
                    min_radius=0.006, spreading=params["spreading"], monopodial=bool(rng.random() < 0.4),
                    plane_normal=np.array([0.0, 1.0, 0.0]),
                    max_tubes=260)
    tubes = fit_tubes(grow(rng, np.zeros(3), np.array([0.0, 0.0, 1.0]), growth))
    tubes += _anastomoses(rng, tubes, params["anastomosis"])
    wave = rng.uniform(0.0, 2.0 * np.pi)
    for centres, _ in tubes:
        # A fan is not flat: it cups and undulates, which the growth plane alone would not give.
        centres[:, 1] += params["curvature"] * centres[:, 0] ** 2 + 0.03 * np.sin(4.0 * centres[:, 2] + wave)
    plan = Plan(tubes=tubes, blend=0.012)
    plan.solids.append(base_pad(rng, rng.uniform(0.04, 0.08), 0.025))
    detail = Detail()
    detail.spots(rng, 0.003, 0.024, 1.2)
    detail.bumps(rng, 0.002, 0.08)
    return detail.into(plan), params


def columnar(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Columnar / digitate (Porites cylindrica-like): thick upright fingers on an encrusting base, pitted."""
    params = {
        "columns": int(rng.integers(3, 15)),
        "radius": rng.uniform(0.04, 0.09),
        "height": rng.uniform(0.3, 1.0),
        "fork_probability": rng.uniform(0.0, 0.5),
        "base_radius": rng.uniform(0.25, 0.5),
        "pit_spacing": rng.uniform(0.022, 0.035),
    }
    tubes: list[Tube] = []
    for position in _scatter(rng, params["columns"], params["base_radius"] * 0.8, 1.6 * params["radius"]):
        radius = params["radius"] * rng.uniform(0.8, 1.2)
        height = params["height"] * rng.uniform(0.6, 1.3)
        forks = int(rng.random() < params["fork_probability"])
        growth = Growth(radius=radius, internode=height / (1.0 + 0.6 * forks), internode_decay=0.6, step=0.04,
                        taper=rng.uniform(-0.04, 0.04), branch_angle=rng.uniform(0.3, 0.6), child_ratio=0.85,
                        tropism=0.1, wander=rng.uniform(0.01, 0.05), max_order=forks, min_radius=0.02)
        heading = np.array([rng.normal(0, 0.15), rng.normal(0, 0.15), 1.0])
        tubes += grow(rng, np.array([position[0], position[1], 0.02]), heading, growth)
    base_height = rng.uniform(0.05, 0.12)
    extent = max(float(np.ptp(np.concatenate([c for c, _ in tubes]), axis=0).max()), 2.0 * params["base_radius"])
    scale = 1.0 / extent
    plan = Plan(tubes=[(c * scale, np.maximum(r * scale, MIN_RADIUS)) for c, r in tubes], blend=0.03)
    plan.solids.append(base_pad(rng, params["base_radius"] * scale, base_height * scale))
    detail = Detail()
    detail.spots(rng, 0.007, params["pit_spacing"], 0.8)
    detail.bumps(rng, 0.008, 0.12)
    return detail.into(plan), params


def tabular(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Tabular / plate (Acropora hyacinthus-like): a horizontal ridged table on a stalk, with upright branchlets."""
    params = {
        "stalk_height": rng.uniform(0.12, 0.3),
        "stalk_radius": rng.uniform(0.05, 0.09),
        "thickness": rng.uniform(0.03, 0.06),
        "dish": rng.uniform(-0.1, 0.3),
        "porosity": rng.uniform(0.0, 1.0),
        "branchlets": int(rng.integers(20, 160)),
        "ridges": int(rng.integers(30, 70)),
    }
    radius = 0.5
    lobes = [(k, rng.uniform(0.0, 0.06), rng.uniform(0.0, 2.0 * np.pi)) for k in range(2, 6)]
    height, thickness, dish = params["stalk_height"], params["thickness"], params["dish"]
    holes = WaveNoise(rng, rng.uniform(0.06, 0.1), waves=24, planar=True)
    hole_threshold = 2.6 - 1.4 * params["porosity"]
    ridge_phase = WaveNoise(rng, 0.2, waves=8, planar=True)

    def outline(theta):
        return radius * (1.0 + sum(a * np.cos(k * theta + phase) for k, a, phase in lobes))

    def plate(x, y, z):
        # Porosity and ridges are the same through the plate's thickness: evaluate them in 2D.
        r = np.sqrt(x * x + y * y)
        theta = np.arctan2(y, x)
        edge = outline(theta)
        points = np.stack(np.broadcast_arrays(x, y, np.zeros_like(y)), -1)[:, :, 0].reshape(-1, 3)
        ridge = 0.5 + 0.5 * np.cos(params["ridges"] * theta + 2.0 * ridge_phase(points).reshape(r.shape))
        half = 0.5 * thickness * (1.0 - 0.5 * np.clip(r / edge, 0, 1)) * (0.75 + 0.25 * ridge)
        slab = np.abs(z - height - dish * r * r) - half
        hole = (holes(points).reshape(r.shape) - hole_threshold) * 0.02
        return np.maximum(np.maximum(slab, r - edge), np.where(r > 0.25 * radius, hole, -1.0))

    reach = radius * 1.3
    plan = Plan(blend=0.03)
    plan.solids.append((np.array([-reach, -reach, height - thickness]),
                        np.array([reach, reach, height + max(dish, 0.0) * reach**2 + thickness]), plate))
    stalk = np.array([[0.0, 0.0, 0.0], [rng.normal(0, 0.02), rng.normal(0, 0.02), height]])
    plan.tubes.append((stalk, params["stalk_radius"] * np.array([1.0, 1.6])))
    for x, y in _scatter(rng, params["branchlets"], 0.9 * radius, 0.035):
        r = np.hypot(x, y)
        if r > 0.92 * outline(np.arctan2(y, x)):
            continue
        z = height + dish * r * r
        length = rng.uniform(0.02, 0.07)
        tip = np.array([x + rng.normal(0, 0.01), y + rng.normal(0, 0.01), z + 0.5 * thickness + length])
        plan.tubes.append((np.array([[x, y, z], tip]), np.array([rng.uniform(0.014, 0.022), MIN_RADIUS])))
    plan.solids.append(base_pad(rng, rng.uniform(0.08, 0.15), 0.03))
    detail = Detail()
    detail.spots(rng, -0.004, 0.03, 1.1)
    detail.spots(rng, 0.003, 0.022, 1.2)
    detail.bumps(rng, 0.004, 0.2)
    return detail.into(plan), params


def massive(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Massive brain coral (Diploria / Platygyra-like): a lobed dome covered in meandering grooves."""
    params = {
        "width_ratio": rng.uniform(0.7, 1.0),
        "height_ratio": rng.uniform(0.35, 0.8),
        "flatness": rng.uniform(2.0, 3.2),
        "lobes": rng.uniform(0.0, 0.08),
        "groove_wavelength": rng.uniform(0.06, 0.11),
        "groove_depth": rng.uniform(0.01, 0.03),
        "groove_width": rng.uniform(0.35, 0.7),
    }
    axes = 0.5 * np.array([1.0, params["width_ratio"], 2.0 * params["height_ratio"]])
    centre = np.array([0.0, 0.0, -0.15 * axes[2]])
    lower, upper, dome = ellipsoid(centre, axes, params["flatness"])
    lobe_noise = WaveNoise(rng, 0.5, waves=8, spread=0.3)

    def lobed(x, y, z):
        distance = dome(x, y, z)
        points = np.stack(np.broadcast_arrays(x, y, z), -1).reshape(-1, 3)
        return distance + params["lobes"] * lobe_noise(points).reshape(distance.shape)

    reach = params["lobes"] * 3.0
    plan = Plan(solids=[(lower - reach, upper + reach, lobed)], blend=0.02)
    detail = Detail()
    detail.grooves(rng, params["groove_depth"], params["groove_wavelength"], params["groove_width"])
    detail.spots(rng, 0.003, 0.022, 1.0)
    detail.bumps(rng, 0.003, 0.2)
    return detail.into(plan), params


def foliose(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Foliose / encrusting (Turbinaria / Montipora-like): whorls of thin, curled, frilled leaves."""
    params = {
        "leaves": int(rng.integers(3, 10)),
        "tilt": rng.uniform(0.2, 1.2),
        "length": rng.uniform(0.35, 0.6),
        "width": rng.uniform(0.15, 0.35),
        "thickness": rng.uniform(0.022, 0.038),
        "curl": rng.uniform(-0.8, 0.8),
        "frill": rng.uniform(0.0, 0.04),
    }
    plan = Plan(blend=0.03)
    start = rng.uniform(0.0, 2.0 * np.pi)
    for leaf in range(params["leaves"]):
        azimuth = start + 2.0 * np.pi * (leaf + rng.uniform(-0.3, 0.3)) / params["leaves"]
        tilt = np.clip(params["tilt"] + rng.normal(0, 0.2), 0.05, 1.45)
        plan.solids.append(_leaf(rng, azimuth, tilt, params))
    plan.solids.append(base_pad(rng, rng.uniform(0.08, 0.16), 0.04))
    detail = Detail()
    detail.spots(rng, 0.005, rng.uniform(0.025, 0.04), 1.0)
    detail.bumps(rng, 0.003, 0.15)
    return detail.into(plan), params


MORPHOLOGIES: dict[str, Callable[[np.random.Generator], tuple[Plan, dict[str, Any]]]] = {
    "branching": branching,
    "corymbose": corymbose,
    "tabular": tabular,
    "massive": massive,
    "columnar": columnar,
    "foliose": foliose,
    "fan": fan,
}
"""Growth form name -> builder of its plan and drawn parameters."""


def build_coral(seed: int, morphology: str, resolution: int = 128) -> Coral:
    """Generate one coral: watertight, normalised (bbox centred, longest side 1), vertex-coloured.

    Args:
        seed: any non-negative integer; the same seed, form and resolution give the same mesh.
        morphology: a key of ``MORPHOLOGIES``.
        resolution: grid cells along the colony's longest side.

    Raises:
        CoralmeterError: for an unknown morphology or a resolution below 16.
    """
    if morphology not in MORPHOLOGIES:
        raise CoralmeterError(f"unknown morphology {morphology!r}: choose from {', '.join(MORPHOLOGIES)}")
    if resolution < 16:
        raise CoralmeterError(f"resolution must be at least 16 cells, got {resolution}")
    rng = np.random.default_rng(seed)
    plan, params = MORPHOLOGIES[morphology](rng)
    palette = str(rng.choice(list(PALETTES)))
    field_ = realise(plan, resolution)
    mesh = field_.mesh()
    mesh.visual.vertex_colors = vertex_colours(rng, mesh.vertices, field_, palette)
    params = {key: (value.item() if isinstance(value, np.generic) else value) for key, value in params.items()}
    return Coral(normalise(mesh), morphology, seed, {**params, "palette": palette, "resolution": resolution})


class ProceduralGenerator:
    """The ``procedural`` backend (the default)."""

    name = "procedural"
    morphologies = tuple(MORPHOLOGIES)

    def generate(self, seed: int, morphology: str, resolution: int) -> Coral:
        return build_coral(seed, morphology, resolution)


def _trunks(rng: np.random.Generator, count: int, growth: Growth, tilt: float, spread: float = 0.05) -> list[Tube]:
    """Grow ``count`` branch systems from near the centre of the base, leaning out by up to ``tilt`` rad."""
    tubes: list[Tube] = []
    for _ in range(count):
        lean, azimuth = rng.uniform(0.0, tilt), rng.uniform(0.0, 2.0 * np.pi)
        heading = np.array([np.sin(lean) * np.cos(azimuth), np.sin(lean) * np.sin(azimuth), np.cos(lean)])
        start = np.array([rng.normal(0, spread), rng.normal(0, spread), 0.0])
        tubes += grow(rng, start, heading, growth)
    return tubes


def _scatter(rng: np.random.Generator, count: int, radius: float, spacing: float) -> list[np.ndarray]:
    """Up to ``count`` points in a disc of ``radius``, at least ``spacing`` apart (dart throwing)."""
    points: list[np.ndarray] = []
    for _ in range(30 * count):
        if len(points) == count:
            break
        candidate = radius * np.sqrt(rng.random()) * np.array([np.cos(a := rng.uniform(0, 2 * np.pi)), np.sin(a)])
        if all(np.linalg.norm(candidate - p) >= spacing for p in points):
            points.append(candidate)
    return points


def _anastomoses(rng: np.random.Generator, tubes: list[Tube], probability: float) -> list[Tube]:
    """Bridges from branch tips to the nearest other branch: the meshwork of a sea fan."""
    centres = np.concatenate([c for c, _ in tubes])
    owner = np.concatenate([np.full(len(c), i) for i, (c, _) in enumerate(tubes)])
    tree = cKDTree(centres)
    bridges: list[Tube] = []
    for index, (tube_centres, radii) in enumerate(tubes):
        if rng.random() >= probability:
            continue
        tip = tube_centres[-1]
        neighbours = tree.query_ball_point(tip, 0.09)
        others = [n for n in neighbours if owner[n] != index and np.linalg.norm(centres[n] - tip) > 0.03]
        if others:
            target = centres[min(others, key=lambda n: np.linalg.norm(centres[n] - tip))]
            bridges.append((np.array([tip, target]), np.full(2, max(radii[-1], MIN_RADIUS))))
    return bridges


def _leaf(rng: np.random.Generator, azimuth: float, tilt: float, params: dict[str, Any]) -> tuple[np.ndarray, np.ndarray, Distance]:
    """One thin, curled, frilled leaf growing out of the base at ``azimuth``, ``tilt`` rad from vertical."""
    out = np.array([np.cos(azimuth), np.sin(azimuth), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    along = np.cos(tilt) * up + np.sin(tilt) * out
    across = np.cross(up, out)
    normal = np.cross(along, across)
    origin = 0.05 * out + np.array([0.0, 0.0, rng.uniform(0.0, 0.08)])
    length = params["length"] * rng.uniform(0.8, 1.2)
    width = params["width"] * rng.uniform(0.8, 1.2)
    thickness, curl = params["thickness"], params["curl"] * rng.uniform(0.7, 1.3)
    cup = rng.uniform(-1.5, 1.5)
    frill, frequency, phase = params["frill"], rng.uniform(8.0, 20.0), rng.uniform(0, 2 * np.pi)
    margin_frequency, margin_phase = rng.uniform(6.0, 14.0), rng.uniform(0, 2 * np.pi)

    def distance(x, y, z):
        px, py, pz = x - origin[0], y - origin[1], z - origin[2]
        s = px * along[0] + py * along[1] + pz * along[2]
        t = px * across[0] + py * across[1] + pz * across[2]
        q = px * normal[0] + py * normal[1] + pz * normal[2]
        u = np.clip(s / length, 0.0, 1.0)
        middle = curl * s * s + cup * t * t + frill * u * u * np.sin(frequency * t + phase)
        half_width = width * (0.25 + 0.75 * np.sqrt(u))
        edge = length * (1.0 + 0.08 * np.sin(margin_frequency * t + margin_phase))
        sheet = np.abs(q - middle) - 0.5 * thickness * (1.0 - 0.4 * u)
        return np.maximum(np.maximum(sheet, np.abs(t) - half_width), np.maximum(-s, s - edge))

    # The leaf's box, from its mid-surface sampled over the (s, t) domain.
    s, t = (a.ravel() for a in np.meshgrid(np.linspace(0, 1.1 * length, 12), np.linspace(-width, width, 12)))
    middle = curl * s * s + cup * t * t
    surface = origin + s[:, None] * along + t[:, None] * across + middle[:, None] * normal
    reach = frill + thickness
    return surface.min(0) - reach, surface.max(0) + reach, distance


def _smoothstep(lower: float, upper: float, value: np.ndarray) -> np.ndarray:
    t = np.clip((value - lower) / (upper - lower), 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)
