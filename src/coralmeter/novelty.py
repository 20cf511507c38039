"""How unlike the training set an input is, and the wider σ that follows from it.

The network's σ (and the validation temperature that scales it) is honest only for inputs
like its validation split. A colony of a shape the generator never makes, or a capture with
fewer or other views, gets a σ that is too small. :class:`Novelty` measures two things a
prediction can be unlike the training set in:

* ``descriptors``: the distance of the cloud's standardised descriptors (the same numbers
  the heads read) to their :data:`K_NEIGHBOURS` nearest training corals, relative to the
  typical such distance among the training corals themselves, minus one (0 for a typical
  training coral, clipped at 0);
* ``views``: ``log(trained views / views)`` when the capture has fewer views than the
  training scenes had at the fewest (their 5th percentile; 0 otherwise);
* ``one_sided``: how much the cameras crowd to one side of the colony: the length of the
  mean of the horizontal unit vectors from the colony's centre to the cameras (0 for a full
  ring or sphere, 0.92 for an 80° arc, 1 for a single direction), beyond the training
  scenes' (:attr:`Novelty.trained_one_sided`);
* ``extractor_forced``: 1 when the cloud comes from another extractor than the training
  clouds (``--force``), else 0;
* ``embedding``: the distance of what the network makes of the cloud — the inputs of its
  heads, averaged over the passes — to the training corals' (:class:`EmbeddingReference`:
  standardised, whitened on their leading principal axes, :data:`K_NEIGHBOURS` nearest, in
  units of the typical such distance, minus one, clipped at 0). The hand-made descriptors
  miss shapes the generator never makes (a hollow tube, a table on a stem: within a source the
  error falls as their distance grows); the network's own features see more of the shape;
* ``second_volume``, ``second_area``: how far a second model, trained on other inputs, reads the
  same cloud otherwise (:attr:`Novelty.second_opinion`, e.g. the rendered-depth model beside the
  photo model): ``|log(μ_other / μ)|`` of each target (0 without a second model). Two models that
  learnt from other clouds agree on colonies like both training sets and part where the colony,
  or its capture, is unlike them; the part they do not share is what neither alone can see.

The relative σ then becomes ``sqrt((c·s)² + Σ_j (w_j·f_j)²)`` per target, where ``s`` is the
network's own relative σ (its variance plus the spread of the passes, over μ), ``f_j`` the
features and ``c``, ``w_j ≥ 0`` fitted by :func:`fit_widening` on calibration sets that are
held out from training: the validation split and captures or sources unlike it
(``coralmeter calibrate``). Each calibration source weighs the same in the fit, and a last
common factor makes μ ± 1.645σ hold 90 % of the calibration truths.

The fit knows how errors grow only as far as its calibration corals reach: each feature is
taken at most at its largest value among them (:attr:`Novelty.feature_max`), so σ stops
widening there instead of growing without bound, and an input beyond that range is named
(:meth:`Novelty.beyond_calibration`, the ``beyond_calibration`` warning of ``predict``).

The embedding distance also raises a warning of its own where the widening cannot help. A
colony captured as the training scenes were (no fewer views, not one-sided, the training
extractor) whose embedding lies farther from the training corals' than 95 % of the
calibration corals captured so (:attr:`Novelty.shape_alarm`) is called an unfamiliar shape
(:meth:`Novelty.unfamiliar_shape`, the ``unfamiliar_shape`` warning). Among such colonies the
distance tells shape; after another capture it mostly tells the capture, so it says nothing there.
Where calibration corals of sources unlike the training set were given, σ of an input with that
warning is also multiplied by :attr:`Novelty.alarm_widening` (:func:`fit_alarm_widening`): a
widening for the few colonies the alarm picks out, which leaves every other colony's σ alone.

A photo model's σ also widens for a capture whose photos are blurrier than its training photos
(``reconstruct.masks.capture_texture_scale`` above :attr:`Novelty.blur_range`'s first value):
:attr:`Novelty.blur_widening` (:func:`fit_blur_widening`), fitted on held-out colonies photographed
blurred, multiplies σ as the alarm's widening does. Only the photos tell a blur: the features
above measure the cloud and the capture's geometry, not how sharp the photos were. In the same way
:attr:`Novelty.cut_widening` (:func:`fit_cut_widening`), fitted on held-out close-ups, multiplies σ of a
capture in whose views the frame cuts the colony (``reconstruct.pipeline.cut_share`` of its masks at
least :attr:`Novelty.cut_range`'s first value): its masks tell it, not its cloud. A cut cloud's embedding
lies farther out than a whole colony's, so a close-up has a shape alarm of its own, fitted on the cut
calibration captures as the shape alarm is on the whole ones (:attr:`Novelty.cut_alarm`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Sequence

import numpy as np
from scipy import optimize
from scipy.spatial import cKDTree

from coralmeter.errors import CoralmeterError
from coralmeter.inputs import TARGETS, Z_90

VERSION = 5
FEATURES = ("descriptors", "views", "one_sided", "extractor_forced", "embedding", "second_volume", "second_area")
"""The novelty features, in the order of :attr:`Novelty.weights`."""
SECOND_FEATURES = {"volume": "second_volume", "surface_area": "second_area"}
"""Per target, the feature of the second model's disagreement."""
EARLIER_FEATURES = {3: FEATURES[:4], 4: FEATURES[:5]}
"""The features of earlier record versions that still load (the later features weigh 0 there)."""
K_NEIGHBOURS = 5
EMBEDDING_AXES = 32
"""Leading principal axes of the training embeddings that the embedding distance is taken along."""
STANDARD_CLIP = 10.0
"""Standardised descriptors are clipped to ± this many training σ before distances are taken."""
RANGE_SLACK = 0.1
"""A descriptor lies beyond the training range when it passes the reference corals' least or largest value by more
than this share of their span (a side at which the reference reaches :data:`STANDARD_CLIP` has no bound)."""
WIDENED_WARNING = 1.5
"""σ widened by more than this factor raises the ``unfamiliar`` warning."""
SHAPE_ALARM_QUANTILE = 0.95
"""Share of the calibration corals captured like the training scenes below :attr:`Novelty.shape_alarm`."""
ALIKE_ONE_SIDED = 0.1
"""A capture more one-sided than the training scenes by more than this is not captured like them."""
FAR_DISAGREEMENT = 3.0
"""The disagreement given to an answer that is not positive (a factor of e³ ≈ 20)."""
SHAPE_ALARM_MIN_CORALS = 20
"""Fewer calibration corals captured like the training scenes than this: no shape alarm."""
ALARM_WIDENING_MIN_CORALS = 5
"""Fewer calibration corals beyond the shape alarm than this: σ is not widened by the alarm."""
BLUR_WIDENING_MIN_CORALS = 5
"""Fewer blurred (or cut) calibration captures than this: the blur (or cut) widening is refused."""


