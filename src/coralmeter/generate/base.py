"""The generate stage's interface: its config, its result type and the backend protocol."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import trimesh


@dataclass
class GenerateConfig:
    """Which synthetic corals to generate into a dataset."""

    count: int = 100
    """Number of corals in the dataset (an existing dataset is extended up to this count)."""
    seed: int = 0
    """Dataset seed: every coral's seed, morphology and split follow from it and the coral's index."""
    generator: str = "procedural"
    """Backend that builds the meshes: procedural, or infinigen (Infinigen's factories, after 'make infinigen-env')."""
    morphologies: tuple[str, ...] = ()
    """Growth forms to cycle through, in order; empty = every form the generator offers."""
    resolution: int = 128
    """Grid cells along the longest side of a colony (procedural); the mesh detail scales with it."""
    workers: int = 1
    """Processes generating in parallel on this machine (launcher "local")."""
    launcher: str = "local"
    """"local" (process pool), "slurm" or "submitit-local" (submitit, see ``parallel.run_tasks``)."""
    max_minutes: float | None = None
    """Start no new coral after this many minutes: corals.csv then lists those made, and a rerun goes on
    (Infinigen corals take minutes each); None = no limit, 0 = only list the corals already made."""
    retry_refused: bool = False
    """Try again the corals refused.json lists (after an upgrade whose repair may now make them); without it they
    are skipped."""


@dataclass
class Coral:
    """One generated colony.

    Attributes:
        mesh: watertight, normalised (bbox centred at the origin, longest side 1), +Z up,
            with RGBA vertex colours.
        morphology: its growth form.
        seed: the seed it was generated from.
        params: the randomised parameters drawn for it (JSON-serialisable).
    """

    mesh: trimesh.Trimesh
    morphology: str
    seed: int
    params: dict[str, Any] = field(default_factory=dict)


class Generator(Protocol):
    """A backend: builds one coral from a seed."""

    name: str
    morphologies: tuple[str, ...]

    def generate(self, seed: int, morphology: str, resolution: int) -> Coral:
        """The coral of ``morphology`` for ``seed``; the same arguments give the same mesh."""
        ...
