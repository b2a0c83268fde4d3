"""Sim oracle detector: open-vocabulary boxes from the renderer's segmentation, with realistic faults.

It stands in for Grounding DINO in the simulator. Boxes are the extent of each object's VISIBLE
pixels (an object half behind another gets the box of its visible half, as a real detector would),
jittered by `box_noise_px`; each true detection is dropped with probability `miss_rate`; each query
gets a low-scored false positive with probability `false_positive_rate`.

    >>> import numpy as np
    >>> det = OracleDetector(np.random.default_rng(0))
    >>> # detections = det.detect(frame, ["red cup"])

Box coordinates are pixel centres (OpenCV): an object whose visible pixels span columns 10..20
gets x0 = 10, x1 = 20, so the box centre is where the pinhole model puts the object's centre.
"""

from __future__ import annotations

import re
import zlib
from dataclasses import replace
from functools import lru_cache

import numpy as np

from dronevla_cli.config.realism_perception import DetectionRealism
from dronevla_cli.types import Detection, Frame, ObjectInfo

_ARTICLES = frozenset({"the", "a", "an"})
_COLORS = frozenset(
    {
        "red", "green", "blue", "yellow", "orange", "purple", "pink", "black", "white", "gray",
        "brown", "cyan", "magenta", "violet", "silver", "gold", "beige", "navy", "teal",
    }
)  # fmt: skip
_COLOR_ALIASES = {"grey": "gray"}
_FALSE_POSITIVE_LABEL = "background"


def _singular(word: str) -> str:
    # Enough English to make "cups", "boxes" and "batteries" name the same thing as the category.
    if len(word) > 4 and word.endswith("ies"):
        return word[:-3] + "y"
    if len(word) > 4 and word.endswith(("ches", "shes", "xes", "sses", "zes")):
        return word[:-2]
    if len(word) > 3 and word.endswith("s") and not word.endswith(("ss", "us", "is")):
        return word[:-1]
    return word


@lru_cache(maxsize=4096)
def _tokens(text: str) -> tuple[str, ...]:
    """Lowercase words, without articles or punctuation, singular, with colour aliases folded."""
    words = re.split(r"[^a-z0-9]+", text.lower().replace("_", " "))
    return tuple(_singular(_COLOR_ALIASES.get(w, w)) for w in words if w and w not in _ARTICLES)


def _contains(haystack: tuple[str, ...], needle: tuple[str, ...]) -> bool:
    n = len(needle)
    return n > 0 and any(haystack[i : i + n] == needle for i in range(len(haystack) - n + 1))


def query_matches(query: str, info: ObjectInfo) -> bool:
    """Whether an open-vocabulary query names this object.

    After normalising (lowercase, no articles, singular), the query matches when it contains the
    object's category or one of its synonyms and every colour word in the query is the object's
    colour ("red cup" matches a red cup, "cup" every cup, "green cup" not the red one), or when it
    is the instance name with underscores as spaces ("red_cup" -> "red cup").
    """
    try:
        return _query_matches_cached(query, info)
    except TypeError:  # an ObjectInfo built with unhashable fields (a list of synonyms)
        return _query_matches(query, info)


@lru_cache(maxsize=4096)  # the same few queries and objects come back every frame
def _query_matches_cached(query: str, info: ObjectInfo) -> bool:
    return _query_matches(query, info)


def _query_matches(query: str, info: ObjectInfo) -> bool:
    q = _tokens(query)
    if not q:
        return False
    if q == _tokens(info.name):
        return True
    names = [_tokens(info.category), *(_tokens(s) for s in info.synonyms)]
    named = [name for name in names if _contains(q, name)]
    if not named:
        return False
    # A colour word inside the name itself ("orange" the fruit) is not a colour constraint.
    name_words = {word for name in named for word in name}
    query_colors = {w for w in q if w in _COLORS} - name_words
    if not query_colors:
        return True
    object_colors = set(_tokens(info.color)) if info.color else set()
    return query_colors <= object_colors


def describe(info: ObjectInfo) -> str:
    """A short phrase for the object, e.g. "red cup": what a user would call it."""
    category = info.category.replace("_", " ")
    return f"{info.color} {category}" if info.color else category


def confusable(a: ObjectInfo, b: ObjectInfo) -> bool:
    """Whether a detector may take one object for the other: the same colour or the same category."""
    return bool((a.color and a.color == b.color) or a.category == b.category)


