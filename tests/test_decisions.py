"""The labelled decision set: labels against an independent shortest path, and the set's round trip."""

import math

import numpy as np
import pytest

from vlmnav.bench.decisions import (
    decision_set_specs,
    label_candidates,
    load_decision_set,
    snapshots_of_episode,
    write_decision_set,
)
from vlmnav.bench.suite import expand_suite, load_suite
from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings
from vlmnav.sim.worlds import load_world

pytest_plugins = ["conftest_vlm"]

S = Settings()
RES = 0.1


def octile_m(a_xy, b_xy) -> float:
    """The 8-connected grid distance between the cells of two points in open space, by hand."""
    (ax, ay), (bx, by) = [(math.floor(x / RES), math.floor(y / RES)) for x, y in (a_xy, b_xy)]
    dx, dy = abs(ax - bx), abs(ay - by)
    return (max(dx, dy) - min(dx, dy) + math.sqrt(2) * min(dx, dy)) * RES


def labelled(truth: np.ndarray, seen: np.ndarray, robot, goal):
    view = build_planning_view(Grid2D(seen, RES), robot, goal, S)
    return view, label_candidates(view, OracleScorer(Grid2D(truth, RES), S))


def test_labels_in_a_straight_corridor_are_the_distance_along_it():
    # 30 x 3 m, walled; the robot has seen its first 10 m; the goal 15 m beyond
    truth = np.full((300, 30), OCCUPIED, np.uint8)
    truth[1:299, 1:29] = FREE
    seen = truth.copy()
    seen[100:] = UNKNOWN
    view, labels = labelled(truth, seen, (2.05, 1.45), (25.05, 1.45))
    assert labels and len(labels) == len(view.candidates)
    for c, label in zip(view.candidates, labels, strict=True):
        assert label["true_route_m"] == pytest.approx(c.geodesic_m + octile_m(c.world, (25.05, 1.45)), abs=1e-9)
    assert min(label["regret_m"] for label in labels) == 0.0


def test_labels_in_an_open_room_are_the_octile_distance_on():
    # a 12 x 12 m room, the robot seeing a 3 m square around it: every way on is open
    truth = np.full((120, 120), OCCUPIED, np.uint8)
    truth[1:119, 1:119] = FREE
    seen = np.full_like(truth, UNKNOWN)
    seen[10:50, 10:50] = truth[10:50, 10:50]
    goal = (10.05, 9.05)
    view, labels = labelled(truth, seen, (3.05, 3.05), goal)
    assert len(labels) >= 2
    best = min(c.geodesic_m + octile_m(c.world, goal) for c in view.candidates)
    for c, label in zip(view.candidates, labels, strict=True):
        expected = c.geodesic_m + octile_m(c.world, goal)
        assert label["true_route_m"] == pytest.approx(expected, abs=1e-9)
        assert label["regret_m"] == pytest.approx(expected - best, abs=1e-9)


@pytest.fixture(scope="module")
def snapshots():
    spec = expand_suite(load_suite("procedural"), planners=["dynus"], trials=1)[0]
    return spec, snapshots_of_episode(spec, "structural", 6) + snapshots_of_episode(spec, "greedy-frontier", 6)


def test_a_set_round_trips_and_rebuilds_the_planners_views(snapshots, tmp_path):
    spec, snaps = snapshots
    assert 2 <= len(snaps) <= 12 and {s.behaviour for s in snaps} == {"structural", "greedy-frontier"}
    summary = write_decision_set(snaps, tmp_path, {"test": True})
    assert summary["snapshots"] == len(snaps) and summary["worlds"] == 1
    back = load_decision_set(tmp_path)
    truth = load_world(spec.world_spec, S).truth_2d
    oracle = OracleScorer(truth, S)
    for s, b in zip(snaps, back, strict=True):
        assert b.id == s.id and np.array_equal(b.states, s.states) and b.candidates == s.candidates
        view = b.view()
        assert [c.label for c in view.candidates] == [c["label"] for c in b.candidates]
        for c, stored in zip(view.candidates, b.candidates, strict=True):
            assert c.world == pytest.approx(tuple(stored["world"]), abs=1e-9) and c.kind == stored["kind"]
        # the oracle's choice is the best candidate: top-1, no regret
        assert oracle.score(view).best_label(view) == b.best
        assert next(c for c in b.candidates if c["label"] == b.best)["regret_m"] == 0.0
    import gzip

    (tmp_path / "decisions.json.gz").write_bytes(gzip.compress(b'{"version": 0}'))
    with pytest.raises(ConfigError, match="version 0; this vlmnav reads version 2"):
        load_decision_set(tmp_path)
    with pytest.raises(ConfigError, match="cannot read the decision set"):
        load_decision_set(tmp_path / "nowhere")


