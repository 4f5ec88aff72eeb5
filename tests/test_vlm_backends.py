"""The real ``openai`` and ``anthropic`` clients against local servers that speak their
wire protocols: what arrives (image, schema, parameters, concurrency), and that the
VLM's answer decides."""

import asyncio
import base64
import json
import logging
import time

import pytest
from vlm_servers import (
    ANTHROPIC_TEST_KEY,
    GOAL,
    OPENAI_TEST_KEY,
    ROBOT,
    VLMServer,
    answer,
    junction_map,
    junction_view,
    status,
)

from vlmnav.errors import BackendError
from vlmnav.planner.planner import Planner
from vlmnav.scoring.backends import make_backend, parse_model_spec
from vlmnav.scoring.backends.base import VLMRequest
from vlmnav.scoring.backends.gemini import GeminiBackend, _failure
from vlmnav.scoring.backends.openai_chat import OpenAIChatBackend
from vlmnav.scoring.backends.openai_responses import OpenAIResponsesBackend
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.scoring.prompt import build_prompt
from vlmnav.scoring.schema import answer_schema
from vlmnav.scoring.transcript import read_transcript
from vlmnav.scoring.vlm import VLMScorer
from vlmnav.settings import Settings

# fixtures: chat_server, responses_server, anthropic_server, fake_keys
pytest_plugins = ["conftest_vlm"]

LABELS = ["C1", "C2", "P"]
EVEN = {"C1": 0.2, "P": 0.5, "C2": 0.3}


def settings_for(server, spec="openai:gpt-4.1-2025-04-14", render=None, **vlm):
    return Settings().updated(
        vlm={"model": spec, "base_url": server.base_url, **vlm}, **({"render": render} if render else {})
    )


def check_schema(schema):
    """Strict, with analysis first and every candidate label required."""
    assert schema["required"] == ["analysis", *LABELS]
    assert list(schema["properties"]) == ["analysis", *LABELS]
    assert schema["additionalProperties"] is False
    for label in LABELS:
        entry = schema["properties"][label]
        assert entry["required"] == ["justification", "belief"]
        assert list(entry["properties"]) == ["justification", "belief"]


def test_view_has_the_three_corridor_ends():
    view = junction_view()
    assert view.labels == LABELS
    # the north and south ends, and straight on: the east end, toward the goal
    expected = [(9.95, 15.95), (9.95, 4.05), (15.95, 10.05)]
    assert [c.world for c in view.candidates] == [pytest.approx(w) for w in expected]


def test_chat_completions_request_on_the_wire(chat_server, fake_keys):
    chat_server.script = [answer(EVEN)]
    s = settings_for(chat_server, samples=1, temperature=0.3, request_timeout_s=7.5, max_output_tokens=900)
    view = junction_view(s)
    result = VLMScorer(s).score(view)
    assert result.fallback_reason is None and result.samples_ok == 1
    (req,) = chat_server.requests
    body = req.body
    assert req.path == "/v1/chat/completions" and req.had_credentials
    assert body["model"] == "gpt-4.1-2025-04-14"
    assert body["temperature"] == 0.3
    assert body["max_tokens"] == 900  # a compatible server: max_tokens, not max_completion_tokens
    assert "n" not in body  # n samples are n requests
    # the SDK sends the configured timeout along; its retries are off (ours are counted)
    assert float(req.headers["x-stainless-read-timeout"]) == 7.5
    assert req.headers["x-stainless-retry-count"] == "0"
    # developer prompt first, as 'system' for a server that is not OpenAI's
    system, user = body["messages"]
    prompt = build_prompt(view, "image")
    assert system == {"role": "system", "content": prompt.developer}
    text, image = user["content"]
    assert text == {"type": "text", "text": prompt.user_text}
    url = image["image_url"]["url"]
    assert url.startswith("data:image/png;base64,")
    assert base64.b64decode(url.split(",", 1)[1]) == prompt.image_png
    assert image["image_url"]["detail"] == "high"
    rf = body["response_format"]
    assert rf["type"] == "json_schema" and rf["json_schema"]["strict"] is True
    assert rf["json_schema"]["schema"] == answer_schema(LABELS)
    check_schema(rf["json_schema"]["schema"])


def test_developer_role_can_be_forced(chat_server, fake_keys):
    s = settings_for(chat_server, samples=1, developer_role="developer")
    VLMScorer(s).score(junction_view(s))
    assert chat_server.requests[0].body["messages"][0]["role"] == "developer"


def test_reasoning_models_get_no_temperature(chat_server, fake_keys):
    s = settings_for(chat_server, spec="openai:o4-mini", samples=1, temperature=0.2)
    VLMScorer(s).score(junction_view(s))
    assert "temperature" not in chat_server.requests[0].body


