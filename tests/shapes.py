"""Test shapes shared by the test folders."""

from __future__ import annotations

import numpy as np
import trimesh

from coralmeter.generate.geometry import normalise


def lobed_blob(seed: int = 0, lobes: int = 6, subdivisions: int = 4, squash: tuple[float, float, float] = (1.0, 0.8, 0.7),
               sharpness: float = 8.0, dent: float = -0.25, bulge: float = 0.45) -> trimesh.Trimesh:
    """A watertight, non-convex blob: a sphere with smooth random lobes and dents, normalised
    like a generated coral (bbox centred, max side 1)."""
    sphere = trimesh.creation.icosphere(subdivisions=subdivisions)
    rng = np.random.default_rng(seed)
    directions = sphere.vertices
    radius = np.ones(len(directions))
    for _ in range(lobes):
        axis = rng.normal(size=3)
        axis /= np.linalg.norm(axis)
        radius += rng.uniform(dent, bulge) * np.exp(-sharpness * (1.0 - directions @ axis))
    return normalise(trimesh.Trimesh(directions * radius[:, None] * np.array(squash), sphere.faces))


def box_with_loose_sheets(count: int) -> trimesh.Trimesh:
    """A closed box and ``count`` small open squares floating over it (polyps no repair closes)."""
    parts = [trimesh.creation.box((1.0, 0.6, 0.5))]
    for index in range(count):
        x, y = -0.4 + 0.2 * (index % 5), -0.2 + 0.1 * (index // 5)
        vertices = np.array([[x, y, 0.3], [x + 0.1, y, 0.3], [x + 0.1, y + 0.08, 0.32], [x, y + 0.08, 0.32]])
        parts.append(trimesh.Trimesh(vertices, [[0, 1, 2], [0, 2, 3]], process=False))
    return trimesh.util.concatenate(parts)
