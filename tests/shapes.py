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
