"""The ``coralmeter`` command line: one subcommand per stage, plus predict and demo.

Every subcommand is a typed function; tyro turns its signature and docstring into the
options and ``--help``. User errors print one line and exit with status 2 (``--debug`` shows
the traceback).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Annotated, Literal, Optional

import tyro

from coralmeter.errors import CoralmeterError

Positional = tyro.conf.Positional
log = logging.getLogger("coralmeter")

Launcher = Literal["local", "slurm", "submitit-local"]


def generate(out: Path, count: int = 10, seed: int = 0, generator: str = "procedural",
             morphologies: Optional[list[str]] = None, resolution: Optional[int] = None, workers: int = 1,
             launcher: Launcher = "local") -> None:
    """Generate watertight synthetic corals, normalised to bbox max side = 1, with ground truth.

    Args:
        out: the dataset folder (created; an existing one is extended and resumed).
        count: corals the dataset should hold.
        seed: dataset seed; the same seed gives byte-identical meshes and corals.csv.
        generator: backend: procedural (built in) or infinigen (needs Blender's bpy).
        morphologies: growth forms to draw from (default: all of the generator's).
        resolution: implicit-grid cells on the long side (default: the generator's).
        workers: local worker processes.
        launcher: local process pool, slurm (submitit) or submitit-local.
    """
    from coralmeter.generate import GenerateConfig, generate_dataset

    options = dict(count=count, seed=seed, generator=generator, workers=workers, launcher=launcher)
    if morphologies:
        options["morphologies"] = list(morphologies)
    if resolution:
        options["resolution"] = resolution
    records = generate_dataset(out, GenerateConfig(**options))
    print(f"{len(records)} corals in {out}")


def import_mesh(files: Positional[list[Path]], dataset: Path, cap_base: bool = False,
                split: Literal["train", "val", "test"] = "test") -> None:
    """Add user meshes (scans, other generators) to a dataset, normalised, with ground truth.

    Args:
        files: mesh files (PLY, OBJ, STL, OFF).
        dataset: the dataset folder (created if missing).
        cap_base: close open holes (a scan's base on the substrate) with a fan to each hole's centroid.
        split: split of the imported corals.
    """
    from coralmeter.generate.importer import import_meshes

    for record in import_meshes(files, dataset, cap_base=cap_base, split=split):
        print(f"{record.id}: volume {record.volume:.5g}, surface area {record.surface_area:.5g} (bbox max side = 1)")


def render(dataset: Path, layout: Literal["ring", "section80", "sphere"] = "ring", views: Optional[int] = None,
           width: int = 1024, height: int = 768, no_rgb: bool = False,
           depth_backend: Literal["raycast", "vtk"] = "raycast", anti_aliasing: bool = True, seed: int = 0,
           workers: int = 1, launcher: Launcher = "local") -> None:
    """Render every coral of a dataset that has no scene yet (the paper's camera and lights).

    Args:
        dataset: the dataset folder.
        layout: ring (30 views around, the paper's multi-view), section80 (16 views in an 80°×80°
            section, the paper's limited view) or sphere.
        views: views per coral (default: the layout's).
        width: image width, pixels.
        height: image height, pixels.
        no_rgb: write only masks, depth and cameras (fast; enough for the depth extractor).
        depth_backend: masks and depth by exact ray casting (fast) or from VTK's z-buffer.
        anti_aliasing: supersample the colour images (about 3x the colour cost).
        seed: render seed, combined with each coral's own seed (cameras, lights).
        workers: local worker processes.
        launcher: local process pool, slurm (submitit) or submitit-local.
    """
    from coralmeter.render import RenderConfig, render_dataset

    options = dict(layout=layout, width=width, height=height, no_rgb=no_rgb, depth_backend=depth_backend,
                   anti_aliasing=anti_aliasing, seed=seed)
    if views:
        options["views"] = views
    done = render_dataset(dataset, RenderConfig(**options), workers=workers, launcher=launcher)
    print(f"rendered {len(done)} corals in {dataset}")


def extract(dataset: Path, extractor: str = "depth", workers: int = 1, launcher: Launcher = "local",
            noise: bool = False, selection: Literal["all", "top25"] = "all", weights: Optional[Path] = None) -> None:
    """Turn every rendered coral's scene into a point cloud with confidence (points/<extractor>.npz).

    Args:
        dataset: the dataset folder.
        extractor: depth (fuse depth maps), carve (silhouettes only) or vggt (needs weights).
        workers: local worker processes.
        launcher: local process pool, slurm (submitit) or submitit-local.
        noise: depth only: add the noise model that imitates learned point maps.
        selection: keep all points or the top 25 % by confidence.
        weights: vggt only: a local VGGT checkpoint.
    """
    from coralmeter.extract import extract_dataset

    options = _extractor_options(extractor, noise, selection, weights)
    counts = extract_dataset(dataset, extractor, workers=workers, launcher=launcher, options=options)
    print(f"extracted {counts['written']} point clouds with {extractor} ({counts['skipped']} already there)")


def _extractor_options(extractor: str, noise: bool, selection: str, weights: Optional[Path]) -> dict:
    options: dict = {"selection": selection}
    if noise:
        if extractor != "depth":
            raise CoralmeterError("--noise applies to the depth extractor only")
        options["noise"] = True
    if weights is not None:
        if extractor != "vggt":
            raise CoralmeterError("--weights applies to the vggt extractor only")
        options["weights"] = str(weights)
    return options


def train(dataset: Path, out: Path, preset: Literal["paper", "cpu", "tiny"] = "cpu", extractor: Optional[str] = None,
          backbone: Optional[str] = None, shared_backbone: bool = False, n_points: Optional[int] = None,
          batch_size: Optional[int] = None, max_epochs: Optional[int] = None, max_time_minutes: Optional[float] = None,
          devices: int = 1, num_nodes: int = 1, strategy: str = "auto", accelerator: str = "auto",
          seed: int = 0, resume: Optional[Path] = None, train_ids: Optional[Path] = None) -> None:
    """Train the volume and area regressors (PyTorch Lightning); best checkpoint, calibrated σ, weights.pt.

    Args:
        dataset: a dataset folder with extracted point clouds.
        out: the run folder.
        preset: paper (40 000 points, batch 1, for a GPU), cpu (under an hour on 2 cores) or tiny (tests).
        extractor: which clouds to learn from (default: the preset's, depth).
        backbone: dgcnn, gcn, gin, sage, pointtransformer or pointmlp (default dgcnn).
        shared_backbone: one backbone with two heads instead of two networks.
        n_points: points per coral per step.
        batch_size: corals per step.
        max_epochs: upper bound on epochs.
        max_time_minutes: stop after this wall time, keeping the best checkpoint.
        devices: processes or GPUs; more than 1 trains with DDP.
        num_nodes: machines for multi-node DDP.
        strategy: Lightning strategy (ddp, ddp_spawn, ...).
        accelerator: auto, cpu or gpu.
        seed: seed of weights and point subsets.
        resume: a checkpoint (.ckpt) to continue from.
        train_ids: a text file of coral ids (one a line) to train on instead of the whole train split.
    """
    from coralmeter.train import preset as make_preset
    from coralmeter.train import train as run_training

    config = make_preset(preset)
    for name, value in dict(extractor=extractor, batch_size=batch_size, max_epochs=max_epochs,
                            max_time_minutes=max_time_minutes, seed=seed, strategy=strategy,
                            accelerator=accelerator, devices=devices, num_nodes=num_nodes).items():
        if value is not None:
            setattr(config, name, value)
    if backbone:
        config.model.backbone = backbone
    config.model.shared_backbone = shared_backbone or config.model.shared_backbone
    if n_points:
        config.sampling.n_points = n_points
    ids = _read_ids(train_ids) if train_ids else None
    result = run_training(dataset, out, config, resume=resume, train_ids=ids)
    print(f"best checkpoint {result.best_checkpoint}\nweights {result.weights}\n"
          f"σ calibration {json.dumps(result.calibration)}\n{result.seconds / 60:.1f} min")


def _read_ids(path: Path) -> list[str]:
    if not path.is_file():
        raise CoralmeterError(f"{path} does not exist: give a text file with one coral id a line")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def evaluate(dataset: Path, out: Path, checkpoint: Optional[Path] = None,
             split: Literal["test", "val", "train", "all"] = "test", extractor: Optional[str] = None,
             volume_threshold: float = 0.02, area_threshold: float = 2.0, force: bool = False) -> None:
    """Evaluate a model on a split: metrics.json, predictions.csv and plots.

    Args:
        dataset: a dataset folder with extracted point clouds.
        out: folder for the outputs.
        checkpoint: a .ckpt or .pt (default: the shipped model).
        split: which corals.
        extractor: which clouds (default: the model's).
        volume_threshold: volume that splits the error histograms by magnitude.
        area_threshold: area that splits the error histograms by magnitude.
        force: allow clouds of another extractor than the model's.
    """
    from coralmeter.evaluate import evaluate as run_evaluation

    metrics = run_evaluation(dataset, out, checkpoint=checkpoint, split=split, extractor=extractor, force=force,
                             thresholds={"volume": volume_threshold, "surface_area": area_threshold})
    for target in ("volume", "surface_area"):
        m = metrics[target]
        print(f"{target:13s} MAPE {m['mape_mean']:6.2f} % (median {m['mape_median']:.2f} %)  MAE {m['mae']:.4g}  "
              f"RMSE {m['rmse']:.4g}  90% coverage {m['coverage_90']:.2f}  n={m['n']}")
    print(f"written to {out}")


def filter_corals(run: Path, dataset: Path, out: Path, share: float = 0.03, split: Literal["train", "val", "all"] = "train") -> None:
    """Flag the worst-predicted corals (the paper's dataset-filtering step) and write the kept ids.

    Args:
        run: a finished training run folder (uses its best checkpoint).
        dataset: the dataset it was trained on.
        out: text file of the kept coral ids (for 'train --train-ids'); a .flagged.csv is written beside it.
        share: fraction flagged, by absolute or by relative error of either target.
        split: which corals to screen.
    """
    from coralmeter.train.filter import filter_dataset

    kept, flagged = filter_dataset(run, dataset, out, share=share, split=split)
    print(f"flagged {len(flagged)} corals, kept {len(kept)}; ids in {out}")


def predict(scene: Positional[Path], checkpoint: Optional[Path] = None, extractor: Optional[str] = None,
            max_dimension: Optional[str] = None, json_output: Annotated[bool, tyro.conf.arg(name="json")] = False,
            force: bool = False) -> None:
    """Predict the volume and surface area of one colony from its scene folder.

    Args:
        scene: a scene folder (transforms.json, images, masks, depth).
        checkpoint: a .ckpt or .pt (default: the shipped model).
        extractor: point extractor (default: the one the model was trained on).
        max_dimension: the colony's real largest extent, e.g. 12.5cm, for answers in cm³ / cm².
        json_output: print one JSON object instead of a table.
        force: use an extractor the model was not trained on.
    """
    from coralmeter.predict import format_table, predict_scene

    result, _ = predict_scene(scene, checkpoint=checkpoint, extractor=extractor, max_dimension=max_dimension,
                              force=force)
    print(json.dumps(result.to_dict()) if json_output else format_table(result))


def demo(out: Path = Path("demo_out"), count: int = 7, seed: int = 900_000, width: int = 512, height: int = 384,
         views: int = 30, workers: int = 2) -> None:
    """The main job end to end: fresh corals → render → extract → predict, with a table and a figure.

    Args:
        out: working folder (a dataset folder plus the figure and table).
        count: corals to make (seven: one of each growth form).
        seed: dataset seed (far from any used for training).
        width: image width, pixels.
        height: image height, pixels.
        views: ring views per coral.
        workers: local worker processes.
    """
    from coralmeter.demo import run_demo

    print(run_demo(out, count=count, seed=seed, width=width, height=height, views=views, workers=workers))


COMMANDS = {
    "generate": generate,
    "import-mesh": import_mesh,
    "render": render,
    "extract": extract,
    "train": train,
    "evaluate": evaluate,
    "filter": filter_corals,
    "predict": predict,
    "demo": demo,
}


def main(argv: list[str] | None = None) -> int:
    """Entry point of the ``coralmeter`` script."""
    args = list(sys.argv[1:] if argv is None else argv)
    debug = "--debug" in args
    if debug:
        args.remove("--debug")
    logging.basicConfig(level=logging.DEBUG if debug else logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    try:
        tyro.extras.subcommand_cli_from_dict(COMMANDS, args=args, prog="coralmeter",
                                             description="Coral volume and surface area from sparse multi-view images.")
    except CoralmeterError as error:
        if debug:
            raise
        print(f"coralmeter: error: {error}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coralmeter: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
