"""Procedural corals: twelve growth forms as implicit fields, watertight by construction.

Each form draws its parameters, lays out primitives in colony units (about 1 across, base at
z = 0) — branch tubes grown by ``skeleton.grow``, or analytic solids for domes, plates, leaves,
hollow tubes, flattened blades and crusts — and a displacement for the surface detail that
dominates a real colony's area (corallite pits, radial corallites, meandering grooves and
valleys, knobs). ``realise`` samples the field on a grid fitted to the colony, cuts a flat
attachment at z = 0, and meshes it.

The last five forms (tubular, meandroid, laminar, palmate, encrusting) were added for the shapes
of Infinigen's tube, brain, leather and elkhorn corals and of crusts. They come after the
original seven in ``MORPHOLOGIES``, whose order datasets cycle through: a dataset generated
with the default forms before they were added is rebuilt by naming the seven
(``--morphologies branching corymbose tabular massive columnar foliose fan``; its dataset.json
lists them), and every original form gives the same mesh for a seed as before.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Callable

import numpy as np
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.generate.base import Coral
from coralmeter.generate.colour import PALETTES, vertex_colours
from coralmeter.generate.field import Distance, Field, Grid, WaveNoise, cone_distance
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
    hollows: list[np.ndarray] = field(default_factory=list)
    """Paths (K, 3) through open cavities of the colony, from deep inside to out of the opening, for checks."""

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

    def swellings(self, rng: np.random.Generator, amplitude: float, wavelength: float) -> None:
        """Knobs that only add material, so that thin walls and plates are never thinned by them."""
        noise = WaveNoise(rng, wavelength, waves=16, spread=0.5)
        self.add(amplitude, lambda p: -0.5 * (1.0 + np.tanh(0.8 * noise(p))))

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


def tubular(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Tube / vase sponge-like colony: a cluster of hollow, open-topped tubes, flaring or bent, from one base."""
    params = {
        "tubes": int(rng.integers(1, 7)),
        "radius": rng.uniform(0.06, 0.13),
        "height": rng.uniform(0.5, 1.0),
        "flare": rng.uniform(0.0, 0.9),
        "wall": rng.uniform(0.02, 0.06),
        "depth": rng.uniform(0.7, 0.92),
        "lean": rng.uniform(0.05, 0.55),
        "bending": rng.uniform(0.0, 0.05),
    }
    count = params["tubes"]
    radius = params["radius"] * (1.5 if count <= 2 else 1.0)
    tubes: list[Tube] = []
    for position in _scatter(rng, count, radius * (0.3 + 0.7 * np.sqrt(count - 1)), 1.8 * radius):
        r0 = radius * rng.uniform(0.75, 1.25)
        length = params["height"] * rng.uniform(0.55, 1.0)
        r1 = r0 * (1.0 + params["flare"] * rng.uniform(0.5, 1.2))
        outward = np.arctan2(position[1], position[0]) if np.hypot(*position) > 0.2 * radius else rng.uniform(0, 2 * np.pi)
        azimuth, lean = outward + rng.normal(0.0, 0.3), params["lean"] * rng.uniform(0.4, 1.2)
        heading = np.array([np.sin(lean) * np.cos(azimuth), np.sin(lean) * np.sin(azimuth), np.cos(lean)])
        growth = Growth(radius=r0, internode=length, internode_decay=1.0, step=length / 10.0, taper=-(r1 - r0) / length,
                        branch_angle=0.0, child_ratio=1.0, tropism=rng.uniform(-0.02, 0.05), wander=params["bending"],
                        max_order=0, min_radius=r0)
        tubes += grow(rng, np.array([position[0], position[1], 0.0]), heading, growth)
    plan = Plan(blend=0.02)
    for centres, radii in fit_tubes(tubes):
        wall = float(np.clip(params["wall"] * rng.uniform(0.85, 1.15), 0.018, 0.5 * radii.min()))
        solid, hollow = _hollow_tube(centres, radii, wall, params["depth"])
        plan.solids.append(solid)
        plan.hollows.append(hollow)
    plan.solids.append(base_pad(rng, rng.uniform(0.1, 0.2), 0.03))
    detail = Detail()
    detail.spots(rng, -0.005, rng.uniform(0.03, 0.05), 1.0)
    detail.spots(rng, 0.002, 0.02, 1.2)
    detail.swellings(rng, 0.004, rng.uniform(0.1, 0.2))
    return detail.into(plan), params


