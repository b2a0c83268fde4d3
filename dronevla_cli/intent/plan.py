"""From one prompt to an ordered list of fetch requests: split, parse each clause, find spatial qualifiers.

>>> plan = parse_plan("bring me the red cup and then the apple")
>>> [(r.priority, r.phrase) for r in plan.requests]
[(1, 'red cup'), (2, 'apple')]

Each clause goes through the rule-based parser (`grammar.parse_prompt`) first; a clause it cannot
read ("I need to tighten a screw") becomes a request whose whole text is the intent, for the
semantic matcher to rank the seen objects against. Nothing here knows what is on the table: the
requests are matched to seen objects later (`resolve`).
"""

from __future__ import annotations

import re
from dataclasses import asdict, dataclass
from typing import Any

from dronevla_cli.intent.grammar import (
    EXAMPLES,
    RECIPIENT,
    TO_PERSON_VERBS,
    IntentError,
    normalise,
    parse_prompt,
    refuse_negation,
)
from dronevla_cli.types import Task, TaskKind

# Words that join requests; each part after the first is its own clause.
_SPLIT = re.compile(
    r"\s*[,;]\s*(?:and\s+)?(?:then\s+)?|\s+(?:and\s+then|and\s+after\s+that|and\s+also|and|then|after\s+that"
    r"|afterwards|followed\s+by|as\s+well\s+as|plus)\s+"
)
_LEAD = re.compile(
    r"^(?:(?:but|and|also|then|next|after\s+that|afterwards)\s+)*"
    r"(?P<order>first(?:\s+of\s+all)?|firstly|before\s+that|finally|lastly|last)?[\s,]*"
)
_TRAIL_FIRST = re.compile(r"\s+(?:first|first\s+of\s+all|before\s+anything\s+else)$")
_VERB_HEAD = re.compile(rf"^(?P<head>{TO_PERSON_VERBS}(?:\s+{RECIPIENT})?)\s+")
_PERSON_ANCHOR = re.compile(
    r"^(?:me|us|myself|the\s+person|the\s+human|the\s+user|the\s+operator|him|her|them)$"
)
_NEAR = re.compile(
    r"^(?P<noun>.*?)\s*\b(?:(?:that|which)(?:\s+is|'s)\s+|standing\s+)?(?:right\s+)?"
    r"(?P<rel>next\s+to|beside|besides|near(?:\s+to)?|by|close\s+to|closest\s+to|nearest\s+to"
    r"|(?:nearest|closest)(?=\s+(?:me|us)$)|farthest\s+from|furthest\s+from)\s+(?P<anchor>.+)$"
)
_LEFT = re.compile(r"\b(?:left[- ]?most|on\s+the\s+left|furthest\s+left|left)\b")
_RIGHT = re.compile(r"\b(?:right[- ]?most|on\s+the\s+right|furthest\s+right|right)\b")
_CLOSEST = re.compile(r"\b(?:closest|nearest)\b")
_FARTHEST = re.compile(r"\b(?:farthest|furthest)\b")
_ARTICLE = re.compile(r"^(?:the|a|an|my|that|this|some)\s+")
_ORDINALS = ("first", "second", "third", "fourth", "fifth", "sixth")


@dataclass(frozen=True)
class Qualifier:
    """A spatial condition on the object: leftmost / rightmost (seen from the person, looking at the
    table), closest_to_person / farthest_from_person, or next_to another object named by `anchor`."""

    kind: str
    anchor: str | None = None


@dataclass(frozen=True)
class TaskRequest:
    """One fetch the prompt asks for, before it is matched to a seen object."""

    kind: TaskKind
    phrase: str  # what names the object, qualifiers removed: "red cup", "cup", "something to drink"
    qualifier: Qualifier | None
    place: str | None
    priority: int  # 1 is flown first
    why_priority: str
    clause: str  # the part of the prompt it came from
    rule_parsed: bool  # the rule-based grammar read the clause; else the whole clause is the intent

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["kind"] = self.kind.value
        return d


@dataclass(frozen=True)
class IntentPlan:
    """The requests of one prompt, in the order they are to be flown (priority 1 first)."""

    prompt: str
    requests: tuple[TaskRequest, ...]

    @property
    def kind(self) -> TaskKind:
        return self.requests[0].kind

    @property
    def is_plain(self) -> bool:
        """One rule-parsed request without a qualifier: the vertical slice's path decides it."""
        return len(self.requests) == 1 and self.requests[0].rule_parsed and self.requests[0].qualifier is None

    def first_task(self) -> Task:
        r = self.requests[0]
        query = None if r.kind == TaskKind.SURVEY else r.phrase
        return Task(r.kind, query, place=r.place, prompt=self.prompt)


