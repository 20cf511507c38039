"""The ``coralmeter`` command line: one subcommand per stage, plus predict and demo.

Each subcommand is built from the typed config of its stage (tyro reads the dataclass fields
and their docstrings), so an option's default and help are the config's own and cannot
drift: ``generate`` from :class:`~coralmeter.generate.GenerateConfig`, ``render`` from
:class:`~coralmeter.render.RenderConfig`, ``extract`` from the chosen extractor's options
dataclass, ``train`` from the chosen preset's :class:`~coralmeter.train.TrainConfig`. Choices
of backends come from their registries. User errors print one line and exit with status 2
(``--debug`` shows the traceback).
"""

from __future__ import annotations

import json
import logging
import sys
from pathlib import Path
from typing import Annotated, Callable, Literal, Optional

import tyro

from coralmeter.errors import CoralmeterError
from coralmeter.evaluate.metrics import MAGNITUDE_THRESHOLDS
from coralmeter.extract import EXTRACTOR_OPTIONS, EXTRACTORS
from coralmeter.generate import GenerateConfig
from coralmeter.io.dataset import SPLITS
from coralmeter.parallel import LAUNCHERS
from coralmeter.reconstruct.pipeline import ReconstructOptions
from coralmeter.render import RenderConfig
from coralmeter.train.config import PRESETS, TrainConfig, preset
from coralmeter.units import parse_length_cm

Positional = tyro.conf.Positional
Flat = tyro.conf.arg(name="")
"""Puts a config's fields at the top level of a subcommand (``--count``, not ``--config.count``)."""
log = logging.getLogger("coralmeter")

Launcher = Literal[LAUNCHERS]
ExtractorName = Literal[EXTRACTORS.names()]
PresetName = Literal[PRESETS.names()]


def generate(out: Path, config: Annotated[GenerateConfig, Flat] = GenerateConfig()) -> None:
    """Generate watertight synthetic corals, normalised to bbox max side = 1, with ground truth.

    Args:
        out: the dataset folder (created; an existing one is extended and resumed).
        config: what to generate.
    """
    from coralmeter.generate import generate_dataset

    records = generate_dataset(out, config)
    print(f"{len(records)} corals in {out}")


def import_mesh(files: Positional[list[Path]], dataset: Path, cap_base: bool = False,
                split: Literal[SPLITS] = "test", repair: bool = True) -> None:
    """Add user meshes (scans, other generators) to a dataset, normalised, with ground truth.

    Args:
        files: mesh files (PLY, OBJ, STL, OFF, GLB, GLTF).
        dataset: the dataset folder (created if missing).
        cap_base: close open holes (a scan's base on the substrate) with a fan to each hole's centroid.
        split: split of the imported corals.
        repair: make meshes that are not closed volumes into ones (union of bodies, capping, a
            watertight wrap); --no-repair refuses them instead.
    """
    import json as json_module

    from coralmeter.generate.importer import import_meshes
    from coralmeter.io.dataset import Dataset

    for record in import_meshes(files, dataset, cap_base=cap_base, split=split, repair_mesh=repair):
        report = json_module.loads((Dataset(dataset).coral_dir(record.id) / "import.json").read_text())["repair"]
        print(f"{record.id}: volume {record.volume:.5g}, surface area {record.surface_area:.5g} (bbox max side = 1); "
              f"{report['method']}, {report['faces_in']} -> {report['faces_out']} faces")


def render(dataset: Path, config: Annotated[RenderConfig, Flat, tyro.conf.FlagCreatePairsOff] = RenderConfig(),
           workers: int = 1,
           launcher: Launcher = "local") -> None:
    """Render every coral of a dataset that has no scene yet (the paper's cameras and lights).

    Args:
        dataset: the dataset folder.
        config: how to render.
        workers: local worker processes.
        launcher: local process pool, slurm (submitit) or submitit-local.
    """
    from coralmeter.render import render_dataset

    done = render_dataset(dataset, config, workers=workers, launcher=launcher)
    print(f"rendered {len(done)} corals in {dataset}")


