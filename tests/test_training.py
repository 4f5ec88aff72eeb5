"""Training the learned subgoal model: labels, floor plans, collection, fitting."""

from __future__ import annotations

import heapq
import json
import math

import numpy as np
import pytest
from PIL import Image

from vlmnav.candidates.view import build_planning_view
from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import passable_cells
from vlmnav.training.collect import EpisodeJob, pack_records, run_job
from vlmnav.training.floorplans import (
    VALIDATION_EVERY,
    FloorPlan,
    choose_plans,
    load_plan,
    plan_split,
    read_index,
)
from vlmnav.training.labels import subgoal_labels


def dijkstra(mask: np.ndarray, sources: dict[tuple[int, int], float]) -> dict[tuple[int, int], float]:
    """Plain Dijkstra over the 8-neighbours of ``mask`` cells, a diagonal step only when both
    cells beside it are in ``mask`` (the corner rule), written apart from vlmnav's."""
    dist = dict(sources)
    heap = [(d, c) for c, d in sources.items()]
    heapq.heapify(heap)
    nx, ny = mask.shape
    while heap:
        d, (x, y) = heapq.heappop(heap)
        if d > dist.get((x, y), math.inf):
            continue
        for dx in (-1, 0, 1):
            for dy in (-1, 0, 1):
                if not (dx or dy):
                    continue
                u, v = x + dx, y + dy
                if not (0 <= u < nx and 0 <= v < ny and mask[u, v]):
                    continue
                if dx and dy and not (mask[x + dx, y] and mask[x, y + dy]):
                    continue
                nd = d + (math.sqrt(2) if dx and dy else 1.0)
                if nd < dist.get((u, v), math.inf):
                    dist[(u, v)] = nd
                    heapq.heappush(heap, (nd, (u, v)))
    return dist


def two_ways():
    """A room the robot stands in with two doors: the west door leads round to the goal,
    the east one into a closet. Truth and what the robot has seen (the room only)."""
    t = np.full((120, 80), OCCUPIED, np.uint8)
    t[40:80, 10:40] = FREE              # the room, x 4..8 m, y 1..4 m
    t[30:40, 25:35] = FREE              # west door (x 3..4, 1 m wide), into the corridor
    t[10:30, 10:70] = FREE              # the corridor west, x 1..3 m, up to y 7 m
    t[30:100, 60:70] = FREE             # ... then east along the top, y 6..7 m
    t[80:90, 15:25] = FREE              # east door into the closet
    t[90:110, 15:35] = FREE             # the closet, x 9..11 m
    seen = np.full(t.shape, UNKNOWN, np.uint8)
    seen[39:81, 9:41] = t[39:81, 9:41]  # the room and its walls
    seen[39, 25:35] = seen[80, 15:25] = UNKNOWN  # the doors not seen through yet
    return Grid2D(t, 0.1), Grid2D(seen, 0.1)


def test_labels_match_an_independent_search():
    truth, seen = two_ways()
    goal = (9.55, 6.55)
    view = build_planning_view(seen, (6.0, 2.5), goal)
    passable = passable_cells(truth, 0.3)
    field = GridGraph(passable).distances([truth.world_to_cell(goal)]) * 0.1
    labels = subgoal_labels(view, truth, passable, field)
    assert labels is not None and len(view.candidates) >= 2
    beyond = passable & ~view.passable
    goal_cell = truth.world_to_cell(goal)
    from_goal = dijkstra(beyond, {goal_cell: 0.0})
    for i, c in enumerate(view.candidates):
        # where it leads in: the cells beyond within 0.5 m of it, each that far from it
        entries = {
            (x, y): math.hypot(x - c.cell[0], y - c.cell[1])
            for x in range(beyond.shape[0]) for y in range(beyond.shape[1])
            if beyond[x, y] and math.hypot(x - c.cell[0], y - c.cell[1]) <= 5.0
        }
        on = min((d + from_goal.get(e, math.inf) for e, d in entries.items()), default=math.inf) * 0.1
        assert labels.success[i] == math.isfinite(on)
        if math.isfinite(on):
            assert labels.success_m[i] == pytest.approx(on, abs=1e-6)
            assert labels.explore_m[i] == 0.0
        else:
            depth = max(dijkstra(beyond, entries).values(), default=0.0) * 0.1
            assert labels.explore_m[i] == pytest.approx(2 * depth, abs=1e-6)
    west = min(range(len(view.candidates)), key=lambda i: view.candidates[i].world[0])
    east = max(range(len(view.candidates)), key=lambda i: view.candidates[i].world[0])
    assert labels.success[west] and not labels.success[east]
    # the oracle's number: the known way to the candidate, then the true way on
    assert labels.true_route_m[west] < labels.true_route_m[east]


def test_no_labels_when_the_goal_is_in_known_space():
    truth, seen = two_ways()
    view = build_planning_view(seen, (6.0, 2.5), (9.55, 6.55))
    passable = passable_cells(truth, 0.3)
    # a goal in the room the robot knows: nothing lies beyond to label
    field = GridGraph(passable).distances([truth.world_to_cell((5.0, 3.0))]) * 0.1
    view_in = build_planning_view(seen, (6.0, 2.5), (5.0, 3.0))
    assert subgoal_labels(view_in, truth, passable, field) is None
    with pytest.raises(MapError, match="truth's geometry"):
        subgoal_labels(view, Grid2D(truth.states[:100], 0.1), passable[:100], field[:100])


