"""Rule-based intent parsing: the operator's prompt -> a Task (target query, recipient or place).

>>> parse_prompt("bring me the red cup").target_query
'red cup'
"""

from __future__ import annotations

import re

from dronevla_cli.types import Task, TaskKind

EXAMPLES = (
    "bring me the red cup",
    "fetch the screwdriver",
    "give the apple to the person",
    "put the book on the dropzone",
    "survey the table",
)

_ARTICLES = r"(?:the|a|an|my|that|this|some)"
_TO_PERSON_VERBS = r"(?:bring|fetch|get|grab|hand|give|pass|deliver|pick\s+up|take)"
_RECIPIENT = r"(?:me|us|him|her|them|the\s+person|the\s+human|the\s+user|the\s+operator|person|human)"
_PLACE_VERBS = r"(?:put|place|drop|set|leave|move|take|bring|deliver|carry)"

_SURVEY = re.compile(
    r"^(?:survey|scan|inspect|look\s+at|check)\b.*$|^what(?:'s|\s+is)\s+on\s+the\s+table\b.*$"
)
_TO_PLACE = re.compile(
    rf"^{_PLACE_VERBS}\s+(?:{_ARTICLES}\s+)?(?P<obj>.+?)\s+(?:on|onto|in|into|at|to)\s+(?:{_ARTICLES}\s+)?"
    rf"(?P<place>[a-z_ ]+?)$"
)
_TO_PERSON = re.compile(
    rf"^{_TO_PERSON_VERBS}\s+(?:{_RECIPIENT}\s+)?(?:{_ARTICLES}\s+)?(?P<obj>.+?)"
    rf"(?:\s+(?:to|for)\s+{_RECIPIENT})?$"
)


class IntentError(ValueError):
    """The prompt could not be turned into a task."""


def _normalise(prompt: str) -> str:
    text = prompt.strip().lower()
    text = re.sub(r"^(?:please|drone|hey drone|could you|can you|would you)[\s,]+", "", text)
    text = re.sub(r"^(?:please)[\s,]+", "", text)
    text = re.sub(r"[\s,]*(?:please)?[.!?]*$", "", text)
    return re.sub(r"\s+", " ", text)


def parse_prompt(prompt: str, places: tuple[str, ...] = ("dropzone",)) -> Task:
    """Parse `prompt` into a Task; `places` are the named places of the world (for "put X on Y")."""
    text = _normalise(prompt)
    if not text:
        raise IntentError("the prompt is empty; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES))
    if _SURVEY.match(text):
        return Task(TaskKind.SURVEY, None, prompt=prompt)
    known_places = {p.replace("_", " "): p for p in places}
    match = _TO_PLACE.match(text)
    if match and match.group("place").strip() in known_places:
        place = known_places[match.group("place").strip()]
        return Task(TaskKind.FETCH_TO_PLACE, match.group("obj").strip(), place=place, prompt=prompt)
    if match and not text.startswith(("bring", "deliver", "take")):
        raise IntentError(
            f"unknown place {match.group('place').strip()!r}; the world's places are: {', '.join(places) or 'none'}"
        )
    match = _TO_PERSON.match(text)
    if match and match.group("obj").strip() not in {"", "it", "something", "me", "us", "him", "her", "them"}:
        return Task(TaskKind.FETCH_TO_PERSON, match.group("obj").strip(), prompt=prompt)
    raise IntentError(
        f"cannot understand the prompt {prompt!r}; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES)
    )
