"""Everything a VLM server can do wrong: each time the decision comes back within its
deadline with a valid subgoal, the failures counted and the reason recorded."""

import asyncio
import json
import socket
import threading
import time

import pytest
from vlm_servers import (
    GOAL,
    REFUSAL,
    ROBOT,
    Behaviour,
    answer,
    answer_text,
    content,
    hang,
    junction_map,
    junction_view,
    raw,
    refuse,
    reset,
    status,
    trickle,
)

from vlmnav.planner.planner import Planner
from vlmnav.scoring import vlm as vlm_module
from vlmnav.scoring.transcript import read_transcript
from vlmnav.scoring.vlm import VLMScorer
from vlmnav.settings import Settings

pytest_plugins = ["conftest_vlm"]

LABELS = ["C1", "C2", "P"]
DEADLINE_S = 2.0
TIMEOUT_S = 1.0
# slack for building the view, the fallback scorer and closing connections
SLACK_S = 0.5


def fault_settings(server, **vlm):
    return Settings().updated(
        vlm={
            "model": "openai:gpt-4.1",
            "base_url": server.base_url,
            "samples": 3,
            "request_timeout_s": TIMEOUT_S,
            "decision_deadline_s": DEADLINE_S,
            "max_retries": 2,
            "backoff_initial_s": 0.05,
            "backoff_max_s": 0.2,
            **vlm,
        }
    )


def decide(server, **vlm):
    s = fault_settings(server, **vlm)
    planner = Planner(s, scorer=VLMScorer(s))
    t0 = time.perf_counter()
    decision = planner.decide(junction_map(), ROBOT, GOAL)
    return decision, time.perf_counter() - t0


NAN_TEXT = (
    '{"analysis": "", "C1": {"justification": "", "belief": NaN},'
    ' "P": {"justification": "", "belief": 0.5}, "C2": {"justification": "", "belief": 0.5}}'
)

FAULTS = {
    # name: (script, substring of every failure)
    "malformed_json": ([raw('{"analysis": "cut off', )], "malformed_json"),
    "missing_labels": ([answer({"C1": 0.5, "P": 0.5})], "missing_labels"),
    "extra_labels": ([answer({"C1": 0.4, "P": 0.3, "C2": 0.2, "C9": 0.1})], "extra_labels"),
    "negative": ([answer({"C1": -0.2, "P": 0.6, "C2": 0.6})], "negative_belief"),
    "nan": ([raw(NAN_TEXT)], "nan_belief"),
    "all_zero": ([answer({"C1": 0, "P": 0, "C2": 0})], "zero_sum"),
    "empty": ([raw("")], "empty"),
    "http_500": ([status(500)], "HTTP 500"),
    "http_429_past_deadline": ([status(429, retry_after="30")], "would pass the deadline"),
    "timeout": ([hang()], "timeout"),
    "reset": ([reset()], "connection error"),
    "trickle": ([trickle({"C1": 0.1, "P": 0.8, "C2": 0.1}, trickle_s=0.05)], "timeout"),
    # a runaway generation: objects nested 900 deep, twelve times over (65 kB), each
    # brace a start the parser might try; parsed on the event loop, which the deadline
    # cannot interrupt, every try reads on to the end
    "runaway_nesting": ([raw(('{"a":' * 900 + "1" + "}" * 900) * 12)], "malformed_json"),
    "too_long": ([raw("x" * 100_000 + " " + answer_text({"C1": 0.1, "P": 0.8, "C2": 0.1}))], "too_long"),
}


@pytest.mark.parametrize("fault", list(FAULTS))
def test_fault_falls_back_within_the_deadline(fault, chat_server, fake_keys):
    script, reason = FAULTS[fault]
    chat_server.script = script
    decision, elapsed = decide(chat_server)
    assert elapsed < DEADLINE_S + SLACK_S, elapsed
    assert decision.source == "fallback"
    assert decision.label in LABELS and decision.subgoal is not None  # a valid subgoal
    assert decision.samples_requested == 3
    assert (decision.samples_ok, decision.samples_failed) == (0, 3)
    assert len(decision.failures) == 3 and all(reason in f for f in decision.failures), decision.failures
    assert decision.fallback_reason.startswith("no usable VLM answer: 3 of 3 samples failed")
    assert reason in decision.fallback_reason