def test_string_map_goes_as_text(chat_server, fake_keys):
    s = settings_for(chat_server, render={"format": "string"}, samples=1)
    view = junction_view(s)
    VLMScorer(s).score(view)
    user = chat_server.requests[0].body["messages"][1]
    prompt = build_prompt(view, "string")
    assert user == {"role": "user", "content": prompt.user_text}
    assert prompt.map_string in user["content"]


def test_samples_are_concurrent(chat_server, fake_keys):
    # every request takes 1 s at the server: three in sequence would take 3 s
    chat_server.script = [answer(EVEN, delay_s=1.0)]
    s = settings_for(chat_server, samples=3)
    scorer = VLMScorer(s)
    view = junction_view(s)
    t0 = time.perf_counter()
    result = scorer.score(view)
    elapsed = time.perf_counter() - t0
    assert result.samples_ok == 3
    assert elapsed < 1.5, elapsed
    assert chat_server.max_in_flight == 3
    first_done = min(r.t_done for r in chat_server.requests)
    assert all(r.t_arrived < first_done for r in chat_server.requests)  # all in flight together


def test_concurrency_limit_is_respected(chat_server, fake_keys):
    chat_server.script = [answer(EVEN, delay_s=0.3)]
    s = settings_for(chat_server, samples=4, max_concurrency=2)
    result = VLMScorer(s).score(junction_view(s))
    assert result.samples_ok == 4 and chat_server.max_in_flight == 2


def test_the_vlm_answer_decides(chat_server, fake_keys):
    # the server gives all belief to C2 (the south end, farther from the goal than P)
    chat_server.script = [answer({"C1": 0.0, "P": 0.0, "C2": 1.0})]
    s = settings_for(chat_server)
    planner = Planner(s, scorer=VLMScorer(s), fallback=GreedyFrontierScorer())
    decision = planner.decide(junction_map(), ROBOT, GOAL)
    assert decision.source == "vlm" and decision.label == "C2"
    assert decision.subgoal_xy == pytest.approx((9.95, 4.05))
    assert decision.samples_ok == 3 and decision.samples_failed == 0
    assert [s.belief for s in decision.scores] == [0.0, 1.0, 0.0]
    # 3 samples x (1000 in, 200 out) tokens at gpt-4.1's $2 / $8 per million:
    # 3000 * 2e-6 + 600 * 8e-6 = 0.006 + 0.0048
    assert (decision.input_tokens, decision.output_tokens) == (3000, 600)
    assert decision.cost_usd == pytest.approx(0.0108)
    # the greedy choice would have been the east end: the VLM overruled it
    assert GreedyFrontierScorer().score(junction_view(s)).best_label(junction_view(s)) != "C2"


def test_a_model_without_a_price_costs_unknown_not_nothing(chat_server, fake_keys, tmp_path):
    # o3 is not in vlm.prices_per_mtok: 3000 + 600 tokens were spent at a price nobody gave
    chat_server.script = [answer({"C1": 0.0, "P": 0.0, "C2": 1.0})]
    s = settings_for(chat_server, spec="openai:o3")
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOT, GOAL)
    assert (decision.input_tokens, decision.output_tokens) == (3000, 600)
    assert decision.cost_usd is None and decision.to_dict()["cost_usd"] is None
    # given a price, the same answer costs 3000 * 2e-6 + 600 * 8e-6
    chat_server.script = [answer({"C1": 0.0, "P": 0.0, "C2": 1.0})]
    prices = {**s.vlm.prices_per_mtok, "o3": (2.0, 8.0)}
    priced = s.updated(vlm={"prices_per_mtok": prices})
    assert Planner(priced, scorer=VLMScorer(priced)).decide(junction_map(), ROBOT, GOAL).cost_usd == pytest.approx(0.0108)


def test_aggregation_of_three_different_answers(chat_server, fake_keys):
    chat_server.script = [
        answer({"C1": 0.6, "P": 0.3, "C2": 0.1}),
        answer({"C1": 0.2, "P": 0.2, "C2": 0.6}),
        answer({"C1": 0.5, "P": 0.5, "C2": 0.0}),
    ]
    s = settings_for(chat_server)
    view = junction_view(s)
    result = VLMScorer(s).score(view)
    # medians C1 .5, C2 .1, P .3 (sum .9), MADs .1 .1 .1 whatever order the answers arrived in
    assert [c.belief for c in result.scores] == pytest.approx([5 / 9, 1 / 9, 3 / 9])
    assert [c.mad for c in result.scores] == pytest.approx([0.1, 0.1, 0.1])
    assert result.best_label(view) == "C1"
    assert all(len(c.justifications) == 3 for c in result.scores)
    assert result.analysis.count("[sample") == 3