def _extract_command(chosen: str) -> Callable[..., None]:
    """``extract`` with the options of the extractor named on the command line (its defaults, its help)."""
    options_class = EXTRACTOR_OPTIONS[chosen]

    def extract(dataset: Path, options, extractor: ExtractorName = "depth", workers: int = 1,
                launcher: Launcher = "local") -> None:
        """Turn every rendered coral's scene into a point cloud with confidence (points/<extractor>.npz).

        The options below are the chosen extractor's: 'coralmeter extract --extractor carve --help'
        lists carve's. Corals that have a cloud are skipped; clouds made with other options stop
        the run, naming the options that differ.

        Args:
            dataset: the dataset folder.
            options: the extractor's options.
            extractor: depth (fuse depth maps), carve (silhouettes only) or vggt (needs weights).
            workers: local worker processes.
            launcher: local process pool, slurm (submitit) or submitit-local.
        """
        from coralmeter.extract import extract_dataset

        counts = extract_dataset(dataset, extractor, workers=workers, launcher=launcher, options=options)
        print(f"extracted {counts['written']} point clouds with {extractor} ({counts['skipped']} already there)")

    extract.__annotations__ = {**extract.__annotations__, "dataset": Path,
                               "options": Annotated[options_class, Flat], "extractor": ExtractorName,
                               "workers": int, "launcher": Launcher, "return": None}
    extract.__defaults__ = (options_class(), chosen, 1, "local")
    return extract


def _train_command(chosen: str) -> Callable[..., None]:
    """``train`` with the values of the preset named on the command line as its defaults."""

    def train(dataset: Path, out: Path, config, resume: Optional[Path] = None,
              train_ids: Optional[Path] = None, init_weights: Optional[Path] = None, restandardise: bool = False) -> None:
        """Train the volume and area regressors (PyTorch Lightning); best checkpoint, calibrated σ, weights.pt.

        The defaults below are the chosen preset's: 'coralmeter train --preset paper --help' lists
        the paper's.

        Args:
            dataset: a dataset folder with extracted point clouds.
            out: the run folder.
            config: the training config.
            resume: a checkpoint (.ckpt) to continue from.
            train_ids: a text file of coral ids (one a line) to train on instead of the whole train split; an id
                listed n times is drawn n times an epoch (oversampling a source).
            init_weights: start from this model's weights (fine-tuning; same preset), e.g. the shipped default.pt.
            restandardise: with --init-weights, standardise the descriptors on this dataset's train split instead of
                as the starting model did (its first descriptor layers changed to match, so it starts from the same
                function): for a fine-tune on inputs of another kind, e.g. photo-path clouds.
        """
        from coralmeter.train import train as run_training

        ids = _read_ids(train_ids) if train_ids else None
        result = run_training(dataset, out, config, resume=resume, train_ids=ids, init_weights=init_weights,
                              restandardise=restandardise)
        print(f"best checkpoint {result.best_checkpoint}\nweights {result.weights}\n"
              f"σ calibration {json.dumps(result.calibration)}\n{result.seconds / 60:.1f} min")

    train.__annotations__ = {**train.__annotations__, "dataset": Path, "out": Path,
                             "config": Annotated[TrainConfig, tyro.conf.OmitArgPrefixes, Flat],
                             "resume": Optional[Path], "train_ids": Optional[Path], "init_weights": Optional[Path],
                             "restandardise": bool, "return": None}
    train.__defaults__ = (preset(chosen), None, None, None, False)
    return train


def _read_ids(path: Path) -> list[str]:
    if not path.is_file():
        raise CoralmeterError(f"{path} does not exist: give a text file with one coral id a line")
    return [line.strip() for line in path.read_text().splitlines() if line.strip()]


