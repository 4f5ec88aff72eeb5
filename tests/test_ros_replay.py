"""``vlmnav ros replay``: a recorded flight re-decided by the same policy, offline."""

import csv
import json
import subprocess
import sys
from functools import partial

import pytest

pytest.importorskip("cyclonedds")
pytest.importorskip("rosbags")

from vlmnav.errors import MapError  # noqa: E402
from vlmnav.ros import messages as m  # noqa: E402
from vlmnav.ros.replay import replay_bag  # noqa: E402
from vlmnav.settings import Settings  # noqa: E402
from vlmnav.sim.episode import EpisodeRun, run_episode  # noqa: E402
from vlmnav.sim.worlds import load_world  # noqa: E402

GOAL = (36.0, 42.0)


class Recording(EpisodeRun):
    """An episode that notes, each cycle, the map and the pose its navigator was given."""

    def __init__(self, *args, cycles, **kwargs):
        super().__init__(*args, **kwargs)
        self.cycles_seen = cycles

    def _high_level_target(self, grid):
        self.cycles_seen.append((grid, self.pos))
        return super()._high_level_target(grid)


def write_bag(bag, cycles, storage="mcap"):
    """A ROS 2 bag of the map and odometry the robot had at each cycle, a second apart."""
    from rosbags.rosbag2 import StoragePlugin, Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS2_HUMBLE)
    plugin = {"sqlite3": StoragePlugin.SQLITE3, "mcap": StoragePlugin.MCAP}[storage]
    with Writer(bag, version=8, storage_plugin=plugin) as writer:
        maps = writer.add_connection("/NX01/map", "nav_msgs/msg/OccupancyGrid", typestore=ts)
        odom = writer.add_connection("/NX01/odom", "nav_msgs/msg/Odometry", typestore=ts)
        for k, (grid, pos) in enumerate(cycles):
            t = (k + 1) * 1_000_000_000
            # the node's own CDR: the bytes a ROS 2 recorder stores
            writer.write(odom, t, m.odometry((*pos, 1.5), stamp_s=t * 1e-9).serialize())
            writer.write(maps, t + 1, m.occupancy_grid(grid, stamp_s=t * 1e-9).serialize())
    return bag


@pytest.fixture(scope="module")
def flight(tmp_path_factory):
    """The paper route flown in the simulator with the offline scorer, its cycles, its bag."""
    settings = Settings()
    cycles: list = []
    result = run_episode(load_world("willow", settings), (30.0, 10.0), GOAL, "offline", settings, seed=0,
                         run_type=partial(Recording, cycles=cycles))
    return write_bag(tmp_path_factory.mktemp("bag") / "flight", cycles), result, cycles


def test_the_replay_makes_the_simulators_decisions(flight, tmp_path):
    bag, result, _ = flight
    out = tmp_path / "replay"
    summary = replay_bag(bag, GOAL, Settings().updated(ros={"namespace": "NX01"}), out)
    assert summary["map_updates"] == result.steps
    decided = [json.loads(line) for line in (out / "decisions.jsonl").read_text().splitlines()]
    assert summary["decisions"] == len(decided) == len(result.decision_log)
    for got, want in zip(decided, result.decision_log, strict=True):
        assert got["navigation"]["trigger"] == want["trigger"]
        assert got["subgoal"]["label"] == want["subgoal"]["label"]
        assert got["subgoal"]["world"] == pytest.approx(want["subgoal"]["world"])
        assert got["navigation"]["robot_xy"] == pytest.approx(want["robot_xy"])
    rows = list(csv.DictReader((out / "timeline.csv").open()))
    assert len(rows) >= summary["map_updates"]
    assert float(rows[-1]["bag_time_s"]) == pytest.approx(result.steps - 1, abs=1e-6)
    figures = sorted((out / "figures").glob("decision-*.png"))
    assert len(figures) == sum(1 for d in decided if d["source"] != "direct")
    assert json.loads((out / "summary.json").read_text()) == summary


def test_the_command_replays_a_bag_and_names_a_missing_topic(flight, tmp_path):
    bag = write_bag(tmp_path / "start", flight[2][:4], storage="sqlite3")  # its first cycles
    r = subprocess.run([sys.executable, "-m", "vlmnav", "ros", "replay", str(bag), "--goal", "36", "42",
                        "--namespace", "NX01", "--out", str(tmp_path / "o")], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("4 map updates, 4 decisions") and (tmp_path / "o" / "decisions.jsonl").is_file()
    with pytest.raises(MapError, match="has no /robot/map, /robot/odom; its topics: /NX01/map"):
        replay_bag(bag, GOAL, Settings().updated(ros={"namespace": "robot"}), tmp_path / "x")
    r = subprocess.run([sys.executable, "-m", "vlmnav", "ros", "replay", str(tmp_path / "nothing"),
                        "--goal", "1", "2", "--out", str(tmp_path / "y")], capture_output=True, text=True)
    assert r.returncode == 2 and "does not exist" in r.stderr