def meandroid(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Meandroid brain coral (Platygyra / Leptoria-like): a dome or a few lobes cut by deep, narrow meandering valleys."""
    params = {
        "lobes": int(rng.integers(1, 5)),
        "width_ratio": rng.uniform(0.7, 1.0),
        "height_ratio": rng.uniform(0.5, 1.1),
        "flatness": rng.uniform(2.0, 3.0),
        "valley_wavelength": rng.uniform(0.075, 0.12),
        "valley_width": rng.uniform(0.25, 0.4),
    }
    params["valley_depth"] = float(np.clip(params["valley_wavelength"] * rng.uniform(0.6, 1.0), 0.04, 0.12))
    main = 0.5 * np.array([1.0, params["width_ratio"], 2.0 * params["height_ratio"]])
    domes = [(np.array([0.0, 0.0, -0.15 * main[2]]), main)]
    for _ in range(params["lobes"] - 1):
        axes = main * rng.uniform(0.35, 0.65) * np.array([1.0, 1.0, rng.uniform(0.8, 1.3)])
        azimuth, reach = rng.uniform(0.0, 2.0 * np.pi), rng.uniform(0.8, 1.2)
        offset = reach * np.array([main[0] * np.cos(azimuth), main[1] * np.sin(azimuth), 0.0])
        domes.append((offset + np.array([0.0, 0.0, -rng.uniform(0.1, 0.4) * axes[2]]), axes))
    lower = np.min([c - a for c, a in domes], axis=0)
    upper = np.max([c + a for c, a in domes], axis=0)
    lower[2] = 0.0
    scale = 1.0 / float((upper - lower).max())
    plan = Plan(blend=0.08)
    for centre, axes in domes:
        plan.solids.append(ellipsoid(centre * scale, axes * scale, params["flatness"] * rng.uniform(0.9, 1.1)))
    detail = Detail()
    # Grooves carve in by their depth and raise the ridges by as much: crest to floor is twice it.
    detail.grooves(rng, 0.5 * params["valley_depth"], params["valley_wavelength"], params["valley_width"])
    detail.bumps(rng, 0.003, 0.2)
    return detail.into(plan), params


def laminar(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Laminar / leather coral (Pavona cactus / Sarcophyton-like): thin upright wavy plates fused at the base."""
    params = {
        "plates": int(rng.integers(1, 6)),
        "thickness": rng.uniform(0.016, 0.03),
        "spread": rng.uniform(0.6, 1.3),
        "lobes": rng.uniform(0.03, 0.1),
        "ruffle": rng.uniform(0.03, 0.12),
        "curvature": rng.uniform(-0.8, 0.8),
        "lean": rng.uniform(0.0, 0.3),
    }
    start = rng.uniform(0.0, np.pi)
    plates = [_plate_shape(rng, start + np.pi * (k + rng.uniform(-0.3, 0.3)) / params["plates"], params)
              for k in range(params["plates"])]
    surface = np.concatenate([_plate_surface(plate) for plate in plates])
    surface = surface[surface[:, 2] >= 0.0]
    scale = 1.0 / float(np.ptp(surface, axis=0).max())
    plan = Plan(blend=0.03)
    for plate in plates:
        plan.solids.append(_scaled(_plate(plate, params["thickness"] / scale), scale))
    plan.solids.append(base_pad(rng, rng.uniform(0.1, 0.16), 0.03))
    detail = Detail()
    detail.spots(rng, -0.003, rng.uniform(0.025, 0.04), 1.0)
    detail.swellings(rng, 0.002, 0.12)
    return detail.into(plan), params


def palmate(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Palmate elkhorn (Acropora palmata-like): a short trunk splitting into broad, flattened, forking knobby blades."""
    params = {
        "blades": int(rng.integers(4, 9)),
        "trunk_height": rng.uniform(0.05, 0.2),
        "trunk_radius": rng.uniform(0.04, 0.07),
        "width": rng.uniform(0.04, 0.07),
        "widening": rng.uniform(0.0, 0.2),
        "thickness": rng.uniform(0.02, 0.035),
        "elevation": rng.uniform(0.15, 0.9),
        "orders": int(rng.integers(2, 5)),
        "internode": rng.uniform(0.1, 0.2),
        "knob_height": rng.uniform(0.003, 0.008),
    }
    top = np.array([rng.normal(0, 0.02), rng.normal(0, 0.02), params["trunk_height"]])
    systems: list[tuple[list[Tube], np.ndarray]] = []
    start = rng.uniform(0.0, 2.0 * np.pi)
    for blade in range(params["blades"]):
        azimuth = start + 2.0 * np.pi * (blade + rng.uniform(-0.3, 0.3)) / params["blades"]
        elevation = np.clip(params["elevation"] + rng.normal(0, 0.2), 0.0, 1.35)
        heading = np.array([np.cos(elevation) * np.cos(azimuth), np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
        # The blade faces up (its thin direction is the vertical's part across the heading), twisted a little.
        face_up = _unit(np.array([0.0, 0.0, 1.0]) - np.sin(elevation) * heading)
        twist = rng.normal(0, 0.3)
        normal = _unit(np.cos(twist) * face_up + np.sin(twist) * np.cross(heading, face_up))
        growth = Growth(radius=params["width"] * rng.uniform(0.8, 1.2), internode=params["internode"],
                        internode_decay=rng.uniform(0.75, 0.9), step=0.03, taper=-params["widening"],
                        branch_angle=rng.uniform(0.6, 1.1), child_ratio=rng.uniform(0.65, 0.85),
                        tropism=rng.uniform(0.0, 0.06), wander=rng.uniform(0.01, 0.04), max_order=params["orders"],
                        min_radius=0.02, spreading=rng.uniform(0.0, 0.04), plane_normal=normal, max_tubes=40)
        systems.append((grow(rng, top + 0.5 * params["trunk_radius"] * heading, heading, growth), normal))
    trunk = (np.array([[0.0, 0.0, 0.0], top]), params["trunk_radius"] * np.array([1.5, 1.0]))
    everything = [trunk] + [tube for tubes, _ in systems for tube in tubes]
    lower = np.min([c.min(0) - r.max() for c, r in everything], axis=0)
    upper = np.max([c.max(0) + r.max() for c, r in everything], axis=0)
    lower[2] = 0.0
    scale = 1.0 / float((upper - lower).max())
    thickness, top = params["thickness"], top * scale
    plan = Plan(tubes=[(trunk[0] * scale, np.maximum(trunk[1] * scale, MIN_RADIUS))], blend=0.025)
    for tubes, normal in systems:
        starts = np.array([c[0] * scale for c, _ in tubes])
        pieces = []
        for centres, half_widths in tubes:
            centres, half_widths = centres * scale, half_widths * scale
            if np.linalg.norm(starts - centres[-1], axis=1).min() > 1e-6:  # a tip: round it off
                u = np.linspace(0.0, 1.0, len(centres))
                half_widths = half_widths * np.sqrt(np.clip(1.0 - ((u - 0.6) / 0.42).clip(0.0) ** 2, 0.1, 1.0))
            half_thickness = 0.5 * thickness * (1.0 + 0.5 * np.exp(-np.linalg.norm(centres - top, axis=1) / 0.1))
            for k in range(len(centres) - 1):
                pieces.append(_blade(centres[k], centres[k + 1], half_widths[k], half_widths[k + 1],
                                     half_thickness[k], half_thickness[k + 1], normal))
        plan.solids.append(_hard_union(pieces, margin=0.1))
    plan.solids.append(base_pad(rng, rng.uniform(0.08, 0.14), 0.03))
    detail = Detail()
    detail.spots(rng, -params["knob_height"], rng.uniform(0.035, 0.06), 0.9)
    detail.spots(rng, 0.002, 0.02, 1.2)
    detail.swellings(rng, 0.003, 0.1)
    return detail.into(plan), params


def encrusting(rng: np.random.Generator) -> tuple[Plan, dict[str, Any]]:
    """Encrusting (Montipora / Porites-like crust): a low, knobbly, irregularly lobed crust spread on the ground."""
    params = {
        "thickness": rng.uniform(0.03, 0.08),
        "mound": rng.uniform(0.0, 0.05),
        "lobes": rng.uniform(0.05, 0.2),
        "knob_height": rng.uniform(0.02, 0.06),
        "knob_spacing": rng.uniform(0.06, 0.14),
        "pit_spacing": rng.uniform(0.022, 0.035),
    }
    lobes = [(k, rng.uniform(0.0, params["lobes"]) / k ** 0.5, rng.uniform(0.0, 2.0 * np.pi)) for k in range(1, 9)]
    warp = WaveNoise(rng, rng.uniform(0.15, 0.3), waves=12, planar=True)
    knobs = WaveNoise(rng, params["knob_spacing"], waves=24, planar=True)
    radius = 0.5 / (1.0 + sum(a for _, a, _ in lobes))
    thickness, mound, knob = params["thickness"], params["mound"], params["knob_height"]

    def crust(x, y, z):
        # The outline and the top are the same at every height: evaluate them once on the xy grid.
        x2, y2 = np.broadcast_arrays(x[:, :, 0], y[:, :, 0])
        points = np.stack([x2, y2, np.zeros_like(x2)], -1).reshape(-1, 3)
        r, theta = np.hypot(x2, y2), np.arctan2(y2, x2)
        edge = radius * (1.0 + sum(a * np.cos(k * theta + phase) for k, a, phase in lobes))
        edge = edge * (1.0 + 0.12 * np.tanh(warp(points).reshape(r.shape)))
        inner = np.clip(1.0 - (r / edge) ** 2, 0.0, 1.0)
        height = thickness * (0.7 + 0.3 * inner) + mound * inner + knob * np.sqrt(inner) * _smoothstep(
            0.0, 1.2, knobs(points).reshape(r.shape))
        spacing = float(x.ravel()[1] - x.ravel()[0]) if x.size > 1 else 1.0
        slope = np.hypot(*np.gradient(height, spacing))
        top = ((z - height[:, :, None]) / np.sqrt(1.0 + slope * slope)[:, :, None])
        side = (r - edge)[:, :, None] * np.ones_like(z)
        outside = np.sqrt(np.maximum(top, 0.0) ** 2 + np.maximum(side, 0.0) ** 2)
        return (outside + np.minimum(np.maximum(top, side), 0.0)).astype(np.float32)

    reach = 0.5 * 1.12 + 0.01  # the largest margin radius
    top = thickness + mound + knob + 0.01
    plan = Plan(solids=[(np.array([-reach, -reach, -0.02]), np.array([reach, reach, top]), crust)], blend=0.02)
    detail = Detail()
    detail.spots(rng, 0.004, params["pit_spacing"], 0.9)
    detail.bumps(rng, 0.004, 0.12)
    return detail.into(plan), params


MORPHOLOGIES: dict[str, Callable[[np.random.Generator], tuple[Plan, dict[str, Any]]]] = {
    "branching": branching,
    "corymbose": corymbose,
    "tabular": tabular,
    "massive": massive,
    "columnar": columnar,
    "foliose": foliose,
    "fan": fan,
    "tubular": tubular,
    "meandroid": meandroid,
    "laminar": laminar,
    "palmate": palmate,
    "encrusting": encrusting,
}
"""Growth form name -> builder of its plan and drawn parameters."""

FIRST_FORMS: tuple[str, ...] = ("branching", "corymbose", "tabular", "massive", "columnar", "foliose", "fan")
"""The seven forms of coralmeter 0.1–0.6, in their order: what datasets made then with the default
mix hold (pass them as ``--morphologies`` to rebuild or extend one), and the demo's forms."""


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


def _unit(vector: np.ndarray) -> np.ndarray:
    return vector / max(float(np.linalg.norm(vector)), 1e-12)


def _hard_union(pieces: list[tuple[np.ndarray, np.ndarray, Distance]], margin: float) -> tuple[np.ndarray, np.ndarray, Distance]:
    """One solid of several pieces joined with a hard minimum (no fillet, no bulge where they overlap).

    Each piece is evaluated only on the voxels within ``margin`` of its box; elsewhere the
    distance is 1 instead of its true value (> ``margin``), which changes no surface as long as
    ``margin`` exceeds the plan's blend and detail amplitude.
    """
    lower = np.min([piece[0] for piece in pieces], axis=0)
    upper = np.max([piece[1] for piece in pieces], axis=0)

    def distance(x, y, z):
        out = np.ones(np.broadcast_shapes(x.shape, y.shape, z.shape), np.float32)
        axes = (x.ravel(), y.ravel(), z.ravel())
        for low, high, piece in pieces:
            cut = [slice(int(np.searchsorted(a, l - margin)), int(np.searchsorted(a, h + margin, side="right")))
                   for a, l, h in zip(axes, low, high)]
            if any(c.stop <= c.start for c in cut):
                continue
            block = tuple(cut)
            np.minimum(out[block], piece(x[cut[0]], y[:, cut[1]], z[:, :, cut[2]]), out=out[block])
        return out

    return lower, upper, distance


def _hollow_tube(centres: np.ndarray, radii: np.ndarray, wall: float, depth: float) -> tuple[tuple[np.ndarray, np.ndarray, Distance], np.ndarray]:
    """A tube with a ``wall``-thick skin around a cavity open at its top end, ``depth`` of its length deep.

    Returns the solid, and points along the axis from halfway down the cavity to just beyond its
    opening (all in the open cavity, about a cell apart: a path out of it).
    """
    lengths = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(centres, axis=0), axis=1))])
    inner = radii - wall
    floor = max((1.0 - depth) * lengths[-1], inner[0] + wall + 0.03)
    axis = [np.interp(floor, lengths, centres[:, k]) for k in range(3)]
    keep = lengths > floor
    tip_heading = _unit(centres[-1] - centres[-2])
    cavity = np.vstack([axis, centres[keep], centres[-1] + (radii[-1] + 0.05) * tip_heading])
    cavity_radii = np.concatenate([[np.interp(floor, lengths, inner)], inner[keep], [inner[-1]]])
    along = np.linspace(0.5 * (floor + lengths[-1]), lengths[-1], 20)
    beyond = np.linspace(0.0, 0.03, 4)[1:, None]
    hollow = np.vstack([np.stack([np.interp(along, lengths, centres[:, k]) for k in range(3)], axis=1),
                        centres[-1] + beyond * tip_heading])
    outer = [_cone(a, b, ra, rb) for a, b, ra, rb in zip(centres[:-1], centres[1:], radii[:-1], radii[1:])]
    hole = [_cone(a, b, ra, rb) for a, b, ra, rb in zip(cavity[:-1], cavity[1:], cavity_radii[:-1], cavity_radii[1:])]
    _, _, body = _hard_union(outer, margin=0.08)
    _, _, space = _hard_union(hole, margin=0.08)
    tip = centres[-1]

    def distance(x, y, z):
        top = (x - tip[0]) * tip_heading[0] + (y - tip[1]) * tip_heading[1] + (z - tip[2]) * tip_heading[2]
        return np.maximum(np.maximum(body(x, y, z), -space(x, y, z)), top)

    reach = radii.max()
    return (centres.min(0) - reach, centres.max(0) + reach, distance), hollow


