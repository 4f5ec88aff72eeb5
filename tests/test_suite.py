"""Suite files: parsing, validation, expansion into episodes, seeds and ids."""

from __future__ import annotations

import shutil
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import pytest

from vlmnav.bench.suite import (
    builtin_suites,
    expand_suite,
    load_suite,
    parse_suite,
    stable_int,
)
from vlmnav.errors import ConfigError
from vlmnav.settings import Settings

HOUSE = """
name: house
trials: 3
worlds:
  - map: aws_small_house
    pairs:
      - {start: [-6.0, -3.0], goal: [6.0, -3.0], name: across}
      - {start: [-5.0, 0.0], goal: [0.0, 0.0]}
planners: [dynus, default]
"""


def test_builtin_suites_listed_and_valid():
    assert builtin_suites() == ["dev-maps", "paper", "procedural", "willow-routes"]
    for name in builtin_suites():
        assert load_suite(name).name == name


def test_paper_suite_is_the_paper_experiment():
    suite = load_suite("paper")
    specs = expand_suite(suite)
    # 1 route x 2 planners x 15 trials
    assert len(specs) == 30
    assert {s.world for s in specs} == {"willow"}
    assert {(s.start, s.goal) for s in specs} == {((30.0, 10.0), (36.0, 42.0))}
    assert [s.planner_name for s in specs].count("dynus") == 15
    # no model configured: "default" is the offline scorer
    assert [s.planner_name for s in specs].count("offline") == 15
    # trials spread: jitter and sensor noise are on
    settings = specs[0].settings_model()
    assert settings.sim.start_jitter_m > 0 and settings.sensor.range_noise_m > 0


def test_willow_routes_are_the_readme_starts():
    readme = (files("vlmnav") / "data" / "maps" / "willow_garage_office3d" / "README.md").read_text()
    specs = expand_suite(load_suite("willow-routes"))
    starts = sorted({s.start for s in specs})
    # the table of starts in the README: (30, 10), (13, 2.5), (8, 2), (8, 1), (8, 0)
    assert starts == [(8.0, 0.0), (8.0, 1.0), (8.0, 2.0), (13.0, 2.5), (30.0, 10.0)]
    for x, y in starts:
        assert f"({x:g}, {y:g})" in readme.replace(".0,", ",").replace(".0)", ")")
    assert {s.goal for s in specs} == {(36.0, 42.0)}


def test_dev_maps_suite_covers_every_dev_map():
    index = (files("vlmnav") / "data" / "maps" / "dev" / "index.json").read_text()
    import json

    names = {m["name"] for m in json.loads(index)}
    suite = load_suite("dev-maps")
    assert {w.label for w in suite.worlds} == names
    assert len(names) == 17
    assert suite.sample.min_detour_ratio > 1


SAMPLED_TWO_WORLDS = """
name: two
worlds:
  - {name: a, procedural: {seed: 3, width_m: 24, height_m: 16}, sample: {count: 1, seed: 0}}
  - {name: b, procedural: {seed: 4, width_m: 24, height_m: 16}, sample: {count: 1, seed: 0}}
planners: [dynus]
"""


def test_expansion_order_seeds_and_labels():
    specs = expand_suite(parse_suite(HOUSE))
    assert len(specs) == 2 * 2 * 3
    # world, pair, planner, trial
    assert [(s.pair, s.planner, s.trial) for s in specs[:6]] == [
        (0, "dynus", 0), (0, "dynus", 1), (0, "dynus", 2),
        (0, "default", 0), (0, "default", 1), (0, "default", 2),
    ]
    assert specs[0].pair_name == "across" and specs[6].pair_name == "aws_small_house#1"
    # common random numbers: same trial, same seed for both planners; trials and pairs differ
    by = {(s.pair, s.planner, s.trial): s.seed for s in specs}
    assert by[(0, "dynus", 1)] == by[(0, "default", 1)]
    assert len({by[(p, "dynus", t)] for p in (0, 1) for t in range(3)}) == 6
    assert len({s.id for s in specs}) == len(specs)


def test_expansion_reports_each_world_before_its_pairs_are_checked():
    suite = parse_suite(SAMPLED_TWO_WORLDS)
    seen = []
    specs = expand_suite(suite, on_world=lambda index, world: seen.append((index, world.label)))
    assert seen == [(0, "a"), (1, "b")]
    assert specs == expand_suite(suite)