def _typical_distance(points: np.ndarray) -> float:
    """Median over the points of the mean distance to their :data:`K_NEIGHBOURS` nearest others (≥ 1e-6)."""
    distances, _ = cKDTree(points).query(points, k=K_NEIGHBOURS + 1)
    return max(float(np.median(distances[:, 1:].mean(axis=1))), 1e-6)


@dataclass
class EmbeddingReference:
    """The training corals as the network sees them (its heads' inputs), for distances to them.

    Attributes:
        mean, scale: (F,) per-channel mean and standard deviation of the training embeddings.
        axes: (P, F) their leading principal axes, each divided by its spread (whitening).
        points: (N, P) the training embeddings projected on the axes.
        typical: median mean distance of a training coral to its nearest training corals.
    """

    mean: np.ndarray
    scale: np.ndarray
    axes: np.ndarray
    points: np.ndarray
    typical: float

    def __post_init__(self) -> None:
        self.mean, self.scale = (np.asarray(a, dtype=np.float64) for a in (self.mean, self.scale))
        self.axes, self.points = (np.asarray(a, dtype=np.float64) for a in (self.axes, self.points))
        self._tree = cKDTree(self.points)

    @classmethod
    def from_embeddings(cls, embeddings: np.ndarray, axes: int = EMBEDDING_AXES) -> EmbeddingReference:
        """The reference over (N, F) training embeddings."""
        embeddings = np.asarray(embeddings, dtype=np.float64)
        if embeddings.ndim != 2 or len(embeddings) <= K_NEIGHBOURS:
            raise CoralmeterError(f"an embedding reference needs more than {K_NEIGHBOURS} corals, got {len(embeddings)}")
        mean, scale = embeddings.mean(axis=0), embeddings.std(axis=0)
        scale = np.where(scale > 1e-8, scale, 1.0)
        centred = (embeddings - mean) / scale
        _, singular, rows = np.linalg.svd(centred, full_matrices=False)
        count = min(axes, len(singular))
        keep = singular[:count] > 1e-6 * max(float(singular[0]), 1e-300)
        spread = singular[:count][keep] / math.sqrt(len(centred))
        whitening = rows[:count][keep] / spread[:, None]
        points = centred @ whitening.T
        return cls(mean=mean, scale=scale, axes=whitening, points=points, typical=_typical_distance(points))

    def distance(self, embedding: np.ndarray) -> float:
        """Mean distance of one (F,) embedding to its nearest training corals, in units of :attr:`typical`."""
        embedding = np.asarray(embedding, dtype=np.float64)
        if embedding.shape != self.mean.shape:
            raise CoralmeterError(f"an embedding of {embedding.shape[-1]} channels against a reference of "
                                  f"{len(self.mean)}: the widening was calibrated for another network")
        distances, _ = self._tree.query(((embedding - self.mean) / self.scale) @ self.axes.T, k=K_NEIGHBOURS)
        return float(np.mean(distances) / self.typical)

    def to_dict(self) -> dict[str, Any]:
        return {"mean": self.mean.tolist(), "scale": self.scale.tolist(), "axes": self.axes.tolist(),
                "points": self.points.tolist(), "typical": self.typical}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> EmbeddingReference:
        return cls(mean=data["mean"], scale=data["scale"], axes=data["axes"], points=data["points"],
                   typical=float(data["typical"]))


