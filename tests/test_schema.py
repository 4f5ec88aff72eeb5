"""The per-decision answer schema and the parser that validates and renormalizes answers."""

from __future__ import annotations

import json
import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from vlmnav.errors import VlmnavError
from vlmnav.scoring.schema import REASONS, AnswerError, answer_schema, parse_answer

LABELS = ["C1", "C2", "K"]

# The keywords OpenAI's strict structured outputs accept in the schemas built here.
STRICT_KEYWORDS = {"type", "properties", "required", "additionalProperties", "description"}


def answer(beliefs: dict, analysis="corridor north, rooms east") -> str:
    body = {"analysis": analysis}
    body.update({k: {"justification": f"about {k}", "belief": b} for k, b in beliefs.items()})
    return json.dumps(body)


def reason_of(text, labels=LABELS) -> str:
    with pytest.raises(AnswerError) as info:
        parse_answer(text, labels)
    assert info.value.reason in REASONS
    assert isinstance(info.value, VlmnavError)
    return info.value.reason


def walk_objects(schema: dict):
    yield schema
    for sub in schema.get("properties", {}).values():
        yield from walk_objects(sub)


def test_schema_shape_and_order():
    s = answer_schema(LABELS)
    assert list(s["properties"]) == ["analysis", *LABELS]
    assert s["required"] == ["analysis", *LABELS]
    assert s["properties"]["analysis"]["type"] == "string"
    for label in LABELS:
        entry = s["properties"][label]
        # justification before belief: the model writes its reason before its number
        assert list(entry["properties"]) == ["justification", "belief"]
        assert entry["required"] == ["justification", "belief"]
        assert entry["properties"]["belief"]["type"] == "number"


def test_schema_keeps_to_openai_strict_mode():
    s = answer_schema(LABELS)
    assert s["type"] == "object"  # the root of a strict schema must be an object
    for node in walk_objects(s):
        assert set(node) <= STRICT_KEYWORDS, set(node) - STRICT_KEYWORDS
        if node["type"] == "object":
            assert node["additionalProperties"] is False
            assert node["required"] == list(node["properties"])  # every property required
    json.dumps(s)  # plain JSON
    assert answer_schema(LABELS) == s and answer_schema(LABELS) is not s  # built per call


def test_schema_validates_what_the_parser_accepts():
    jsonschema = pytest.importorskip("jsonschema")
    s = answer_schema(LABELS)
    good = json.loads(answer({"C1": 0.2, "C2": 0.3, "K": 0.5}))
    jsonschema.validate(good, s)
    for bad in (
        {k: v for k, v in good.items() if k != "C2"},
        {**good, "C9": {"justification": "", "belief": 0.1}},
        {**good, "K": {"belief": 0.5}},
        {**good, "K": {"justification": "", "belief": 0.5, "extra": 1}},
    ):
        with pytest.raises(jsonschema.ValidationError):
            jsonschema.validate(bad, s)


@pytest.mark.parametrize("labels", [[], ["C1", "C1"], ["C1", ""], ["C1", 3], ["analysis", "C1"]])
def test_bad_label_lists_are_errors(labels):
    with pytest.raises(VlmnavError):
        answer_schema(labels)


def test_valid_answer_is_renormalized():
    # 0.5 + 0.5 + 1.0 = 2.0: the beliefs become 0.25, 0.25, 0.5
    a = parse_answer(answer({"K": 1.0, "C1": 0.5, "C2": 0.5}), LABELS)
    assert list(a.beliefs) == LABELS  # ordered like the labels, not like the answer
    assert a.beliefs == {"C1": 0.25, "C2": 0.25, "K": 0.5}
    assert a.raw_beliefs == {"C1": 0.5, "C2": 0.5, "K": 1.0}
    assert a.justifications == {"C1": "about C1", "C2": "about C2", "K": "about K"}
    assert a.analysis == "corridor north, rooms east"
    assert json.loads(json.dumps(a.to_dict()))["beliefs"]["K"] == 0.5