def evaluate(dataset: Path, out: Path, checkpoint: Optional[Path] = None,
             split: Literal[SPLITS + ("all",)] = "test", extractor: Optional[ExtractorName] = None,
             volume_threshold: float = MAGNITUDE_THRESHOLDS["volume"],
             area_threshold: float = MAGNITUDE_THRESHOLDS["surface_area"], force: bool = False) -> None:
    """Evaluate a model on a split: metrics.json, predictions.csv and plots.

    Args:
        dataset: a dataset folder with extracted point clouds.
        out: folder for the outputs.
        checkpoint: a .ckpt or .pt (default: the shipped model).
        split: which corals.
        extractor: which clouds (default: the model's).
        volume_threshold: volume that splits the error histograms by magnitude.
        area_threshold: area that splits the error histograms by magnitude.
        force: evaluate clouds made otherwise than the model's training clouds (with a warning).
    """
    from coralmeter.evaluate import evaluate as run_evaluation

    metrics = run_evaluation(dataset, out, checkpoint=checkpoint, split=split, extractor=extractor, force=force,
                             thresholds={"volume": volume_threshold, "surface_area": area_threshold})
    for target in ("volume", "surface_area"):
        m = metrics[target]
        print(f"{target:13s} MAPE {m['mape_mean']:6.2f} % (median {m['mape_median']:.2f} %)  MAE {m['mae']:.4g}  "
              f"RMSE {m['rmse']:.4g}  90% coverage {m['coverage_90']:.2f}  n={m['n']}")
    if metrics["warnings"]:
        print("warnings: " + ", ".join(f"{code} ×{count}" for code, count in metrics["warnings"].items()))
    print(f"written to {out}")


def baseline(dataset: Path, method: str, out: Path, split: Literal[SPLITS + ("all",)] = "test",
             extractor: ExtractorName = "depth", fit_on: Optional[Literal[SPLITS]] = None,
             alpha: Optional[float] = None, resolution: Optional[int] = None) -> None:
    """Measure a split with a geometric baseline (no learning): metrics.json and predictions.csv.

    Args:
        dataset: a dataset folder with extracted point clouds.
        method: convex_hull, alpha_shape, poisson, visual_hull or tsdf.
        out: folder for the outputs.
        split: which corals.
        extractor: which clouds.
        fit_on: alpha_shape: choose alpha on this split (a grid from 0.01 to 0.5) first.
        alpha: alpha_shape: circumradius limit, normalised units (largest extent 1).
        resolution: poisson, visual_hull, tsdf: grid cells along the longest side.
    """
    from coralmeter.baselines import run_baseline

    options = {name: value for name, value in (("alpha", alpha), ("resolution", resolution)) if value is not None}
    metrics = run_baseline(dataset, out, method, split=split, extractor=extractor, options=options, fit_on=fit_on)
    if "alpha_fit" in metrics:
        print(f"alpha {metrics['options']['alpha']:.4g}, fitted on {metrics['alpha_fit']['n']} {fit_on} corals")
    for target in ("volume", "surface_area"):
        m = metrics[target]
        print(f"{target:13s} MAPE {m['mape_mean']:6.2f} % (median {m['mape_median']:.2f} %)  MAE {m['mae']:.4g}  "
              f"RMSE {m['rmse']:.4g}  n={m['n']}")
    print(f"{method}: {metrics['seconds_per_coral']:.2f} s per coral; written to {out}")


def filter_corals(run: Path, dataset: Path, out: Path, share: float = 0.03,
                  split: Literal["train", "val", "all"] = "train") -> None:
    """Flag the worst-predicted corals (the paper's dataset-filtering step) and write the kept ids.

    Args:
        run: a training run folder (its weights.pt, or checkpoints/best.ckpt if training stopped early).
        dataset: the dataset it was trained on.
        out: text file of the kept coral ids (for 'train --train-ids'); a .flagged.csv is written beside it.
        share: fraction flagged, by absolute or by relative error of either target.
        split: which corals to screen.
    """
    from coralmeter.train.filter import filter_dataset

    kept, flagged = filter_dataset(run, dataset, out, share=share, split=split)
    print(f"flagged {len(flagged)} corals, kept {len(kept)}; ids in {out}")


