"""``vlmnav sim`` end to end, on a bundled real building (no network)."""

import json

import pytest

from vlmnav.cli.main import main
from vlmnav.sim.results import load_episode_log

# aws_small_house (0.05 m cells): a route the sampler picked, about 10.6 m through two rooms
ROUTE = ["--world", "aws_small_house", "--start", "5.775", "-3.175", "--goal", "4.075", "4.575"]
KEYS = {"success", "path_length_m", "optimal_length_m", "travel_time_s", "spl", "decisions", "vlm_calls", "wait_time_s"}


def run_json(capsys, *args):
    code = main(["sim", *ROUTE, *args, "--json"])
    out = capsys.readouterr().out
    return code, json.loads(out)


def test_json_has_the_metrics(capsys):
    code, d = run_json(capsys, "--planner", "dynus")
    assert code == 0
    assert KEYS <= set(d)
    assert d["success"] is True and d["decisions"] == 0 and d["vlm_calls"] == 0
    assert d["optimal_length_m"] == pytest.approx(10.6, abs=0.3)
    assert d["path_length_m"] >= d["optimal_length_m"]  # no driven path beats the optimum
    assert d["spl"] == pytest.approx(d["optimal_length_m"] / max(d["path_length_m"], d["optimal_length_m"]))
    # at most 1 m/s: the travel time is at least the path length in seconds
    assert d["travel_time_s"] >= d["path_length_m"]


def test_out_writes_the_episode_log_and_the_path_figure(capsys, tmp_path):
    code, d = run_json(capsys, "--planner", "greedy-frontier", "--out", str(tmp_path / "ep"))
    assert code == 0
    log = load_episode_log(tmp_path / "ep" / "episode.json")
    assert log.summary()["path_length_m"] == d["path_length_m"]
    assert log.trajectory["speed"] and log.decision_log
    png = (tmp_path / "ep" / "path.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 10_000


def test_vlm_needs_a_model(capsys):
    assert main(["sim", *ROUTE, "--planner", "vlm"]) == 2
    assert "--model" in capsys.readouterr().err


def test_vlm_with_a_replay_that_has_no_answers_falls_back_and_counts_the_calls(capsys, tmp_path):
    transcript = tmp_path / "empty.jsonl"
    transcript.write_text("")
    code, d = run_json(capsys, "--planner", "vlm", "--model", f"replay:{transcript}", "--out", str(tmp_path / "ep"))
    assert code == 0 and d["success"]
    assert d["vlm_calls"] >= 1  # the model was asked...
    asked = [x for x in load_episode_log(tmp_path / "ep" / "episode.json").decision_log if x["source"] != "direct"]
    assert asked and all(x["source"] == "fallback" and "no usable VLM answer" in x["fallback_reason"] for x in asked)
    assert all(x["samples"]["failed"] == x["samples"]["requested"] == 3 for x in asked)  # ...and failed


def test_bad_start_is_a_one_line_error(capsys):
    args = ["sim", "--world", "aws_small_house", "--start", "3", "2", "--goal", "4.075", "4.575", "--planner", "dynus"]
    assert main(args) == 2
    err = capsys.readouterr().err
    assert "closer than the robot radius" in err and len(err.strip().splitlines()) == 1


def test_config_file_sets_budgets(capsys, tmp_path):
    config = tmp_path / "s.yaml"
    config.write_text("sim:\n  max_steps: 3\n")
    code, d = run_json(capsys, "--planner", "dynus", "--config", str(config))
    assert code == 0 and d["success"] is False and d["reason"].startswith("step budget")
    assert d["steps"] == 3