def _cone(a: np.ndarray, b: np.ndarray, ra: float, rb: float) -> tuple[np.ndarray, np.ndarray, Distance]:
    """A segment of a tube as a solid (see ``field.cone_distance``)."""
    r = max(ra, rb)
    return np.minimum(a, b) - r, np.maximum(a, b) + r, lambda x, y, z: cone_distance(x, y, z, a, b, ra, rb)


def _blade(a: np.ndarray, b: np.ndarray, wa: float, wb: float, ta: float, tb: float,
           normal: np.ndarray) -> tuple[np.ndarray, np.ndarray, Distance]:
    """A flat segment of a blade from ``a`` to ``b``: half width ``wa`` → ``wb`` across, half thickness ``ta`` → ``tb``
    along ``normal``, its edges rounded (the points within the half thickness of a flat strip)."""
    axis = b - a
    length2 = max(float(axis @ axis), 1e-12)
    across = _unit(np.cross(axis, normal))

    def distance(x, y, z):
        px, py, pz = x - a[0], y - a[1], z - a[2]
        u = np.clip((px * axis[0] + py * axis[1] + pz * axis[2]) / length2, 0.0, 1.0)
        half = ta + u * (tb - ta)
        flat = np.maximum(wa + u * (wb - wa) - half, 0.0)
        v = np.clip(px * across[0] + py * across[1] + pz * across[2], -flat, flat)
        dx, dy, dz = px - u * axis[0] - v * across[0], py - u * axis[1] - v * across[1], pz - u * axis[2] - v * across[2]
        return np.sqrt(dx * dx + dy * dy + dz * dz) - half

    reach = max(wa, wb, ta, tb)
    return np.minimum(a, b) - reach, np.maximum(a, b) + reach, distance


