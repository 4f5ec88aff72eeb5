"""The benchmark runner: results store, parallel runs, resume after a kill, errors, Ray."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from vlmnav.bench.runner import RESULTS_FILE, finished_rows, pending_specs, run_specs
from vlmnav.bench.store import (
    ResultsError,
    ResultsWriter,
    latest_rows,
    read_rows,
    truncate_torn_tail,
)
from vlmnav.bench.suite import expand_suite, parse_suite

# ---------------------------------------------------------------- results store


def test_rows_round_trip_as_strict_json(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path) as out:
        out.append({"id": "a", "x": 1.5, "bad": float("nan"), "inf": [float("inf")]})
        out.append({"id": "b", "x": 2})
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    assert [json.loads(line) for line in text.splitlines()] == [
        {"id": "a", "x": 1.5, "bad": None, "inf": [None]},
        {"id": "b", "x": 2},
    ]
    assert read_rows(path) == [json.loads(line) for line in text.splitlines()]


def test_torn_last_line_is_ignored_then_cut_before_appending(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path) as out:
        out.append({"id": "a"})
    whole = path.read_bytes()
    path.write_bytes(whole + b'{"id": "b", "succ')  # killed mid-write
    assert [r["id"] for r in read_rows(path)] == ["a"]
    with ResultsWriter(path) as out:  # a resumed run
        out.append({"id": "c"})
    assert path.read_bytes() == whole + b'{"id":"c"}\n'
    assert truncate_torn_tail(path) == 0


def test_corrupt_middle_line_is_an_error(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    path.write_bytes(b'{"id": "a"}\nnot json\n{"id": "c"}\n')
    with pytest.raises(ResultsError, match="line 2 is not a JSON object"):
        read_rows(path)
    with pytest.raises(ResultsError, match="line 2"):
        with ResultsWriter(path):
            pass
    assert path.read_bytes() == b'{"id": "a"}\nnot json\n{"id": "c"}\n'  # left as it was


def test_one_writer_at_a_time(tmp_path: Path):
    path = tmp_path / "r.jsonl"
    with ResultsWriter(path):
        with pytest.raises(ResultsError, match="another run is writing"):
            with ResultsWriter(path):
                pass
    with ResultsWriter(path) as out:  # released on exit
        out.append({"id": "a"})


def test_latest_row_of_each_id_wins():
    rows = [{"id": "a", "v": 1}, {"id": "b", "v": 2}, {"id": "a", "v": 3}]
    assert latest_rows(rows) == {"a": {"id": "a", "v": 3}, "b": {"id": "b", "v": 2}}


# ---------------------------------------------------------------- running episodes

# A small procedural office and short routes: each episode takes a second or two.
# Blocking decisions: the path then never depends on the measured (wall-clock)
# latency of a decision, so two runs of an episode are equal, not just close.
TINY = """
name: tiny
trials: 2
settings:
  sim: {start_jitter_m: 0.3}
  sensor: {range_noise_m: 0.03, dropout: 0.05}
  planner: {blocking: true}
budgets: {max_sim_time_s: 300}
worlds:
  - procedural: {seed: 3, width_m: 24, height_m: 16}
    sample: {count: 1, seed: 0, min_geodesic_m: 10, min_detour_ratio: 1.3}