def calibrate(out: Path, fit: Optional[list[Path]] = None, reference: Optional[Path] = None,
              checkpoint: Optional[Path] = None,
              reference_split: Literal[SPLITS + ("all",)] = "train", fit_split: Literal[SPLITS + ("all",)] = "all",
              keep_widening: bool = False, unlike: Optional[list[Path]] = None,
              second_opinion: Optional[Path] = None, blurred: Optional[list[Path]] = None,
              cut: Optional[list[Path]] = None) -> None:
    """Fit how σ widens for inputs unlike the training set; write the calibrated model.

    Args:
        out: the calibrated model file to write (.pt).
        fit: calibration datasets held out from training, each one source (the validation split,
            other captures, other generators), extracted as the model's recipe says; DIR@carve
            reads a dataset's carve clouds instead, forced on the model (as predict --force).
        reference: a dataset of the model's training corals, extracted as trained.
        checkpoint: the model to calibrate (default: the shipped model).
        reference_split: which corals of the reference dataset.
        fit_split: which corals of each calibration dataset.
        keep_widening: keep the model's fitted σ widening and its descriptor reference as they are;
            add only the embedding reference and fit the unfamiliar-shape alarm (σ is unchanged but for
            --unlike's widening).
        unlike: calibration datasets of sources unlike the training corals (e.g. Infinigen corals of
            seeds >= 10 000): their colonies and --fit's that raise unfamiliar_shape fit how much σ widens
            when it is raised; they fit nothing else (without them σ does not widen with the alarm).
        second_opinion: a second model trained on other inputs (e.g. the shipped default.pt beside a photo
            model): σ also widens with how far its answer lies from the model's; predict runs it too, so it
            must stay beside --out or among the shipped weights.
        blurred: a photo model's calibration datasets of held-out colonies photographed blurred
            (reconstruct-dataset's output): their blurred captures fit how much σ widens for photos blurrier
            than the training photos. Given alone (no --fit, --reference), the model's calibration is
            kept and only this is fitted.
        cut: calibration datasets of held-out colonies captured from near (render --margin below 1, then
            reconstruct-dataset for a photo model): their captures in which the frame cuts the colony in a
            tenth or more of the views fit how much σ widens for such close-ups (the colony_cut warning).
            Given alone, as --blurred.
    """
    from coralmeter.evaluate.calibrate import calibrate as run_calibration
    from coralmeter.inference import load_model

    report = run_calibration(checkpoint, reference, fit or [], out, reference_split=reference_split,
                             fit_split=fit_split, keep_widening=keep_widening, unlike=unlike or [],
                             second_opinion=second_opinion, blurred=blurred or [], cut=cut or [])
    print(f"{'source':24s} {'n':>4s}  volume 90% coverage  area 90% coverage  unfamiliar_shape")
    for source, entry in report.items():
        v, a = entry["volume"], entry["surface_area"]
        print(f"{source:24s} {entry['n']:4d}  {v['coverage_before']:.2f} → {v['coverage_after']:.2f}"
              f"          {a['coverage_before']:.2f} → {a['coverage_after']:.2f}        {entry['unfamiliar_shape']:.2f}")
    novelty = load_model(out).novelty
    widening = novelty.alarm_widening
    if widening:
        print(f"σ of an unfamiliar shape widened ×{widening['volume']:.2f} (volume), ×{widening['surface_area']:.2f} (area)")
    if novelty.blur_widening:
        low, high = novelty.blur_range
        print(f"σ of blurred photos (texture beyond {low:.2f} px; calibrated to {high:.2f} px) widened "
              f"×{novelty.blur_widening['volume']:.2f} (volume), ×{novelty.blur_widening['surface_area']:.2f} (area)")
    if novelty.cut_widening:
        low, high = novelty.cut_range
        print(f"σ of close-ups (the frame cutting the colony in {low:.0%} of the views or more; calibrated to {high:.0%}) "
              f"widened ×{novelty.cut_widening['volume']:.2f} (volume), ×{novelty.cut_widening['surface_area']:.2f} (area)")
        if novelty.cut_alarm is not None:
            print(f"close-ups' own shape alarm: embedding feature above {novelty.cut_alarm:.2f} (whole colonies': "
                  f"{novelty.shape_alarm:.2f})")
    print(f"written to {out}")


