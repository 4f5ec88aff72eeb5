"""The learned subgoal scorer's parts: the ordering search, the numpy network, the inputs, the model file."""

from __future__ import annotations

import itertools
import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.scoring.learned.inputs import SCALAR_NAMES, InputSpec, encode_view, network_input
from vlmnav.scoring.learned.network import (
    SubgoalModel,
    conv3x3,
    forward,
    init_weights,
    load_subgoal_model,
    max_pool2,
    patch2x2,
)
from vlmnav.scoring.learned.ordering import MAX_EXACT, first_subgoal_costs, ordering_cost

DATA = Path(__file__).with_name("data")


# -- the ordering search -------------------------------------------------------------


def _instance(rng, n):
    p = rng.random(n)
    p[rng.random(n) < 0.3] = rng.choice([0.0, 1.0])  # sure ways and dead ends too
    pts = rng.random((n, 2)) * 20
    between = np.hypot(*(pts[:, None] - pts[None]).transpose(2, 0, 1))
    return p, rng.random(n) * 30, rng.random(n) * 20, rng.random(n) * 15, between


@pytest.mark.parametrize("n", [1, 2, 3, 4, 6, 7])
def test_first_subgoal_costs_are_the_best_orderings_by_enumeration(n):
    rng = np.random.default_rng(n)
    for _ in range(10):
        p, s, e, r, b = _instance(rng, n)
        got = first_subgoal_costs(p, s, e, r, b)
        for i in range(n):
            rest = [j for j in range(n) if j != i]
            best = min(ordering_cost((i, *perm), p, s, e, r, b) for perm in itertools.permutations(rest))
            assert got[i] == pytest.approx(best, rel=1e-12, abs=1e-9)


def test_a_sure_way_first_ends_the_ordering():
    # p = 1: nothing after it is ever paid for, however dear
    got = first_subgoal_costs([1.0, 0.5], [10.0, 1.0], [0.0, 1e6], [3.0, 1.0], [[0.0, 1e6], [1e6, 0.0]])
    assert got[0] == pytest.approx(13.0)


def test_more_subgoals_than_the_exact_search_takes_are_ordered_among_the_cheapest():
    rng = np.random.default_rng(5)
    n = MAX_EXACT + 3
    p, s, e, r, b = _instance(rng, n)
    got = first_subgoal_costs(p, s, e, r, b)
    assert got.shape == (n,) and np.isfinite(got).all()
    # each is the cost of a real ordering beginning with it, so no less than the best one's
    exact = first_subgoal_costs(p[:MAX_EXACT], s[:MAX_EXACT], e[:MAX_EXACT], r[:MAX_EXACT], b[:MAX_EXACT, :MAX_EXACT])
    assert exact.shape == (MAX_EXACT,)
    for i in range(n):
        assert got[i] >= r[i] + p[i] * s[i] + (1 - p[i]) * e[i] - 1e-9


# -- the numpy network -----------------------------------------------------------------


def test_conv3x3_is_scipys_correlation_with_zero_padding():
    from scipy.signal import correlate2d

    rng = np.random.default_rng(0)
    x = rng.random((2, 7, 5, 3), dtype=np.float32)
    w = rng.standard_normal((4, 3, 3, 3)).astype(np.float32)
    b = rng.standard_normal(4).astype(np.float32)
    got = conv3x3(x, w, b)
    for n in range(2):
        for o in range(4):
            want = sum(correlate2d(x[n, :, :, c], w[o, c], mode="same") for c in range(3)) + b[o]
            np.testing.assert_allclose(got[n, :, :, o], want, rtol=1e-5, atol=1e-5)