def test_ids_and_seeds_are_stable_across_processes():
    # Python's str hash changes per process; ids and seeds must not.
    code = (
        "from vlmnav.bench.suite import expand_suite, parse_suite\n"
        f"print([(s.id, s.seed) for s in expand_suite(parse_suite({HOUSE!r}))])"
    )
    outs = {
        subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True,
                       env={"PYTHONHASHSEED": str(h), "PATH": "/usr/bin:/bin"}).stdout
        for h in (1, 2)
    }
    assert len(outs) == 1
    assert outs.pop().strip() == str([(s.id, s.seed) for s in expand_suite(parse_suite(HOUSE))])


def test_stable_int_is_sha256_based():
    # sha256(json.dumps([1, "a"])) = sha256(b'[1, "a"]'), first 4 bytes big-endian
    import hashlib

    expected = int.from_bytes(hashlib.sha256(b'[1, "a"]').digest()[:4], "big")
    assert stable_int(1, "a") == expected


def test_model_override_turns_default_into_vlm_and_keeps_dynus_ids():
    suite = parse_suite(HOUSE)
    offline = expand_suite(suite)
    vlm = expand_suite(suite, overrides={"vlm": {"model": "openai:gpt-4.1"}})
    assert {s.planner_name for s in vlm if s.planner == "default"} == {"vlm"}
    assert vlm[0].settings["vlm"]["model"] == "openai:gpt-4.1"
    dyn_ids = lambda specs: [s.id for s in specs if s.planner == "dynus"]  # noqa: E731
    assert dyn_ids(offline) == dyn_ids(vlm)
    assert [s.id for s in offline if s.planner == "default"] != [s.id for s in vlm if s.planner == "default"]


def test_vlm_without_model_is_an_error():
    suite = parse_suite(HOUSE.replace("[dynus, default]", "[dynus, vlm]"))
    with pytest.raises(ConfigError, match="needs a model"):
        expand_suite(suite)


def test_trial_override_keeps_the_first_trials():
    suite = parse_suite(HOUSE)
    three = expand_suite(suite)
    five = expand_suite(suite, trials=5)
    assert {s.id for s in three} < {s.id for s in five}
    assert len(five) == 2 * 2 * 5


def test_planner_filter():
    suite = parse_suite(HOUSE)
    assert {s.planner for s in expand_suite(suite, planners=["dynus"])} == {"dynus"}
    # each spec keeps its planner's place in the suite, chosen alone or not (for the tables' order)
    assert {(s.planner, s.planner_index) for s in expand_suite(suite)} == {("dynus", 0), ("default", 1)}
    assert {s.planner_index for s in expand_suite(suite, planners=["default"])} == {1}
    assert {s.world_index for s in expand_suite(suite)} == {0}
    with pytest.raises(ConfigError, match="no planner 'oracle'.*dynus, default"):
        expand_suite(suite, planners=["oracle"])