def test_sum_not_one_and_percent_answers_are_renormalized():
    # 30 + 30 + 60 = 120 -> 0.25, 0.25, 0.5; 0.5 + 0.7 = 1.2 -> 5/12, 7/12
    assert parse_answer(answer({"C1": 30, "C2": 30, "K": 60}), LABELS).beliefs == {
        "C1": 0.25, "C2": 0.25, "K": 0.5
    }
    b = parse_answer(answer({"C1": 0.5, "C2": 0.7}), ["C1", "C2"]).beliefs
    assert b["C1"] == pytest.approx(5 / 12) and b["C2"] == pytest.approx(7 / 12)
    # a zero belief is allowed as long as another is positive
    assert parse_answer(answer({"C1": 0, "C2": 0, "K": 0.3}), LABELS).beliefs["K"] == 1.0


def test_json_in_a_fence_or_in_prose():
    body = answer({"C1": 0.1, "C2": 0.1, "K": 0.8})
    for text in (
        f"```json\n{body}\n```",
        f"```\n{body}\n```",
        f"Here is my assessment.\n```json\n{body}\n```\nGood luck!",
        f"Sure! {body} Hope this helps.",
        f"\n\n  {body}  \n",
    ):
        assert parse_answer(text, LABELS).beliefs["K"] == pytest.approx(0.8)


def test_json_in_prose_that_has_braces_of_its_own():
    body = answer({"C1": 0.2, "C2": 0.3, "K": 0.5})
    for text in (
        f"Here is my answer:\n{body}\nPositions are given as {{row, col}}.",
        f"Using (row, col) as {{r, c}}, my answer is: {body}",
        f"{body} and {{this}} is not part of it}}",
    ):
        assert parse_answer(text, LABELS).beliefs == {"C1": 0.2, "C2": 0.3, "K": 0.5}, text


def test_the_first_object_that_is_an_answer_wins():
    # a format example in a fence before the answer in a fence: the example is no answer
    body = answer({"C1": 0.2, "C2": 0.3, "K": 0.5})
    text = f'Format:\n```json\n{{"C1": {{"belief": 1}}}}\n```\nAnswer:\n```json\n{body}\n```'
    assert parse_answer(text, LABELS).beliefs == {"C1": 0.2, "C2": 0.3, "K": 0.5}
    # of two answers, the first
    other = answer({"C1": 1, "C2": 0, "K": 0})
    assert parse_answer(f"{body}\n{other}", LABELS).beliefs["K"] == 0.5
    # when none is an answer, the reason is that of the first object found
    assert reason_of('Format: {"C1": {"belief": 1}} and {"C2": 3}') == "missing_labels"


@pytest.mark.parametrize(
    "text",
    [
        # C1 given twice, first 0.9 then 0: which one the model meant is unknowable
        '{"analysis": "C1 is clearly best.", "C1": {"justification": "open", "belief": 0.9},'
        ' "C2": {"justification": "", "belief": 0.05}, "K": {"justification": "", "belief": 0.05},'
        ' "C1": {"justification": "dead end", "belief": 0.0}}',
        # a belief given twice inside one entry
        '{"C1": {"belief": 0.9, "belief": 0.1}, "C2": {"belief": 0.5}, "K": {"belief": 0.5}}',
        # in prose, too
        'Answer: {"C1": {"belief": 1}, "C2": {"belief": 0}, "K": {"belief": 0}, "K": {"belief": 2}}',
    ],
)
def test_a_key_given_twice_is_rejected(text):
    with pytest.raises(AnswerError, match="given twice") as info:
        parse_answer(text, LABELS)
    assert info.value.reason == "duplicate_keys" and info.value.reason in REASONS


@pytest.mark.parametrize("text", [[{"type": "text", "text": answer({"C1": 1, "C2": 0, "K": 0})}], 42, b"{}", {}])
def test_an_answer_that_is_no_string_is_rejected(text):
    with pytest.raises(AnswerError, match=f"not text but {type(text).__name__}") as info:
        parse_answer(text, LABELS)
    assert info.value.reason == "not_text"


def test_missing_analysis_or_justification_is_tolerated():
    text = json.dumps({"C1": {"belief": 0.4}, "C2": {"belief": 0.6, "justification": "hall"}})
    a = parse_answer(text, ["C1", "C2"])
    assert a.analysis == "" and a.justifications == {"C1": "", "C2": "hall"}