def test_openai_base_url_from_the_environment(chat_server, fake_keys, monkeypatch):
    # no base_url in the settings: the SDK's own OPENAI_BASE_URL decides where requests go
    monkeypatch.setenv("OPENAI_BASE_URL", chat_server.base_url)
    s = Settings().updated(vlm={"model": "openai:gpt-4.1", "samples": 2})
    result = VLMScorer(s).score(junction_view(s))
    assert result.samples_ok == 2 and len(chat_server.requests) == 2


def test_responses_api_request_on_the_wire(responses_server, fake_keys):
    responses_server.script = [answer({"C1": 0.1, "P": 0.1, "C2": 0.8})]
    s = settings_for(responses_server, spec="openai-responses:gpt-4.1", samples=2, temperature=0.7)
    view = junction_view(s)
    result = VLMScorer(s).score(view)
    assert result.samples_ok == 2 and result.best_label(view) == "C2"
    assert len(responses_server.requests) == 2
    body = responses_server.requests[0].body
    prompt = build_prompt(view, "image")
    assert body["instructions"] == prompt.developer
    assert body["temperature"] == 0.7 and body["max_output_tokens"] == 4096
    (msg,) = body["input"]
    text, image = msg["content"]
    assert text == {"type": "input_text", "text": prompt.user_text}
    assert image["type"] == "input_image"
    assert base64.b64decode(image["image_url"].split(",", 1)[1]) == prompt.image_png
    fmt = body["text"]["format"]
    assert fmt["type"] == "json_schema" and fmt["strict"] is True
    check_schema(fmt["schema"])


def test_anthropic_request_on_the_wire(anthropic_server, fake_keys):
    anthropic_server.script = [answer({"C1": 0.7, "P": 0.2, "C2": 0.1})]
    s = settings_for(anthropic_server, spec="anthropic:claude-sonnet-4-5", samples=3, request_timeout_s=9.0)
    view = junction_view(s)
    scorer = VLMScorer(s)
    t0 = time.perf_counter()
    result = scorer.score(view)
    assert time.perf_counter() - t0 < 2.0
    assert result.samples_ok == 3 and result.best_label(view) == "C1"
    req = anthropic_server.requests[0]
    assert req.path == "/v1/messages" and req.had_credentials
    assert float(req.headers["x-stainless-timeout"]) == 9.0
    body = req.body
    prompt = build_prompt(view, "image")
    assert body["system"] == prompt.developer and body["max_tokens"] == 4096
    assert "temperature" not in body  # rejected by the API version the SDK sends
    image, text = body["messages"][0]["content"]
    assert image["source"]["media_type"] == "image/png"
    assert base64.b64decode(image["source"]["data"]) == prompt.image_png
    assert text == {"type": "text", "text": prompt.user_text}
    fmt = body["output_config"]["format"]
    assert fmt["type"] == "json_schema"
    check_schema(fmt["schema"])
    # 3 x (1000, 200) tokens at claude-sonnet-4-5's $3 / $15: 0.009 + 0.009
    assert result.cost_usd == pytest.approx(0.018)


def test_score_inside_a_running_event_loop(chat_server, fake_keys):
    s = settings_for(chat_server, samples=2)
    scorer = VLMScorer(s)
    view = junction_view(s)

    async def robot_stack():
        sync = scorer.score(view)  # called from inside a loop: runs in a worker thread
        awaited = await scorer.ascore(view)
        return sync, awaited

    sync, awaited = asyncio.run(robot_stack())
    assert sync.samples_ok == awaited.samples_ok == 2


def test_transcript_has_everything_but_the_key(chat_server, fake_keys, tmp_path):
    chat_server.script = [status(401), answer(EVEN)]
    chat_server.script[0].echo_credentials = True  # the error body repeats the Authorization header
    path = tmp_path / "t.jsonl"
    s = settings_for(chat_server, samples=2, transcript=str(path), temperature=0.5)
    result = VLMScorer(s).score(junction_view(s))
    assert result.samples_ok == 1 and result.samples_failed == 1
    text = path.read_text()
    assert OPENAI_TEST_KEY not in text
    assert OPENAI_TEST_KEY not in json.dumps(result.to_dict())
    assert "[redacted]" in text  # the echoed key was there and was removed
    records = read_transcript(path)
    assert len(records) == 2 and all(r["final"] for r in records)
    ok = next(r for r in records if r["event"] == "answer")
    failed = next(r for r in records if r["event"] == "failure")
    assert ok["beliefs"] == EVEN and json.loads(ok["text"])["P"]["belief"] == 0.5
    assert ok["parameters"]["temperature"] == 0.5 and ok["model"] == "gpt-4.1-2025-04-14"
    assert ok["input_tokens"] == 1000 and ok["output_tokens"] == 200 and ok["latency_s"] > 0
    assert len(ok["prompt_hash"]) == 64 and len(ok["image_sha256"]) == 64
    assert failed["failure"].startswith("HTTP 401") and failed["text"] is None