@dataclass
class Novelty:
    """A model's reference set and its fitted σ widening.

    Attributes:
        reference: (N, D) standardised descriptors of training corals.
        typical: median distance of a reference coral to its nearest reference corals.
        trained_views: the fewest views of the training scenes (their 5th percentile).
        trained_one_sided: the training scenes' one-sidedness (their median).
        scale: per target, ``c``: the factor on the network's relative σ.
        weights: per target, one ``w_j`` per :data:`FEATURES`.
        fitted_on: what the widening was fitted on (sources, counts, coverage).
        feature_max: per :data:`FEATURES`, the largest value among the calibration corals: the
            widening is not extrapolated past it (None: not recorded, the features are not capped).
        embedding: the training corals' embeddings (None: the ``embedding`` feature is 0).
        shape_alarm: the ``embedding`` feature above which an input captured like the training
            scenes is an unfamiliar shape (None: not fitted, never raised).
        alarm_widening: per target, the factor on σ of an input that is an unfamiliar shape
            (None: not fitted, σ is not widened by the alarm).
        second_opinion: the file name of the second model whose disagreement widens σ, looked for
            beside this model's file and then among the shipped weights (None: no second model).
            Its μ must stay what it was at calibration: recalibrate after retraining it.
        blur_widening: per target, the factor on σ of a capture whose photos are blurred (None: not
            fitted, σ is not widened for blur).
        blur_range: (the texture scale above which a capture is blurred, the largest among the blurred
            calibration captures), in pixels (None with no blur widening).
        cut_widening: per target, the factor on σ of a capture in whose views the frame cuts the colony
            (None: not fitted, σ is not widened for it).
        cut_range: (the share of a capture's views cut by the frame from which it is widened, the largest among
            the cut calibration captures) (None with no cut widening).
        cut_alarm: the ``embedding`` feature above which a capture that gets the cut widening is an unfamiliar
            shape (None: :attr:`shape_alarm` serves it too).
    """

    reference: np.ndarray
    typical: float
    trained_views: int
    trained_one_sided: float = 0.0
    scale: dict[str, float] = field(default_factory=lambda: {t: 1.0 for t in TARGETS})
    weights: dict[str, list[float]] = field(default_factory=lambda: {t: [0.0] * len(FEATURES) for t in TARGETS})
    fitted_on: dict[str, Any] = field(default_factory=dict)
    feature_max: list[float] | None = None
    embedding: EmbeddingReference | None = None
    shape_alarm: float | None = None
    alarm_widening: dict[str, float] | None = None
    second_opinion: str | None = None
    blur_widening: dict[str, float] | None = None
    blur_range: tuple[float, float] | None = None
    cut_widening: dict[str, float] | None = None
    cut_range: tuple[float, float] | None = None
    cut_alarm: float | None = None

    def __post_init__(self) -> None:
        self.reference = np.asarray(self.reference, dtype=np.float32)
        self._tree = cKDTree(self.reference)

    @classmethod
    def from_reference(cls, standardised: np.ndarray, trained_views: int, trained_one_sided: float = 0.0) -> Novelty:
        """A novelty measure (not yet fitted) over these standardised training descriptors."""
        standardised = np.clip(np.asarray(standardised, dtype=np.float32), -STANDARD_CLIP, STANDARD_CLIP)
        if len(standardised) <= K_NEIGHBOURS:
            raise CoralmeterError(f"a reference set needs more than {K_NEIGHBOURS} corals, got {len(standardised)}")
        return cls(reference=standardised, typical=_typical_distance(standardised), trained_views=int(trained_views),
                   trained_one_sided=float(trained_one_sided))

    def out_of_range(self, standardised: np.ndarray) -> int:
        """How many descriptors lie beyond the range of the reference corals' (:data:`RANGE_SLACK`).

        The reference corals are the model's own training corals, so a value they reached is one the
        network learnt from, even where its standardisation (made on another training set, for a
        fine-tuned model) puts it many σ out.
        """
        low, high = self.reference.min(axis=0), self.reference.max(axis=0)
        slack = RANGE_SLACK * (high - low)
        value = np.asarray(standardised, dtype=np.float32).reshape(-1)
        below = (value < low - slack) & (low > -STANDARD_CLIP)
        above = (value > high + slack) & (high < STANDARD_CLIP)
        return int(np.sum(below | above))

    def descriptor_distance(self, standardised: np.ndarray) -> float:
        """Mean distance to the nearest reference corals, in units of :attr:`typical`."""
        query = np.clip(np.asarray(standardised, dtype=np.float32), -STANDARD_CLIP, STANDARD_CLIP)
        distances, _ = self._tree.query(query, k=K_NEIGHBOURS)
        return float(np.mean(distances) / self.typical)

    def embedding_distance(self, embedding: np.ndarray | None) -> float | None:
        """The network embedding's distance to the training corals' (None without a reference or an embedding)."""
        if self.embedding is None or embedding is None:
            return None
        return self.embedding.distance(embedding)

    def features(self, standardised: np.ndarray | None, views: int, one_sided: float | None = None,
                 forced: bool = False, embedding: np.ndarray | None = None,
                 disagreement: dict[str, float] | None = None) -> np.ndarray:
        """The :data:`FEATURES` of one input (descriptors, one-sidedness, embedding or the second model's
        ``disagreement`` (:func:`disagreement`) None: that feature is 0)."""
        distance = 0.0 if standardised is None else max(0.0, self.descriptor_distance(standardised) - 1.0)
        few = max(0.0, math.log(self.trained_views / max(int(views), 1)))
        sided = 0.0 if one_sided is None else max(0.0, float(one_sided) - self.trained_one_sided)
        seen = self.embedding_distance(embedding)
        unlike = 0.0 if seen is None else max(0.0, seen - 1.0)
        second = [float((disagreement or {}).get(target, 0.0)) for target in SECOND_FEATURES]
        return np.array([distance, few, sided, float(bool(forced)), unlike, *second])

    def relative_std(self, target: str, network_relative: float, features: np.ndarray, alarm: bool = True,
                     texture_scale: float | None = None, cut_share: float | None = None) -> float:
        """The widened relative σ (σ / μ) of one target (features capped at :attr:`feature_max`; times
        :attr:`alarm_widening` for an unfamiliar shape unless ``alarm`` is False, :attr:`blur_widening` for a
        capture whose photos' ``texture_scale`` makes it :meth:`blurred`, and :attr:`cut_widening` for one whose
        ``cut_share`` makes it :meth:`cut`)."""
        weights = _per_feature(self.weights[target])
        capped = _per_feature(features)
        if self.feature_max is not None:
            capped = np.minimum(capped, _per_feature(self.feature_max))
        relative = math.sqrt((self.scale[target] * network_relative) ** 2 + float(np.sum((weights * capped) ** 2)))
        if alarm and self.alarm_widening is not None and self.unfamiliar_shape(features, cut_share):
            relative *= self.alarm_widening[target]
        if self.blurred(texture_scale):
            relative *= self.blur_widening[target]
        if self.cut(cut_share):
            relative *= self.cut_widening[target]
        return float(relative)

    def blurred(self, texture_scale: float | None) -> bool:
        """Whether a capture whose photos' texture spans ``texture_scale`` pixels gets the blur widening."""
        return self.blur_widening is not None and texture_scale is not None and texture_scale > self.blur_range[0]

    def cut(self, cut_share: float | None) -> bool:
        """Whether a capture with ``cut_share`` of its views cut by the frame gets the cut widening."""
        return self.cut_widening is not None and cut_share is not None and cut_share >= self.cut_range[0]

    def unfamiliar_shape(self, features: np.ndarray, cut_share: float | None = None) -> bool:
        """Whether an input captured like the training scenes lies beyond its alarm in embedding: :attr:`cut_alarm`
        for a capture with ``cut_share`` of its views cut that gets the cut widening, else :attr:`shape_alarm`."""
        threshold = self.alarm_for(cut_share)
        return threshold is not None and captured_alike(features) and \
            float(_per_feature(features)[FEATURES.index("embedding")]) > threshold

    def alarm_for(self, cut_share: float | None = None) -> float | None:
        """The shape alarm that applies to a capture with ``cut_share`` of its views cut by the frame."""
        return self.cut_alarm if self.cut_alarm is not None and self.cut(cut_share) else self.shape_alarm

    def beyond_calibration(self, features: np.ndarray, texture_scale: float | None = None,
                           cut_share: float | None = None) -> list[str]:
        """The :data:`FEATURES` of an input that lie past the calibration corals' range while
        some target's σ widens with them (and ``texture_scale`` when the photos are blurrier than the blurred
        calibration captures were, ``cut_share`` when more of its views are cut than of any cut calibration
        capture's): there σ is a lower bound of what the error may be."""
        beyond = ["texture_scale"] if self.blurred(texture_scale) and texture_scale > self.blur_range[1] else []
        beyond += ["cut_share"] if self.cut(cut_share) and cut_share > self.cut_range[1] else []
        if self.feature_max is None:
            return beyond
        used = np.any([_per_feature(w) > 0 for w in self.weights.values()], axis=0)
        ranges = zip(FEATURES, _per_feature(features), _per_feature(self.feature_max), used)
        return [name for name, value, top, weighs in ranges if weighs and value > top] + beyond

    def to_dict(self) -> dict[str, Any]:
        return {"version": VERSION, "features": list(FEATURES), "reference": self.reference.tolist(),
                "typical": self.typical, "trained_views": self.trained_views,
                "trained_one_sided": self.trained_one_sided, "scale": dict(self.scale),
                "weights": {t: list(map(float, w)) for t, w in self.weights.items()}, "fitted_on": dict(self.fitted_on),
                "feature_max": None if self.feature_max is None else list(map(float, self.feature_max)),
                "embedding": None if self.embedding is None else self.embedding.to_dict(),
                "shape_alarm": self.shape_alarm,
                "alarm_widening": None if self.alarm_widening is None else dict(self.alarm_widening),
                "second_opinion": self.second_opinion,
                "blur_widening": None if self.blur_widening is None else dict(self.blur_widening),
                "blur_range": None if self.blur_range is None else list(self.blur_range),
                "cut_widening": None if self.cut_widening is None else dict(self.cut_widening),
                "cut_range": None if self.cut_range is None else list(self.cut_range), "cut_alarm": self.cut_alarm}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> Novelty | None:
        """The record's novelty, or None when it was written for other features (then σ is not widened)."""
        features = {VERSION: FEATURES, **EARLIER_FEATURES}.get(data.get("version"))
        if features is None or list(data.get("features", ())) != list(features):
            return None
        embedding = data.get("embedding")
        return cls(reference=np.asarray(data["reference"], dtype=np.float32), typical=float(data["typical"]),
                   trained_views=int(data["trained_views"]), trained_one_sided=float(data["trained_one_sided"]),
                   scale={t: float(v) for t, v in data["scale"].items()},
                   weights={t: [float(x) for x in w] for t, w in data["weights"].items()},
                   fitted_on=dict(data.get("fitted_on", {})),
                   feature_max=None if data.get("feature_max") is None else [float(x) for x in data["feature_max"]],
                   embedding=None if embedding is None else EmbeddingReference.from_dict(embedding),
                   shape_alarm=None if data.get("shape_alarm") is None else float(data["shape_alarm"]),
                   alarm_widening=None if data.get("alarm_widening") is None
                   else {t: float(v) for t, v in data["alarm_widening"].items()},
                   second_opinion=data.get("second_opinion"),
                   blur_widening=None if data.get("blur_widening") is None
                   else {t: float(v) for t, v in data["blur_widening"].items()},
                   blur_range=_pair(data.get("blur_range")),
                   cut_widening=None if data.get("cut_widening") is None
                   else {t: float(v) for t, v in data["cut_widening"].items()},
                   cut_range=_pair(data.get("cut_range")),
                   cut_alarm=None if data.get("cut_alarm") is None else float(data["cut_alarm"]))