def test_settings_layers_apply_in_order():
    suite = parse_suite("""
name: layers
settings: {sim: {max_steps: 100, start_jitter_m: 0.2}}
budgets: {max_steps: 200}
worlds:
  - map: aws_small_house
    settings: {sim: {start_jitter_m: 0.3}}
    pairs: [{start: [-6, -3], goal: [6, -3]}]
planners:
  - dynus
  - {name: offline, label: offline-wide, settings: {offline: {unknown_radius_m: 8.0}}}
""")
    dyn, off = expand_suite(suite)
    assert dyn.settings["sim"]["max_steps"] == 200          # budgets over suite settings
    assert dyn.settings["sim"]["start_jitter_m"] == 0.3     # world over suite
    assert dyn.settings["offline"]["unknown_radius_m"] == Settings().offline.unknown_radius_m  # default
    assert off.settings["offline"]["unknown_radius_m"] == 8.0 and off.planner == "offline-wide"
    assert dyn.seed == off.seed and dyn.id != off.id


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("name: x\nworlds: [aws_small_house]\nplanners: [dynus]", "no 'pairs' or 'sample'"),
        ("name: x\nworlds: [atlantis]\nsample: {count: 1}\nplanners: [dynus]", "bundled maps: willow"),
        ("name: x\nworlds: [{map: nowhere/map.yaml, pairs: [{start: [0, 0], goal: [1, 1]}]}]\nplanners: [dynus]",
         "map file of world 'nowhere' not found"),
        ("name: x\nworlds: [{map: willow, procedural: {seed: 1}, pairs: []}]\nplanners: [dynus]",
         "exactly one of 'map' and 'procedural'"),
        ("name: x\nworlds: [procedural-house:three]\nsample: {count: 1}\nplanners: [dynus]",
         "world 'procedural-house:three': bad procedural world 'procedural-house:three': expected"),
        ("name: x\nworlds: [willow]\nsample: {count: 1}\nplanners: [dynus, dynus]", "repeated: \\['dynus'\\]"),
        ("name: x\nworlds: [{map: willow, pairs: [{start: [30, 10], goal: [36, 42], name: r},"
         " {start: [30, 10], goal: [31, 42], name: r}]}]\nplanners: [dynus]", "pair names must differ, repeated: \\['r'\\]"),
        ("name: x\nworlds: [willow]\nsample: {count: 1}\nplanners: [{name: dynus, settings: {sim: {max_steps: 0}}}]",
         "settings of planner 'dynus'.*max_steps"),
        ("name: x\nworlds: [willow]\nsample: {count: 1}\nplanners: [dynus]\nsettings: {simulation: {a: 1}}",
         "unknown settings section 'simulation'"),
        ("name: x\nworlds: [willow]\nsample: {count: 1}\nplanners: [dynus]\ntrails: 3", "trails: Extra inputs"),
        ("name: x\nworlds: [{map: willow, pairs: [{start: [1, 2, 3], goal: [1, 1]}]}]\nplanners: [dynus]",
         "start"),
        ("name: a b\nworlds: [willow]\nsample: {count: 1}\nplanners: [dynus]", "name: String should match"),
        ("- not a mapping", "must be a mapping"),
        ("name: [unclosed", "cannot parse"),
    ],
)
def test_bad_suites_name_the_problem(text, message):
    with pytest.raises(ConfigError, match=message):
        parse_suite(text)


def test_map_paths_are_relative_to_the_suite_file(tmp_path: Path):
    house = files("vlmnav") / "data" / "maps" / "dev" / "aws_small_house"
    target = tmp_path / "maps" / "house"
    target.mkdir(parents=True)
    for name in ("map.yaml", "map.png"):
        shutil.copy(str(house / name), target / name)
    suite_file = tmp_path / "suites" / "mine.yaml"
    suite_file.parent.mkdir()
    suite_file.write_text(
        "name: mine\nworlds:\n  - map: ../maps/house/map.yaml\n    pairs: [{start: [-6, -3], goal: [6, -3]}]\n"
        "planners: [dynus]\n"
    )
    (spec,) = expand_suite(load_suite(suite_file))
    assert spec.world == "house"  # the folder of a map.yaml names the building
    assert spec.world_spec == str((target / "map.yaml").resolve())


def test_load_suite_unknown_name():
    with pytest.raises(ConfigError, match="built-in suites: dev-maps, paper, procedural, willow-routes"):
        load_suite("papers")


def test_procedural_world_keys_and_spec():
    suite = parse_suite("""
name: p
worlds:
  - {procedural: {seed: 4}, pairs: [{start: [2, 17], goal: [28.5, 13]}]}
  - {procedural: {seed: 4, width_m: 30}, pairs: [{start: [2, 17], goal: [28.5, 13]}]}
planners: [dynus]
""")
    a, b = expand_suite(suite)
    # the names vlmnav.sim.worlds.load_world takes
    assert (a.world_spec, b.world_spec) == ("procedural:4", "procedural:4:30x30")
    assert a.seed != b.seed
    # a procedural house is named as load_world names it
    (house,) = expand_suite(parse_suite(
        "name: h\nworlds: [{map: 'procedural-house:3:24x16', pairs: [{start: [1, 1], goal: [5, 5]}]}]\n"
        "planners: [dynus]"
    ))
    assert house.world_spec == "procedural-house:3:24x16"
    with pytest.raises(ConfigError, match="width_m: Input should be greater than or equal to 12"):
        parse_suite("name: p\nworlds: [{procedural: {seed: 1, width_m: 5}}]\nsample: {count: 1}\nplanners: [dynus]")


