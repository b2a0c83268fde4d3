"""Match each request of an IntentPlan to one seen object: names first, then meaning, then where it is.

    seen = seen_from_layout(world, layout)  # or mission.task_queue.seen_from_world_model after a survey
    resolutions = resolve_queue(plan, seen, Scene(person_xy, table_xy))

How a request is matched, in order:
1. names: the rule-based fast path. The request's words name a seen object's category or synonym,
   with its colour if one is given ("red cup", "the fruit"); no model is loaded.
2. any: a generic noun ("the one", "the red thing"): every graspable seen object (of that colour).
3. semantic: neither, so the sentence-embedding model scores the request against each graspable
   object's phrases (its colour and category, synonyms, and what it is for, config/affordances.yaml);
   the best phrase is the object's score; below SEMANTIC_MIN_SCORE it is not a match.
Then a spatial qualifier orders the matches: leftmost / rightmost as the PERSON sees it looking at the
table's centre (left is the person's left; without a person, the drone's current view), closest to or
farthest from the person, or nearest to another object ("next to the plant").

Candidates within a margin of the best (AMBIGUOUS_SCORE_MARGIN, or AMBIGUOUS_DISTANCE_M for spatial
orderings) are ambiguous: `choose` (a terminal prompt) picks one, or, without it, the best is taken
and the others are reported. Objects an earlier task already took are not candidates.
"""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from dronevla_cli.config import WorldSpec
from dronevla_cli.intent.plan import IntentPlan, TaskRequest
from dronevla_cli.intent.semantic import MatcherUnavailableError, SemanticMatcher, unavailable_reason
from dronevla_cli.perception.oracle import query_matches
from dronevla_cli.resources import affordances_path
from dronevla_cli.types import ObjectInfo

if TYPE_CHECKING:
    from dronevla_cli.sim.layout import SceneLayout


def _xyz(p: Any) -> tuple[float, float, float]:
    return float(p[0]), float(p[1]), float(p[2])


AFFORDANCES_PATH = affordances_path()
# Cosine similarity. In the prompt set (tests/mission/intent_prompts.yaml) nonsense peaks at 0.49
# ("a laptop" ~ phone) and the weakest request missed, "ring my mom", scores 0.42.
SEMANTIC_MIN_SCORE = 0.5
AMBIGUOUS_SCORE_MARGIN = 0.04
AMBIGUOUS_DISTANCE_M = 0.03
_GENERIC = frozenset({"one", "thing", "object", "item", "something", "anything", "stuff"})
_WORD = re.compile(r"[a-z]+")


@dataclass(frozen=True)
class SeenObject:
    """An object the survey saw (or, for `dronevla intent`, the seeded layout holds)."""

    label: str
    description: str  # what a user would call it, e.g. "red cup"
    p_world: tuple[float, float, float]
    info: ObjectInfo
    graspable: bool = True
    views: int = 0


@dataclass(frozen=True)
class Scene:
    """Where the spatial qualifiers are measured from (world xy, metres)."""

    person_xy: tuple[float, float] | None
    table_xy: tuple[float, float]
    viewer_xy: tuple[float, float] | None = None  # used for left/right when no person is known


@dataclass(frozen=True)
class Candidate:
    label: str
    description: str
    score: float  # 1.0 for a name match; cosine similarity for semantic; for spatial orderings see `why`
    why: str


@dataclass
class Resolution:
    """The outcome of matching one request: the chosen label (or None) and the ranked candidates."""

    request: TaskRequest
    label: str | None
    method: str  # names / any / semantic / none
    candidates: list[Candidate] = field(default_factory=list)  # best first
    ambiguous: bool = False
    asked: bool = False
    reason: str = ""
    n_close: int = 1  # how many candidates, best first, are within the ambiguity margin

    @property
    def alternatives(self) -> list[str]:
        """The other candidates as good as the chosen one within the margin."""
        return [c.label for c in self.candidates[: self.n_close] if c.label != self.label]

    def as_dict(self) -> dict[str, Any]:
        return {
            "priority": self.request.priority,
            "why_priority": self.request.why_priority,
            "request": self.request.phrase,
            "clause": self.request.clause,
            "task_kind": self.request.kind.value,
            "place": self.request.place,
            "qualifier": None if self.request.qualifier is None else vars(self.request.qualifier),
            "label": self.label,
            "method": self.method,
            "ambiguous": self.ambiguous,
            "asked": self.asked,
            "alternatives": self.alternatives,
            "reason": self.reason,
            "candidates": [vars(c) | {"score": round(c.score, 3)} for c in self.candidates[:5]],
        }


Chooser = Callable[[TaskRequest, list[Candidate]], int]


