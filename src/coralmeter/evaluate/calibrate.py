"""``coralmeter calibrate``: fit a model's σ widening for inputs unlike its training set.

A reference set (training corals, as the model was trained on them) fixes what "like the
training set" means; calibration sets held out from training — the validation split, and
captures or sources unlike it (fewer views, other layouts, other generators) — fix how much σ
must grow with the distance from it (:mod:`coralmeter.novelty`). The result is a copy of the
model file with the widening in its record; ``predict`` and ``evaluate`` then apply it.

A photo model's σ can also be widened for blurred photos (``blurred``: reconstructions of
held-out colonies photographed out of focus), and any model's for close-ups, in whose views the frame
cuts the colony (``cut``), on their own, keeping the rest of its calibration.
"""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inference import (LoadedModel, capture_geometry, export_weights, load_model, predict_cloud,
                                  scene_cut_share, scene_texture_scale, second_answer, second_opinion_path,
                                  standardised_descriptors)
from coralmeter.inputs import TARGETS
from coralmeter.io.dataset import Dataset
from coralmeter.io.scene import load_scene
from coralmeter.models.descriptors import DescriptorCache, model_descriptors
from coralmeter.novelty import (K_NEIGHBOURS, CalibrationRow, EmbeddingReference, Novelty, coverage, disagreement,
                                fit_alarm_widening, fit_blur_widening, fit_cut_widening, fit_shape_alarm,
                                fit_widening)

log = logging.getLogger(__name__)


def _corals(model: LoadedModel, dataset_root: Path, split: str, extractor: str | None = None):
    """(record, cloud, scene, cache) of each coral of a split that has the model's clouds (or, forced,
    another extractor's)."""
    dataset = Dataset(dataset_root).require()
    extractor = extractor or model.recipe.extractor
    for record in dataset.records(split):
        path = dataset.points_path(record.id, extractor)
        if not path.is_file():
            continue
        cloud = PointCloud.load(path)
        if extractor == model.recipe.extractor:
            model.recipe.check_cloud(cloud, str(path))
        yield record, cloud, load_scene(dataset.scene_dir(record.id)), \
            DescriptorCache(dataset.descriptors_path(record.id, extractor))


def reference_set(model: LoadedModel, dataset_root: str | Path, split: str = "train",
                  progress: bool = False) -> Novelty:
    """The (unfitted) novelty measure over a dataset split's standardised descriptors and the
    network's embeddings of them."""
    from tqdm.auto import tqdm

    if not model.network.n_descriptors:
        raise CoralmeterError(f"{model.source} reads no descriptors: its σ cannot be widened by distance to the "
                              "training set (train with the descriptors on)")
    standard, views, sided, embeddings = [], [], [], []
    for _, cloud, scene, cache in tqdm(list(_corals(model, Path(dataset_root), split)), desc="reference",
                                       disable=not progress, unit="coral"):
        standard.append(standardised_descriptors(model, model_descriptors(model.settings, cloud, scene, cache)))
        embeddings.append(predict_cloud(model, cloud, calibrated=False, scene=scene, cache=cache).embedding)
        count, one_sided = capture_geometry(scene, cloud.centre)
        views.append(count)
        sided.append(one_sided)
    if len(standard) <= K_NEIGHBOURS:
        raise CoralmeterError(f"{dataset_root} has {len(standard)} {split} corals with {model.recipe.extractor} "
                              f"clouds: a reference set needs more than {K_NEIGHBOURS} (hundreds are better; extract "
                              "the split first)")
    # the fewest views the training saw (a twentieth of its scenes had as few or fewer): σ widens below them
    novelty = Novelty.from_reference(np.stack(standard), trained_views=int(np.percentile(views, 5)),
                                     trained_one_sided=float(np.median(sided)))
    novelty.embedding = EmbeddingReference.from_embeddings(np.stack(embeddings))
    return novelty


def split_fit_entry(entry: str | Path) -> tuple[Path, str | None]:
    """``DIR`` or ``DIR@EXTRACTOR`` (that extractor's clouds, forced on the model) → (folder, extractor)."""
    text = str(entry)
    folder, at, extractor = text.rpartition("@")
    if at and extractor and "/" not in extractor:
        from coralmeter.extract import EXTRACTORS

        return Path(folder), EXTRACTORS.check(extractor)
    return Path(text), None