def test_sampled_pairs_are_seeded_and_meet_the_rule():
    from vlmnav.sim.worlds import load_world, optimal_path

    text = """
name: sampled
seed: 5
sample: {count: 2, seed: 1, min_geodesic_m: 12, min_detour_ratio: 1.3}
worlds:
  - {procedural: {seed: 2, width_m: 24, height_m: 16}}
  - {procedural: {seed: 3, width_m: 24, height_m: 16}, pairs: [{start: [1, 4.5], goal: [2, 5]}]}
planners: [dynus]
"""
    specs = expand_suite(parse_suite(text))
    assert specs == expand_suite(parse_suite(text))  # the same pairs every time
    sampled = [s for s in specs if s.world == "procedural:2:24x16"]
    explicit = [s for s in specs if s.world == "procedural:3:24x16"]
    # a world with explicit pairs does not get the suite's rule
    assert len(sampled) == 2 and len(explicit) == 1
    world = load_world("procedural:2:24x16", Settings())
    for s in sampled:
        _, geodesic = optimal_path(world, s.start, s.goal)
        straight = ((s.start[0] - s.goal[0]) ** 2 + (s.start[1] - s.goal[1]) ** 2) ** 0.5
        # the optimal path runs between cell centres; the sampler's geodesic too
        assert geodesic >= 12 - 1e-6 and geodesic >= 1.3 * straight - 1e-6
    # another suite seed draws other pairs
    other = expand_suite(parse_suite(text.replace("seed: 5", "seed: 6")))
    assert {(s.start, s.goal) for s in other if s.world == "procedural:2:24x16"} != {
        (s.start, s.goal) for s in sampled
    }


def test_an_impossible_sample_rule_names_the_world():
    text = "name: s\nsample: {count: 1, min_geodesic_m: 500}\nworlds: [aws_small_house]\nplanners: [dynus]"
    with pytest.raises(ConfigError, match="world 'aws_small_house': no start/goal pair .* relax its 'sample' rule"):
        expand_suite(parse_suite(text))


def test_builtin_name_wins_over_a_folder_of_that_name(tmp_path, monkeypatch):
    from vlmnav.bench.suite import load_suite

    (tmp_path / "paper").mkdir()  # e.g. the results folder of an earlier `vlmnav bench paper`
    monkeypatch.chdir(tmp_path)
    assert load_suite("paper").name == "paper"


@pytest.mark.parametrize(
    ("pair", "message"),
    [
        ("{name: far, start: [100, 0], goal: [0, 0]}", "pair 'far': start \\(100, 0\\) is outside the map"),
        ("{start: [0, 0], goal: [-9.5, 5.7]}", "pair 'aws_small_house#0': goal \\(-9.5, 5.7\\) is on an unknown"),
        ("{start: [0, 0], goal: [-9, -5.5]}", "goal \\(-9, -5.5\\) is closer than the robot radius"),
    ],
)
def test_an_explicit_pair_the_robot_cannot_stand_on_stops_the_suite_before_it_runs(pair, message):
    suite = parse_suite(f"name: x\nworlds: [{{map: aws_small_house, pairs: [{pair}]}}]\nplanners: [dynus]")
    with pytest.raises(ConfigError, match=message):
        expand_suite(suite)


@pytest.mark.parametrize(
    ("world", "message"),
    [
        ("procedural:-1:24x16", "the seed must be >= 0"),
        ("procedural:3:2x2", "a procedural office needs at least 12 x 12 m"),
        ("procedural-house:3:6x20", "a procedural house needs at least 8 x 8 m"),
        ("procedural:3:100000x100000", "a procedural office is at most 500 m on a side, got 100000 x 100000 m"),
    ],
)
def test_a_procedural_world_the_generator_refuses_is_a_suite_error(world, message):
    with pytest.raises(ConfigError, match=message):
        parse_suite(f"name: x\nworlds: ['{world}']\nsample: {{count: 1}}\nplanners: [dynus]")


def two_rooms(folder: Path, door_m: float = 0.0) -> Path:
    """A hand-made 10 x 6 m map_server map (0.05 m cells): 0.1 m outer walls and a 0.1 m wall
    at x 5.0-5.1 m between two rooms, with a door ``door_m`` wide centred at y = 3 m (none: 0)."""
    import numpy as np
    from PIL import Image

    image = np.full((120, 200), 254, np.uint8)  # rows run from y = 6 m down to y = 0
    image[:, :2] = image[:, -2:] = image[:2, :] = image[-2:, :] = 0
    image[:, 100:102] = 0
    half = round(door_m / 2 / 0.05)
    image[60 - half : 60 + half, 100:102] = 254
    Image.fromarray(image).save(folder / "rooms.png")
    (folder / "rooms.yaml").write_text(
        "image: rooms.png\nresolution: 0.05\norigin: [0.0, 0.0, 0.0]\nnegate: 0\n"
        "occupied_thresh: 0.65\nfree_thresh: 0.196\n"
    )
    return folder / "rooms.yaml"