def occluded_fraction(segmentation: np.ndarray, depth_m: np.ndarray, n_objects: int,
                      step_m: float = 0.03) -> np.ndarray:  # fmt: skip
    """Per object index: the fraction of its outline that borders something nearer (by `step_m`), (n,).

    An outline pixel is one of the object's with a 4-neighbour that is not; it is occluded when that
    neighbour has valid depth nearer than the object's there (a cup half behind a box)."""
    z = np.where(depth_m > 0.0, depth_m, np.inf).astype(np.float32)
    own = (segmentation >= 0) & (segmentation < n_objects)
    outline = np.zeros(n_objects)
    hidden = np.zeros(n_objects)
    # Each pixel against its neighbour below, above, right and left (slices: no wrap at the border); a
    # pair that differs is an edge seen from both of its sides.
    for a, b in ((np.s_[:-1, :], np.s_[1:, :]), (np.s_[:, :-1], np.s_[:, 1:])):
        differ = segmentation[a] != segmentation[b]
        for mine, theirs in ((a, b), (b, a)):
            edge = own[mine] & differ
            ids = segmentation[mine][edge].astype(np.int64)
            outline += np.bincount(ids, minlength=n_objects)[:n_objects]
            nearer = z[theirs][edge] < z[mine][edge] - step_m
            hidden += np.bincount(ids[nearer], minlength=n_objects)[:n_objects]
    return np.divide(hidden, outline, out=np.zeros(n_objects), where=outline > 0)


def visible_extents(segmentation: np.ndarray, n_objects: int) -> tuple[np.ndarray, np.ndarray]:
    """Per object index: visible pixel count (n,) and inclusive pixel box (n, 4) x0, y0, x1, y1.

    Objects with no visible pixels get a count of 0 and a meaningless box. Vectorised: one pass
    with np.flatnonzero and two bincounts of (object, row) and (object, column) occupancy.
    """
    h, w = segmentation.shape
    flat = segmentation.ravel()
    # flatnonzero + divmod is about 3x cheaper than 2D np.nonzero, which builds two index arrays.
    idx = np.flatnonzero((flat >= 0) & (flat < n_objects))
    ids = flat[idx].astype(np.int64)
    rows = idx // w
    cols = idx - rows * w
    row_occ = np.bincount(ids * h + rows, minlength=n_objects * h).reshape(n_objects, h) > 0
    col_occ = np.bincount(ids * w + cols, minlength=n_objects * w).reshape(n_objects, w) > 0
    counts = np.bincount(ids, minlength=n_objects)
    boxes = np.stack(
        [
            np.argmax(col_occ, axis=1),
            np.argmax(row_occ, axis=1),
            w - 1 - np.argmax(col_occ[:, ::-1], axis=1),
            h - 1 - np.argmax(row_occ[:, ::-1], axis=1),
        ],
        axis=1,
    ).astype(float)
    return counts, boxes