def _pair(values: Sequence[float] | None) -> tuple[float, float] | None:
    return None if values is None else (float(values[0]), float(values[1]))


def disagreement(mean: dict[str, float], other: dict[str, float]) -> dict[str, float]:
    """Per target, ``|log(other / mean)|``: how far a second model's answer lies from this one's (either
    answer not positive: :data:`FAR_DISAGREEMENT`)."""
    far = {}
    for target in SECOND_FEATURES:
        a, b = float(mean[target]), float(other[target])
        far[target] = abs(math.log(b / a)) if a > 0 and b > 0 else FAR_DISAGREEMENT
    return far


def _per_feature(values: Sequence[float] | np.ndarray) -> np.ndarray:
    """One value per :data:`FEATURES`: a widening fitted with fewer features weighs the later ones 0."""
    values = np.asarray(values, dtype=float)
    return np.concatenate([values, np.zeros(len(FEATURES) - len(values))]) if len(values) < len(FEATURES) else values


def captured_alike(features: np.ndarray) -> bool:
    """Whether an input's capture is like the training scenes': no fewer views, not more one-sided, not forced."""
    features = _per_feature(features)
    return bool(features[FEATURES.index("views")] == 0 and features[FEATURES.index("one_sided")] <= ALIKE_ONE_SIDED
                and features[FEATURES.index("extractor_forced")] == 0)