def _default_cache_dir() -> Path:
    import os

    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "coralmeter" / "descriptors"


def reconstruct(photos: Positional[Path], out: Path,
                options: Annotated[ReconstructOptions, Flat] = ReconstructOptions()) -> None:
    """Turn a folder of photos of one colony into a scene folder (cameras, masks, depth, scale).

    Args:
        photos: a folder of JPEG/PNG photos of one colony, taken around it (EXIF kept).
        out: the scene folder to write (not inside the photo folder).
        options: how.
    """
    from coralmeter.reconstruct.pipeline import reconstruct as run_reconstruct

    report = run_reconstruct(photos, out, options, progress=True)
    cameras = report["cameras"]
    scale = report.get("scale", {})
    print(f"{report['used']} of {report['photos']} photos registered ({cameras['mapper']}"
          + (f", {cameras['reprojection_px']:.2f} px" if "reprojection_px" in cameras else "") + "); "
          f"masks: {', '.join(sorted(set(report['masks']['method'])))}; "
          + (f"scale: 1 unit = {scale['unit_cm']:.4g} cm ({scale['source']}); " if scale else "scale: unknown; ")
          + f"{report['seconds']['total']:.0f} s → {out}")
    if cameras.get("missing_photos"):
        print(f"not registered: {', '.join(cameras['missing_photos'])}")


def reconstruct_dataset(source: Path, out: Path, options: Annotated[ReconstructOptions, Flat] = ReconstructOptions(),
                        sfm_share: float = 0.2, split: Literal[SPLITS + ("all",)] = "all", limit: int = 0,
                        seed: int = 0, workers: int = 1) -> None:
    """Photo-path dataset: every rendered coral's photos (RGB renders) reconstructed as a user's would be.

    Args:
        source: a dataset rendered with RGB images (render without --no-rgb; --texture and --background make them photo-like).
        out: the photo dataset to write (same ids and ground truth; resumed when it exists).
        options: how the photos are reconstructed.
        sfm_share: fraction of corals whose cameras come from structure from motion (the rest keep the render's).
        split: which corals of the source.
        limit: at most this many corals (0 = all).
        seed: draws which corals run structure from motion.
        workers: local worker processes.
    """
    from coralmeter.reconstruct.dataset import reconstruct_dataset as run

    counts = run(source, out, options, sfm_share=sfm_share, split=split, limit=limit, seed=seed, workers=workers)
    print(f"reconstructed {counts['written']} corals into {out} ({counts['skipped']} already there, "
          f"{counts['refused']} refused now, {counts['refused_before']} before; see refused.json)")