def calibration_rows(model: LoadedModel, novelty: Novelty, dataset_root: str | Path, split: str = "all",
                     source: str | None = None, progress: bool = False,
                     extractor: str | None = None, texture: bool = False) -> list[CalibrationRow]:
    """Each coral's truth, μ, network σ and novelty features (``extractor``: another extractor's
    clouds, as ``predict --force`` would measure them; ``texture``: also how blurred each scene's photos are, and
    how many of its views the frame cuts)."""
    from tqdm.auto import tqdm

    forced = extractor is not None and extractor != model.recipe.extractor
    source = source or Path(dataset_root).name + (f"@{extractor}" if forced else "")
    extractor = extractor or model.recipe.extractor
    rows = []
    for record, cloud, scene, cache in tqdm(list(_corals(model, Path(dataset_root), split, extractor)), desc=source,
                                            disable=not progress, unit="coral"):
        prediction = predict_cloud(model, cloud, calibrated=False, scene=scene, cache=cache)
        standard = standardised_descriptors(model, model_descriptors(model.settings, cloud, scene, cache))
        mean = {t: float(getattr(prediction, t)) for t in TARGETS}
        second = second_answer(model, cloud, scene=scene, cache=cache)
        rows.append(CalibrationRow(source=source, truth={t: float(getattr(record, t)) for t in TARGETS},
                                   mean=mean, network_std=dict(prediction.network_std),
                                   features=novelty.features(standard, *capture_geometry(scene, cloud.centre),
                                                             forced=forced, embedding=prediction.embedding,
                                                             disagreement=None if second is None
                                                             else disagreement(mean, second)),
                                   coral_id=record.id, texture_scale=scene_texture_scale(scene) if texture else None,
                                   cut_share=scene_cut_share(scene) if texture else None))
    if not rows:
        raise CoralmeterError(f"no {split} corals of {dataset_root} have {extractor} clouds: "
                              "run 'coralmeter extract' for them first")
    return rows


def fit_novelty(novelty: Novelty, rows: Sequence[CalibrationRow], before: dict[str, float],
                keep_widening: bool = False, unlike: Sequence[CalibrationRow] = ()) -> dict[str, Any]:
    """Fit the widening of every target (and the shape alarm) into ``novelty``; return coverage per source before
    and after, and the share of each source's corals called an unfamiliar shape.

    Args:
        before: the model's σ calibration factors until now (for the "before" coverage).
        keep_widening: fit only the shape alarm; keep the widening ``novelty`` has.
        unlike: calibration corals of sources unlike the training set. With them, the alarm's own
            widening is fitted on the corals of ``rows`` and ``unlike`` beyond the alarm; they fit
            nothing else. Without them, σ is not widened by the alarm.
    """
    if not keep_widening:
        for target in TARGETS:
            c, w, _ = fit_widening(rows, target)
            novelty.scale[target], novelty.weights[target] = c, w
        novelty.feature_max = np.stack([r.features for r in rows]).max(axis=0).tolist()
    novelty.shape_alarm = None if novelty.embedding is None else fit_shape_alarm(rows)
    novelty.alarm_widening = None
    if unlike and novelty.shape_alarm is not None:
        factors = {target: fit_alarm_widening([*rows, *unlike], novelty, target) for target in TARGETS}
        novelty.alarm_widening = None if None in factors.values() else factors
    report: dict[str, Any] = {}
    rows = [*rows, *unlike]
    for source in dict.fromkeys(r.source for r in rows):
        part = [r for r in rows if r.source == source]
        report[source] = {"n": len(part), "unfamiliar_shape": float(np.mean([
            novelty.unfamiliar_shape(r.features, r.cut_share) for r in part])), **{
            target: {"coverage_before": coverage(part, target, None, before[target]),
                     "coverage_after": coverage(part, target, novelty),
                     "mape": 100 * float(np.mean([abs(r.mean[target] - r.truth[target]) / r.truth[target] for r in part])),
                     "mean_features": np.stack([r.features for r in part]).mean(axis=0).round(4).tolist()}
            for target in TARGETS}}
    return report


