"""The Gymnasium environment vlmnav/SubgoalNav-v0."""

import importlib
import sys
import warnings

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

from gymnasium.utils.env_checker import check_env  # noqa: E402

from vlmnav.errors import BackendError, ConfigError, PoseError  # noqa: E402
from vlmnav.sim import gym_env  # noqa: E402

WORLD = "procedural:3:24x16"


def test_check_env_passes_without_warnings():
    env = gym.make(gym_env.ENV_ID, world=WORLD, render_mode="rgb_array").unwrapped
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # any checker warning fails the test
        check_env(env, skip_render_check=False)


def test_registered_and_made_by_id():
    env = gym.make(gym_env.ENV_ID, world=WORLD)
    obs, info = env.reset(seed=0)
    assert env.observation_space.contains(obs)
    assert env.action_space.n == 8  # settings.candidates.max_candidates
    assert np.array_equal(obs["action_mask"], info["action_mask"])
    env.close()


def test_episode_rewards_sum_to_minus_path_length_plus_bonus():
    env = gym_env.SubgoalNavEnv(world=WORLD, success_bonus=10.0)
    obs, info = env.reset(seed=4)
    total, chosen = 0.0, 0
    while True:
        valid = np.flatnonzero(obs["action_mask"])
        assert len(valid) == len(info["labels"])
        # the first candidate of the view: the labels are C1..Cn then G/P/K
        obs, reward, terminated, truncated, info = env.step(int(valid[0]) if len(valid) else 0)
        total += reward
        chosen += int(info["action_valid"])
        if terminated or truncated:
            break
    episode = env.episode
    assert info["reason"] == episode.reason
    if terminated and episode.success:
        assert total == pytest.approx(-episode.path_length_m + 10.0)
        assert episode.path_length_m >= 0.98 * episode.optimal_length_m
    else:
        assert total == pytest.approx(-episode.path_length_m)
    # every valid action is one logged decision of the agent
    assert chosen == len([d for d in episode.decision_log if d["source"] == "agent"])


def test_same_seed_same_observations_and_rewards():
    def rollout(seed):
        env = gym_env.SubgoalNavEnv(world=WORLD)
        obs, _ = env.reset(seed=seed)
        out = [obs["map"].copy()]
        for _ in range(4):
            obs, reward, terminated, truncated, _ = env.step(0)
            out += [obs["map"].copy(), reward]
            if terminated or truncated:
                break
        return out

    a, b = rollout(9), rollout(9)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))


def test_invalid_action_drives_one_cycle_toward_the_goal():
    env = gym_env.SubgoalNavEnv(world=WORLD)
    obs, info = env.reset(seed=3)  # a start with 2 candidates of 8 actions
    n = len(info["labels"])
    assert n < env.action_space.n, "the test needs a masked action"
    d0 = info["distance_to_goal_m"]
    obs, reward, terminated, truncated, info = env.step(env.action_space.n - 1)
    assert info["action_valid"] is False
    # one cycle: at most one step of 0.5 m driven
    assert -0.5 - 1e-9 <= reward <= 0.0
    assert info["distance_to_goal_m"] <= d0 + 1e-9 or terminated


def test_choosing_straight_on_drives_one_cycle_toward_the_goal():
    env = gym_env.SubgoalNavEnv(world=WORLD)
    obs, info = env.reset(seed=0)
    assert info["labels"] == ["P"], "the test needs a start where straight on is the only choice"
    for _ in range(3):
        obs, reward, terminated, truncated, info = env.step(0)
        assert not (terminated or truncated)
        # straight on holds for one cycle: one step of at most 0.5 m, and it moves
        assert -0.5 - 1e-9 <= reward < 0.0


def test_render_rgb_array_and_fixed_poses():
    sampled = gym_env.SubgoalNavEnv(world=WORLD)
    sampled.reset(seed=0)
    start = sampled.episode.start
    env = gym_env.SubgoalNavEnv(world=WORLD, start=start, goal=None, render_mode="rgb_array")
    env.reset(seed=5)
    frame = env.render()
    assert frame.dtype == np.uint8 and frame.ndim == 3 and frame.shape[2] == 3
    assert env.episode.start == start and env.episode.goal != sampled.episode.goal
    assert gym_env.SubgoalNavEnv(world=WORLD).render() is None  # no render mode: nothing


def test_bad_start_is_a_pose_error():
    env = gym_env.SubgoalNavEnv(world=WORLD)
    with pytest.raises(PoseError):
        env.reset(seed=0, options={"start": (-5.0, -5.0), "goal": (2.0, 2.0)})