def test_the_shipped_set_is_what_the_build_command_makes():
    shipped = load_decision_set()
    assert len(shipped) >= 300 and len({s.world for s in shipped}) >= 15
    assert 0.1 <= sum(not s.straight_on_best for s in shipped) / len(shipped) <= 0.9  # easy and hard
    by_id = {s.id: s for s in shipped}
    spec = next(s for s in decision_set_specs(seed=0) if s.world_spec.startswith("procedural"))
    again = snapshots_of_episode(spec, "structural", 8)
    assert len(again) >= 2
    for s in again:
        kept = by_id[s.id]
        assert kept.world_spec == spec.world_spec and kept.candidates == s.candidates
        assert np.array_equal(kept.states, s.states) and kept.origin == pytest.approx(s.origin, abs=0.0)


def test_the_oracle_is_always_right_and_straight_on_takes_the_heading(snapshots):
    from vlmnav.bench.decisions import evaluate_decision_set

    _, snaps = snapshots
    rows, summary = evaluate_decision_set(snaps, "oracle")
    assert summary["top1"] == 1.0 and summary["mean_regret_m"] == 0.0 and summary["log_loss"] == 0.0
    assert summary["brier"] == 0.0 and summary["cost_usd"] == 0.0
    rows, _ = evaluate_decision_set(snaps, "straight-on")
    for s, r in zip(snaps, rows, strict=True):
        kinds = {c["label"]: c["kind"] for c in s.candidates}
        assert kinds[r["choice"]] == "projection"
        assert r["regret_m"] == next(c["regret_m"] for c in s.candidates if c["label"] == r["choice"])