def calibrate(checkpoint: str | Path | None, reference: str | Path | None, fit: Sequence[str | Path], out: str | Path,
              reference_split: str = "train", fit_split: str = "all", progress: bool = True,
              keep_widening: bool = False, unlike: Sequence[str | Path] = (),
              second_opinion: str | Path | None = None, blurred: Sequence[str | Path] = (),
              cut: Sequence[str | Path] = ()) -> dict[str, Any]:
    """Fit the σ widening of a model and write the widened model to ``out``.

    Args:
        checkpoint: the model (default: the shipped one).
        reference: a dataset of the model's training corals, extracted as trained (None, with no
            ``fit``: only the blur and cut widenings are fitted, on ``blurred`` and ``cut``).
        fit: calibration datasets held out from training (each one source); ``DIR@EXTRACTOR``
            reads that extractor's clouds, forced on the model (what ``predict --force`` does).
        out: the model file to write (``.pt``).
        reference_split: which of the reference dataset's corals.
        fit_split: which corals of each calibration dataset.
        keep_widening: keep the model's fitted widening (scale, weights, their caps and its descriptor
            reference) and only add the embedding reference of ``reference`` and the shape alarm fitted
            on ``fit``: σ stays as it was (but for ``unlike``'s widening of unfamiliar shapes), the
            ``unfamiliar_shape`` warning becomes possible.
        unlike: calibration datasets of sources unlike the training corals (``DIR@EXTRACTOR`` as in
            ``fit``). Their corals, and those of ``fit``, beyond the shape alarm fit how much σ widens
            when the alarm is raised; they fit nothing else.
        second_opinion: a second model, trained on other inputs (e.g. the rendered-depth model beside a
            photo model): how far its answer for each calibration coral lies from the model's is two more
            features of the widening (``second_volume``, ``second_area``). ``predict`` then runs it too; it
            must stay beside ``out`` or among the shipped weights, under its name.
        blurred: a photo model's calibration datasets of colonies held out from training whose photos
            were blurred (``reconstruct-dataset``'s reconstructions of them): their captures whose photos'
            texture spans more than ``reconstruct.masks.AGREEMENT_BLURRED_SCALE`` pixels fit the factor on σ
            of a blurred capture (:func:`coralmeter.novelty.fit_blur_widening`); they fit nothing else. With
            no ``reference`` and ``fit``, the model's calibration is kept and only this is fitted (a
            recalibration without ``blurred`` drops it, unless ``keep_widening``).
        cut: calibration datasets of colonies held out from training captured from near, so that the frame cuts
            the colony in some views: their captures with ``reconstruct.pipeline.CUT_VIEWS_SHARE`` or more of
            their views cut fit the factor on σ of such a capture (:func:`coralmeter.novelty.fit_cut_widening`,
            after the blur widening); they fit nothing else, and are kept or dropped as ``blurred`` are.

    Returns:
        Per calibration source: corals, and per target the 90 % coverage before and after, MAPE
        and the mean novelty features.
    """
    out = Path(out)
    if out.suffix != ".pt":
        raise CoralmeterError(f"--out {out}: give a .pt file name for the calibrated model")
    if reference is None and not fit and (blurred or cut):
        return calibrate_captures(checkpoint, out, blurred=blurred, cut=cut, split=fit_split, progress=progress)
    if not fit:
        raise CoralmeterError("give at least one calibration dataset (--fit DIR ...), held out from training")
    if reference is None:
        raise CoralmeterError("give the dataset of the model's training corals (--reference DIR) beside --fit")
    model = load_model(checkpoint)
    if blurred:
        _check_blur_model(model)
    if keep_widening and model.novelty is None:
        raise CoralmeterError(f"{model.source} has no σ widening to keep: calibrate it without --keep-widening")
    if keep_widening and second_opinion is not None:
        raise CoralmeterError("--second-opinion adds features to the σ widening, which --keep-widening keeps as it is: "
                              "give one of them")
    if second_opinion is not None:
        model.second = load_model(second_opinion, second=False)
        found = second_opinion_path(out, Path(second_opinion).name)
        if found.read_bytes() != Path(second_opinion).read_bytes():
            raise CoralmeterError(f"--second-opinion {second_opinion}: the calibrated model would read {found} "
                                  f"instead, another file of the same name; copy {second_opinion} beside {out}")
    fresh = reference_set(model, reference, reference_split, progress=progress)
    novelty = fresh
    if keep_widening:
        novelty = model.novelty
        novelty.embedding = fresh.embedding
    elif second_opinion is not None:
        novelty.second_opinion = Path(second_opinion).name
    else:
        model.second = None

    def measured(entries: Sequence[str | Path]) -> list[CalibrationRow]:
        rows: list[CalibrationRow] = []
        for entry in entries:
            root, extractor = split_fit_entry(entry)
            rows += calibration_rows(model, novelty, root, fit_split, progress=progress, extractor=extractor)
        return rows

    rows, unlike_rows = measured(fit), measured(unlike)
    report = fit_novelty(novelty, rows, model.calibration, keep_widening=keep_widening, unlike=unlike_rows)
    described = f"{reference} ({reference_split}, {len(fresh.reference)} corals)"
    if keep_widening:
        novelty.fitted_on = {**novelty.fitted_on, "embedding_reference": described, "shape_alarm_sources": report}
    else:
        novelty.fitted_on = {"reference": described, "sources": report}
    report.update(_fit_captures(model, novelty, blurred, cut, fit_split, progress))
    model.novelty = novelty
    if not keep_widening:
        model.calibration = dict(novelty.scale)
    model.calibrated = True
    export_weights(model, out)
    return report