def fit_shape_alarm(rows: Sequence[CalibrationRow]) -> float | None:
    """The :data:`SHAPE_ALARM_QUANTILE` quantile of the embedding feature among calibration corals captured like
    the training scenes (None with fewer than :data:`SHAPE_ALARM_MIN_CORALS` of them, or no embedding reference)."""
    alike = [float(_per_feature(r.features)[FEATURES.index("embedding")]) for r in rows if captured_alike(r.features)]
    if len(alike) < SHAPE_ALARM_MIN_CORALS:
        return None
    return float(np.quantile(alike, SHAPE_ALARM_QUANTILE))


def fit_alarm_widening(rows: Sequence[CalibrationRow], novelty: Novelty, target: str) -> float | None:
    """The factor on σ that makes μ ± 1.645σ hold 90 % (source-weighted) of the calibration corals that
    ``novelty`` calls unfamiliar shapes, at least 1 (None with fewer than :data:`ALARM_WIDENING_MIN_CORALS`
    of them)."""
    alarmed = [r for r in rows if novelty.unfamiliar_shape(r.features)]
    if len(alarmed) < ALARM_WIDENING_MIN_CORALS:
        return None
    z = np.array([abs(r.mean[target] - r.truth[target]) / r.mean[target]
                  / novelty.relative_std(target, r.network_std[target] / r.mean[target], r.features, alarm=False)
                  for r in alarmed])
    return max(1.0, _covering_factor(z, _source_weights([r.source for r in alarmed])))