@lru_cache(maxsize=4)
def load_affordances(path: Path = AFFORDANCES_PATH) -> dict[str, tuple[str, ...]]:
    """Category -> phrases saying what such an object is for."""
    from pydantic import RootModel

    from dronevla_cli.config import load_yaml_model

    table = load_yaml_model(path, RootModel[dict[str, tuple[str, ...]]]).root
    return {str(k): tuple(str(p) for p in v) for k, v in table.items()}


def _describe(info: ObjectInfo) -> str:
    category = info.category.replace("_", " ")
    return f"{info.color} {category}" if info.color else category


def catalogue(world: WorldSpec) -> dict[str, tuple[ObjectInfo, bool]]:
    """The world file's objects by label: what a seen label is (category, colour, synonyms)."""
    return {
        o.name: (o.info(), o.graspable)
        for o in world.objects
    }


def seen_from_layout(world: WorldSpec, layout: SceneLayout) -> list[SeenObject]:
    """Every object of a seeded layout as if the survey had seen it: `dronevla intent`'s stand-in."""
    cat = catalogue(world)
    return [
        SeenObject(p.name, _describe(cat[p.name][0]), _xyz(p.p_world), cat[p.name][0], cat[p.name][1])
        for p in layout.objects
    ]


def object_phrases(obj: SeenObject, affordances: dict[str, tuple[str, ...]]) -> list[tuple[str, str]]:
    """(phrase, where it comes from) for the semantic matcher."""
    info = obj.info
    phrases = [(f"a {obj.description}", "name"), (info.category.replace("_", " "), "category")]
    phrases += [(s, "synonym") for s in info.synonyms]
    phrases += [(u, f"a use of a {info.category}") for u in affordances.get(info.category, ())]
    return phrases


def _words(text: str) -> set[str]:
    return set(_WORD.findall(text.lower()))


def _match(
    request_text: str,
    seen: list[SeenObject],
    matcher: SemanticMatcher | None,
    affordances: dict[str, tuple[str, ...]],
) -> tuple[str, list[Candidate], str]:
    """(method, candidates best first, note) for a request without its qualifier."""
    named = [s for s in seen if query_matches(request_text, s.info)]
    if named:
        named.sort(key=lambda s: (-s.views, s.label))
        return (
            "names",
            [
                Candidate(s.label, s.description, 1.0, f"the words {request_text!r} name a {s.description}")
                for s in named
            ],
            "",
        )
    words = _words(request_text)
    colours = {s.info.color for s in seen if s.info.color} & words
    graspable = [s for s in seen if s.graspable and (not colours or s.info.color in colours)]
    if words and words <= _GENERIC | colours | {"the", "a", "an"} and words & _GENERIC:
        graspable.sort(key=lambda s: (-s.views, s.label))
        what = f"any {' or '.join(sorted(colours))} object" if colours else "any object"
        return "any", [Candidate(s.label, s.description, 1.0, what) for s in graspable], ""
    if matcher is None:
        return "none", [], unavailable_reason() or "semantic matching is off"
    try:
        matcher.load()
    except MatcherUnavailableError as exc:
        return "none", [], str(exc)
    ranked = []
    for s in graspable:
        phrases = object_phrases(s, affordances)
        sims = matcher.similarity(request_text, [p for p, _ in phrases])
        k = int(np.argmax(sims))
        score = float(sims[k])
        if score >= SEMANTIC_MIN_SCORE:
            ranked.append(
                Candidate(
                    s.label, s.description, score, f"{score:.2f} like {phrases[k][0]!r} ({phrases[k][1]})"
                )
            )
    # Equal scores (the same phrase matched) go to the object seen in more frames, as the single-task
    # path's choose_target does: the better localised one.
    views = {s.label: s.views for s in graspable}
    ranked.sort(key=lambda c: (-round(c.score, 3), -views[c.label], c.label))
    return "semantic", ranked, "" if ranked else f"nothing scores {SEMANTIC_MIN_SCORE} or more"


