"""The ``infinigen`` backend: Infinigen's coral factories (the paper's data source), made
closed volumes by :func:`coralmeter.generate.repair.repair`.

Infinigen runs in Blender's ``bpy`` and pins numpy < 2, trimesh < 3.23 and scikit-image <
0.20, which clash with coralmeter's own, so it lives in an environment of its own
(``make infinigen-env`` builds ``.venv-infinigen``; ``CORALMETER_INFINIGEN_PYTHON`` names
another interpreter). Each coral is spawned there by ``infinigen_worker.py`` as a raw mesh
(0.5–8 M faces, often hundreds of overlapping, partly open bodies), with vertex colours that
imitate its material's where the worker can read them, and repaired here; the repaired mesh
takes each colour from the nearest raw vertex.

Factory seeds are ``INFINIGEN_TRAINING_SEEDS`` and up, so that corals made for training or
validation never share a seed with the independent evaluation corals (seeds below it).
"""

from __future__ import annotations

import os
import subprocess
import tempfile
from pathlib import Path

import trimesh

from coralmeter.errors import CoralmeterError, RefusedCoral
from coralmeter.generate.base import Coral
from coralmeter.generate.repair import repair

FACTORIES = {
    "bush": "BushCoralFactory", "twig": "TwigCoralFactory", "elkhorn": "ElkhornCoralFactory",
    "tube": "TubeCoralFactory", "fan": "FanCoralFactory", "star": "StarCoralFactory", "table": "TableCoralFactory",
    "leather": "LeatherCoralFactory", "cauliflower": "CauliflowerCoralFactory", "honeycomb": "HoneycombCoralFactory",
    "brain": "BrainCoralFactory",
}
"""Growth form (the morphology column) → Infinigen factory class."""

INFINIGEN_TRAINING_SEEDS = 10_000
"""Generated Infinigen corals take factory seeds from here up; lower ones are kept for evaluation."""
WORKER_TIMEOUT_S = 900
MAX_DROPPED_AREA = 0.2
"""The share of a coral's surface that broken loose bodies may hold and be left out of its union.
Bush, twig and table corals carry hundreds of polyps of ~200 faces, closed but with edges of 3-6
faces, that neither a cap nor a wrap of their own closes: 11-15 % of the area, well under 1 % of
the volume. Left out, the coral is the rest, and its ground truth is that of the mesh rendered."""
_WORKER = Path(__file__).with_name("infinigen_worker.py")


def infinigen_python() -> Path:
    """The interpreter of Infinigen's environment.

    Raises:
        CoralmeterError: when it does not exist, saying how to build it.
    """
    path = Path(os.environ.get("CORALMETER_INFINIGEN_PYTHON", ".venv-infinigen/bin/python"))
    if not path.is_file():
        raise CoralmeterError(f"Infinigen's environment is missing ({path}): build it with 'make infinigen-env' "
                              "(about 10 minutes; bpy and Infinigen from PyPI), or point CORALMETER_INFINIGEN_PYTHON "
                              "at its python")
    return path


def spawn_raw(factory: str, factory_seed: int, out: Path, timeout_s: float = WORKER_TIMEOUT_S) -> Path:
    """Run one Infinigen factory in its environment and write the raw mesh to ``out`` (PLY).

    Raises:
        CoralmeterError: for an unknown factory, a missing environment, or a worker that fails.
    """
    if factory not in FACTORIES.values():
        raise CoralmeterError(f"unknown Infinigen factory {factory!r}: choose one of {', '.join(FACTORIES.values())}")
    python = infinigen_python()
    env = {**os.environ, "INFINIGEN_MINIMAL_INSTALL": "True"}
    try:
        # -I: the worker's own folder must not be on sys.path (this package's infinigen.py would
        # shadow Infinigen's), nor coralmeter's environment
        done = subprocess.run([str(python), "-I", str(_WORKER), factory, str(factory_seed), str(out)], env=env,
                              capture_output=True, text=True, timeout=timeout_s)
    except subprocess.TimeoutExpired as error:
        raise CoralmeterError(f"Infinigen's {factory} (seed {factory_seed}) ran past {timeout_s:.0f} s") from error
    if done.returncode != 0 or not out.is_file():
        tail = (done.stderr or done.stdout).strip().splitlines()[-1:] or ["no output"]
        raise CoralmeterError(f"Infinigen's {factory} (seed {factory_seed}) failed: {tail[0][:300]}")
    return out


class InfinigenGenerator:
    """Infinigen corals, as in the paper, made closed volumes; needs ``make infinigen-env``.

    Infinigen's colours live in Blender shader nodes; the worker imitates them in vertex
    colours (``infinigen_worker.material_vertex_colours``: the Base Color's ramp and mix of
    noises, with a numpy noise in place of Blender's). A coral whose material it cannot read
    comes without colour (renders use the default coral colour).
    """

    name = "infinigen"
    morphologies = tuple(FACTORIES)
    fresh_workers = True
    """A new worker process per coral: a repair leaves several GB of memory behind in its process."""

    def __init__(self) -> None:
        infinigen_python()  # a missing environment is an error before any work, not a refused coral

    def generate(self, seed: int, morphology: str, resolution: int) -> Coral:
        """The coral of ``morphology``'s factory for ``seed`` (mapped to a training seed).

        ``resolution`` is not used: Infinigen's meshes come at their own detail, reduced to
        the repair's face budget.
        """
        if morphology not in FACTORIES:
            raise CoralmeterError(f"unknown Infinigen form {morphology!r}: choose one of {', '.join(FACTORIES)}")
        factory_seed = INFINIGEN_TRAINING_SEEDS + int(seed) % (2**31 - INFINIGEN_TRAINING_SEEDS)
        return self.generate_factory_seed(morphology, factory_seed)

    def generate_factory_seed(self, morphology: str, factory_seed: int) -> Coral:
        """The coral of one factory seed, any seed (evaluation sets use seeds below ``INFINIGEN_TRAINING_SEEDS``).

        Its mesh has the raw mesh's vertex colours (RGBA, each repaired vertex's from the nearest
        raw vertex, see :func:`coralmeter.generate.repair.repair`), or none when the raw mesh had none.
        """
        with tempfile.TemporaryDirectory(prefix="coralmeter-infinigen-") as folder:
            raw_path = spawn_raw(FACTORIES[morphology], factory_seed, Path(folder) / "raw.ply")
            raw = trimesh.load(raw_path, process=False)
        raw.merge_vertices()
        raw.update_faces(raw.nondegenerate_faces())
        try:
            mesh, report = repair(raw, max_dropped_area=MAX_DROPPED_AREA)
        except CoralmeterError as error:
            raise RefusedCoral(f"Infinigen {morphology} (factory seed {factory_seed}) cannot be made a trustworthy "
                                  f"volume: {error}") from error
        return Coral(mesh=mesh, morphology=morphology, seed=factory_seed,
                     params={"factory": FACTORIES[morphology], "factory_seed": factory_seed, "repair": report.to_dict()})