def _plate_shape(rng: np.random.Generator, azimuth: float, params: dict[str, Any]) -> dict[str, Any]:
    """The drawn shape of one upright plate facing ``azimuth`` ± 90° (before the colony is fitted to size 1)."""
    sector = params["spread"] * rng.uniform(0.8, 1.2)
    radius = rng.uniform(0.8, 1.0) / max(2.0 * np.sin(min(sector, 0.5 * np.pi)), 1.0)
    return {
        "across": np.array([np.cos(azimuth), np.sin(azimuth), 0.0]),
        "normal": np.array([-np.sin(azimuth), np.cos(azimuth), 0.0]),
        "sector": sector,
        "radius": radius,
        "below": rng.uniform(0.08, 0.2) * radius,
        "origin": np.append(rng.normal(0.0, 0.05, size=2), 0.0),
        "lobes": [(k, rng.uniform(0.0, params["lobes"]), rng.uniform(0, 2 * np.pi)) for k in range(3, 13)],
        "ruffle": params["ruffle"] * rng.uniform(0.6, 1.4) * radius,
        "frequency": rng.uniform(5.0, 14.0),
        "phase": rng.uniform(0, 2 * np.pi),
        "curl": params["curvature"] * rng.uniform(0.5, 1.5),
        "lean": params["lean"] * rng.uniform(-1.0, 1.0),
    }