planners: [dynus, offline]
"""


def with_episodes_that_raise(specs):
    """The specs and, for each, one starting in a wall: an episode that raises (a suite
    cannot hold such a pair: expand_suite refuses it)."""
    bad = [
        s.model_copy(update={"id": f"{s.id}-wall", "pair": 1, "pair_name": "in-a-wall", "start": (0.05, 0.05)})
        for s in specs
    ]
    return [*specs, *bad]

#: Row fields measured on the wall clock: they differ between two runs of one episode.
CLOCK_FIELDS = {"wall_time_s", "sim_time_s", "wait_time_s", "decision_latency_mean_s", "decision_latency_max_s"}


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    specs = with_episodes_that_raise(expand_suite(parse_suite(TINY)))
    out = tmp_path_factory.mktemp("tiny")
    summary = run_specs(specs, out, jobs=2, progress=False)
    return specs, out, summary


def test_every_episode_has_one_row_and_a_log(tiny_run):
    specs, out, summary = tiny_run
    rows = read_rows(out / RESULTS_FILE)
    assert sorted(r["id"] for r in rows) == sorted(s.id for s in specs)
    assert (summary.total, summary.ran, summary.skipped) == (8, 8, 0)
    from vlmnav.sim.results import SUMMARY_KEYS, load_episode_log

    good = [r for r in rows if r["pair_name"] != "in-a-wall"]
    assert len(good) == 4 and summary.succeeded == 4
    for r in good:
        # every metric of the simulator, and the episode's description
        assert set(SUMMARY_KEYS) - {"start"} <= set(r)
        assert r["start_actual"] != r["start"]  # jittered
        assert r["success"] and r["error"] is None
        # the episode ends within sim.goal_tolerance_m (0.5 m) of the goal
        assert r["path_length_m"] >= r["optimal_length_m"] - 0.5 - 1e-6
        log = load_episode_log(out / r["log"])
        assert log.path_length_m == pytest.approx(r["path_length_m"])
        assert len(log.trajectory["xy"]) > 10
    offline = [r for r in good if r["planner"] == "offline"]
    assert all(r["decisions"] >= 1 and r["vlm_calls"] == 0 for r in offline)


def test_an_episode_that_raises_is_recorded_and_the_run_goes_on(tiny_run):
    _, out, summary = tiny_run
    bad = [r for r in read_rows(out / RESULTS_FILE) if r["pair_name"] == "in-a-wall"]
    assert len(bad) == 4 and summary.errors == 4
    for r in bad:
        assert r["success"] is False
        assert r["reason"].startswith("error: PoseError: start (0.05, 0.05)")
        assert "Traceback" in r["error"] and r["log"] is None


def test_rerun_skips_finished_episodes_and_retries_errors_on_request(tiny_run):
    specs, out, _ = tiny_run
    before = (out / RESULTS_FILE).read_bytes()
    again = run_specs(specs, out, jobs=2, progress=False)
    assert (again.ran, again.skipped) == (0, 8)
    assert (out / RESULTS_FILE).read_bytes() == before
    retried = run_specs(specs, out, jobs=1, progress=False, retry_errors=True)
    assert (retried.ran, retried.errors) == (4, 4)
    rows = read_rows(out / RESULTS_FILE)
    assert len(rows) == 12 and len(finished_rows(out)) == 8
    assert pending_specs(specs, rows) == []


def test_same_episodes_same_results_in_one_process(tiny_run):
    specs, out, _ = tiny_run
    from vlmnav.bench.runner import run_episode_spec

    rows = {r["id"]: r for r in finished_rows(out)}
    spec = next(s for s in specs if s.planner == "offline" and s.pair_name != "in-a-wall")
    row, _ = run_episode_spec(spec.model_dump(mode="json"))
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_FIELDS}  # noqa: E731
    assert strip(json.loads(json.dumps(row))) == strip(rows[spec.id])


def test_ray_gives_the_process_pool_results(tiny_run, tmp_path: Path):
    pytest.importorskip("ray", reason="Ray is an optional extra: pip install 'vlmnav[ray]'")
    specs, out, _ = tiny_run
    good = [s for s in specs if s.pair_name != "in-a-wall"]
    summary = run_specs(good, tmp_path, jobs=2, executor="ray", progress=False)
    assert (summary.ran, summary.succeeded) == (4, 4)
    strip = lambda r: {k: v for k, v in r.items() if k not in CLOCK_FIELDS}  # noqa: E731
    pool = {r["id"]: strip(r) for r in finished_rows(out)}
    ray_rows = finished_rows(tmp_path)
    assert len(ray_rows) == 4
    for r in ray_rows:
        assert strip(r) == pool[r["id"]]


def test_bad_run_arguments(tmp_path: Path):
    from vlmnav.errors import ConfigError

    with pytest.raises(ConfigError, match="unknown executor 'dask'"):
        run_specs([], tmp_path, executor="dask")
    with pytest.raises(ConfigError, match="--address needs --executor ray"):
        run_specs([], tmp_path, address="auto")
    with pytest.raises(ConfigError, match="--jobs must be at least 1"):
        run_specs([], tmp_path, jobs=0)


def copy_of(folder: Path, tmp_path: Path) -> Path:
    import shutil

    return Path(shutil.copytree(folder, tmp_path / "copy"))


def test_a_rerun_with_other_settings_is_refused_before_any_episode_runs(tiny_run, tmp_path: Path):
    _, out, _ = tiny_run
    out = copy_of(out, tmp_path)
    before = (out / RESULTS_FILE).read_bytes()
    jitter = TINY.replace("start_jitter_m: 0.3", "start_jitter_m: 0.2")
    with pytest.raises(ResultsError) as refused:
        run_specs(expand_suite(parse_suite(jitter)), out, jobs=2, progress=False)
    message = str(refused.value)
    assert "\n" not in message
    # the first of the 4 episodes in the folder's places, in the order of the specs
    assert "world 'procedural:3:24x16', pair 'procedural:3:24x16#0', trial 0, planner 'dynus'" in message
    assert "sim.start_jitter_m 0.3 there, 0.2 now" in message and "holds 4 of this run's episodes" in message
    assert "another --out" in message and "delete" in message
    # renamed as well: still the same places (the world is matched by its map, not its name)
    renamed = jitter.replace("  - procedural:", "  - name: office\n    procedural:")
    with pytest.raises(ResultsError, match="start_jitter_m 0.3 there, 0.2 now"):
        run_specs(expand_suite(parse_suite(renamed)), out, jobs=2, progress=False)
    assert (out / RESULTS_FILE).read_bytes() == before  # nothing ran, nothing written


def test_cli_bench_refuses_a_folder_of_other_settings_in_one_line(tiny_run, tmp_path: Path, capsys):
    from vlmnav.cli.main import main

    _, out, _ = tiny_run
    out = copy_of(out, tmp_path)
    suite_file = tmp_path / "tiny.yaml"
    suite_file.write_text(TINY.replace("max_sim_time_s: 300", "max_sim_time_s: 200"))
    assert main(["bench", str(suite_file), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1
    assert err.startswith("vlmnav bench: error: ") and "sim.max_sim_time_s 300.0 there, 200.0 now" in err


def test_more_trials_planners_or_a_model_for_other_planners_extend_a_folder(tiny_run, tmp_path: Path):
    _, out, _ = tiny_run
    out = copy_of(out, tmp_path)
    # the VLM's settings are not part of the episodes of dynus and offline: nothing to run
    model = expand_suite(parse_suite(TINY), overrides={"vlm": {"model": "openai:gpt-4.1"}})
    assert (run_specs(model, out, jobs=2, progress=False).ran, len(finished_rows(out))) == (0, 8)
    # a third trial of both planners and a planner with three trials
    more = TINY.replace("planners: [dynus, offline]", "planners: [dynus, offline, {name: dynus, label: again}]")
    summary = run_specs(expand_suite(parse_suite(more), trials=3), out, jobs=2, progress=False)
    assert (summary.total, summary.skipped, summary.ran, summary.errors) == (9, 4, 5, 0)
    assert len(finished_rows(out)) == 13
    # a later, smaller run's table counts its own episodes only, not the folder's others
    original = tiny_run[0]
    mine = finished_rows(out, original)
    assert len(original) == 8 and sorted(r["id"] for r in mine) == sorted(s.id for s in original)


def map_file_suite(folder: Path, goal=(0.0, 0.0)) -> str:
    """A suite on a copy of a bundled house in ``folder`` (made on the first call), one
    named pair and one by its index; the oracle, a few seconds an episode."""
    import shutil

    from vlmnav.maps.load import bundled_map_path

    house = folder / "house"
    if not house.exists():
        shutil.copytree(bundled_map_path("aws_small_house").parent, house)
    return f"""
