"""Render a mesh into a scene folder, and every coral of a dataset that lacks one."""

from __future__ import annotations

import contextlib
import logging
import time
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import trimesh

from coralmeter import __version__
from coralmeter.errors import CoralmeterError
from coralmeter.io.atomic import atomic_dir
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import RENDER_KEY, Camera, save_npy, save_png, write_transforms
from coralmeter.parallel import run_tasks
from coralmeter.render.appearance import Scenery, make_scenery, marker_pixels, marker_visibility
from coralmeter.render.base import RenderConfig
from coralmeter.render.cameras import bounding_sphere, checked, make_cameras

if TYPE_CHECKING:
    from coralmeter.render.rasterise import VtkRenderer

log = logging.getLogger(__name__)

MIXED_BACKGROUNDS = ("black", "uniform", "reef")
"""What ``background="mixed"`` draws from, one per coral."""

MARKER_KEY = "marker_placement"
"""Entry of the render record (``"coralmeter_render"``) with the placed marker: dictionary, id, side, centre,
corners (top-left, top-right, bottom-right, bottom-left of the black square) and the views that see it whole."""


@dataclass
class RenderTimings:
    """Seconds spent in each part of rendering one scene."""

    raycast: float = 0.0
    """Masks and depth (ray casting, or the VTK z-buffer with depth_backend="vtk")."""
    rgb: float = 0.0
    """Colour images, including building the plotter."""
    write: float = 0.0
    """Encoding and writing files."""


def load_mesh(mesh: trimesh.Trimesh | str | Path) -> trimesh.Trimesh:
    """The mesh itself, or the mesh read from a file (vertex colours kept).

    Raises:
        CoralmeterError: when the file is missing, unreadable or holds no triangles.
    """
    if isinstance(mesh, trimesh.Trimesh):
        loaded = mesh
        name = "the mesh"
    else:
        path = Path(mesh)
        name = str(path)
        if not path.is_file():
            raise CoralmeterError(f"mesh file {path} does not exist: generate or import the coral first")
        try:
            loaded = trimesh.load(path, force="mesh", process=False)
        except Exception as error:
            raise CoralmeterError(f"cannot read mesh {path} ({error}): re-export it as PLY, OBJ or STL") from error
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise CoralmeterError(f"{name} has no triangles: check the mesh file")
    return loaded


def _seed_sequence(config_seed: int, coral_seed: int) -> np.random.SeedSequence:
    return np.random.SeedSequence([config_seed % 2**63, coral_seed % 2**63])


def render_scene(mesh: trimesh.Trimesh | str | Path, scene_dir: str | Path, config: RenderConfig,
                 seed: int) -> RenderTimings:
    """Render one mesh into a scene folder, atomically (a failed render leaves no folder).

    Writes ``transforms.json`` (cameras, frame paths, the settings under
    ``"coralmeter_render"``, and with a marker its placement under `MARKER_KEY` there),
    ``images/NNN.png`` (RGB, on ``config.background``; not with ``no_rgb``), ``masks/NNN.png``
    (255 = coral) and ``depth/NNN.npy`` (float32 z-depth, 0 = none). Masks and depth are the
    coral's alone, whatever the background and marker. The cameras depend only on the seeds
    and the layout settings, so a ``no_rgb`` render has the same cameras as a full one.

    Args:
        mesh: the mesh or a mesh file.
        scene_dir: the scene folder to create (replaced if it exists).
        config: render settings.
        seed: the coral's seed, combined with ``config.seed``.

    Returns:
        Seconds per stage.

    Raises:
        CoralmeterError: on bad settings, an unreadable mesh, or a ground (reef, marker) with
            views from below it.
        MissingExtraError: for a marker without OpenCV.
    """
    checked(config)
    mesh = load_mesh(mesh)
    # Children are numbered, so adding the last two kept every earlier render's cameras and lights.
    camera_seed, light_seed, detail_seed, scenery_seed = _seed_sequence(config.seed, seed).spawn(4)
    centre, radius = bounding_sphere(mesh.vertices)
    cameras = make_cameras(config, centre, radius, np.random.default_rng(camera_seed))
    timings = RenderTimings()
    pixel_size = min(float(np.dot(centre - camera.position, camera.forward)) / camera.fl_y for camera in cameras)
    start = time.perf_counter()
    background = config.background
    if background == "mixed":
        background = MIXED_BACKGROUNDS[np.random.default_rng(scenery_seed.spawn(1)[0]).integers(len(MIXED_BACKGROUNDS))]
    scenery = make_scenery(background, config.marker, mesh.vertices, pixel_size, not config.no_rgb,
                           np.random.default_rng(scenery_seed))
    if scenery is not None:
        scenery.check_cameras(cameras, config.layout)
    timings.rgb += time.perf_counter() - start
    with contextlib.ExitStack() as stack:
        rasteriser = None
        if not config.no_rgb or config.depth_backend == "vtk":
            from coralmeter.render.rasterise import VtkRenderer

            start = time.perf_counter()
            rasteriser = stack.enter_context(
                VtkRenderer(mesh, config, np.random.default_rng(light_seed), centre, radius,
                            detail_rng=np.random.default_rng(detail_seed), pixel_size=pixel_size))
            timings.rgb += time.perf_counter() - start
        with atomic_dir(scene_dir) as folder:
            frames, scenery = _render_views(mesh, cameras, config, rasteriser, folder, timings, scenery)
            start = time.perf_counter()
            record = {**config.to_dict(), "coral_seed": int(seed), "version": __version__}
            if config.background == "mixed":
                record["background_drawn"] = background
            if scenery is not None and scenery.marker is not None:
                record[MARKER_KEY] = scenery.marker.record()
            extra = {RENDER_KEY: record}
            write_transforms(folder, frames, cameras, extra=extra)
            timings.write += time.perf_counter() - start
    log.info("rendered %d views into %s (raycast %.2fs, rgb %.2fs, write %.2fs)", len(cameras), scene_dir,
             timings.raycast, timings.rgb, timings.write)
    return timings