def test_patch2x2_and_pooling_by_hand():
    rng = np.random.default_rng(1)
    x = rng.random((1, 4, 6, 2), dtype=np.float32)
    w = rng.standard_normal((3, 2, 2, 2)).astype(np.float32)
    got = patch2x2(x, w, np.zeros(3, np.float32))
    i, j, o = 1, 2, 2
    want = sum(x[0, 2 * i + a, 2 * j + c, ch] * w[o, ch, a, c] for a in (0, 1) for c in (0, 1) for ch in (0, 1))
    assert got[0, i, j, o] == pytest.approx(want, rel=1e-5)
    pooled = max_pool2(x)
    assert pooled[0, 1, 2, 1] == x[0, 2:4, 4:6, 1].max()


def test_the_numpy_network_gives_pytorchs_outputs():
    # weights, inputs and outputs written by PyTorch (tests/data/make_torch_reference.py)
    sys.path.insert(0, str(DATA))
    try:
        from make_torch_reference import LAYERS
    finally:
        sys.path.remove(str(DATA))
    ref = np.load(DATA / "torch_reference.npz")
    weights = {k[2:]: ref[k] for k in ref.files if k.startswith("w:")}
    out = forward(LAYERS, weights, ref["local"], ref["wide"], ref["scalars"])
    np.testing.assert_allclose(out, ref["out"], rtol=1e-4, atol=1e-4)


# -- the model file ----------------------------------------------------------------------

SMALL = {
    "local": [["patch", 3, 4], ["relu"], ["pool"]],
    "wide": [["patch", 3, 2], ["relu"]],
    "head": [["linear", 4 * 12 * 12 + 2 * 12 * 12 + len(SCALAR_NAMES), 3]],
}


def small_model(temperature_m=1.5) -> SubgoalModel:
    return SubgoalModel(InputSpec(), SMALL, init_weights(SMALL, np.random.default_rng(0)), temperature_m, {"note": "test"})


def test_a_model_file_round_trips(tmp_path):
    model = small_model()
    path = model.save(tmp_path / "m.npz")
    back = load_subgoal_model(path)
    assert back.layers == model.layers and back.temperature_m == 1.5 and back.meta == {"note": "test"}
    x = [np.random.default_rng(2).random(s, dtype=np.float32) for s in ((2, 3, 48, 48), (2, 3, 24, 24), (2, 12))]
    np.testing.assert_array_equal(back.outputs(*x), model.outputs(*x))


def test_bad_model_files_are_named(tmp_path):
    with pytest.raises(ConfigError, match="cannot read the subgoal model .*missing.npz"):
        load_subgoal_model(tmp_path / "missing.npz")
    text = tmp_path / "text.npz"
    text.write_text("not a model")
    with pytest.raises(ConfigError, match="cannot read the subgoal model"):
        load_subgoal_model(text)
    np.savez(tmp_path / "plain.npz", a=np.zeros(3))
    with pytest.raises(ConfigError, match="not a vlmnav subgoal model"):
        load_subgoal_model(tmp_path / "plain.npz")
    model = small_model()
    path = model.save(tmp_path / "m.npz")
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    header = json.loads(str(arrays.pop("__header__")))
    other = dict(header, scalars=["geodesic_m"])
    np.savez(tmp_path / "scalars.npz", __header__=np.array(json.dumps(other)), **arrays)
    with pytest.raises(ConfigError, match="takes the scalars"):
        load_subgoal_model(tmp_path / "scalars.npz")
    arrays["head.0.weight"] = arrays["head.0.weight"][:, :10]
    np.savez(tmp_path / "shape.npz", __header__=np.array(json.dumps(header)), **arrays)
    with pytest.raises(ConfigError, match="is not valid"):
        load_subgoal_model(tmp_path / "shape.npz")


# -- the inputs --------------------------------------------------------------------------


