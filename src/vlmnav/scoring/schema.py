"""The structured answer: a JSON schema built per decision, and a strict parser.

The schema asks for a free-text ``analysis`` first, so that the model reasons
before it commits, then one object per candidate label with its
``justification`` before its ``belief``. It keeps to the subset of JSON Schema
that OpenAI's strict structured outputs accept (every object lists all its
properties as required and sets ``additionalProperties: false``; no numeric
bounds, whose support differs between providers and OpenAI-compatible servers):
the range 0..1 is stated in the description; the parser accepts any non-negative
beliefs and renormalizes them (a model answering in percent is read the same).

A schema cannot make beliefs sum to 1, so :func:`parse_answer` renormalizes
every answer and rejects what cannot be renormalized honestly: beliefs that are
negative, NaN or infinite, not numbers, or all zero; labels missing, extra or
given twice; malformed, empty or runaway (over 100 000 characters) text. Each rejection is an :class:`AnswerError` with a short
machine-readable ``reason`` for compliance counts.

>>> schema = answer_schema(["C1", "G"])
>>> list(schema["properties"]), schema["required"]
(['analysis', 'C1', 'G'], ['analysis', 'C1', 'G'])

A model that answers in percent, 20 and 60, is renormalized to 20/80 and 60/80:

>>> a = parse_answer('{"analysis": "corridor", "C1": {"justification": "room", "belief": 20},'
...                  ' "G": {"justification": "open", "belief": 60}}', ["C1", "G"])
>>> a.beliefs, a.raw_beliefs["G"]
({'C1': 0.25, 'G': 0.75}, 60.0)
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import asdict, dataclass

from vlmnav.errors import VlmnavError

#: Name of the schema, for APIs that want one (OpenAI's ``json_schema.name``).
SCHEMA_NAME = "candidate_beliefs"

#: Longest answer parsed, in characters. The schema's answer for 26 candidates fits in a
#: few thousand; a text a hundred times longer is a runaway generation, and parsing it
#: (on the event loop, which the decision deadline cannot interrupt) would cost seconds.
MAX_ANSWER_CHARS = 100_000

#: How many of the text's ``{`` are tried as the start of the answer. Each try may scan
#: the rest of the text, so an unbounded count is quadratic in a degenerate answer.
MAX_ANSWER_STARTS = 32

#: Every reason an answer can be rejected for.
REASONS = (
    "empty",
    "too_long",
    "not_text",
    "malformed_json",
    "not_object",
    "duplicate_keys",
    "missing_labels",
    "extra_labels",
    "bad_entry",
    "non_numeric_belief",
    "negative_belief",
    "nan_belief",
    "zero_sum",
)


class AnswerError(VlmnavError, ValueError):
    """A model's answer cannot be used; ``reason`` is one of :data:`REASONS`."""

    def __init__(self, reason: str, message: str):
        super().__init__(f"{reason}: {message}")
        self.reason = reason


def _check_labels(labels) -> list[str]:
    labels = list(labels)
    if not labels:
        raise VlmnavError("an answer schema needs at least one candidate label")
    for label in labels:
        if not isinstance(label, str) or not label:
            raise VlmnavError(f"candidate labels must be non-empty strings, got {label!r}")
    if len(set(labels)) != len(labels):
        raise VlmnavError(f"candidate labels must be unique, got {labels}")
    if "analysis" in labels:
        raise VlmnavError("'analysis' cannot be a candidate label: it names the analysis field")
    return labels


def answer_schema(labels) -> dict:
    """JSON schema of the answer for these candidate labels, in their order.

    Valid for OpenAI strict structured outputs; usable as is by providers that take
    a plain JSON schema.

    >>> s = answer_schema(["C1"])
    >>> s["properties"]["C1"]["required"], s["properties"]["C1"]["additionalProperties"]
    (['justification', 'belief'], False)
    """
    labels = _check_labels(labels)
    properties: dict = {
        "analysis": {
            "type": "string",
            "description": "Your evaluation and comparison of the candidate moves, before any belief.",
        }
    }
    for label in labels:
        properties[label] = {
            "type": "object",
            "description": f"Candidate move {label}.",
            "properties": {
                "justification": {
                    "type": "string",
                    "description": f"Brief justification of the belief in {label}.",
                },
                "belief": {
                    "type": "number",
                    "description": (
                        f"Belief between 0 and 1 that {label} is strictly better than the other "
                        "moves; the beliefs of all candidates sum to exactly 1."
                    ),
                },
            },
            "required": ["justification", "belief"],
            "additionalProperties": False,
        }
    return {
        "type": "object",
        "properties": properties,
        "required": ["analysis", *labels],
        "additionalProperties": False,
    }


@dataclass(frozen=True)
class ParsedAnswer:
    """One valid answer: ``beliefs`` renormalized to sum to 1, ``raw_beliefs`` as given.

    All dictionaries are keyed by label in the order of the labels asked for.
    """

    analysis: str
    beliefs: dict[str, float]
    raw_beliefs: dict[str, float]
    justifications: dict[str, str]

    def to_dict(self) -> dict:
        return asdict(self)


def _unique_keys(pairs: list[tuple[str, object]]) -> dict:
    """A JSON object of an answer; a key given twice is an error, not the last one winning
    (``json``'s default), which would decide on half of a contradictory answer."""
    obj: dict = {}
    for key, value in pairs:
        if key in obj:
            raise AnswerError("duplicate_keys", f"{key!r} is given twice")
        obj[key] = value
    return obj


_DECODER = json.JSONDecoder(object_pairs_hook=_unique_keys)