def _render_views(mesh: trimesh.Trimesh, cameras: list[Camera], config: RenderConfig,
                  rasteriser: VtkRenderer | None, folder: Path, timings: RenderTimings,
                  scenery: Scenery | None = None) -> tuple[list[dict[str, str]], Scenery | None]:
    """Masks and depth of every view, then colour images.

    The marker goes where the most views see it whole, which the coral's depth maps tell; the
    scenery is drawn only after all the depth views, so VTK's z-buffer depth stays the coral's.

    Returns:
        The frames' file paths, and the scenery with its marker placed.
    """
    frames = []
    masks = []
    marker_seen = []
    if config.depth_backend == "raycast":
        from coralmeter.render.raycast import RaycastRenderer

        start = time.perf_counter()
        caster = RaycastRenderer(mesh)
        timings.raycast += time.perf_counter() - start
        depth_and_mask = caster.render_view
    else:
        def depth_and_mask(camera: Camera) -> tuple[np.ndarray, np.ndarray]:
            depth = rasteriser.depth(camera)
            return depth, depth > 0

    for index, camera in enumerate(cameras):
        start = time.perf_counter()
        depth, mask = depth_and_mask(camera)
        timings.raycast += time.perf_counter() - start
        start = time.perf_counter()
        name = f"{index:03d}"
        save_png(folder / "masks" / f"{name}.png", mask.astype(np.uint8) * np.uint8(255))
        save_npy(folder / "depth" / f"{name}.npy", depth.astype(np.float32, copy=False))
        timings.write += time.perf_counter() - start
        frames.append({"mask_path": f"masks/{name}.png", "depth_file_path": f"depth/{name}.npy"})
        masks.append(mask)
        if scenery is not None and scenery.candidates:
            marker_seen.append(marker_visibility(camera, depth, scenery.candidates))
    if marker_seen:
        scenery = scenery.place_marker(marker_seen)
    if config.no_rgb:
        return frames, scenery
    if scenery is not None:
        rasteriser.add_scenery(scenery)
    for index, (camera, mask, frame) in enumerate(zip(cameras, masks, frames)):
        start = time.perf_counter()
        image = rasteriser.rgb(camera)
        if scenery is None or scenery.background == "black":
            # Pixels whose centre misses the coral (and the marker) are background, so images and masks agree.
            keep = mask if scenery is None else mask | marker_pixels(camera, scenery.marker)
            image[~keep] = 0
        timings.rgb += time.perf_counter() - start
        start = time.perf_counter()
        save_png(folder / "images" / f"{index:03d}.png", image)
        timings.write += time.perf_counter() - start
        frame["file_path"] = f"images/{index:03d}.png"
    return frames, scenery


def _render_task(task: tuple[str, str, RenderConfig, int]) -> str:
    """Worker entry point: render one coral; returns the scene folder."""
    mesh_path, scene_dir, config, seed = task
    render_scene(mesh_path, scene_dir, config, seed)
    return scene_dir


def render_dataset(dataset_root: str | Path, config: RenderConfig, workers: int = 1, launcher: str = "local",
                   progress: bool = True) -> list[str]:
    """Render every coral of a dataset that lacks ``corals/<id>/scene/transforms.json``.

    Each coral's seed in ``corals.csv`` seeds its cameras and lights, so a re-render
    reproduces the same scene.

    Args:
        dataset_root: the dataset folder.
        config: render settings.
        workers: local processes.
        launcher: "local", "slurm" or "submitit-local" (see `coralmeter.parallel.run_tasks`).
        progress: show a progress bar.

    Returns:
        The ids of the corals rendered now (the others were skipped).

    Raises:
        CoralmeterError: on bad settings, a missing dataset or a coral without a mesh.
    """
    checked(config)
    dataset = Dataset(dataset_root).require()
    records = dataset.records()
    tasks = []
    ids = []
    for record in records:
        if (dataset.scene_dir(record.id) / "transforms.json").is_file():
            continue
        mesh_path = dataset.mesh_path(record.id)
        if not mesh_path.is_file():
            raise CoralmeterError(f"coral {record.id} has no mesh ({mesh_path}): run 'coralmeter generate' on {dataset.root}")
        tasks.append((str(mesh_path), str(dataset.scene_dir(record.id)), config, record.seed))
        ids.append(record.id)
    log.info("rendering %d corals of %s (%d already rendered)", len(tasks), dataset.root,
             len(records) - len(tasks))
    run_tasks(_render_task, tasks, workers=workers, launcher=launcher, description="render", progress=progress)
    return ids