def test_http_500_is_retried_then_given_up(chat_server, fake_keys):
    chat_server.script = [status(500)]
    decision, _ = decide(chat_server)
    # 3 samples x (1 attempt + max_retries 2)
    assert len(chat_server.requests) == 9
    assert all("(after 3 attempts)" in f for f in decision.failures)


def test_429_retry_after_is_honoured(chat_server, fake_keys):
    chat_server.script = [status(429, retry_after="0.4"), answer({"C1": 0.1, "P": 0.2, "C2": 0.7})]
    decision, elapsed = decide(chat_server)
    assert decision.source == "vlm" and decision.label == "C2"
    assert (decision.samples_ok, decision.samples_failed) == (3, 0)
    assert len(chat_server.requests) == 4  # one sample asked twice
    limited = min(chat_server.requests, key=lambda r: r.t_arrived)  # the first got the 429
    retry = max(chat_server.requests, key=lambda r: r.t_arrived)
    assert retry.t_arrived - limited.t_done >= 0.4
    assert retry.headers["x-stainless-retry-count"] == "0"  # the SDK did not retry on its own


def test_429_retry_after_ms_is_honoured(chat_server, fake_keys):
    chat_server.script = [status(429, retry_after_ms="300", retry_after="5"), answer({"C1": 1, "P": 0, "C2": 0})]
    decision, elapsed = decide(chat_server)
    assert decision.source == "vlm" and decision.samples_ok == 3
    first = min(chat_server.requests, key=lambda r: r.t_arrived)
    retry = max(chat_server.requests, key=lambda r: r.t_arrived)
    # retry-after-ms (0.3 s) wins over the coarser retry-after (5 s, which would pass the deadline)
    assert 0.3 <= retry.t_arrived - first.t_done < 1.5


def test_connection_reset_then_recovery(chat_server, fake_keys):
    chat_server.script = [reset(), answer({"C1": 0.1, "P": 0.8, "C2": 0.1})]
    decision, _ = decide(chat_server)
    assert decision.source == "vlm" and decision.label == "P" and decision.samples_ok == 3


def test_beliefs_not_summing_to_one_are_renormalised(chat_server, fake_keys):
    # every sample says 2 : 1 : 1 -> 0.5, 0.25, 0.25; no failure
    chat_server.script = [answer({"C1": 2.0, "P": 1.0, "C2": 1.0})]
    decision, _ = decide(chat_server)
    assert decision.source == "vlm" and decision.samples_failed == 0
    assert [s.belief for s in decision.scores] == pytest.approx([0.5, 0.25, 0.25])


def test_one_bad_sample_is_excluded_and_counted(chat_server, fake_keys):
    chat_server.script = [
        raw("I think C1 is best."),
        answer({"C1": 0.2, "P": 0.7, "C2": 0.1}),
        answer({"C1": 0.4, "P": 0.5, "C2": 0.1}),
    ]
    decision, _ = decide(chat_server)
    assert decision.source == "vlm" and (decision.samples_ok, decision.samples_failed) == (2, 1)
    assert decision.failures[0].endswith("malformed_json: the answer is not valid JSON (Expecting value at char 0)")
    # medians over the two good samples only: C1 .3, C2 .1, P .6 (sum 1)
    assert [s.belief for s in decision.scores] == pytest.approx([0.3, 0.1, 0.6])


def test_what_arrived_by_the_deadline_is_used(chat_server, fake_keys):
    # two samples answer, the third hangs: at the deadline the two decide
    chat_server.script = [answer({"C1": 0.0, "P": 0.1, "C2": 0.9}), answer({"C1": 0.0, "P": 0.1, "C2": 0.9}), hang()]
    decision, elapsed = decide(chat_server, request_timeout_s=10.0)
    assert DEADLINE_S - 0.1 < elapsed < DEADLINE_S + SLACK_S
    assert decision.source == "vlm" and decision.label == "C2"
    assert (decision.samples_ok, decision.samples_failed) == (2, 1)
    assert "deadline: no answer within 2 s" in decision.failures[0]


def test_ascore_never_raises_and_reports_timing(chat_server, fake_keys):
    import asyncio

    chat_server.script = [Behaviour("hang")]
    s = fault_settings(chat_server, decision_deadline_s=0.5)
    result = asyncio.run(VLMScorer(s).ascore(junction_view(s)))
    assert result.scores == [] and result.samples_failed == 3
    assert 0.5 <= result.latency_s < 0.5 + SLACK_S