def _plate_frame(plate: dict[str, Any], s, h):
    """Of the plate's (across, up) coordinates: polar radius, angle, margin radius and mid-surface offset."""
    r = np.sqrt(s * s + h * h) + 1e-9
    theta = np.arctan2(s, h)
    sector, radius = plate["sector"], plate["radius"]
    rounding = np.cos(0.5 * np.pi * np.clip(theta / sector, -1.0, 1.0)) ** 0.35
    edge = radius * rounding * (1.0 + sum(a * np.cos(k * theta + p) for k, a, p in plate["lobes"]))
    wave = plate["ruffle"] * (r / radius) ** 2 * np.sin(plate["frequency"] * theta + plate["phase"])
    middle = plate["curl"] * s * s + plate["lean"] * h + wave
    return r, theta, edge, middle


def _plate_surface(plate: dict[str, Any]) -> np.ndarray:
    """Points of the plate's mid-surface (its margin included), to size the colony."""
    theta = np.linspace(-plate["sector"], plate["sector"], 41)
    s, h = np.sin(theta), np.cos(theta)
    _, _, edge, _ = _plate_frame(plate, s, h)
    fraction = np.linspace(0.0, 1.0, 8)[:, None]
    s, h = (fraction * edge * s).ravel(), (fraction * edge * h).ravel()
    _, _, _, middle = _plate_frame(plate, s, h)
    up = np.array([0.0, 0.0, 1.0])
    return (plate["origin"] + s[:, None] * plate["across"] + (h - plate["below"])[:, None] * up
            + middle[:, None] * plate["normal"])


