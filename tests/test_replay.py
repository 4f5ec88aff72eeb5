"""A decision sequence recorded through the local server replays offline, identically."""

import json

import pytest
from vlm_servers import GOAL, answer, hang, junction_map, raw, status

from vlmnav.errors import BackendError
from vlmnav.planner.planner import Planner
from vlmnav.scoring.backends.replay import ReplayBackend
from vlmnav.scoring.transcript import Transcript, read_transcript
from vlmnav.scoring.vlm import VLMScorer
from vlmnav.settings import Settings

pytest_plugins = ["conftest_vlm"]

# the robot walks east along the corridor; each position is another view, another prompt
ROBOTS = [(5.0, 10.0), (6.5, 10.0), (8.0, 10.0)]
SCRIPTS = [
    [answer({"C1": 0.2, "P": 0.7, "C2": 0.1}), answer({"C1": 0.1, "P": 0.8, "C2": 0.1}), answer({"C1": 0.3, "P": 0.3, "C2": 0.4})],
    [answer({"C1": 0.6, "P": 0.3, "C2": 0.1}), raw("not json"), answer({"C1": 0.5, "P": 0.4, "C2": 0.1})],
    [raw(""), raw("{"), raw("[]")],  # nothing usable: the fallback decides
]


def summary(d):
    return (
        d.label,
        d.source,
        d.fallback_reason,
        [(s.label, s.belief, s.mad, s.median, s.samples, s.justifications) for s in d.scores],
        d.analysis,
        (d.samples_requested, d.samples_ok, d.samples_failed),
        d.failures,
        (d.input_tokens, d.output_tokens, d.cost_usd),
    )


def record(server, path):
    s = Settings().updated(vlm={"model": "openai:gpt-4.1", "base_url": server.base_url, "transcript": str(path)})
    planner = Planner(s, scorer=VLMScorer(s))
    decisions = []
    for robot, script in zip(ROBOTS, SCRIPTS, strict=True):
        server.play(script)
        decisions.append(planner.decide(junction_map(), robot, GOAL))
    return decisions


def replay(path):
    s = Settings().updated(vlm={"model": f"replay:{path}"})
    planner = Planner(s, scorer=VLMScorer(s))
    return [planner.decide(junction_map(), robot, GOAL) for robot in ROBOTS]


def test_recorded_sequence_replays_to_identical_decisions(chat_server, fake_keys, tmp_path):
    path = tmp_path / "run.jsonl"
    recorded = record(chat_server, path)
    assert [d.source for d in recorded] == ["vlm", "vlm", "fallback"]
    assert recorded[0].label == "P" and recorded[1].samples_failed == 1
    chat_server.stop()  # offline from here on
    n_requests = len(chat_server.requests)
    replayed = replay(path)
    assert [summary(d) for d in replayed] == [summary(d) for d in recorded]
    assert len(chat_server.requests) == n_requests


def test_the_same_prompt_twice_replays_in_recorded_order(chat_server, fake_keys, tmp_path):
    path = tmp_path / "twice.jsonl"
    s = Settings().updated(
        vlm={"model": "openai:gpt-4.1", "base_url": chat_server.base_url, "transcript": str(path), "samples": 1}
    )
    planner = Planner(s, scorer=VLMScorer(s))
    chat_server.script = [answer({"C1": 1, "P": 0, "C2": 0}), answer({"C1": 0, "P": 0, "C2": 1})]
    first = planner.decide(junction_map(), ROBOTS[0], GOAL)
    second = planner.decide(junction_map(), ROBOTS[0], GOAL)
    assert (first.label, second.label) == ("C1", "C2")
    r = Settings().updated(vlm={"model": f"replay:{path}", "samples": 1})
    again = Planner(r, scorer=VLMScorer(r))
    assert [again.decide(junction_map(), ROBOTS[0], GOAL).label for _ in range(3)] == ["C1", "C2", "C2"]


def test_unrecorded_prompt_falls_back_with_the_reason(chat_server, fake_keys, tmp_path):
    path = tmp_path / "one.jsonl"
    record(chat_server, path)
    s = Settings().updated(vlm={"model": f"replay:{path}"})
    decision = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), (9.0, 10.0), GOAL)
    assert decision.source == "fallback" and decision.samples_failed == 3
    assert "has no answer for prompt" in decision.fallback_reason


def test_transcript_marks_one_final_line_per_sample(chat_server, fake_keys, tmp_path):
    path = tmp_path / "run.jsonl"
    record(chat_server, path)
    records = read_transcript(path)
    finals = [r for r in records if r["final"]]
    assert len(finals) == 9  # 3 decisions x 3 samples, no retries needed
    assert len({r["decision"] for r in finals}) == 3
    assert ReplayBackend(path).model == "gpt-4.1" and len(ReplayBackend(path)) == 9


def test_replay_of_a_missing_or_broken_transcript(tmp_path):
    with pytest.raises(BackendError, match="transcript not found"):
        ReplayBackend(tmp_path / "nope.jsonl")
    bad = tmp_path / "bad.jsonl"
    bad.write_text('{"final": true}\nnot json\n{"final": true}\n')
    with pytest.raises(BackendError, match="bad.jsonl:2"):
        ReplayBackend(bad)
    # a last line cut short by a crash is skipped
    cut = tmp_path / "cut.jsonl"
    cut.write_text('{"final": true, "prompt_hash": "h", "sample_index": 0, "text": "{}"}\n{"final": tr')
    assert len(ReplayBackend(cut)) == 1


