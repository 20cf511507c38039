"""Reasons to doubt a measurement: the checks behind ``predict``'s ``warnings`` and its refusals.

Each warning is ``{"code": ..., "message": ...}`` with a stable short code:

| code | when |
|---|---|
| ``few_views`` | fewer than half the views of the model's training scenes (photographs: fewer than 12) |
| ``views_unregistered`` | some of the photos a scene was reconstructed from did not register: the colony is measured from the others |
| ``focal_refitted`` | the photos' known focal length (EXIF, ``--focal-px``, ``--intrinsics``) did not fit them, and structure from motion refitted it (an in-air focal length under water behind a flat port is 1.33 times too short) |
| ``focal_mismatch`` | the photos' known focal length did not fit them and was kept (``--sfm.no-refit-focal``, or the photos' own focal lengths moved unlike): shapes come out stretched or flattened |
| ``masks_empty`` | some views' masks show no coral |
| ``mask_full`` | some masks cover the whole image: the colony is cut by the frame, or the mask is wrong |
| ``colony_cut`` | in a tenth or more of the views the colony runs off the frame (its mask covers more than 2 % of the image's edge): the model learnt from colonies seen whole |
| ``mask_mismatch`` | some masks' areas lie more than 10 times from the median mask's: masks made from photos that took the background, or missed most of the colony |
| ``extractor_forced`` | the cloud comes from another extractor than the model was trained on |
| ``recipe_mismatch`` | the cloud was extracted with other options than the training clouds |
| ``capture_differs`` | the scene was captured otherwise than the training scenes (render settings; for photos, a colony spanning other pixels than in the training photos, or photos blurrier than any of them) |
| ``points_filtered`` | most points were dropped as outliers before the colony's size was measured |
| ``out_of_range`` | descriptors of the capture lie beyond the range of the model's training corals (``inference.descriptors_out_of_range``) |
| ``unfamiliar`` | the input is far from the training corals (descriptors, views, a second model's disagreement), so σ was widened more than ×1.5 (apart from the shape alarm's widening) |
| ``beyond_calibration`` | the input lies farther from the training corals than any calibration coral did: σ widened only as far as calibrated, and may be too small |
| ``unfamiliar_shape`` | captured like the training scenes, yet what the network makes of the colony lies farther from its training corals than 95 % of the calibration corals captured so: μ and σ may both be wrong |
| ``sigma_uncalibrated`` | the checkpoint's σ was never calibrated |
| ``scale_unknown`` | no length was given: the answer is in normalised units |
| ``scale_conflict`` | ``--max-dimension`` and the scene's own scale disagree by more than 2 %: the numbers use ``--max-dimension`` |

A scene with fewer than :data:`MIN_VIEWS` views, or whose masks show the colony in none of
them, is refused instead (:class:`~coralmeter.errors.CoralmeterError`).
"""

from __future__ import annotations

from pathlib import Path

from coralmeter.errors import CoralmeterError
from coralmeter.extract.base import PointCloud
from coralmeter.inference import Prediction
from coralmeter.novelty import WIDENED_WARNING
from coralmeter.io.scene import Scene
from coralmeter.reconstruct.pipeline import (COLONY_PIXELS, CUT_VIEWS_SHARE, RECONSTRUCT_KEY, TRAINED_SPAN,
                                             WHOLE_IMAGE_SHARE, colony_span, frame_cuts, photo_texture_scale)
from coralmeter.reconstruct.sfm import FOCAL_CAUSE
from coralmeter.recipe import InputRecipe, capture_kind

