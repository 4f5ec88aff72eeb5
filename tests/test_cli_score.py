"""``vlmnav score`` against the local Chat Completions server."""

import json

import pytest
from PIL import Image
from vlm_servers import GOAL, ROBOT, answer, favour, junction_map, status

from vlmnav.cli.main import main
from vlmnav.maps.mapserver import write_map_yaml

pytest_plugins = ["conftest_vlm"]


@pytest.fixture
def junction_yaml(tmp_path):
    path = tmp_path / "junction.yaml"
    write_map_yaml(junction_map(), path)
    return path


@pytest.fixture
def to_server(chat_server, fake_keys, monkeypatch):
    # the SDK's own variable routes `--model openai:...` to the local server
    monkeypatch.setenv("OPENAI_BASE_URL", chat_server.base_url)
    return chat_server


def score(args, capsys):
    code = main(["score", *map(str, args)])
    out, err = capsys.readouterr()
    return code, out, err


def base_args(yaml_path, *extra):
    return [yaml_path, "--robot", *ROBOT, "--goal", *GOAL, "--model", "openai:gpt-4.1", *extra]


def test_json_decision_with_outputs(junction_yaml, to_server, tmp_path, capsys):
    to_server.script = [answer({"C1": 0.1, "P": 0.1, "C2": 0.8})]
    out_dir = tmp_path / "out"
    code, out, _ = score(base_args(junction_yaml, "--samples", 2, "--json", "--out", out_dir), capsys)
    assert code == 0
    d = json.loads(out)
    assert d["subgoal"]["label"] == "C2"
    assert d["subgoal"]["world"] == pytest.approx([9.95, 4.05])
    assert d["source"] == "vlm" and d["fallback_reason"] is None
    assert [c["label"] for c in d["candidates"]] == ["C1", "C2", "P"]
    south = d["candidates"][1]
    assert south["belief"] == pytest.approx(0.8) and south["mad"] == 0.0 and len(south["justifications"]) == 2
    assert d["tokens"] == {"input": 2000, "output": 400}
    assert d["latency_s"] > 0
    assert len(to_server.requests) == 2
    assert json.loads((out_dir / "decision.json").read_text())["subgoal"]["label"] == "C2"
    with Image.open(out_dir / "map.png") as im:
        assert im.size[0] >= 720
    with Image.open(out_dir / "decision.png") as im:
        assert im.size[0] > 0
    records = [json.loads(line) for line in (out_dir / "transcript.jsonl").read_text().splitlines()]
    assert len(records) == 2 and {r["event"] for r in records} == {"answer"}


def test_string_format_sends_text_and_writes_it(junction_yaml, to_server, tmp_path, capsys):
    to_server.script = [favour("P")]
    code, out, _ = score(base_args(junction_yaml, "--format", "string", "--json", "--out", tmp_path / "o"), capsys)
    assert code == 0 and json.loads(out)["subgoal"]["label"] == "P"
    sent = to_server.requests[0].body["messages"][1]["content"]
    assert isinstance(sent, str)
    assert (tmp_path / "o" / "map.txt").read_text().strip() in sent


def test_table_output_names_the_fallback(junction_yaml, to_server, capsys):
    to_server.script = [status(500)]
    config = junction_yaml.parent / "fast.yaml"
    config.write_text("vlm:\n  max_retries: 0\n  decision_deadline_s: 5\n")
    code, out, _ = score(base_args(junction_yaml, "--config", config), capsys)
    assert code == 0
    assert "source fallback (offline)" in out
    assert "fallback reason: no usable VLM answer: 3 of 3 samples failed" in out
    assert out.count("failed: sample") == 3


def test_real_building_with_observed_radius(to_server, capsys):
    # the paper's route in the Willow Garage office, seen from the start within 10 m;
    # the server backs C1, whatever the candidates are
    to_server.script = [favour("C1")]
    code, out, _ = score(
        ["willow", "--robot", 30, 10, "--goal", 36, 42, "--model", "openai:gpt-4.1",
         "--observed-radius", 10, "--json"],
        capsys,
    )
    assert code == 0
    d = json.loads(out)
    labels = [c["label"] for c in d["candidates"]]
    assert "C1" in labels and d["source"] == "vlm" and d["subgoal"]["label"] == "C1"


def test_bad_input_is_one_error_line(junction_yaml, to_server, capsys):
    code, _, err = score(base_args(junction_yaml, "--samples", 0), capsys)
    assert code == 2 and "--samples must be at least 1" in err
    code, _, err = score([junction_yaml, "--robot", 5, 10, "--goal", 19, 10.5, "--model", "gpt-4.1"], capsys)
    assert code == 2 and "must be 'provider:name'" in err
    code, _, err = score([junction_yaml, "--robot", 50, 50, "--goal", 19, 10.5, "--model", "openai:x"], capsys)
    assert code == 2 and "robot" in err
