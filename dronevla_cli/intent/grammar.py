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
TO_PERSON_VERBS = r"(?:bring|fetch|get|grab|hand|give|pass|deliver|pick\s+up|take)"
RECIPIENT = r"(?:me|us|him|her|them|the\s+person|the\s+human|the\s+user|the\s+operator|person|human)"
_PLACE_VERBS = r"(?:put|place|drop|set|leave|move|take|bring|deliver|carry)"

_SURVEY = re.compile(
    r"^(?:survey|scan|inspect|look\s+at|check)\b.*$|^what(?:'s|\s+is)\s+on\s+the\s+table\b.*$"
)
_TO_PLACE = re.compile(
    rf"^{_PLACE_VERBS}\s+(?:{_ARTICLES}\s+)?(?P<obj>.+?)\s+(?:on|onto|in|into|at|to)\s+(?:{_ARTICLES}\s+)?"
    rf"(?P<place>[a-z_ ]+?)$"
)
_TO_PERSON = re.compile(
    rf"^{TO_PERSON_VERBS}\s+(?:{RECIPIENT}\s+)?(?:{_ARTICLES}\s+)?(?P<obj>.+?)"
    rf"(?:\s+(?:to|for)\s+{RECIPIENT})?$"
)


class IntentError(ValueError):
    """The prompt could not be turned into a task."""


# "don't bring me the red cup": a prohibition, nothing to fly.
_PROHIBIT = re.compile(
    r"^(?:(?:i\s+)?(?:don't|dont|do\s+not|never|no\s+need\s+to|stop|cancel|please\s+don't)\b)"
)
# An object named by what it is not: "a cup, not the red one", "anything but the cup", "except the apple".
_EXCLUDE = re.compile(
    r"\b(?:not|isn't|aren't|except|excluding|other\s+than|but\s+not"
    r"|(?:anything|everything|all|any\s+\w+)\s+but|without|instead\s+of|rather\s+than|apart\s+from)\b"
)


def refuse_negation(text: str) -> None:
    """IntentError for a prompt that says what not to do or names an object by exclusion: such a prompt is
    never turned into a fetch of the object it mentions. `text` is normalised (lower case)."""
    text = text.replace("\u2019", "'")
    if _PROHIBIT.match(text):
        raise IntentError(f"the prompt says what not to do ({text!r}): nothing to fetch, so nothing flies; "
                          'say what to bring, e.g. "bring me the blue cup"')  # fmt: skip
    match = _EXCLUDE.search(text)
    if match:
        raise IntentError(f"the prompt names an object by what it is not ({match.group(0)!r} in {text!r}), "
                          "which dronevla cannot honour safely; name the object itself, e.g. "
                          '"bring me the blue cup"')  # fmt: skip


def normalise(prompt: str) -> str:
    text = prompt.strip().lower().replace("\u2019", "'")
    text = re.sub(r"^(?:please|drone|hey drone|could you|can you|would you)[\s,]+", "", text)
    text = re.sub(r"^(?:please)[\s,]+", "", text)
    text = re.sub(r"[\s,]*(?:please)?[.!?]*$", "", text)
    return re.sub(r"\s+", " ", text)


def parse_prompt(prompt: str, places: tuple[str, ...] = ("dropzone",)) -> Task:
    """Parse `prompt` into a Task; `places` are the named places of the world (for "put X on Y")."""
    text = normalise(prompt)
    if not text:
        raise IntentError("the prompt is empty; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES))
    refuse_negation(text)
    if _SURVEY.match(text):
        return Task(TaskKind.SURVEY, None, prompt=prompt)
    known_places = {p.replace("_", " "): p for p in places}
    match = _TO_PLACE.match(text)
    if match and match.group("place").strip() in known_places:
        place = known_places[match.group("place").strip()]
        return Task(TaskKind.FETCH_TO_PLACE, match.group("obj").strip(), place=place, prompt=prompt)
    if match and not text.startswith(("bring", "deliver", "take")):
        raise IntentError(
            f"unknown place {match.group('place').strip()!r}; "
            f"the world's places are: {', '.join(places) or 'none'}"
        )
    match = _TO_PERSON.match(text)
    if match and match.group("obj").strip() not in {"", "it", "something", "me", "us", "him", "her", "them"}:
        return Task(TaskKind.FETCH_TO_PERSON, match.group("obj").strip(), prompt=prompt)
    raise IntentError(
        f"cannot understand the prompt {prompt!r}; try e.g. " + " / ".join(f'"{e}"' for e in EXAMPLES)
    )
