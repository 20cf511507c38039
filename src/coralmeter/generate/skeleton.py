"""Branch skeletons grown like coral colonies: tubes (polylines with radii) from a base.

Growth is a simple stochastic L-system: a branch tip advances in steps, bending at random and
towards the light (+Z), thins as it goes, and after one internode either forks in two
(dichotomous, as in Pocillopora and sea fans) or keeps its leader and sends out one lateral
branch (monopodial, as in staghorn Acropora).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

UP = np.array([0.0, 0.0, 1.0])


@dataclass
class Growth:
    """How a skeleton grows. Lengths are in colony units (the colony is about 1 across)."""

    radius: float
    """Radius of the first branch at its base."""
    internode: float
    """Mean branch length between two forks."""
    internode_decay: float
    """Factor on the internode length per branching order (< 1: shorter twigs)."""
    step: float
    """Length of one polyline segment."""
    taper: float
    """Radius lost per unit length along a branch."""
    branch_angle: float
    """Angle between a child branch and its parent, radians."""
    child_ratio: float
    """Radius of a child branch relative to its parent's at the fork."""
    tropism: float
    """Pull of the growth direction towards +Z per step (phototropism)."""
    wander: float
    """Random bending per step."""
    max_order: int
    """Branching orders before a branch stops at a tip."""
    min_radius: float
    """Branches never get thinner than this (so the grid still resolves them)."""
    spreading: float = 0.0
    """Pull of the growth direction away from the start point per step (fans and bushes fill out)."""
    monopodial: bool = False
    """True: the leader continues and one lateral branch forks off; False: the tip splits in two."""
    plane_normal: np.ndarray | None = None
    """If given, growth stays in the plane through the base with this normal (sea fans)."""
    max_tubes: int = 400
    """Hard cap on the number of branches, bounding the cost of a colony."""


def grow(rng: np.random.Generator, start: np.ndarray, direction: np.ndarray, growth: Growth) -> list[tuple[np.ndarray, np.ndarray]]:
    """Grow one branch system from ``start`` in ``direction``.

    Returns:
        tubes: (centres (M, 3), radii (M,)) for every branch between two forks.
    """
    tubes: list[tuple[np.ndarray, np.ndarray]] = []
    origin = np.asarray(start, float)
    stack = [(origin, _unit(direction, growth.plane_normal), growth.radius, 0)]
    while stack and len(tubes) < growth.max_tubes:
        point, heading, radius, order = stack.pop()
        length = growth.internode * growth.internode_decay**order * rng.uniform(0.7, 1.3)
        steps = max(2, int(round(length / growth.step)))
        centres, radii = [point], [radius]
        for _ in range(steps):
            away = point - origin
            bend = growth.wander * rng.normal(size=3) + growth.tropism * UP
            bend += growth.spreading * away / max(np.linalg.norm(away), 1e-9)
            heading = _unit(heading + bend, growth.plane_normal)
            point = point + growth.step * heading
            radius = max(growth.min_radius, radius - growth.taper * growth.step)
            centres.append(point)
            radii.append(radius)
        tubes.append((np.array(centres), np.array(radii)))
        if order >= growth.max_order:
            continue
        child_radius = max(growth.min_radius, radius * growth.child_ratio)
        if growth.monopodial:
            leader = _turn(rng, heading, 0.15 * growth.branch_angle, growth.plane_normal)
            lateral = _turn(rng, heading, growth.branch_angle, growth.plane_normal)
            stack.append((point, lateral, child_radius, order + 1))
            stack.append((point, leader, max(growth.min_radius, 0.95 * radius), order + 1))
        else:
            axis = _perpendicular(rng, heading, growth.plane_normal)
            half = 0.5 * growth.branch_angle * rng.uniform(0.7, 1.3)
            for sign in (1.0, -1.0):
                stack.append((point, _rotate(heading, axis, sign * half), child_radius, order + 1))
    return tubes


def _unit(vector: np.ndarray, plane_normal: np.ndarray | None) -> np.ndarray:
    if plane_normal is not None:
        vector = vector - (vector @ plane_normal) * plane_normal
    return vector / max(np.linalg.norm(vector), 1e-12)


def _perpendicular(rng: np.random.Generator, heading: np.ndarray, plane_normal: np.ndarray | None) -> np.ndarray:
    """A random rotation axis perpendicular to ``heading`` (the plane normal for planar growth)."""
    if plane_normal is not None:
        return plane_normal
    axis = np.cross(heading, rng.normal(size=3))
    return axis / max(np.linalg.norm(axis), 1e-12)


def _turn(rng: np.random.Generator, heading: np.ndarray, angle: float, plane_normal: np.ndarray | None) -> np.ndarray:
    """``heading`` turned by ``angle`` (±10 %) about a random perpendicular axis."""
    axis = _perpendicular(rng, heading, plane_normal)
    sign = rng.choice([-1.0, 1.0]) if plane_normal is not None else 1.0
    return _unit(_rotate(heading, axis, sign * angle * rng.uniform(0.9, 1.1)), plane_normal)


def _rotate(vector: np.ndarray, axis: np.ndarray, angle: float) -> np.ndarray:
    """Rodrigues' rotation of ``vector`` about the unit ``axis``."""
    return vector * np.cos(angle) + np.cross(axis, vector) * np.sin(angle) + axis * (axis @ vector) * (1.0 - np.cos(angle))