def _plate(plate: dict[str, Any], thickness: float) -> tuple[np.ndarray, np.ndarray, Distance]:
    """One thin upright plate: a rounded, lobed, undulating fan-shaped sheet rising from the base."""
    across, normal, origin = plate["across"], plate["normal"], plate["origin"]
    curl, lean, ruffle, radius = plate["curl"], plate["lean"], plate["ruffle"], plate["radius"]
    frequency, phase = plate["frequency"], plate["phase"]

    def distance(x, y, z):
        px, py = x - origin[0], y - origin[1]
        s = px * across[0] + py * across[1]
        q = px * normal[0] + py * normal[1]
        h = z + plate["below"]
        r, theta, edge, middle = _plate_frame(plate, s, h)
        wave, ripple = np.sin(frequency * theta + phase), frequency * np.cos(frequency * theta + phase)
        slope_s = 2.0 * curl * s + ruffle / radius**2 * (2.0 * s * wave + h * ripple)
        slope_h = lean + ruffle / radius**2 * (2.0 * h * wave - s * ripple)
        half = 0.5 * thickness * (1.1 - 0.2 * np.clip(r / radius, 0.0, 1.0))
        sheet = (np.abs(q - middle) - half) / np.sqrt(1.0 + slope_s**2 + slope_h**2)
        outline = np.maximum(r - edge, (np.abs(theta) - plate["sector"]) * r)
        return np.maximum(sheet, outline)

    surface = _plate_surface(plate)
    reach = thickness + 0.03 * radius
    lower, upper = surface.min(0) - reach, surface.max(0) + reach
    lower[2] = max(lower[2], -0.05)
    return lower, upper, distance


def _scaled(solid: tuple[np.ndarray, np.ndarray, Distance], scale: float) -> tuple[np.ndarray, np.ndarray, Distance]:
    """``solid`` scaled by ``scale`` about the origin."""
    lower, upper, distance = solid
    return lower * scale, upper * scale, lambda x, y, z: scale * distance(x / scale, y / scale, z / scale)