def corridor_with_room(turn: int = 0, mirror: bool = False):
    """A corridor east with a room to the north, seen from its west end; the goal beyond its
    east end. ``turn`` quarter turns counter-clockwise and ``mirror`` (y -> -y) of the whole
    scene, map, robot and goal."""
    s = np.full((320, 320), UNKNOWN, np.uint8)
    s[40:200, 140:160] = FREE
    s[40:200, 139] = s[40:200, 160] = OCCUPIED
    s[40, 139:161] = OCCUPIED
    s[80:120, 161:200] = FREE
    s[79, 160:201] = s[120, 160:201] = s[79:121, 200] = OCCUPIED
    s[95:105, 160] = FREE
    s[100:121, 165:201] = UNKNOWN  # the room's far corner, unseen
    robot, goal = np.array([6.05, 15.05]), np.array([28.05, 15.05])

    def move(xy):
        x, y = xy - 16.0
        if mirror:
            y = -y
        for _ in range(turn):
            x, y = -y, x
        return (round(float(x + 16.0), 6), round(float(y + 16.0), 6))

    if mirror:
        s = s[:, ::-1]
    s = np.rot90(s, turn)
    return Grid2D(np.ascontiguousarray(s), 0.1), move(robot), move(goal)


def _unturn(xy, turn):
    x, y = xy[0] - 16.0, xy[1] - 16.0
    for _ in range(turn):
        x, y = y, -x
    return (x + 16.0, y + 16.0)


def test_the_crops_are_the_same_in_the_goals_frame_whatever_the_heading():
    grid, robot, goal = corridor_with_room()
    view = build_planning_view(grid, robot, goal)
    ref = encode_view(view, np.full(len(view.candidates), 10.0))
    assert len(view.candidates) >= 2
    for turn in (1, 2, 3):
        grid_t, robot_t, goal_t = corridor_with_room(turn)
        view_t = build_planning_view(grid_t, robot_t, goal_t)
        got = encode_view(view_t, np.full(len(view_t.candidates), 10.0))
        assert len(view_t.candidates) == len(view.candidates)
        for j, c in enumerate(view_t.candidates):
            back = _unturn(c.world, turn)
            i = min(range(len(view.candidates)), key=lambda k: math.dist(view.candidates[k].world, back))
            assert math.dist(view.candidates[i].world, back) < 1e-6
            # the map's side, 320 cells, is a multiple of the 0.4 m blocks' 4 cells, so a
            # quarter turn of the map about its centre is a quarter turn of its blocks: the
            # same crops, pixel for pixel
            np.testing.assert_array_equal(got.local[j], ref.local[i])
            np.testing.assert_array_equal(got.wide[j], ref.wide[i])
            np.testing.assert_allclose(got.scalars[j], ref.scalars[i], atol=1e-4)


def test_a_mirrored_scene_gives_mirrored_crops():
    grid, robot, goal = corridor_with_room()
    view = build_planning_view(grid, robot, goal)
    ref = encode_view(view, np.full(len(view.candidates), 10.0))
    grid_m, robot_m, goal_m = corridor_with_room(mirror=True)
    view_m = build_planning_view(grid_m, robot_m, goal_m)
    got = encode_view(view_m, np.full(len(view_m.candidates), 10.0))
    left = SCALAR_NAMES.index("robot_left_m")
    for i, c in enumerate(view.candidates):
        j = min(range(len(view_m.candidates)), key=lambda k: math.dist(
            view_m.candidates[k].world, (c.world[0], 32.0 - c.world[1])))
        np.testing.assert_array_equal(got.local[j], ref.local[i][..., ::-1])
        assert got.scalars[j, left] == pytest.approx(-ref.scalars[i, left], abs=1e-4)


def test_network_input_is_in_range_and_marks_the_blocked_route():
    grid, robot, goal = corridor_with_room()
    view = build_planning_view(grid, robot, goal)
    routes = np.full(len(view.candidates), 12.0)
    routes[0] = np.inf
    x = encode_view(view, routes)
    local, wide, scalars = network_input(x.local, x.wide, x.scalars, InputSpec())
    assert local.dtype == np.float32 and 0.0 <= local.min() and local.max() <= 1.0
    blocked = SCALAR_NAMES.index("route_blocked")
    assert scalars[0, blocked] == 1.0 and scalars[0, SCALAR_NAMES.index("route_m")] == 0.0
    assert (scalars[1:, blocked] == 0.0).all()