MIN_VIEWS = 3
"""Fewer views than this are refused: no extractor can place a colony's surface from them."""
FEW_VIEWS_SHARE = 0.5
"""A scene with fewer than this share of the training scenes' views gets ``few_views``."""
PHOTO_FEW_VIEWS = 12
"""A photographed scene with fewer views than this gets ``few_views``."""
OUTLIER_SHARE = 0.5
"""Share of a cloud's points dropped from its bounding box above which ``points_filtered`` is raised."""
FULL_MASK_SHARE = WHOLE_IMAGE_SHARE
"""A mask covering more than this share of its image is ``mask_full``."""
SPAN_MARGIN = 1.1
"""A photographed scene's span may lie this factor beyond :data:`TRAINED_SPAN` before ``capture_differs`` is raised."""
TRAINED_TEXTURE_SCALE = (0.59, 0.78)
"""5th and 95th percentiles, over the photo model's training captures, of the pixels their photos' finest texture spans
(``reconstruct.masks.texture_scale``, median over a capture's photos; at most 0.82). Beyond
``reconstruct.masks.AGREEMENT_BLURRED_SCALE`` (0.9) a scene is ``capture_differs``."""
BLURRED_VOLUME_SHIFT = -0.10
"""How much lower the photo model reads colonies' volumes from photos blurred by 1.2 pixels (BENCHMARKS.md, "0.26.0")."""
MISMATCH_AREA_RATIO = 10.0
"""A mask whose area is more than this factor from the median mask's is ``mask_mismatch`` (a fan seen edge-on
shows a fifth or so of its face-on area; a tabular colony's masks that missed it, a thirtieth of the three that did not)."""

WarningEntry = dict[str, str]
"""``{"code": ..., "message": ...}``."""


def warning(code: str, message: str) -> WarningEntry:
    """One entry of ``predict``'s ``warnings``."""
    return {"code": code, "message": message}


def capture_warnings(scene: Scene, recipe: InputRecipe, needs_masks: bool) -> list[WarningEntry]:
    """Doubts about a scene before anything is extracted from it.

    Args:
        scene: the scene.
        recipe: the model's recipe (its training scenes' views).
        needs_masks: whether the extractor or the model reads the masks (then every mask is
            read and checked).

    Raises:
        CoralmeterError: for fewer than :data:`MIN_VIEWS` views, or masks that show the colony
            in no view, or a broken mask file (named).
    """
    views = len(scene.frames)
    if views < MIN_VIEWS:
        raise CoralmeterError(f"{scene.root} has {views} view(s): a measurement needs at least {MIN_VIEWS}, "
                              "and many more (the shipped model was trained on 30) for a trustworthy one")
    found: list[WarningEntry] = []
    trained = recipe.render.get("views") if capture_kind(scene) == recipe.capture == "rendered" else None
    if trained and views < FEW_VIEWS_SHARE * trained:
        found.append(warning("few_views", f"{views} views, against {trained} in the model's training scenes: "
                                          "expect larger errors (a calibrated model widens σ for them)"))
    elif trained is None and views < PHOTO_FEW_VIEWS:
        found.append(warning("few_views", f"{views} views: fewer than {PHOTO_FEW_VIEWS} leave much of the colony unseen"))
    found += _unregistered(scene)
    found += _focal(scene)
    if needs_masks and all(frame.mask_path is not None for frame in scene.frames):
        empty, full, cut, areas, masks = [], [], [], {}, []
        for index, frame in enumerate(scene.frames):
            mask = frame.load_mask()
            masks.append(mask)
            if not mask.any():
                empty.append(index)
            elif mask.mean() > FULL_MASK_SHARE:
                full.append(index)
            else:
                areas[index] = float(mask.mean())
                if frame_cuts(mask):
                    cut.append(index)
        if len(empty) == views:
            raise CoralmeterError(f"{scene.root}: no view's mask shows the colony (all {views} are empty): "
                                  "check the masks (255 = coral)")
        if empty:
            found.append(warning("masks_empty", f"the masks of {len(empty)} of {views} views are empty "
                                                f"(views {_list(empty)}): those views add nothing"))
        if full:
            found.append(warning("mask_full", f"the masks of {len(full)} of {views} views cover the whole image "
                                              f"(views {_list(full)}): the colony is cut by the frame, or the masks are wrong"))
        if cut and len(cut) >= CUT_VIEWS_SHARE * views:
            found.append(warning("colony_cut", f"the colony runs off the frame in {len(cut)} of {views} views "
                                               f"(views {_list(cut)}): what lies beyond the frame is seen from fewer "
                                               "views, and the model learnt from colonies seen whole (a model calibrated "
                                               "with --cut widens σ for it); step back so that the whole colony fits in "
                                               "every photo"))
        from coralmeter.reconstruct.masks import far_from_median

        odd = [index for index, far in zip(areas, far_from_median(list(areas.values()), MISMATCH_AREA_RATIO)) if far]
        if odd:
            found.append(warning("mask_mismatch", f"the masks of {len(odd)} of {views} views are more than "
                                                  f"{MISMATCH_AREA_RATIO:g} times larger or smaller than the median "
                                                  f"view's (views {_list(odd)}): some masks are wrong (they took the "
                                                  "background, or missed the colony); check masks/, or give --masks"))
        if recipe.capture == "photos":
            found += _photo_span(scene, colony_span(masks))
    if recipe.capture == "photos":
        found += _photo_blur(scene)
    return found