@pytest.mark.parametrize(
    ("text", "reason"),
    [
        ("", "empty"),
        ("   \n\t", "empty"),
        (None, "empty"),
        ('{"analysis": "x", "C1": {"belief": 0.5', "malformed_json"),
        ("I would go to C1.", "malformed_json"),
        ("```json\n{'C1': 0.5}\n```", "malformed_json"),
        ("[0.2, 0.3, 0.5]", "not_object"),
        ('"C1"', "not_object"),
        (answer({"C1": 0.5, "C2": 0.5}), "missing_labels"),
        (answer({"C1": 0.5, "C2": 0.3, "K": 0.1, "C4": 0.1}), "extra_labels"),
        (answer({"c1": 0.5, "C2": 0.3, "K": 0.2}), "missing_labels"),  # labels are exact
        (answer({"C1": -0.1, "C2": 0.6, "K": 0.5}), "negative_belief"),
        ('{"C1": {"belief": NaN}, "C2": {"belief": 0.5}, "K": {"belief": 0.5}}', "nan_belief"),
        ('{"C1": {"belief": Infinity}, "C2": {"belief": 0.5}, "K": {"belief": 0}}', "nan_belief"),
        ('{"C1": {"belief": 1e400}, "C2": {"belief": 0.5}, "K": {"belief": 0}}', "nan_belief"),
        # an integer beyond the float range, one beyond Python's 4300-digit limit, and
        # nesting deeper than the decoder's recursion: each is an answer, not a crash
        pytest.param('{"C1": {"belief": 1' + "0" * 400 + '}, "C2": {"belief": 0.5}, "K": {"belief": 0}}',
                     "nan_belief", id="integer-beyond-float"),
        pytest.param('{"C1": {"belief": ' + "9" * 5000 + '}, "C2": {"belief": 0.5}, "K": {"belief": 0}}',
                     "malformed_json", id="integer-of-5000-digits"),
        pytest.param("[" * 100_000, "malformed_json", id="nested-100000-deep"),
        (answer({"C1": "0.5", "C2": 0.3, "K": 0.2}), "non_numeric_belief"),
        (answer({"C1": True, "C2": 0.3, "K": 0.2}), "non_numeric_belief"),
        (answer({"C1": None, "C2": 0.3, "K": 0.2}), "non_numeric_belief"),
        (answer({"C1": [0.5], "C2": 0.3, "K": 0.2}), "non_numeric_belief"),
        (answer({"C1": 0, "C2": 0.0, "K": 0}), "zero_sum"),
        ('{"C1": 0.5, "C2": 0.3, "K": 0.2}', "bad_entry"),  # beliefs not wrapped in objects
        ('{"C1": {"justification": "x"}, "C2": {"belief": 1}, "K": {"belief": 0}}', "bad_entry"),
        ('{"C1": {"justification": 3, "belief": 1}, "C2": {"belief": 0}, "K": {"belief": 0}}',
         "bad_entry"),
        ('{"analysis": ["x"], "C1": {"belief": 1}, "C2": {"belief": 0}, "K": {"belief": 0}}',
         "bad_entry"),
    ],
)
def test_faults_are_rejected_with_a_reason(text, reason):
    assert reason_of(text) == reason


def test_error_message_names_the_problem():
    with pytest.raises(AnswerError, match=r"missing_labels: no entry for \['K'\]"):
        parse_answer(answer({"C1": 0.5, "C2": 0.5}), LABELS)
    with pytest.raises(AnswerError, match="belief of C2 is negative: -0.2"):
        parse_answer(answer({"C1": 0.5, "C2": -0.2, "K": 0.1}), LABELS)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(0, 1e6, allow_nan=False), min_size=1, max_size=8).filter(
    lambda xs: sum(xs) > 0))
def test_renormalized_beliefs_sum_to_one_and_keep_ratios(values):
    labels = [f"C{i}" for i in range(1, len(values) + 1)]
    a = parse_answer(answer(dict(zip(labels, values, strict=True))), labels)
    assert math.isclose(math.fsum(a.beliefs.values()), 1.0, rel_tol=1e-12)
    total = math.fsum(values)
    for label, v in zip(labels, values, strict=True):
        assert a.beliefs[label] == pytest.approx(v / total, rel=1e-12, abs=1e-300)