def fit_blur_widening(rows: Sequence[CalibrationRow], novelty: Novelty, blurred_from: float) -> None:
    """Fit :attr:`Novelty.blur_widening` and :attr:`Novelty.blur_range` into ``novelty``: per target the factor on σ
    (at least 1) that makes μ ± 1.645σ hold 90 % (source-weighted) of the calibration captures whose photos' texture
    scale lies above ``blurred_from`` pixels.

    Raises:
        CoralmeterError: with fewer than :data:`BLUR_WIDENING_MIN_CORALS` such captures.
    """
    blurred = [r for r in rows if r.texture_scale is not None and r.texture_scale > blurred_from]
    _enough(blurred, rows, f"captures whose photos' texture spans more than {blurred_from:g} pixels",
            "give reconstructions of blurred photos (--blurred)")
    novelty.blur_widening = None
    novelty.blur_widening = _capture_widening(blurred, novelty)
    novelty.blur_range = (float(blurred_from), max(float(r.texture_scale) for r in blurred))


def fit_cut_widening(rows: Sequence[CalibrationRow], novelty: Novelty, cut_from: float) -> None:
    """Fit :attr:`Novelty.cut_widening`, :attr:`Novelty.cut_range` and :attr:`Novelty.cut_alarm` into ``novelty``:
    the alarm as :func:`fit_shape_alarm` fits the shape alarm, on the calibration captures with at least ``cut_from``
    of their views cut by the frame (None with too few of them, or no shape alarm: then the shape alarm serves them),
    and per target the factor on σ (at least 1, on top of any blur widening and of the alarm's widening where the cut
    alarm is raised) that makes μ ± 1.645σ hold 90 % (source-weighted) of those captures.

    Raises:
        CoralmeterError: with fewer than :data:`BLUR_WIDENING_MIN_CORALS` such captures.
    """
    cut = [r for r in rows if r.cut_share is not None and r.cut_share >= cut_from]
    _enough(cut, rows, f"captures with {cut_from:.0%} or more of their views cut by the frame",
            "give close-ups, in which the colony runs off the frame (--cut)")
    novelty.cut_range = (float(cut_from), max(float(r.cut_share) for r in cut))
    novelty.cut_alarm = None if novelty.shape_alarm is None else fit_shape_alarm(cut)
    novelty.cut_widening = {target: 1.0 for target in TARGETS}  # so that the cut alarm applies while fitting
    novelty.cut_widening = _capture_widening(cut, novelty)