def test_client_that_cannot_be_built_falls_back(chat_server, fake_keys, monkeypatch):
    s = fault_settings(chat_server)
    scorer = VLMScorer(s)
    monkeypatch.delenv("OPENAI_API_KEY")  # gone after construction: the SDK refuses to build
    decision = Planner(s, scorer=scorer).decide(junction_map(), ROBOT, GOAL)
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert all("client error: OpenAIError" in f for f in decision.failures)
    assert chat_server.requests == []


def test_anthropic_overloaded_is_retried(anthropic_server, fake_keys):
    # 529 is Anthropic's "overloaded": a 5xx, worth a retry after what it asks
    anthropic_server.script = [status(529, retry_after="0.2"), answer({"C1": 0.1, "P": 0.1, "C2": 0.8})]
    s = fault_settings(anthropic_server, model="anthropic:claude-sonnet-4-5")
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOT, GOAL)
    assert decision.source == "vlm" and decision.label == "C2" and decision.samples_ok == 3
    assert len(anthropic_server.requests) == 4


def test_responses_api_faults_fall_back(responses_server, fake_keys):
    responses_server.script = [reset()]
    s = fault_settings(responses_server, model="openai-responses:gpt-4.1", max_retries=1)
    t0 = time.perf_counter()
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOT, GOAL)
    assert time.perf_counter() - t0 < DEADLINE_S + SLACK_S
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert all("connection error" in f and "(after 2 attempts)" in f for f in decision.failures)
    # the failure names the server it tried
    assert all("connection error to http://127.0.0.1:" in f for f in decision.failures)
    assert len(responses_server.requests) == 6


@pytest.mark.parametrize("caller", ["plain", "inside_a_loop"])
def test_a_hanging_name_lookup_does_not_hold_the_decision(caller, chat_server, fake_keys, monkeypatch):
    # a dead resolver: the lookup of "localhost" returns only when released (at most 5 s),
    # and the SDK runs it in a worker thread that no cancellation can stop
    release = threading.Event()
    lookup = socket.getaddrinfo

    def stuck(host, *args, **kwargs):
        if host in ("localhost", b"localhost"):
            release.wait(5.0)
        return lookup(host, *args, **kwargs)

    monkeypatch.setattr(socket, "getaddrinfo", stuck)
    s = fault_settings(
        chat_server,
        base_url=f"http://localhost:{chat_server.port}/v1",
        decision_deadline_s=1.0,
        request_timeout_s=0.8,
        max_retries=0,
    )
    planner = Planner(s, scorer=VLMScorer(s))

    async def in_a_loop():
        return planner.decide(junction_map(), ROBOT, GOAL)  # score() from inside a running loop

    t0 = time.perf_counter()
    try:
        if caller == "plain":
            decision = planner.decide(junction_map(), ROBOT, GOAL)
        else:
            decision = asyncio.run(in_a_loop())
        elapsed = time.perf_counter() - t0
    finally:
        release.set()
    assert elapsed < 1.0 + SLACK_S, elapsed  # not the 5 s the lookup is stuck for
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert all("timeout after 0.8 s" in f for f in decision.failures), decision.failures
    assert chat_server.requests == []


REFUSALS = {
    # protocol: (model spec, USD per million tokens in and out)
    "chat": ("openai:gpt-4.1", (2.0, 8.0)),
    "responses": ("openai-responses:gpt-4.1", (2.0, 8.0)),
    "anthropic": ("anthropic:claude-sonnet-4-5", (3.0, 15.0)),
}