def _photo_span(scene: Scene, span: float) -> list[WarningEntry]:
    """``capture_differs`` when a scene of the photo path shows the colony at another size, in pixels, than the
    photo model's training photos did: every step works in pixels, so the model reads it otherwise."""
    if RECONSTRUCT_KEY not in scene.meta or not span:
        return []
    low, high = TRAINED_SPAN
    if low / SPAN_MARGIN <= span <= high * SPAN_MARGIN:
        return []
    if span > high:
        read_again = scene.meta[RECONSTRUCT_KEY].get("photo_scale", {}).get("first_pass", {}).get("read_again")
        advice = (f"reconstruct the photos again with --colony-pixels {COLONY_PIXELS:g} (the default)" if not read_again
                  else f"read at {read_again['max_image_size']} pixels, their masks lost the colony (a colony that fills "
                       "the frame hides the ground round it), so they were read larger; step back so that the whole "
                       "colony fits in every photo")
        return [warning("capture_differs", f"the colony spans {span:.0f} pixels in the scene's photos, against "
                                           f"{low:.0f}-{high:.0f} in the photo model's training photos: every step "
                                           f"works in pixels, and the model reads a colony seen larger as smaller; {advice}")]
    return [warning("capture_differs", f"the colony spans only {span:.0f} pixels in the scene's photos, against "
                                       f"{low:.0f}-{high:.0f} in the photo model's training photos: expect larger "
                                       "errors; photograph the colony larger in the frame, or give larger photos")]


def _photo_blur(scene: Scene) -> list[WarningEntry]:
    """``capture_differs`` when a scene of the photo path was reconstructed from photos blurrier than any of the
    photo model's training photos (``reconstruct.masks.capture_texture_scale``)."""
    from coralmeter.reconstruct.masks import AGREEMENT_BLURRED_SCALE

    blur = photo_texture_scale(scene)
    if blur is None or blur <= AGREEMENT_BLURRED_SCALE:
        return []
    low, high = TRAINED_TEXTURE_SCALE
    return [warning("capture_differs", f"the photos are blurred: their finest texture spans {blur:.2f} pixels, against "
                                       f"{low:.2f}-{high:.2f} in the photo model's training photos, and the model reads "
                                       f"blurred colonies smaller ({BLURRED_VOLUME_SHIFT:+.0%} in volume at a 1.2-pixel "
                                       "blur; a calibrated photo model widens σ for it); photograph the colony in "
                                       "focus, with a faster shutter")]