def rooms_suite(tmp_path: Path, pair: str, planners: str = "[dynus]", door_m: float = 0.0):
    two_rooms(tmp_path, door_m)
    return parse_suite(
        f"name: rooms\nworlds: [{{map: rooms.yaml, name: rooms, pairs: [{pair}]}}]\nplanners: {planners}\n",
        base_dir=tmp_path,
    )


# the start (0.8, 2) is 0.7 m from the west wall's face: its cell centre (0.825, 2.025) is
# 0.75 m from the centre of the wall's nearest cell, room for the default 0.3 m robot, not for 0.9 m
NEAR_WALL = "{name: near, start: [0.8, 2.0], goal: [3.0, 3.0]}"


def test_a_pair_is_checked_with_the_radius_of_each_planner(tmp_path: Path):
    wide = "[dynus, {name: offline, label: offline-wide, settings: {robot: {radius_m: 0.9}}}]"
    assert len(expand_suite(rooms_suite(tmp_path, NEAR_WALL))) == 1  # fits the default robot
    with pytest.raises(ConfigError, match=r"pair 'near': start \(0.8, 2\) is closer than the robot radius \(0.9 m\)"):
        expand_suite(rooms_suite(tmp_path, NEAR_WALL, wide))
    # the wide planner is checked even when only the others run: the suite is one experiment
    with pytest.raises(ConfigError, match=r"robot radius \(0.9 m\)"):
        expand_suite(rooms_suite(tmp_path, NEAR_WALL, wide), planners=["dynus"])


def test_a_pair_is_checked_with_the_radius_of_the_command_line_settings(tmp_path: Path):
    suite = rooms_suite(tmp_path, NEAR_WALL)
    with pytest.raises(ConfigError, match=r"pair 'near': start \(0.8, 2\) is closer than the robot radius \(0.9 m\)"):
        expand_suite(suite, overrides={"robot": {"radius_m": 0.9}})


def test_a_pair_without_a_path_between_its_ends_stops_the_suite_before_it_runs(tmp_path: Path):
    # (2, 2) and (8, 2) are in the two rooms, and the wall between them has no door
    with pytest.raises(ConfigError, match=r"pair 'across': no path from start to goal for a robot of radius 0.3 m"):
        expand_suite(rooms_suite(tmp_path, "{name: across, start: [2.0, 2.0], goal: [8.0, 2.0]}"))
    # a door 1 m wide lets a 0.3 m robot through (0.6 m across), not a 0.6 m one (1.2 m across)
    across = "{name: across, start: [2.0, 3.0], goal: [8.0, 3.0]}"
    assert len(expand_suite(rooms_suite(tmp_path, across, door_m=1.0))) == 1
    wide = "[dynus, {name: dynus, label: wide, settings: {robot: {radius_m: 0.6}}}]"
    with pytest.raises(ConfigError, match=r"pair 'across': no path from start to goal for a robot of radius 0.6 m"):
        expand_suite(rooms_suite(tmp_path, across, wide, door_m=1.0))


def test_sampled_pairs_fit_the_widest_robot_and_are_the_same_for_every_planner():
    from vlmnav.sim.worlds import load_world, optimal_path

    suite = parse_suite("""
name: wide
sample: {count: 4, seed: 0, min_geodesic_m: 8, min_detour_ratio: 1.2}
worlds: [{procedural: {seed: 3, width_m: 24, height_m: 16}}]
planners: [dynus, {name: dynus, label: wide, settings: {robot: {radius_m: 0.6}}}]
""")
    specs = expand_suite(suite)
    pairs = lambda label: [(s.start, s.goal) for s in specs if s.planner == label]  # noqa: E731
    assert len(pairs("wide")) == 4 and pairs("wide") == pairs("dynus")
    # running one planner alone samples the very same pairs
    assert pairs("dynus") == [(s.start, s.goal) for s in expand_suite(suite, planners=["dynus"])]
    wide = load_world("procedural:3:24x16", Settings().updated(robot={"radius_m": 0.6}))
    for start, goal in pairs("wide"):
        assert optimal_path(wide, start, goal) is not None  # raises PoseError where the robot does not fit