name: edits
settings: {{planner: {{blocking: true}}}}
worlds:
  - map: {house / "map.yaml"}
    pairs:
      - {{start: [-5.0, 0.0], goal: [{goal[0]}, {goal[1]}], name: hall}}
      - {{start: [-6.0, -3.0], goal: [6.0, -3.0]}}
planners: [oracle]
"""


def test_a_folder_refuses_a_named_pair_moved_or_a_map_edited_since(tmp_path: Path):
    from PIL import Image

    out = tmp_path / "run"
    first = expand_suite(parse_suite(map_file_suite(tmp_path)))
    assert all(s.map_sha256 and len(s.map_sha256) == 64 for s in first)
    assert run_specs(first, out, jobs=1, progress=False).ran == 2
    # the named pair's goal moved: its old episode would be averaged with the new one
    moved = expand_suite(parse_suite(map_file_suite(tmp_path, goal=(0.5, 0.0))))
    refused = r"pair 'hall', trial 0, planner 'oracle' \(goal \[0.0, 0.0\] there, \[0.5, 0.0\] now\)"
    with pytest.raises(ResultsError, match=refused):
        run_specs(moved, out, jobs=1, progress=False)
    # a pair inserted before the unnamed one moves its index, not its place: the folder grows
    inserted = map_file_suite(tmp_path).replace(
        "      - {start: [-6.0", "      - {start: [-6.0, -3.0], goal: [0.0, 0.0]}\n      - {start: [-6.0"
    )
    assert run_specs(expand_suite(parse_suite(inserted)), out, jobs=1, progress=False).ran == 1
    before = (out / RESULTS_FILE).read_bytes()
    # the map's image edited (a pillar): the same episodes, on another map
    image = tmp_path / "house" / "map.png"
    pixels = np.array(Image.open(image))
    pixels[:3, :3] = 0
    Image.fromarray(pixels).save(image)
    edited = expand_suite(parse_suite(map_file_suite(tmp_path)))
    assert [s.id for s in edited] == [s.id for s in first]
    assert edited[0].map_sha256 != first[0].map_sha256
    changed = r"holds 2 of this run's episodes.*the map's files changed \(sha256 [0-9a-f]{12} there"
    with pytest.raises(ResultsError, match=changed):
        run_specs(edited, out, jobs=1, progress=False)
    assert (out / RESULTS_FILE).read_bytes() == before  # nothing ran, nothing written


# ---------------------------------------------------------------- killed and resumed

RESUME = """
name: resume
trials: 6
settings: {sim: {start_jitter_m: 0.3}}
worlds:
  - procedural: {seed: 5, width_m: 20, height_m: 14}
    sample: {count: 1, seed: 0, min_geodesic_m: 8, min_detour_ratio: 1.2}