@pytest.mark.parametrize("start", ["26", b"12", "ab", {"x": 1, "y": 2}, (1.0,), (1.0, float("nan"))])
def test_a_start_that_is_not_two_numbers_is_a_pose_error_naming_it(start):
    env = gym_env.SubgoalNavEnv(world=WORLD)
    with pytest.raises(PoseError, match="start must be"):
        env.reset(seed=0, options={"start": start, "goal": (2.0, 2.0)})


def test_render_before_reset_names_render():
    env = gym_env.SubgoalNavEnv(world=WORLD, render_mode="rgb_array")
    with pytest.raises(gym.error.ResetNeeded, match=r"before render\(\)"):
        env.render()


def test_the_start_is_jittered_from_the_seed_as_in_run_episode():
    from vlmnav.settings import Settings
    from vlmnav.sim.episode import run_episode

    settings = Settings(sim={"start_jitter_m": 1.0})
    env = gym_env.SubgoalNavEnv(world=WORLD, settings=settings)
    _, info = env.reset(seed=0)
    start, goal = env.episode.start, env.episode.goal
    starts = []
    for seed in range(3):
        _, info = env.reset(seed=seed, options={"start": start, "goal": goal})
        actual = env.episode.start_actual
        assert tuple(info["robot_xy"]) == actual and 0 < np.hypot(*np.subtract(actual, start)) <= 1.0
        starts.append(actual)
    assert len(set(starts)) == 3
    # the same seed, the same start
    env.reset(seed=1, options={"start": start, "goal": goal})
    assert env.episode.start_actual == starts[1]
    # ... the start run_episode draws from that seed
    assert run_episode(env.world, start, goal, "dynus", settings, seed=1).start_actual == starts[1]


def test_missing_gymnasium_is_a_clear_error(monkeypatch):
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # as if it were not installed
    monkeypatch.delitem(sys.modules, "vlmnav.sim.gym_env")
    with pytest.raises(BackendError, match=r"pip install 'vlmnav\[gym\]'"):
        importlib.import_module("vlmnav.sim.gym_env")


def test_the_step_that_ends_an_episode_observes_where_it_ended():
    from vlmnav.candidates.view import build_planning_view

    env = gym_env.SubgoalNavEnv(world="procedural:3:24x16", max_decisions=1)
    first, _ = env.reset(seed=4)
    obs, reward, terminated, truncated, info = env.step(0)
    assert truncated and not terminated and reward < 0  # the robot moved, then the budget ended it
    run = env.unwrapped._run
    fresh = build_planning_view(run.belief.grid, run.pos, run.goal, env.unwrapped.settings)
    assert np.array_equal(obs["map"], fresh.window.image().astype(np.uint8))
    assert obs["robot"].tolist() == list(fresh.robot_rc) and obs["goal"].tolist() == list(fresh.target.map_rc)
    assert not np.array_equal(obs["map"], first["map"])


def test_stepping_an_ended_episode_asks_for_reset():
    env = gym_env.SubgoalNavEnv(world=WORLD)
    obs, _ = env.reset(seed=1)
    total = 0.0
    while True:
        obs, reward, terminated, truncated, info = env.step(int(obs["action_mask"].argmax()))
        total += reward
        if terminated or truncated:
            break
    episode = env.episode
    assert terminated and episode.success and info["reason"] == "goal reached"
    assert total == pytest.approx(10.0 - episode.path_length_m)  # the bonus, paid once
    ended = (episode.reason, episode.path_length_m, episode.travel_time_s, len(episode.decision_log))
    for _ in range(2):  # no second bonus, no second finish: an error that says what to do
        with pytest.raises(gym.error.ResetNeeded, match=r"has ended \(goal reached\); call reset\(\)") as raised:
            env.step(0)
        assert isinstance(raised.value, ConfigError)  # vlmnav's own error class too
    assert (episode.reason, episode.path_length_m, episode.travel_time_s, len(episode.decision_log)) == ended
    # a truncated episode too, and reset() starts the next one
    env = gym_env.SubgoalNavEnv(world=WORLD, max_decisions=1)
    env.reset(seed=4)
    assert env.step(0)[3]
    with pytest.raises(gym.error.ResetNeeded, match="decision budget"):
        env.step(0)
    env.reset(seed=4)
    assert env.step(0)[3]
    with pytest.raises(gym.error.ResetNeeded, match=r"call reset\(\) before step\(\)"):
        gym_env.SubgoalNavEnv(world=WORLD).step(0)  # before the first reset