def test_an_evaluation_goes_on_where_it_stopped(snapshots, tmp_path):
    import json
    import subprocess
    import sys

    from vlmnav.bench.decisions import evaluate_decision_set

    _, snaps = snapshots
    first, _ = evaluate_decision_set(snaps[:2], "offline", out=tmp_path / "run")
    rows, summary = evaluate_decision_set(snaps, "offline", out=tmp_path / "run")
    assert rows[:2] == first and summary["snapshots"] == len(snaps)
    lines = (tmp_path / "run" / "results.jsonl").read_text().splitlines()
    assert len(lines) == len(snaps)  # the first two were not decided again
    assert 0.0 <= summary["top1"] <= 1.0 and summary["mean_regret_m"] >= 0.0
    # the command, on a set written to disk
    write_decision_set(snaps, tmp_path / "set", {"test": True})
    r = subprocess.run([sys.executable, "-m", "vlmnav", "decisions", "eval", "--set", str(tmp_path / "set"),
                        "--scorer", "greedy-frontier", "--limit", "3", "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["snapshots"] == 3
    r = subprocess.run([sys.executable, "-m", "vlmnav", "decisions", "eval", "--set", str(tmp_path / "set"),
                        "--scorer", "vlm"], capture_output=True, text=True)
    assert r.returncode == 2 and "--scorer vlm needs a model" in r.stderr


def test_a_vlm_on_the_set_through_a_local_server_replays_identically(snapshots, chat_server, fake_keys, tmp_path):
    from vlm_servers import favour

    from vlmnav.bench.decisions import evaluate_decision_set

    _, snaps = snapshots
    picked = [s for s in snaps if any(c["label"] == "C1" for c in s.candidates)][:3]
    assert len(picked) == 3
    transcript = tmp_path / "transcript.jsonl"
    chat_server.script = [favour("C1")] * 3
    live = S.updated(vlm={"model": "openai:gpt-4.1", "base_url": chat_server.base_url,
                          "transcript": str(transcript), "samples": 1})
    rows, summary = evaluate_decision_set(picked, "vlm", live, out=tmp_path / "live")
    assert [r["choice"] for r in rows] == ["C1"] * 3 and {r["source"] for r in rows} == {"vlm"}
    assert summary["vlm_calls"] == 3 and len(chat_server.requests) == 3
    assert all(r["input_tokens"] > 0 for r in rows)
    chat_server.stop()  # offline from here on
    replayed, again = evaluate_decision_set(picked, "vlm", S.updated(vlm={"model": f"replay:{transcript}", "samples": 1}))

    def same(row):
        return {k: v for k, v in row.items() if k != "latency_s"}

    assert [same(r) for r in replayed] == [same(r) for r in rows]
    assert {k: v for k, v in again.items()} == summary


def test_a_vlm_run_decides_snapshots_at_once_keeps_its_cache_and_its_deadline(snapshots, chat_server, fake_keys,
                                                                               tmp_path):
    from dataclasses import replace

    from vlm_servers import Behaviour, hang

    from vlmnav.bench.decisions import evaluate_decision_set

    _, snaps = snapshots
    picked = [s for s in snaps if any(c["label"] == "C1" for c in s.candidates)][:4]
    chat_server.script = [replace(Behaviour("favour", "C1"), delay_s=0.3)]
    live = S.updated(vlm={"model": "openai:gpt-4.1", "base_url": chat_server.base_url, "samples": 2,
                          "max_concurrency": 8, "cache_dir": str(tmp_path / "cache")})
    ticks = []
    rows, summary = evaluate_decision_set(picked, "vlm", live, out=tmp_path / "live", progress=lambda: ticks.append(1))
    # 8 // 2 = 4 snapshots at once, two samples each: more in flight than one decision sends
    assert 2 < chat_server.max_in_flight <= 8
    assert [r["id"] for r in rows] == [s.id for s in picked] and len(ticks) == len(picked)
    assert [r["choice"] for r in rows] == ["C1"] * len(picked) and len(chat_server.requests) == 2 * len(picked)
    # the same decisions again, into a new folder: every answer from the cache, none asked
    chat_server.script = [hang()]
    again, _ = evaluate_decision_set(picked, "vlm", live, out=tmp_path / "again")
    assert len(chat_server.requests) == 2 * len(picked)
    assert [(r["choice"], r["beliefs"]) for r in again] == [(r["choice"], r["beliefs"]) for r in rows]
    # a server that never answers: each decision returns at its deadline, by the fallback
    late = live.updated(vlm={"cache_dir": None, "decision_deadline_s": 0.5, "samples": 1})
    cut, summary = evaluate_decision_set(picked[:2], "vlm", late)
    assert {r["source"] for r in cut} == {"fallback"}
    assert all("deadline" in r["fallback_reason"] for r in cut)
    assert all(r["choice"] in {c["label"] for c in s.candidates} for r, s in zip(cut, picked, strict=False))
    # a run that goes on must be the same run
    with pytest.raises(ConfigError, match="use another --out"):
        evaluate_decision_set(picked, "vlm", live.updated(vlm={"samples": 3}), out=tmp_path / "live")
    with pytest.raises(ConfigError, match="use another --out"):
        evaluate_decision_set(picked, "offline", out=tmp_path / "live")


def test_the_eval_command_shows_its_progress_on_a_terminal(tmp_path):
    import os
    import pty
    import subprocess
    import sys

    # the bundled set; stderr a terminal, stdout a pipe: the bar goes to the terminal only
    leader, follower = pty.openpty()
    r = subprocess.run([sys.executable, "-m", "vlmnav", "decisions", "eval", "--scorer", "straight-on", "--limit",
                        "7", "--out", str(tmp_path / "run")], stdout=subprocess.PIPE, stderr=follower,
                       env={**os.environ, "COLUMNS": "120", "TERM": "xterm"}, timeout=120)
    os.close(follower)
    shown = b""
    while True:
        try:
            chunk = os.read(leader, 65536)
        except OSError:  # the terminal closed
            break
        if not chunk:
            break
        shown += chunk
    os.close(leader)
    assert r.returncode == 0
    assert b"straight-on decisions" in shown and b"7/7" in shown
    assert r.stdout.decode().startswith("straight-on: 7 decisions, top-1") and b"7/7" not in r.stdout


def test_two_runs_compared_on_the_snapshots_both_decided(snapshots, tmp_path):
    import json
    import subprocess
    import sys

    from vlmnav.bench.decisions import compare_results, evaluate_decision_set

    _, snaps = snapshots
    write_decision_set(snaps, tmp_path / "set", {"test": True})
    a, _ = evaluate_decision_set(snaps, "oracle", out=tmp_path / "oracle", set_folder=str(tmp_path / "set"))
    b, _ = evaluate_decision_set(snaps[:-2], "straight-on", out=tmp_path / "straight", set_folder=str(tmp_path / "set"))
    c = compare_results(a, b)
    # the oracle's regret is 0: the difference is straight on's own regret, over the snapshots both decided
    expected = [s_row["regret_m"] for s_row in b]
    assert c["snapshots"] == len(snaps) - 2 and c["worlds"] == 1
    assert c["regret_difference_m"] == pytest.approx(sum(expected) / len(expected))
    assert c["a_better"] == sum(r > 0.5 for r in expected) and c["b_better"] == 0
    assert c["interval_m"][0] <= c["regret_difference_m"] <= c["interval_m"][1]  # one building: no spread
    r = subprocess.run([sys.executable, "-m", "vlmnav", "decisions", "compare", str(tmp_path / "oracle"),
                        str(tmp_path / "straight"), "--json"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["regret_difference_m"] == pytest.approx(c["regret_difference_m"])
    r = subprocess.run([sys.executable, "-m", "vlmnav", "decisions", "compare", str(tmp_path / "oracle"),
                        str(tmp_path / "straight")], capture_output=True, text=True)
    assert r.returncode == 0 and "B's mean regret minus A's: +" in r.stdout and "(oracle)" in r.stdout
    with pytest.raises(ConfigError, match="share no snapshot"):
        compare_results(a[:1], b[1:2])