def fragments(secret: str, n: int = 8) -> set[str]:
    """Every run of ``n`` characters of ``secret``: what a cut-off key would leave."""
    return {secret[i : i + n] for i in range(len(secret) - n + 1)}


# protocol: (model spec, the key the SDK sends, what the error body repeats before it)
ECHOING = {
    "chat": ("openai:gpt-4.1", OPENAI_TEST_KEY, " for Bearer "),
    "responses": ("openai-responses:gpt-4.1", OPENAI_TEST_KEY, " for Bearer "),
    "anthropic": ("anthropic:claude-sonnet-4-5", ANTHROPIC_TEST_KEY, " for "),
}


@pytest.mark.parametrize("protocol", list(ECHOING))
def test_a_long_error_body_leaks_no_part_of_the_key(protocol, request, fake_keys, tmp_path, caplog):
    caplog.set_level(logging.DEBUG, logger="vlmnav")
    server = request.getfixturevalue(f"{protocol}_server")
    spec, key, before = ECHOING[protocol]
    # the message is padded so that the echoed key straddles the 300-character mark
    # up to which error messages are kept: 280 characters come before the key
    pad = "x" * (280 - len("scripted 401") - len(before))
    server.script = [status(401)]
    server.script[0].echo_credentials = True
    server.script[0].message = pad
    path = tmp_path / "t.jsonl"
    s = settings_for(server, spec=spec, samples=1, transcript=str(path))
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOT, GOAL)
    assert decision.source == "fallback" and decision.failures[0].startswith("sample 0: HTTP 401")
    assert "[redacted]" in decision.failures[0]  # the key was there and was removed
    out = "\n".join(
        [path.read_text(), json.dumps(decision.to_dict()), decision.fallback_reason, *decision.failures, caplog.text]
    )
    assert not [f for f in fragments(key) if f in out]


def test_gemini_error_messages_are_redacted_before_they_are_cut(monkeypatch):
    monkeypatch.setenv("GEMINI_API_KEY", "AIza-test-0123456789SECRET")

    class ClientError(Exception):  # the shape of google.genai.errors.APIError
        code = 403
        response = None
        message = "y" * 275 + " key=AIza-test-0123456789SECRET"

    failure = _failure(ClientError(), 5.0)
    assert failure.reason.startswith("HTTP 403: yyy") and not failure.retryable
    assert not [f for f in fragments("AIza-test-0123456789SECRET") if f in failure.reason]


def test_the_cache_key_includes_the_endpoint_and_the_request_shape(chat_server, fake_keys, tmp_path):
    chat_server.script = [answer({"C1": 1.0, "P": 0.0, "C2": 0.0})]
    cache = str(tmp_path / "cache")
    s = settings_for(chat_server, samples=3, cache_dir=cache)
    view = junction_view(s)
    assert VLMScorer(s).score(view).best_label(view) == "C1"
    other = VLMServer("chat").start()  # another server, the same model name
    try:
        other.script = [answer({"C1": 0.0, "P": 0.0, "C2": 1.0})]
        o = settings_for(other, samples=3, cache_dir=cache)
        assert VLMScorer(o).score(view).best_label(view) == "C2"
        assert len(other.requests) == 3  # asked, not served the first server's answers
    finally:
        other.stop()
    n = len(chat_server.requests)
    # the developer prompt as 'developer' instead of 'system' is another request
    VLMScorer(settings_for(chat_server, samples=3, cache_dir=cache, developer_role="developer")).score(view)
    assert len(chat_server.requests) == n + 3
    # so is another image detail
    low = OpenAIChatBackend("gpt-4.1-2025-04-14", chat_server.base_url, image_detail="low")
    VLMScorer(s, backend=low).score(view)
    assert len(chat_server.requests) == n + 6
    # and the same once more is served from the cache
    VLMScorer(s, backend=OpenAIChatBackend("gpt-4.1-2025-04-14", chat_server.base_url, image_detail="low")).score(view)
    assert len(chat_server.requests) == n + 6