# -- floor plans ---------------------------------------------------------------------------


def write_corpus(root, plans: dict[str, np.ndarray]):
    lines = ["id\twidth_px\theight_px\tfree_cells\tfile"]
    for pid, floor in plans.items():
        rel = f"png/{pid[:2]}/{pid}.png"
        (root / rel).parent.mkdir(parents=True, exist_ok=True)
        Image.fromarray(floor).convert("1").save(root / rel)
        lines.append(f"{pid}\t{floor.shape[1]}\t{floor.shape[0]}\t{int(floor.astype(bool).sum())}\t{rel}")
    (root / "index.tsv").write_text("\n".join(lines) + "\n")


def test_a_plan_loads_with_row_0_at_the_top(tmp_path):
    floor = np.zeros((20, 30), np.uint8)
    floor[1:19, 1:29] = 255
    floor[1:5, 1:10] = 0  # a block in the top-left corner (max y, min x)
    write_corpus(tmp_path, {"ab12": floor})
    plans = read_index(tmp_path)
    assert plans == [FloorPlan("ab12", 30, 20, int((floor > 0).sum()), "png/ab/ab12.png")]
    grid = load_plan(tmp_path, plans[0])
    assert grid.shape == (30, 20) and grid.resolution == 0.05
    assert grid.states[3, 17] == OCCUPIED and grid.states[3, 2] == FREE  # top-left is high y
    assert grid.states[0, 10] == OCCUPIED


def test_the_split_is_by_id_and_a_twentieth_is_validation():
    ids = [f"{i:032x}" for i in range(4000)]
    share = np.mean([plan_split(i) == "validation" for i in ids])
    assert abs(share - 1 / VALIDATION_EVERY) < 0.015
    assert [plan_split(i) for i in ids[:50]] == [plan_split(i) for i in ids[:50]]
    plans = [FloorPlan(i, 10, 10, 40000, "x") for i in ids[:400]]
    chosen = choose_plans(plans, "validation", 5, 50.0, seed=3)
    assert len(chosen) == 5 and all(plan_split(p.id) == "validation" for p in chosen)
    assert chosen == choose_plans(plans, "validation", 5, 50.0, seed=3)


def test_a_missing_index_is_named(tmp_path):
    with pytest.raises(MapError, match="index.tsv"):
        read_index(tmp_path)


# -- collection and fitting ------------------------------------------------------------------


@pytest.fixture(scope="module")
def episode_file(tmp_path_factory):
    out = tmp_path_factory.mktemp("collect") / "ep.npz"
    job = EpisodeJob(world="procedural-house:3:16x12", seed=1, behaviour="structural", epsilon=0.2,
                     out=str(out), distances_m=(8.0, 6.0))
    return run_job(job), out


def test_a_collection_episode_writes_its_decisions_whole(episode_file):
    summary, out = episode_file
    assert summary["decisions"] > 0 and out.exists() and not out.with_name(out.name + ".tmp.npz").exists()
    with np.load(out) as d:
        n = len(d["scalars"])
        assert d["local"].shape == (n, 3, 48, 48) and d["wide"].shape == (n, 3, 24, 24)
        assert len(d["between_m"]) == summary["decisions"] == len(d["structural_pick"])
        assert d["decision"].min() == 0 and d["decision"].max() == summary["decisions"] - 1
        assert np.all(np.diff(d["decision"]) >= 0)
        # every decision's true routes: one candidate is the fastest, with a finite way
        assert np.isfinite(d["true_route_m"]).any()
        ok = d["success"]
        assert (np.isfinite(d["success_m"][ok])).all() and np.isinf(d["success_m"][~ok]).all()
        assert (d["explore_m"] >= 0).all()
        assert json.loads(str(d["summary"]))["behaviour"] == "structural"


def test_pack_records_of_no_decisions_is_empty():
    assert pack_records([], 8) == {}


def test_fitting_lowers_the_loss_and_gives_a_model_numpy_runs(episode_file, tmp_path):
    pytest.importorskip("torch")
    from vlmnav.scoring.learned.inputs import InputSpec
    from vlmnav.scoring.learned.network import SubgoalModel
    from vlmnav.training.fit import DEFAULT_LAYERS, evaluate, fit_network, load_dataset

    _, out = episode_file
    data = load_dataset([out])
    losses = []
    weights = fit_network(data, InputSpec(), DEFAULT_LAYERS, epochs=4, lr=3e-3, log=lambda s: losses.append(float(s.split()[-1])))
    assert losses[-1] < losses[0]
    model = SubgoalModel(InputSpec(), DEFAULT_LAYERS, weights, 2.0)
    card = evaluate(model, data)
    assert card["candidates"] == len(data) and 0.0 <= card["p_success"]["auc"] <= 1.0
