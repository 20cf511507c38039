"""Test meshes for the renderer: non-convex noisy blobs and primitives, normalised like generated corals."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from shapes import lobed_blob


def normalise(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """The dataset convention: bbox max side = 1, bbox centred at the origin."""
    mesh = mesh.copy()
    mesh.apply_translation(-mesh.bounds.mean(axis=0))
    mesh.apply_scale(1.0 / mesh.extents.max())
    return mesh


def noisy_sphere(seed: int = 0, subdivisions: int = 4) -> trimesh.Trimesh:
    """A watertight, non-convex blob: a sphere with smooth random lobes and dents."""
    return lobed_blob(seed, lobes=8, subdivisions=subdivisions, squash=(1.0, 0.8, 0.9), sharpness=10.0,
                      dent=-0.3, bulge=0.5)


@pytest.fixture(scope="session")
def blob() -> trimesh.Trimesh:
    return noisy_sphere(0)


@pytest.fixture(scope="session")
def coloured_blob() -> trimesh.Trimesh:
    """The blob, pure red through vertex colours."""
    mesh = noisy_sphere(1)
    mesh.visual.vertex_colors = np.tile([220, 20, 20, 255], (len(mesh.vertices), 1)).astype(np.uint8)
    return mesh


@pytest.fixture(scope="session")
def blob_factory():
    """`noisy_sphere` itself, for tests that need several different blobs."""
    return noisy_sphere