def _qualify(obj: str) -> tuple[str, Qualifier | None]:
    """Split an object phrase into its noun phrase and a spatial qualifier, if it has one."""
    m = _NEAR.match(obj)
    if m and m.group("anchor").strip():
        anchor = _ARTICLE.sub("", m.group("anchor").strip())
        noun = m.group("noun").strip() or "one"
        rel = m.group("rel")
        if _PERSON_ANCHOR.match(m.group("anchor").strip()):
            kind = "farthest_from_person" if rel.startswith(("farthest", "furthest")) else "closest_to_person"
            return noun, Qualifier(kind)
        if not rel.startswith(("farthest", "furthest")):
            return noun, Qualifier("next_to", anchor)
    for pattern, kind in (
        (_LEFT, "leftmost"),
        (_RIGHT, "rightmost"),
        (_CLOSEST, "closest_to_person"),
        (_FARTHEST, "farthest_from_person"),
    ):
        if pattern.search(obj):
            noun = re.sub(r"\s+", " ", pattern.sub(" ", obj)).strip()
            noun = re.sub(r"^(?:the|a|an)\s+|\s+(?:one|side)$", "", noun).strip() or "one"
            return noun, Qualifier(kind)
    return obj, None


def _clauses(text: str) -> list[str]:
    return [p.strip() for p in _SPLIT.split(text) if p and p.strip()]


def parse_plan(prompt: str, places: tuple[str, ...] = ("dropzone",)) -> IntentPlan:
    """Parse `prompt` into an IntentPlan; IntentError for an empty prompt, an unknown place or a negation
    ("don't bring ...", "anything but the cup": refused, never fetched)."""
    text = normalise(prompt)
    if not text:
        raise IntentError("the prompt is empty; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES))
    refuse_negation(text)
    try:
        whole = parse_prompt(text, places)
    except IntentError:  # e.g. "put X on the dropzone and then ..." reads as one unknown place
        whole = None
    if whole is not None and whole.kind == TaskKind.SURVEY:
        return IntentPlan(
            prompt, (TaskRequest(TaskKind.SURVEY, "", None, None, 1, "the only task", text, True),)
        )
    parts = _clauses(text)
    head: str | None = None
    drafts: list[tuple[TaskRequest, str | None]] = []  # (request without priority, order word)
    for part in parts:
        lead = _LEAD.match(part)
        order = lead.group("order") if lead else None
        clause = part[lead.end() :] if lead else part
        if _TRAIL_FIRST.search(clause):
            clause, order = _TRAIL_FIRST.sub("", clause), "first"
        if not clause:
            continue
        task = parse_prompt_or_none(clause, places)
        if task is None and head is not None:
            task = parse_prompt_or_none(f"{head} {clause}", places)
        if task is not None and task.kind != TaskKind.SURVEY:
            verb = _VERB_HEAD.match(clause)
            head = verb.group("head") if verb else head
            noun, qualifier = _qualify(task.target_query or "")
            noun = _ARTICLE.sub("", noun)
            request = TaskRequest(task.kind, noun, qualifier, task.place, 0, "", clause, True)
        else:
            noun, qualifier = _qualify(clause)
            request = TaskRequest(TaskKind.FETCH_TO_PERSON, noun, qualifier, None, 0, "", clause, False)
        drafts.append((request, order))
    if not drafts:
        raise IntentError(
            f"cannot understand the prompt {prompt!r}; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES)
        )
    first = [d for d in drafts if d[1] in ("first", "first of all", "firstly", "before that")]
    ordered = first + [d for d in drafts if d not in first]
    n = len(ordered)
    requests = []
    for k, (req, order) in enumerate(ordered):
        mentioned = drafts.index((req, order)) + 1
        if n == 1:
            why = "the only task"
        elif order in ("first", "first of all", "firstly", "before that"):
            why = f"asked for {order!r} (mentioned {_ordinal(mentioned)})"
        else:
            why = f"mentioned {_ordinal(mentioned)} of {n}" + (f" ({order!r})" if order else "")
            if first:
                why += ", after what was asked for first"
        requests.append(
            TaskRequest(
                req.kind, req.phrase, req.qualifier, req.place, k + 1, why, req.clause, req.rule_parsed
            )
        )
    return IntentPlan(prompt, tuple(requests))


def parse_prompt_or_none(text: str, places: tuple[str, ...]) -> Task | None:
    """The rule-based parse of `text`, or None where the grammar does not read it.

    An unknown place is still an error: "put the book on the moon" is not a vague request."""
    try:
        return parse_prompt(text, places)
    except IntentError as exc:
        if str(exc).startswith("unknown place"):
            raise
        return None


def _ordinal(k: int) -> str:
    return _ORDINALS[k - 1] if 0 < k <= len(_ORDINALS) else f"#{k}"