def _unregistered(scene: Scene) -> list[WarningEntry]:
    """``views_unregistered`` for a scene reconstructed from photos of which some did not register."""
    report = scene.meta.get(RECONSTRUCT_KEY)
    if not isinstance(report, dict) or not isinstance(report.get("photos"), int):
        return []
    given, used = report["photos"], report.get("used", len(scene.frames))
    if not isinstance(used, int) or used >= given:
        return []
    missing = report.get("cameras", {}).get("missing_photos") or []
    named = f" ({', '.join(map(str, missing[:6]))}{', ...' if len(missing) > 6 else ''})" if missing else ""
    return [warning("views_unregistered", f"{given - used} of the {given} photos did not register{named}: the colony "
                                          f"is measured from the other {used}, and the sides only they saw are missing; "
                                          "photograph it again with more overlap between neighbouring photos")]


def _focal(scene: Scene) -> list[WarningEntry]:
    """``focal_refitted`` or ``focal_mismatch`` for a scene whose photos' known focal length bundle adjustment moved
    (``reconstruct.sfm.check_focal``)."""
    report = scene.meta.get(RECONSTRUCT_KEY)
    check = report.get("cameras", {}).get("focal") if isinstance(report, dict) else None
    if not isinstance(check, dict) or not check.get("mismatch"):
        return []
    factor, given = float(check["factor"]), check.get("given_px")
    stated = f" ({given:.0f} px at the size the photos were read)" if isinstance(given, (int, float)) else ""
    if check.get("refitted"):
        port = ("; under water behind a flat port, reconstruct them with --sfm.camera-model OPENCV too, for the port "
                "bends the photo as well (pincushion), which a pinhole camera cannot follow"
                if check.get("camera_model", "PINHOLE") == "PINHOLE" else "")
        return [warning("focal_refitted", f"the photos' focal length{stated} did not fit them: bundle adjustment moved "
                                          f"it ×{factor:.2f}, and the cameras use that ({FOCAL_CAUSE}){port}; if the "
                                          "photos were not taken under water, check the camera's EXIF, or give "
                                          "--focal-px")]
    why = ("kept as given (--sfm.no-refit-focal)" if check.get("agree")
           else "kept, for the photos' own focal lengths moved unlike (from "
                f"×{factor * check['spread'][0]:.2f} to ×{factor * check['spread'][1]:.2f})")
    return [warning("focal_mismatch", f"the photos' focal length{stated} does not fit them: bundle adjustment moves it "
                                      f"×{factor:.2f}, but it was {why}: the colony comes out stretched or flattened, "
                                      "and every number with it; give the right --focal-px, or --intrinsics")]


def cloud_warnings(cloud: PointCloud) -> list[WarningEntry]:
    """Doubts about an extracted cloud."""
    before = int(cloud.meta.get("n_before_selection", len(cloud)) or 0)
    outliers = int(cloud.meta.get("n_outliers_for_scale", 0) or 0)
    if before and outliers > OUTLIER_SHARE * before:
        return [warning("points_filtered", f"{outliers} of {before} points were outliers to the colony's bounding box: "
                                           "its size, and so every number, is uncertain")]
    return []


def descriptor_warnings(out_of_range: int, total: int) -> list[WarningEntry]:
    """Doubts from descriptors beyond the training range (``out_of_range`` of ``total`` values)."""
    if out_of_range:
        return [warning("out_of_range", f"{out_of_range} of {total} descriptors of this capture lie beyond the training "
                                        "set's range: the colony or the capture is unlike any the model learnt from")]
    return []