@pytest.mark.parametrize("protocol", list(REFUSALS))
def test_refusals_are_billed_and_replayed_as_billed(protocol, request, fake_keys, tmp_path):
    server = request.getfixturevalue(f"{protocol}_server")
    server.script = [refuse()]
    spec, (price_in, price_out) = REFUSALS[protocol]
    path = tmp_path / "t.jsonl"
    s = fault_settings(server, model=spec, transcript=str(path))
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOT, GOAL)
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert len(server.requests) == 3  # a refusal is not retried
    assert all("model refused" in f for f in decision.failures), decision.failures
    # each refusal is billed 1000 tokens in and 200 out, like an answer
    assert (decision.input_tokens, decision.output_tokens) == (3000, 600)
    assert decision.cost_usd == pytest.approx((3000 * price_in + 600 * price_out) / 1e6)
    records = read_transcript(path)
    assert [(r["event"], r["input_tokens"], r["output_tokens"]) for r in records] == [
        ("failure", 1000, 200)
    ] * 3
    # the replay reports what the recorded run was billed
    r = Settings().updated(vlm={"model": f"replay:{path}"})
    again = Planner(r, scorer=VLMScorer(r)).decide(junction_map(), ROBOT, GOAL)
    assert (again.input_tokens, again.output_tokens, again.failures) == (3000, 600, decision.failures)
    assert again.cost_usd == pytest.approx(decision.cost_usd)


def test_refusal_reason_quotes_the_model(chat_server, fake_keys):
    chat_server.script = [refuse()]
    decision, _ = decide(chat_server)
    assert decision.failures[0] == f"sample 0: model refused: {REFUSAL}"


def test_content_as_a_list_of_text_parts_is_read(chat_server, fake_keys):
    # some OpenAI-compatible servers send message.content as parts, not as a string
    text = answer_text({"C1": 0.1, "P": 0.8, "C2": 0.1})
    half = len(text) // 2
    chat_server.script = [content([{"type": "text", "text": text[:half]}, {"type": "text", "text": text[half:]}])]
    decision, _ = decide(chat_server)
    assert decision.source == "vlm" and decision.label == "P"
    assert (decision.samples_ok, decision.samples_failed) == (3, 0)


def test_content_that_is_no_text_is_a_named_recorded_failure(chat_server, fake_keys, tmp_path):
    chat_server.script = [content({"C1": 0.1, "P": 0.8, "C2": 0.1})]  # an object where text belongs
    path = tmp_path / "t.jsonl"
    decision, elapsed = decide(chat_server, transcript=str(path))
    assert elapsed < DEADLINE_S + SLACK_S
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert all("content is a dict" in f for f in decision.failures), decision.failures
    assert (decision.input_tokens, decision.output_tokens) == (3000, 600)  # billed all the same
    records = read_transcript(path)
    assert sorted(r["sample_index"] for r in records) == [0, 1, 2]
    assert all(r["final"] and "content is a dict" in r["failure"] for r in records)


def test_any_exception_of_the_parser_is_a_named_recorded_failure(chat_server, fake_keys, tmp_path, monkeypatch):
    def broken(text, labels):
        raise RuntimeError("parser bug")

    monkeypatch.setattr(vlm_module, "parse_answer", broken)
    path = tmp_path / "t.jsonl"
    decision, _ = decide(chat_server, transcript=str(path))
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert all("RuntimeError: parser bug" in f for f in decision.failures), decision.failures
    records = read_transcript(path)
    assert len(records) == 3 and all(r["final"] and "parser bug" in r["failure"] for r in records)
    assert all(r["text"] is not None for r in records)  # the answer that broke it is kept


def test_an_answer_cut_by_the_output_limit_says_so(chat_server, fake_keys):
    chat_server.script = [Behaviour("answer", '{"analysis": "the corridor', finish_reason="length")]
    decision, _ = decide(chat_server)
    assert decision.source == "fallback"
    assert all("cut short by the output limit (finish reason 'length'): malformed_json" in f for f in decision.failures)


def test_a_sample_waiting_for_a_request_slot_is_named_never_sent(chat_server, fake_keys):
    # one slot, answers in 0.8 s, a 2 s deadline: samples 0 and 1 answer, sample 2 is cut
    # in flight, sample 3 never leaves
    chat_server.script = [answer({"C1": 0.1, "P": 0.8, "C2": 0.1}, delay_s=0.8)]
    decision, _ = decide(chat_server, samples=4, max_concurrency=1)
    assert (decision.samples_ok, decision.samples_failed) == (2, 2) and len(chat_server.requests) == 3
    assert decision.failures == [
        "sample 2: deadline: no answer within 2 s (cut during attempt 1)",
        "sample 3: deadline: no answer within 2 s (never sent: waiting for one of vlm.max_concurrency's 1 slots)",
    ]