GOOD = {"C1": 0.1, "P": 0.8, "C2": 0.1}
# case: (script, vlm settings, the least the recorded decision must have taken)
SLOW = {
    # two samples answer at once, the third hangs until the 1.5 s deadline cuts it
    "cut_at_the_deadline": ([answer(GOOD), answer(GOOD), hang()],
                            {"decision_deadline_s": 1.5, "request_timeout_s": 5.0}, 1.5),
    # one sample is rate-limited and asked again 0.8 s later
    "retried": ([status(429, retry_after="0.8"), answer(GOOD)], {}, 0.8),
    # every sample fails twice, 0.6 s apart: the fallback decides
    "failed": ([status(503, retry_after="0.6")], {"max_retries": 1}, 0.6),
}


@pytest.mark.parametrize("case", list(SLOW))
def test_replay_reports_the_recorded_latency(case, chat_server, fake_keys, tmp_path):
    script, vlm, at_least = SLOW[case]
    path = tmp_path / "slow.jsonl"
    chat_server.play(script)
    s = Settings().updated(vlm={
        "model": "openai:gpt-4.1", "base_url": chat_server.base_url, "transcript": str(path),
        "samples": 3, "decision_deadline_s": 3.0, "backoff_initial_s": 0.05, "backoff_max_s": 0.1, **vlm,
    })
    live = Planner(s, scorer=VLMScorer(s)).decide(junction_map(), ROBOTS[0], GOAL)
    assert live.model_latency_s >= at_least
    r = Settings().updated(vlm={"model": f"replay:{path}", "samples": 3})
    replayed = Planner(r, scorer=VLMScorer(r)).decide(junction_map(), ROBOTS[0], GOAL)
    assert summary(replayed) == summary(live)
    assert replayed.timings["total_s"] < 0.5 * at_least  # no waiting in a replay
    # the simulated clock advances as it did when recorded: by when the last sample was
    # done; the recorded decision took only the closing of its client longer than that
    assert replayed.model_latency_s == pytest.approx(live.model_latency_s, abs=0.25)
    finals = [rec for rec in read_transcript(path) if rec["final"]]
    assert replayed.model_latency_s == max(rec["elapsed_s"] for rec in finals)


def test_cached_answers_replay_as_cached(chat_server, fake_keys, tmp_path):
    path = tmp_path / "run.jsonl"
    chat_server.play([answer(GOOD)])
    s = Settings().updated(vlm={
        "model": "openai:gpt-4.1", "base_url": chat_server.base_url, "transcript": str(path),
        "cache_dir": str(tmp_path / "cache"),
    })
    planner = Planner(s, scorer=VLMScorer(s))
    recorded = [planner.decide(junction_map(), ROBOTS[0], GOAL) for _ in range(2)]
    assert len(chat_server.requests) == 3  # the second decision came from the cache
    chat_server.stop()

    def accounts(decisions):
        return [(d.label, d.input_tokens, d.output_tokens, d.cost_usd) for d in decisions]

    # 3 x (1000, 200) tokens at $2 / $8 per million, then nothing: the cache is free
    assert [a[:3] for a in accounts(recorded)] == [("P", 3000, 600), ("P", 0, 0)]
    assert recorded[0].cost_usd == pytest.approx(0.0108) and recorded[1].cost_usd == 0.0
    replayed = replay_twice(path)
    assert accounts(replayed) == accounts(recorded)
    # answers from the cache take the time they took when first asked, replayed or not
    assert replayed[1].model_latency_s == recorded[1].model_latency_s
    assert replayed[0].model_latency_s == pytest.approx(recorded[0].model_latency_s, abs=0.25)
    assert [r["cached"] for r in read_transcript(path) if r["final"]] == [False] * 3 + [True] * 3


def replay_twice(path):
    r = Settings().updated(vlm={"model": f"replay:{path}"})
    planner = Planner(r, scorer=VLMScorer(r))
    return [planner.decide(junction_map(), ROBOTS[0], GOAL) for _ in range(2)]


def test_recording_resumes_after_a_line_cut_by_a_crash(tmp_path):
    path = tmp_path / "t.jsonl"
    good = {"event": "answer", "final": True, "prompt_hash": "a" * 64, "sample_index": 0, "text": "{}"}
    # the crash cut the second record short, and in the middle of the UTF-8 of an "é"
    cut = json.dumps({**good, "text": "café"}, ensure_ascii=False).encode()[:-4]
    path.write_bytes(json.dumps(good).encode() + b"\n" + cut)
    assert [r["sample_index"] for r in read_transcript(path)] == [0]
    Transcript(path).append({**good, "sample_index": 1})  # the recording resumes
    assert [r["sample_index"] for r in read_transcript(path)] == [0, 1]
    Transcript(path).append({**good, "sample_index": 2})
    assert [r["sample_index"] for r in read_transcript(path)] == [0, 1, 2]
    assert len(ReplayBackend(path)) == 3
    # what is not a cut record is still an error
    path.write_text(path.read_text(encoding="utf-8", errors="replace") + "not json\n" + json.dumps(good) + "\n")
    with pytest.raises(BackendError, match="not a JSON transcript line"):
        read_transcript(path)


def test_answers_with_unicode_line_separators_stay_one_record(tmp_path):
    path = tmp_path / "t.jsonl"
    text = "north\u2028east\u2029south\x85west"  # json.dumps keeps these as they are
    Transcript(path).append({"event": "answer", "text": text})
    Transcript(path).append({"event": "answer", "text": "second"})
    assert [r["text"] for r in read_transcript(path)] == [text, "second"]
