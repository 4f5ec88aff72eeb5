"""A decision sequence recorded through the local server replays offline, identically."""

import pytest
from vlm_servers import GOAL, answer, junction_map, raw

from vlmnav.errors import BackendError
from vlmnav.planner.planner import Planner
from vlmnav.scoring.backends.replay import ReplayBackend
from vlmnav.scoring.transcript import read_transcript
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