def test_endpoint_identity_keeps_no_credentials(fake_keys):
    url = "https://user:pa55word@gateway.example:8443/v1?api-key=sk-secret#frag"
    for backend in (OpenAIChatBackend("m", url), OpenAIResponsesBackend("m", url)):
        identity = backend.fingerprint()
        assert identity["endpoint"] == "https://gateway.example:8443/v1"
        assert "pa55word" not in json.dumps(identity) and "sk-secret" not in json.dumps(identity)
    assert OpenAIChatBackend("m", url).fingerprint() != OpenAIChatBackend("m", url, image_detail="low").fingerprint()


def test_cache_serves_repeated_prompts(chat_server, fake_keys, tmp_path):
    chat_server.script = [answer({"C1": 0.1, "P": 0.6, "C2": 0.3})]
    s = settings_for(chat_server, samples=3, cache_dir=str(tmp_path / "cache"))
    view = junction_view(s)
    first = VLMScorer(s).score(view)
    chat_server.script = [answer({"C1": 1.0, "P": 0.0, "C2": 0.0})]  # would change the decision
    second = VLMScorer(s).score(view)
    assert len(chat_server.requests) == 3  # nothing sent the second time
    assert second.beliefs == first.beliefs and second.samples_ok == 3
    assert second.input_tokens == 0 and second.cost_usd == 0.0  # nothing spent
    # another temperature is another key
    VLMScorer(s.updated(vlm={"temperature": 0.2})).score(view)
    assert len(chat_server.requests) == 6


def test_a_cache_that_cannot_be_written_costs_no_answer_and_no_record(chat_server, fake_keys, tmp_path):
    chat_server.script = [answer({"C1": 0.1, "P": 0.6, "C2": 0.3})]
    not_a_directory = tmp_path / "cache"
    not_a_directory.write_text("a file where the cache should be")
    transcript = tmp_path / "t.jsonl"
    s = settings_for(chat_server, samples=3, cache_dir=str(not_a_directory), transcript=str(transcript))
    with pytest.warns(RuntimeWarning, match="vlm.cache_dir"):
        result = VLMScorer(s).score(junction_view(s))
    assert result.samples_ok == 3 and result.beliefs["P"] > 0.5
    records = [json.loads(line) for line in transcript.read_text().splitlines()]
    assert [r["event"] for r in records] == ["answer"] * 3


def test_model_specs():
    assert parse_model_spec("openai:gpt-4.1-2025-04-14") == ("openai", "gpt-4.1-2025-04-14")
    assert parse_model_spec("openai:llama3.2-vision:11b") == ("openai", "llama3.2-vision:11b")
    assert parse_model_spec("replay:/tmp/x.jsonl") == ("replay", "/tmp/x.jsonl")
    for bad in ("gpt-4.1", "mistral:large", "openai:", ""):
        with pytest.raises(BackendError):
            parse_model_spec(bad)


def test_missing_key_is_a_configuration_error(monkeypatch):
    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    with pytest.raises(BackendError, match="OPENAI_API_KEY"):
        make_backend(Settings().vlm, "openai:gpt-4.1")
    for var in ("ANTHROPIC_API_KEY", "ANTHROPIC_AUTH_TOKEN", "ANTHROPIC_PROFILE"):
        monkeypatch.delenv(var, raising=False)
    with pytest.raises(BackendError, match="ANTHROPIC_API_KEY"):
        make_backend(Settings().vlm, "anthropic:claude-sonnet-4-5")


def test_gemini_request_building():
    backend = GeminiBackend("gemini-2.5-pro", require_sdk=False)
    schema = answer_schema(LABELS)
    req = VLMRequest("gemini-2.5-pro", "dev", "user", b"\x89PNG", schema, "s", 0.4, 512, 12.5, "h")
    body = backend.body(req)
    assert body["model"] == "gemini-2.5-pro"
    image, text = body["contents"][0]["parts"]
    assert image == {"inline_data": {"mime_type": "image/png", "data": b"\x89PNG"}}
    assert text == {"text": "user"}
    config = body["config"]
    assert config["system_instruction"] == "dev"
    assert config["response_mime_type"] == "application/json"
    assert config["response_json_schema"] == schema
    assert config["temperature"] == 0.4 and config["max_output_tokens"] == 512
    assert config["http_options"] == {"timeout": 12500}  # milliseconds


def test_gemini_without_its_sdk_names_the_extra():
    try:
        import google.genai  # noqa: F401
    except ImportError:
        with pytest.raises(BackendError, match=r"vlmnav\[gemini\]"):
            make_backend(Settings().vlm, "gemini:gemini-2.5-pro")
    else:
        pytest.skip("google-genai is installed")