def predict(scene: Positional[Path], checkpoint: Optional[Path] = None, extractor: Optional[ExtractorName] = None,
            max_dimension: Optional[str] = None, json_output: Annotated[bool, tyro.conf.arg(name="json")] = False,
            force: bool = False, cache: bool = True, scene_out: Optional[Path] = None,
            photos: Annotated[ReconstructOptions, tyro.conf.arg(name="photos")] = ReconstructOptions()) -> None:
    """Predict the volume and surface area of one colony from its scene folder or a folder of its photos.

    Args:
        scene: a scene folder (transforms.json, images, masks, depth), or a folder of photos, which is
            reconstructed first.
        checkpoint: a .ckpt or .pt (default: the shipped model for the scene's capture kind).
        extractor: point extractor (default: the one the model was trained on, with its options).
        max_dimension: the colony's real largest extent, e.g. 12.5cm, for answers in cm³ / cm².
        json_output: print one JSON object instead of a table.
        force: measure clouds made otherwise than the model's training clouds (with a warning).
        cache: keep the scene's descriptors in $XDG_CACHE_HOME/coralmeter (or ~/.cache/coralmeter) for the next run.
        scene_out: for photos: where the reconstructed scene goes (default: a new folder <photos>_scene beside them).
        photos: for photos: how they are reconstructed (as 'coralmeter reconstruct').
    """
    if max_dimension is not None:
        parse_length_cm(max_dimension)  # refuse a bad length before the model loads
    from coralmeter.predict import format_table, predict_photos, predict_scene
    from coralmeter.reconstruct.pipeline import is_photo_folder

    arguments = dict(checkpoint=checkpoint, extractor=extractor, max_dimension=max_dimension, force=force,
                     cache_dir=_default_cache_dir() if cache else None)
    if is_photo_folder(scene):
        result, _ = predict_photos(scene, scene_out=scene_out, options=photos, progress=not json_output, **arguments)
    else:
        result, _ = predict_scene(scene, **arguments)
    print(json.dumps(result.to_dict()) if json_output else format_table(result))


def demo(out: Path = Path("demo_out"), count: int = 7, seed: int = 900_000, width: int = 512, height: int = 384,
         views: int = 30, workers: int = 2) -> None:
    """The main job end to end: fresh corals → photo-like renders → predict from the photos alone, with a table and a figure.

    Args:
        out: working folder (a dataset folder plus the figure and table).
        count: corals to make (seven: one of each of the first seven growth forms).
        seed: dataset seed (far from any used for training).
        width: image width, pixels.
        height: image height, pixels.
        views: ring views per coral.
        workers: local worker processes.
    """
    from coralmeter.demo import run_demo

    print(run_demo(out, count=count, seed=seed, width=width, height=height, views=views, workers=workers))


def _option(args: list[str], name: str, default: str) -> str:
    """The value of ``--name VALUE`` or ``--name=VALUE`` in ``args`` (the last one wins), else ``default``."""
    value = default
    for index, arg in enumerate(args):
        if arg == name and index + 1 < len(args):
            value = args[index + 1]
        elif arg.startswith(name + "="):
            value = arg.split("=", 1)[1]
    return value


def commands(args: list[str]) -> dict[str, Callable[..., None]]:
    """The subcommands; ``extract`` and ``train`` take their options from the ``--extractor`` and
    ``--preset`` given in ``args``."""
    subcommand = args[0] if args else ""
    extractor = _option(args, "--extractor", "depth") if subcommand == "extract" else "depth"
    chosen_preset = _option(args, "--preset", "cpu") if subcommand == "train" else "cpu"
    return {
        "generate": generate,
        "import-mesh": import_mesh,
        "render": render,
        "extract": _extract_command(EXTRACTORS.check(extractor)),
        "train": _train_command(PRESETS.check(chosen_preset)),
        "evaluate": evaluate,
        "baseline": baseline,
        "filter": filter_corals,
        "calibrate": calibrate,
        "reconstruct": reconstruct,
        "reconstruct-dataset": reconstruct_dataset,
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
        subcommands = commands(args)
        tyro.extras.subcommand_cli_from_dict(subcommands, args=args, prog="coralmeter",
                                             description="Coral volume and surface area from sparse multi-view images.")
    except CoralmeterError as error:
        if debug:
            raise
        print(f"coralmeter: error: {error}", file=sys.stderr)
        return 2
    except OSError as error:
        if debug:
            raise
        where = f" {error.filename}" if error.filename else ""
        print(f"coralmeter: error: cannot use{where}: {error.strerror or error}: check the path and its permissions",
              file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("coralmeter: interrupted", file=sys.stderr)
        return 130
    return 0


if __name__ == "__main__":
    sys.exit(main())