class OracleDetector:
    """`Detector` for the simulator, reading `frame.segmentation` and `frame.objects`.

    Every random choice comes from `rng`, so a seeded mission sees the same misses every run.
    """

    def __init__(
        self,
        rng: np.random.Generator | None = None,
        box_noise_px: float = 1.5,
        miss_rate: float = 0.05,
        false_positive_rate: float = 0.02,
        min_pixels: int = 30,
        score_range: tuple[float, float] = (0.6, 0.95),
        false_positive_score_range: tuple[float, float] = (0.3, 0.55),
        seed: int | None = None,
        realism: DetectionRealism | None = None,
    ) -> None:
        if (rng is None) == (seed is None):
            raise ValueError("give the OracleDetector either an rng or a seed")
        self.rng = rng
        # With a seed, each call draws from a generator keyed by (seed, frame time, queries): a frame's
        # detections then do not depend on what ran before, so re-running the detector on a logged
        # frame reproduces exactly what the mission saw.
        self.seed = seed
        self.box_noise_px = box_noise_px
        self.miss_rate = miss_rate
        self.false_positive_rate = false_positive_rate
        self.min_pixels = min_pixels
        self.score_range = score_range
        self.false_positive_score_range = false_positive_score_range
        # The realism profile's other errors (labels by description, size, occlusion, confusions); the
        # ideal world's are off and draw nothing from the generator.
        self.realism = DetectionRealism() if realism is None else realism

    @property
    def names_instances(self) -> bool:
        """Whether a box's label is the object instance (`ideal`), not its description."""
        return self.realism.labels == "instance"

    @classmethod
    def from_realism(cls, realism: DetectionRealism, seed: int) -> OracleDetector:
        """The sim's detector with the errors of a realism profile's `detection:` block."""
        return cls(seed=seed, box_noise_px=realism.box_noise_px, miss_rate=realism.miss_rate,
                   false_positive_rate=realism.false_positive_rate, realism=realism)  # fmt: skip

    def detect(self, frame: Frame, queries: list[str]) -> list[Detection]:
        """Detections for the queries, best score first.

        With no queries, every visible object is reported (with misses, without false positives)
        and its query is `describe(info)`: the survey uses this to list what it sees.
        """
        if frame.segmentation is None:
            raise ValueError(
                "OracleDetector needs frame.segmentation (simulator frames); use a real detector"
            )
        if self.seed is not None:
            key = zlib.crc32("\x1f".join(queries).encode())
            self.rng = np.random.default_rng([self.seed, int(round(frame.t * 1e6)), key])
        h, w = frame.segmentation.shape
        objects = frame.objects
        counts, boxes = visible_extents(frame.segmentation, len(objects))
        visible = [i for i in range(len(objects)) if counts[i] >= self.min_pixels]

        p_miss = self._miss_chances(frame, counts)
        by_description = self.realism.labels == "description"
        detections: list[Detection] = []
        if not queries:
            for i in visible:
                if self.rng.random() >= p_miss[i]:
                    said = self._inventory_description(i, visible, objects) if by_description else None
                    what = said or describe(objects[i])
                    detections.append(self._true_detection(boxes[i], objects[i], what, w, h))
        for query in queries:
            matching = [i for i in visible if query_matches(query, objects[i])]
            for i in matching:
                if self.rng.random() >= p_miss[i]:
                    detections.append(self._true_detection(boxes[i], objects[i], query, w, h))
            if self.realism.confusion_rate > 0.0:
                detections += self._confusions(query, visible, matching, boxes, objects, w, h)
            if self.rng.random() < self.false_positive_rate:
                others = [i for i in visible if i not in matching]
                detections.append(self._false_positive(query, others, boxes, objects, w, h))
        if by_description:  # a real detector names a box by the phrase it answers, never an instance id
            detections = [replace(d, label=d.query) for d in detections]
        detections.sort(key=lambda d: d.score, reverse=True)
        return detections

    def _miss_chances(self, frame: Frame, counts: np.ndarray) -> np.ndarray:
        """Per object: the chance it is missed, rising for small boxes and for occluded ones."""
        r = self.realism
        p_miss = np.full(len(counts), self.miss_rate)
        if r.small_box_px <= 0.0 and r.occlusion_miss <= 0.0:
            return p_miss
        p_found = np.full(len(counts), 1.0 - self.miss_rate)
        if r.small_box_px > 0.0:
            p_found *= 1.0 - np.exp(-counts / (r.small_box_px * r.small_box_px))  # side**2 = pixel count
        if r.occlusion_miss > 0.0 and frame.segmentation is not None:
            hidden = occluded_fraction(frame.segmentation, frame.depth_m, len(counts))
            p_found *= 1.0 - r.occlusion_miss * hidden
        return 1.0 - p_found

    def _inventory_description(self, i: int, visible: list[int],
                               objects: tuple[ObjectInfo, ...]) -> str | None:  # fmt: skip
        """The description the survey's detector gives object `i`: now and then a look-alike's."""
        if self.realism.confusion_rate <= 0.0 or self.rng.random() >= self.realism.confusion_rate:
            return None
        alike = [j for j in visible if j != i and confusable(objects[i], objects[j])]
        return describe(objects[alike[int(self.rng.integers(len(alike)))]]) if alike else None

    def _confusions(self, query: str, visible: list[int], matching: list[int], boxes: np.ndarray,
                    objects: tuple[ObjectInfo, ...], w: int, h: int) -> list[Detection]:  # fmt: skip
        """Objects in view that share the query's colour or category, confidently taken for it."""
        words = set(_tokens(query))
        out = []
        for i in visible:
            info = objects[i]
            if i in matching or not (words & set(_tokens(info.category)) or words & set(_tokens(info.color))):
                continue
            if self.rng.random() < self.realism.confusion_rate:
                out.append(self._true_detection(boxes[i], info, query, w, h))
        return out

    def _noisy_box(self, box: np.ndarray, w: int, h: int) -> tuple[float, float, float, float]:
        b = box + self.rng.normal(0.0, self.box_noise_px, 4) if self.box_noise_px > 0 else box
        x0, y0, x1, y1 = np.clip(b, 0.0, (w - 1, h - 1, w - 1, h - 1)).tolist()
        return (min(x0, x1), min(y0, y1), max(x0, x1), max(y0, y1))

    def _true_detection(self, box: np.ndarray, info: ObjectInfo, query: str, w: int, h: int) -> Detection:
        score = float(self.rng.uniform(*self.score_range))
        return Detection(self._noisy_box(box, w, h), score, info.name, query)

    def _false_positive(
        self,
        query: str,
        others: list[int],
        boxes: np.ndarray,
        objects: tuple[ObjectInfo, ...],
        w: int,
        h: int,
    ) -> Detection:
        # A confusable object in view is the typical open-vocabulary error; failing that, clutter.
        score = float(self.rng.uniform(*self.false_positive_score_range))
        if others:
            i = others[int(self.rng.integers(len(others)))]
            return Detection(self._noisy_box(boxes[i], w, h), score, objects[i].name, query)
        bw = float(self.rng.uniform(0.05, 0.25)) * w
        bh = float(self.rng.uniform(0.05, 0.25)) * h
        x0 = float(self.rng.uniform(0.0, w - 1 - bw))
        y0 = float(self.rng.uniform(0.0, h - 1 - bh))
        return Detection((x0, y0, x0 + bw, y0 + bh), score, _FALSE_POSITIVE_LABEL, query)