def novelty_warnings(prediction: Prediction) -> list[WarningEntry]:
    """Doubts from a σ that had to be widened much for an input unlike the training corals."""
    novelty = prediction.novelty
    if not novelty:
        return []
    found = []
    if novelty.get("unfamiliar_shape"):
        found.append(warning("unfamiliar_shape",
                             f"what the network makes of this colony lies farther from its training corals "
                             f"({novelty['embedding_distance']:.2f}× their spacing) than it does for 95 % of held-out "
                             f"{'close-ups' if novelty.get('cut_widening') else 'colonies captured alike'} "
                             f"({1 + novelty['shape_alarm']:.2f}×): its shape may be one the "
                             "model never learnt, and the numbers and their σ may both be wrong; check it another way"
                             + _alarm_widening(novelty.get("alarm_widening"))))
    beyond = novelty.get("beyond_calibration") or []
    if beyond:
        found.append(warning("beyond_calibration",
                             f"the input lies beyond the calibration corals in {', '.join(beyond)}: σ widens only as "
                             "far as they reach, so the interval may be too narrow; check the colony another way"))
    # the alarm's own widening is told by unfamiliar_shape, the blur's by capture_differs, the cut's by colony_cut;
    # this warning tells the rest
    alarm, blur = novelty.get("alarm_widening") or {}, novelty.get("blur_widening") or {}
    cut = novelty.get("cut_widening") or {}
    widening = {target: factor / alarm.get(target, 1.0) / blur.get(target, 1.0) / cut.get(target, 1.0)
                for target, factor in novelty["widening"].items()}
    if max(widening.values()) <= WIDENED_WARNING:
        return found
    distance, seen = novelty.get("descriptor_distance"), novelty.get("embedding_distance")
    why = [] if distance is None else [f"its descriptors lie {distance:.1f}× as far from the training corals as "
                                       "they lie from each other"]
    why += [] if seen is None else [f"what the network makes of it lies {seen:.1f}× as far from what it makes of them"]
    why += _second_opinion(novelty.get("second_opinion"), prediction)
    return [warning("unfamiliar", f"σ widened ×{widening['volume']:.1f} (volume) and ×{widening['surface_area']:.1f} "
                                  f"(area) because the input is unlike the training set"
                                  + (": " + "; ".join(why) if why else ""))] + found


def _second_opinion(second: dict | None, prediction: Prediction) -> list[str]:
    """The reason a second model's answer gives, when it lies more than 10 % from this one's."""
    if not second:
        return []
    ratios = {target: second[target] / getattr(prediction, target) for target in ("volume", "surface_area")}
    if all(abs(ratio - 1.0) <= 0.1 for ratio in ratios.values()):
        return []
    return [f"a second model ({Path(second['checkpoint']).name}) reads it as {ratios['volume']:.2f}× the volume and "
            f"{ratios['surface_area']:.2f}× the area"]


def _alarm_widening(factors: dict[str, float] | None) -> str:
    if not factors:
        return ""
    return (f" (σ is widened ×{factors['volume']:.1f} in volume and ×{factors['surface_area']:.1f} in area for it, as "
            "much as calibration colonies of other sources beyond the alarm needed)")


def result_warnings(recipe: InputRecipe, scene: Scene, cloud: PointCloud, prediction: Prediction,
                    calibrated: bool) -> list[WarningEntry]:
    """Doubts about a measurement once made: the cloud and scene against the recipe, the
    cloud's outliers, descriptors beyond the training range, a widened or uncalibrated σ."""
    found = []
    differences = recipe.cloud_differences(cloud)
    if differences and differences[0].startswith("extractor:"):
        found.append(warning("extractor_forced", f"the model was trained on {recipe.extractor!r} clouds, not "
                                                 f"{cloud.meta.get('extractor')!r}: expect biased numbers"))
    elif differences:
        found.append(warning("recipe_mismatch", "the cloud differs from the training clouds: " + "; ".join(differences)))
    differences = recipe.scene_differences(scene)
    if differences:
        found.append(warning("capture_differs", "the scene was captured otherwise than the training scenes: "
                                                + "; ".join(differences)))
    found += cloud_warnings(cloud)
    found += descriptor_warnings(prediction.descriptors_out_of_range, prediction.n_descriptors)
    found += novelty_warnings(prediction)
    if not calibrated:
        found.append(warning("sigma_uncalibrated", "the checkpoint has no σ calibration: σ is the network's own"))
    return found


def _list(indices: list[int], most: int = 8) -> str:
    shown = ", ".join(str(i) for i in indices[:most])
    return shown + (", …" if len(indices) > most else "")