def _enough(chosen: Sequence[CalibrationRow], rows: Sequence[CalibrationRow], what: str, hint: str) -> None:
    if len(chosen) < BLUR_WIDENING_MIN_CORALS:
        sources = ", ".join(dict.fromkeys(r.source for r in rows)) or "none"
        raise CoralmeterError(f"fitting the widening needs at least {BLUR_WIDENING_MIN_CORALS} {what}; {sources} gave "
                              f"{len(chosen)}: {hint}")


def _capture_widening(rows: Sequence[CalibrationRow], novelty: Novelty) -> dict[str, float]:
    """Per target, the factor (at least 1) on σ as ``novelty`` widens it now that makes μ ± 1.645σ hold 90 %
    (source-weighted) of ``rows``."""
    weight = _source_weights([r.source for r in rows])
    factors = {}
    for target in TARGETS:
        z = np.array([abs(r.mean[target] - r.truth[target]) / r.mean[target]
                      / novelty.relative_std(target, r.network_std[target] / r.mean[target], r.features,
                                             texture_scale=r.texture_scale, cut_share=r.cut_share)
                      for r in rows])
        factors[target] = max(1.0, _covering_factor(z, weight))
    return factors


def one_sidedness(positions: np.ndarray, centre: np.ndarray) -> float:
    """Length of the mean horizontal (x, y) unit vector from ``centre`` to the camera ``positions``.

    0 when the cameras surround the colony evenly, 1 when they all look from one direction;
    cameras straight above or below count for nothing.
    """
    offsets = np.asarray(positions, dtype=float)[:, :2] - np.asarray(centre, dtype=float)[:2]
    lengths = np.linalg.norm(offsets, axis=1)
    keep = lengths > 1e-9 * max(float(lengths.max(initial=0.0)), 1e-300)
    if not keep.any():
        return 0.0
    return float(np.linalg.norm((offsets[keep] / lengths[keep, None]).mean(axis=0)))