def _order_spatially(
    req: TaskRequest,
    matches: list[Candidate],
    seen: dict[str, SeenObject],
    scene: Scene,
    all_seen: list[SeenObject],
    matcher: SemanticMatcher | None,
    affordances: dict[str, tuple[str, ...]],
) -> tuple[list[Candidate], str]:
    """Matches re-ranked by the qualifier, with the metric in each `why`; a note when it cannot apply."""
    q = req.qualifier
    assert q is not None  # only qualified requests are ordered
    xy = {c.label: np.array(seen[c.label].p_world[:2]) for c in matches}
    if q.kind == "next_to":
        assert q.anchor is not None  # the grammar gives next_to its anchor
        method, anchors, note = _match(q.anchor, all_seen, matcher, affordances)
        if not anchors:
            return [], f"nothing seen matches {q.anchor!r} (the object it should be next to)" + (
                f": {note}" if note else ""
            )
        anchor = anchors[0]
        a_xy = np.array(seen[anchor.label].p_world[:2])
        ranked = [(float(np.linalg.norm(xy[c.label] - a_xy)), c) for c in matches if c.label != anchor.label]
        ranked.sort(key=lambda d: (d[0], d[1].label))
        return [
            Candidate(c.label, c.description, -d, f"{d:.2f} m from the {anchor.description}")
            for d, c in ranked
        ], ""
    if q.kind in ("closest_to_person", "farthest_from_person"):
        if scene.person_xy is None:
            return [], "no person seen to measure 'closest to me' from"
        p = np.array(scene.person_xy)
        sign = 1.0 if q.kind == "closest_to_person" else -1.0
        ranked = sorted(
            ((float(np.linalg.norm(xy[c.label] - p)), c) for c in matches),
            key=lambda d: (sign * d[0], d[1].label),
        )
        return [
            Candidate(c.label, c.description, -sign * d, f"{d:.2f} m from the person") for d, c in ranked
        ], ""
    viewer, who = (
        (scene.person_xy, "the person") if scene.person_xy is not None else (scene.viewer_xy, "the drone")
    )
    if viewer is None:
        return [], "no viewpoint to tell left from right"
    forward = np.array(scene.table_xy, dtype=float) - np.array(viewer, dtype=float)
    forward /= max(float(np.linalg.norm(forward)), 1e-9)
    left = np.array([-forward[1], forward[0]])
    sign = 1.0 if q.kind == "leftmost" else -1.0
    ranked = sorted(
        ((float((xy[c.label] - np.array(viewer)) @ left), c) for c in matches),
        key=lambda d: (-sign * d[0], d[1].label),
    )
    side = "left" if sign > 0 else "right"
    return [
        Candidate(
            c.label, c.description, sign * d, f"{sign * d:+.2f} m to the {side} as {who} sees the table"
        )
        for d, c in ranked
    ], ""


def resolve_request(
    req: TaskRequest,
    seen: list[SeenObject],
    scene: Scene,
    matcher: SemanticMatcher | None = None,
    choose: Chooser | None = None,
    exclude: frozenset[str] = frozenset(),
) -> Resolution:
    """Match one request to a seen object (see the module docstring for the order of the rules)."""
    affordances = load_affordances()
    pool = [s for s in seen if s.label not in exclude]
    method, matches, note = _match(req.phrase, pool, matcher, affordances)
    if not matches:
        seen_list = ", ".join(s.description for s in pool) or "nothing"
        why = f"nothing seen matches {req.phrase!r}" + (f" ({note})" if note else "") + f"; seen: {seen_list}"
        return Resolution(req, None, "none", reason=why)
    margin = AMBIGUOUS_SCORE_MARGIN
    if req.qualifier is not None:
        by_label = {s.label: s for s in seen}
        matches, note = _order_spatially(req, matches, by_label, scene, seen, matcher, affordances)
        if not matches:
            return Resolution(req, None, method, reason=note)
        margin = AMBIGUOUS_DISTANCE_M
    best = matches[0].score
    close = [c for c in matches if c.score >= best - margin]
    res = Resolution(req, matches[0].label, method, matches, ambiguous=len(close) > 1, n_close=len(close))
    if res.ambiguous and choose is not None:
        k = choose(req, close)
        res.label, res.asked = close[k].label, True
        res.reason = f"asked: the user chose the {close[k].description} ({close[k].why})"
    else:
        res.reason = f"{method}: {matches[0].why}"
        if res.ambiguous:
            res.reason += f"; also close: {', '.join(c.description for c in close[1:])}"
    return res


def resolve_queue(
    plan: IntentPlan,
    seen: list[SeenObject],
    scene: Scene,
    matcher: SemanticMatcher | None = None,
    choose: Chooser | None = None,
) -> list[Resolution]:
    """Resolve every request in priority order; an object taken by one task is not offered to the next."""
    taken: set[str] = set()
    out = []
    for req in plan.requests:
        res = resolve_request(req, seen, scene, matcher, choose, frozenset(taken))
        if res.label is not None:
            taken.add(res.label)
        out.append(res)
    return out


def needs_matcher(plan: IntentPlan, world: WorldSpec) -> bool:
    """Whether some request names nothing in the world's catalogue, so the semantic model must load."""
    infos = [info for info, _ in catalogue(world).values()]
    phrases = [r.phrase for r in plan.requests]
    phrases += [r.qualifier.anchor for r in plan.requests if r.qualifier is not None and r.qualifier.anchor]
    for phrase in phrases:
        words = _words(phrase)
        generic = words & _GENERIC and words <= _GENERIC | {i.color for i in infos if i.color} | {
            "the",
            "a",
            "an",
        }
        if not generic and not any(query_matches(phrase, i) for i in infos):
            return True
    return False