def calibrate_captures(checkpoint: str | Path | None, out: str | Path, blurred: Sequence[str | Path] = (),
                       cut: Sequence[str | Path] = (), split: str = "all", progress: bool = True) -> dict[str, Any]:
    """Fit only a model's blur widening on ``blurred`` and cut widening on ``cut`` (as :func:`calibrate`'s) and write
    the model to ``out``, the rest of its calibration as it was (a widening not asked for is kept).

    Returns:
        Per blurred (cut) source: its blurred (cut) captures, and per target the 90 % coverage before and after and
        MAPE.
    """
    model = load_model(checkpoint)
    if blurred:
        _check_blur_model(model)
    if model.novelty is None:
        raise CoralmeterError(f"{model.source} has no σ widening to add a capture's to: calibrate it with --reference "
                              "and --fit first")
    report = _fit_captures(model, model.novelty, blurred, cut, split, progress)
    model.calibrated = True
    export_weights(model, Path(out))
    return report


def _check_blur_model(model: LoadedModel) -> None:
    if model.recipe.capture != "photos":
        raise CoralmeterError(f"--blurred: {model.source} reads {model.recipe.capture} scenes, not photos; only a "
                              "photo model's σ widens for blurred photos")


def _fit_captures(model: LoadedModel, novelty: Novelty, blurred: Sequence[str | Path], cut: Sequence[str | Path],
                  split: str, progress: bool) -> dict[str, Any]:
    """Fit ``novelty``'s blur widening on the blurred datasets, then its cut widening on the cut ones; their captures'
    coverage before and after."""
    from coralmeter.reconstruct.masks import AGREEMENT_BLURRED_SCALE
    from coralmeter.reconstruct.pipeline import CUT_VIEWS_SHARE

    report: dict[str, Any] = {}
    for entries, fit, start, kind, picked, without in (
            (blurred, fit_blur_widening, AGREEMENT_BLURRED_SCALE, "blurred", novelty.blurred, {"texture_scale": None}),
            (cut, fit_cut_widening, CUT_VIEWS_SHARE, "cut", novelty.cut, {"cut_share": None})):
        if not entries:
            continue
        rows: list[CalibrationRow] = []
        for entry in entries:
            root, extractor = split_fit_entry(entry)
            rows += calibration_rows(model, novelty, root, split, progress=progress, extractor=extractor, texture=True)
        fit(rows, novelty, start)
        statistic = next(iter(without))
        chosen = [r for r in rows if picked(getattr(r, statistic))]
        novelty.fitted_on = {**novelty.fitted_on, f"{'blur' if kind == 'blurred' else kind}_sources": {
            source: sum(r.source == source for r in chosen) for source in dict.fromkeys(r.source for r in rows)}}
        for source in dict.fromkeys(r.source for r in chosen):
            part = [r for r in chosen if r.source == source]
            plain = [CalibrationRow(**{**vars(r), **without}) for r in part]
            report[f"{source} ({kind})"] = {"n": len(part), "unfamiliar_shape": float(np.mean([
                novelty.unfamiliar_shape(r.features, r.cut_share) for r in part])), **{
                target: {"coverage_before": coverage(plain, target, novelty),
                         "coverage_after": coverage(part, target, novelty),
                         "mape": 100 * float(np.mean([abs(r.mean[target] - r.truth[target]) / r.truth[target]
                                                      for r in part])),
                         "mean_features": np.stack([r.features for r in part]).mean(axis=0).round(4).tolist()}
                for target in TARGETS}}
    return report