def test_usage_that_is_no_count_costs_no_answer(chat_server, fake_keys):
    # the SDK passes usage on unchecked: a string, a negative number
    chat_server.script = [
        answer({"C1": 0.1, "P": 0.8, "C2": 0.1}, input_tokens="abc", output_tokens=-10**9),
        answer({"C1": 0.1, "P": 0.8, "C2": 0.1}),
    ]
    decision, _ = decide(chat_server, samples=2)
    assert decision.source == "vlm" and (decision.samples_ok, decision.samples_failed) == (2, 0)
    assert (decision.input_tokens, decision.output_tokens) == (1000, 200)  # the second answer's
    assert decision.cost_usd == pytest.approx((1000 * 2.0 + 200 * 8.0) / 1e6)  # gpt-4.1's list price


def test_an_answer_that_echoes_the_key_is_redacted_everywhere(chat_server, fake_keys, tmp_path):
    from vlm_servers import OPENAI_TEST_KEY

    text = answer_text({"C1": 0.1, "P": 0.8, "C2": 0.1}, analysis="you sent {credentials}")
    chat_server.script = [Behaviour("answer", text.replace("why P", "why P, {credentials}"), echo_credentials=True)]
    transcript, cache = tmp_path / "t.jsonl", tmp_path / "cache"
    decision, _ = decide(chat_server, transcript=str(transcript), cache_dir=str(cache))
    assert decision.source == "vlm" and decision.label == "P"
    assert "you sent Bearer [redacted]" in decision.analysis
    written = [transcript.read_text(), *(f.read_text() for f in cache.rglob("*.json"))]
    assert len(written) == 4  # the transcript and one cached answer per sample
    assert not [w for w in [*written, json.dumps(decision.to_dict())] if OPENAI_TEST_KEY in w]


def test_rejected_answers_are_not_cached(chat_server, fake_keys, tmp_path):
    good = answer({"C1": 0.1, "P": 0.8, "C2": 0.1})
    chat_server.script = [good, good, raw('{"analysis": "cut')]
    first, _ = decide(chat_server, cache_dir=str(tmp_path))
    assert (first.samples_ok, first.samples_failed) == (2, 1)
    asked = len(chat_server.requests)
    chat_server.play([good])
    again, _ = decide(chat_server, cache_dir=str(tmp_path))
    assert (again.samples_ok, again.samples_failed) == (3, 0)
    assert len(chat_server.requests) == asked + 1  # only the rejected sample was asked again


@pytest.mark.parametrize("hang_one", [False, True])
def test_a_transcript_that_cannot_be_written_costs_no_answer(hang_one, chat_server, fake_keys, tmp_path):
    good = answer({"C1": 0.1, "P": 0.8, "C2": 0.1})
    chat_server.script = [good, good, hang() if hang_one else good]
    with pytest.warns(RuntimeWarning, match="vlm.transcript: record not written"):
        decision, _ = decide(chat_server, transcript=str(tmp_path))  # a folder: every write fails
    assert decision.source == "vlm" and decision.label == "P"
    assert decision.samples_ok == (2 if hang_one else 3)


def test_a_500_is_retried_when_its_record_cannot_be_written(chat_server, fake_keys, tmp_path):
    chat_server.script = [status(500), answer({"C1": 0.1, "P": 0.8, "C2": 0.1})]
    with pytest.warns(RuntimeWarning, match="vlm.transcript"):
        decision, _ = decide(chat_server, samples=1, transcript=str(tmp_path))
    assert decision.source == "vlm" and len(chat_server.requests) == 2


def test_cancelling_a_decision_cancels_its_samples(chat_server, fake_keys, tmp_path):
    chat_server.script = [answer({"C1": 0.1, "P": 0.8, "C2": 0.1}, delay_s=1.0)]
    path = tmp_path / "t.jsonl"
    s = fault_settings(chat_server, transcript=str(path))
    planner = Planner(s, scorer=VLMScorer(s))

    async def give_up():
        with pytest.raises(TimeoutError):
            await asyncio.wait_for(planner.adecide(junction_map(), ROBOT, GOAL), 0.4)
        left = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        await asyncio.sleep(1.0)  # long enough for an uncancelled sample to answer and be recorded
        return left

    assert asyncio.run(give_up()) == []
    assert not path.exists() or read_transcript(path) == []