planners: [dynus]
"""


def test_a_killed_bench_resumes_without_recomputing(tmp_path: Path):
    suite_file = tmp_path / "resume.yaml"
    suite_file.write_text(RESUME)
    out = tmp_path / "out"
    results = out / RESULTS_FILE
    process = subprocess.Popen(
        [sys.executable, "-m", "vlmnav", "bench", str(suite_file), "--out", str(out), "--jobs", "1", "--quiet"],
        start_new_session=True,  # its own process group: the kill takes its pool workers too
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and len(read_rows(results)) < 2:
            assert process.poll() is None, process.stderr.read().decode()
            time.sleep(0.1)
        os.killpg(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
    rows_before = read_rows(results)
    assert 2 <= len(rows_before) < 6, "the bench must be killed midway"
    kept = results.read_bytes()
    # a kill in the middle of writing a row leaves a partial last line
    with open(results, "ab") as f:
        f.write(b'{"id": "0123456789abcdef", "suite": "resume", "succ')

    specs = expand_suite(parse_suite(RESUME))
    summary = run_specs(specs, out, jobs=2, progress=False)
    assert (summary.skipped, summary.ran) == (len(rows_before), 6 - len(rows_before))
    data = results.read_bytes()
    assert data.startswith(kept) and data.endswith(b"\n")  # earlier rows untouched, torn line gone
    rows = read_rows(results)
    ids = [r["id"] for r in rows]
    assert len(ids) == len(set(ids)) == 6  # nothing computed twice
    assert set(ids) == {s.id for s in specs}
    assert all((out / r["log"]).is_file() for r in rows)


def _pool_workers(pid: int) -> list[int]:
    """The process-pool workers among the children of ``pid`` (not the resource tracker)."""
    workers = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
            cmdline = (stat.parent / "cmdline").read_bytes().replace(b"\0", b" ")
        except (OSError, IndexError, ValueError):
            continue  # ended meanwhile
        if ppid == pid and b"spawn_main" in cmdline and b"resource_tracker" not in cmdline:
            workers.append(int(stat.parent.name))
    return workers


def test_a_killed_worker_ends_the_bench_with_one_line_and_keeps_the_rows(tmp_path: Path):
    process, out = _bench_with_workers(tmp_path, trials=12)
    # as the kernel's out-of-memory killer would
    code, lines = _stopped(process, lambda p: os.kill(_pool_workers(p.pid)[0], signal.SIGKILL))
    assert code == 2 and len(lines) == 1, lines
    assert lines[0].startswith("vlmnav bench: error: a worker process died") and "run the same command again" in lines[0]
    rows = read_rows(out / RESULTS_FILE)
    assert 1 <= len(rows) < 12 and all((out / r["log"]).is_file() for r in rows)
    pending = pending_specs(expand_suite(parse_suite((tmp_path / "resume.yaml").read_text())), rows)
    assert len(pending) == 12 - len(rows)  # what a rerun does


def _alive(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _bench_with_workers(tmp_path: Path, trials: int):
    suite_file = tmp_path / "resume.yaml"
    suite_file.write_text(RESUME.replace("trials: 6", f"trials: {trials}"))
    out = tmp_path / "out"
    process = subprocess.Popen(
        [sys.executable, "-m", "vlmnav", "bench", str(suite_file), "--out", str(out), "--jobs", "2", "--quiet"],
        start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE,
        # a shell's background job (a CI runner's, say) ignores SIGINT, and so would the bench
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
    )
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline and (len(read_rows(out / RESULTS_FILE)) < 1 or len(_pool_workers(process.pid)) < 2):
        assert process.poll() is None, process.stderr.read().decode()
        time.sleep(0.05)
    return process, out


def _stopped(process: subprocess.Popen, stop) -> tuple[int, list[str]]:
    """``stop(process)``, then its return code and the lines it wrote to stderr (its process
    group killed if it does not end)."""
    try:
        stop(process)
        _, err = process.communicate(timeout=60)
    finally:
        if process.poll() is None:
            os.killpg(process.pid, signal.SIGKILL)
            process.wait(timeout=10)
    return process.returncode, err.decode().strip().splitlines()


def test_the_workers_of_a_driver_killed_with_sigkill_end_too(tmp_path: Path):
    process, _ = _bench_with_workers(tmp_path, trials=12)
    workers = _pool_workers(process.pid)
    try:
        assert len(workers) == 2
        process.kill()  # the driver alone: SIGKILL, which it cannot pass on
        process.wait(timeout=10)
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and any(_alive(w) for w in workers):
            time.sleep(0.1)
        assert not [w for w in workers if _alive(w)]
    finally:
        if process.poll() is None:
            process.kill()
        for w in workers:  # orphans now, no longer the driver's children
            if _alive(w):
                os.kill(w, signal.SIGKILL)


def test_an_interrupted_bench_says_how_to_resume(tmp_path: Path):
    process, out = _bench_with_workers(tmp_path, trials=12)
    code, lines = _stopped(process, lambda p: os.killpg(p.pid, signal.SIGINT))  # Ctrl-C reaches the whole group
    assert code == 130 and len(lines) == 1, lines
    assert lines[0].startswith("vlmnav bench: interrupted after ") and lines[0].endswith("run the same command again to resume")
    assert str(out / RESULTS_FILE) in lines[0]


@pytest.mark.parametrize("command", [["demo", "--trials", "1"], ["bench", "paper", "--trials", "1"]])
def test_a_vlm_without_its_key_stops_the_run_before_any_episode(command, tmp_path: Path, capsys, monkeypatch):
    from vlmnav.cli.main import main

    monkeypatch.delenv("OPENAI_API_KEY", raising=False)
    out = tmp_path / "run"
    assert main([*command, "--model", "openai:gpt-4.1-2025-04-14", "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert err[-1].startswith(f"vlmnav {command[0]}: error: OPENAI_API_KEY is not set")
    assert not (out / RESULTS_FILE).exists()


def test_finished_rows_do_not_depend_on_which_worker_finished_first(tmp_path: Path):
    # rows as two workers may append them: tables and figures must come out the same
    rows = [
        {"id": f"{w}{p}{pl}", "suite": "s", "world": w, "world_index": wi, "pair": p, "trial": 0,
         "planner": pl, "planner_index": pi}
        for wi, w in enumerate(("b", "a")) for p in (1, 0) for pi, pl in enumerate(("dynus", "vlm", "oracle"))
    ]
    orders = []
    for seed in range(3):
        folder = tmp_path / str(seed)
        folder.mkdir()
        shuffled = [rows[i] for i in np.random.default_rng(seed).permutation(len(rows))]
        (folder / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in shuffled))
        orders.append([r["id"] for r in finished_rows(folder)])
    assert orders[0] == orders[1] == orders[2]
    # worlds and planners in the suite's order, not by name
    assert orders[0][:6] == ["b0dynus", "b0vlm", "b0oracle", "b1dynus", "b1vlm", "b1oracle"]
    # rows of an older folder, without those places: by name
    old = [{k: v for k, v in r.items() if not k.endswith("_index")} for r in rows]
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in old))
    assert [r["id"] for r in finished_rows(tmp_path / "old")][:3] == ["a0dynus", "a0oracle", "a0vlm"]
    # with the specs: in their order
    specs = expand_suite(parse_suite(TINY))
    run_rows = [{"id": s.id, "suite": s.suite} for s in specs]
    (tmp_path / "specs").mkdir()
    (tmp_path / "specs" / RESULTS_FILE).write_text("".join(json.dumps(r) + "\n" for r in reversed(run_rows)))
    assert [r["id"] for r in finished_rows(tmp_path / "specs", specs)] == [s.id for s in specs]