@dataclass
class CalibrationRow:
    """One held-out coral for the fit: truth, μ, the network's σ and the novelty features."""

    source: str
    truth: dict[str, float]
    mean: dict[str, float]
    network_std: dict[str, float]
    features: np.ndarray
    coral_id: str = ""
    texture_scale: float | None = None
    """How many pixels the finest texture of the capture's photos spans (None: not measured, or not photos)."""
    cut_share: float | None = None
    """Share of the capture's views whose masks the frame cuts (None: not measured)."""


def _source_weights(sources: Sequence[str]) -> np.ndarray:
    """Weights that give every source the same total (summing to 1)."""
    names, counts = np.unique(np.asarray(sources), return_counts=True)
    per = dict(zip(names, 1.0 / (counts * len(names))))
    return np.array([per[s] for s in sources])


def _covering_factor(z: np.ndarray, weight: np.ndarray) -> float:
    """The factor on σ at which μ ± 1.645σ holds 90 % (by ``weight``) of the corals whose |error| / σ is ``z``."""
    order = np.argsort(z)
    cumulative = np.cumsum(weight[order])
    return float(z[order][np.searchsorted(cumulative, 0.9 * cumulative[-1])] / Z_90)


def fit_widening(rows: Sequence[CalibrationRow], target: str) -> tuple[float, list[float], float]:
    """Fit ``c`` and ``w`` of one target by a source-weighted Gaussian likelihood of the relative
    errors, then scale both so that μ ± 1.645σ holds 90 % (source-weighted) of the truths.

    A feature that is 0 on every calibration coral cannot be fitted: its weight stays 0.

    Returns:
        (c, w, the final common factor).
    """
    if len(rows) < 5:
        raise CoralmeterError(f"fitting the σ widening needs at least 5 calibration corals, got {len(rows)}: "
                              "give more held-out corals (--fit)")
    error = np.array([(r.mean[target] - r.truth[target]) / r.mean[target] for r in rows])
    relative = np.array([r.network_std[target] / r.mean[target] for r in rows])
    features = np.stack([r.features for r in rows])
    weight = _source_weights([r.source for r in rows])

    def variance(theta: np.ndarray) -> np.ndarray:
        c, w = np.exp(theta[0]), np.exp(theta[1:])
        return (c * relative) ** 2 + ((features * w) ** 2).sum(axis=1) + 1e-8

    def loss(theta: np.ndarray) -> float:
        v = variance(theta)
        return float(np.sum(weight * (0.5 * np.log(v) + 0.5 * error**2 / v)))

    start = np.array([0.0] + [math.log(0.05)] * features.shape[1])
    best = optimize.minimize(loss, start, method="L-BFGS-B", bounds=[(-5, 5)] + [(-12, 3)] * features.shape[1])
    theta = best.x
    factor = max(_covering_factor(np.abs(error) / np.sqrt(variance(theta)), weight), 1e-3)
    c = float(np.exp(theta[0]) * factor)
    seen = np.any(features > 0, axis=0)
    w = [float(x) * factor if known else 0.0 for x, known in zip(np.exp(theta[1:]), seen)]
    return c, [x if x > 1e-4 else 0.0 for x in w], factor


def coverage(rows: Sequence[CalibrationRow], target: str, novelty: Novelty | None,
             fallback_scale: float = 1.0) -> float:
    """Share of rows whose truth lies in μ ± 1.645σ (σ widened by ``novelty``, or the network's σ
    times ``fallback_scale``)."""
    inside = []
    for r in rows:
        relative = r.network_std[target] / r.mean[target]
        std = (novelty.relative_std(target, relative, r.features, texture_scale=r.texture_scale,
                                            cut_share=r.cut_share) if novelty is not None
               else fallback_scale * relative) * r.mean[target]
        inside.append(abs(r.mean[target] - r.truth[target]) <= Z_90 * std)
    return float(np.mean(inside)) if inside else float("nan")