def _mentions(value, labels: list[str]) -> bool:
    """True for an object with a candidate label or the analysis among its keys: an
    attempt at the answer, not one entry of it (which parses on its own when the answer
    around it does not)."""
    return isinstance(value, dict) and any(k == "analysis" or k in labels for k in value)


def _malformed(error: Exception | None) -> AnswerError:
    if isinstance(error, json.JSONDecodeError):
        why = f"{error.msg} at char {error.pos}"
    else:
        why = f"{type(error).__name__}: {str(error)[:80]}"
    return AnswerError("malformed_json", f"the answer is not valid JSON ({why})")


def _first_answer(text: str, labels: list[str]) -> ParsedAnswer:
    """The first JSON value in ``text`` that is a valid answer: the whole text, else the
    object that starts at one of its ``{``, in order (non-strict backends wrap the JSON
    in prose, which may have braces of its own, or in fences, after an example of the
    format), up to :data:`MAX_ANSWER_STARTS` of them. When none is, the reason the first
    attempt at an answer was rejected, else why the whole text is not JSON."""
    rejection: AnswerError | None = None
    syntax: Exception | None = None
    braces = (i for i, c in enumerate(text) if c == "{")
    starts = [None, *itertools.islice(braces, MAX_ANSWER_STARTS)]
    for start in starts:
        try:
            value = _DECODER.decode(text) if start is None else _DECODER.raw_decode(text, start)[0]
        except AnswerError as exc:  # a key given twice, at any depth
            rejection = rejection or exc
            continue
        # ValueError: JSONDecodeError, and integers past Python's 4300-digit limit;
        # RecursionError: arrays or objects nested thousands deep
        except (ValueError, RecursionError) as exc:
            syntax = syntax or exc
            continue
        try:
            return _validate(value, labels)
        except AnswerError as exc:
            if start is None or _mentions(value, labels):
                rejection = rejection or exc
    raise rejection or _malformed(syntax)


def _belief(label: str, value) -> float:
    # bool is an int subclass in Python, but true/false is no belief
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise AnswerError("non_numeric_belief", f"belief of {label} is not a number: {value!r}")
    try:
        value = float(value)
    except OverflowError:  # an integer literal beyond the float range
        raise AnswerError("nan_belief", f"belief of {label} is too large to be a number") from None
    if not math.isfinite(value):
        raise AnswerError("nan_belief", f"belief of {label} is {value}")
    if value < 0:
        raise AnswerError("negative_belief", f"belief of {label} is negative: {value:g}")
    return value


def parse_answer(text: str | None, labels) -> ParsedAnswer:
    """Parse and validate a model's answer for these candidate labels.

    Accepted: the schema's JSON, alone, in a fenced code block or surrounded by
    prose (the first object in the text that is a valid answer counts). Beliefs may
    be any non-negative numbers (a model that answers in percent is renormalized like
    any other); ``analysis`` and a justification may be missing (backends without
    strict schemas drop them), the beliefs may not. Raises :class:`AnswerError`
    otherwise, also for ``text`` that is not a string.

    >>> parse_answer('{"C1": {"belief": 0}}', ["C1"])
    Traceback (most recent call last):
    ...
    vlmnav.scoring.schema.AnswerError: zero_sum: all beliefs are zero
    """
    labels = _check_labels(labels)
    if text is not None and not isinstance(text, str):
        # a backend that passed on, say, a list of content parts: an answer, not a crash
        raise AnswerError("not_text", f"the answer is not text but {type(text).__name__}")
    if text is None or not text.strip():
        raise AnswerError("empty", "the answer is empty")
    text = text.strip()
    if len(text) > MAX_ANSWER_CHARS:
        raise AnswerError("too_long", f"the answer has {len(text):,} characters, more than {MAX_ANSWER_CHARS:,}")
    return _first_answer(text, labels)


def _validate(data, labels: list[str]) -> ParsedAnswer:
    """The answer ``data`` (decoded JSON) holds, renormalized; :class:`AnswerError` if none."""
    if not isinstance(data, dict):
        raise AnswerError("not_object", f"the answer must be a JSON object, got {type(data).__name__}")
    keys = [k for k in data if k != "analysis"]
    missing = [label for label in labels if label not in data]
    extra = [k for k in keys if k not in labels]
    if missing:
        also = f" (and unexpected {extra})" if extra else ""
        raise AnswerError("missing_labels", f"no entry for {missing}{also}")
    if extra:
        raise AnswerError("extra_labels", f"entries for labels that are no candidates: {extra}")
    analysis = data.get("analysis", "")
    if not isinstance(analysis, str):
        raise AnswerError("bad_entry", f"analysis must be a string, got {type(analysis).__name__}")
    raw: dict[str, float] = {}
    justifications: dict[str, str] = {}
    for label in labels:
        item = data[label]
        if not isinstance(item, dict) or "belief" not in item:
            raise AnswerError("bad_entry", f"entry of {label} must be an object with a belief, got {item!r}")
        justification = item.get("justification", "")
        if not isinstance(justification, str):
            raise AnswerError("bad_entry", f"justification of {label} must be a string")
        raw[label] = _belief(label, item["belief"])
        justifications[label] = justification
    try:
        total = math.fsum(raw.values())
    except OverflowError:
        raise AnswerError("nan_belief", "beliefs too large to add up") from None
    if total <= 0:
        raise AnswerError("zero_sum", "all beliefs are zero")
    return ParsedAnswer(
        analysis=analysis,
        beliefs={label: raw[label] / total for label in labels},
        raw_beliefs=raw,
        justifications=justifications,
    )
