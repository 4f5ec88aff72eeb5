"""The procedural office generator: real dimensions, connected, walled in, seeded."""

import math

import numpy as np
import pytest
from scipy import ndimage

from vlmnav.errors import ConfigError
from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D
from vlmnav.perception.geodesic import distance_field
from vlmnav.perception.projection import passable_cells
from vlmnav.settings import Settings
from vlmnav.sim.procedural import (
    CORRIDOR_WIDTH_M,
    DOOR_WIDTH_M,
    HALL_WIDTH_M,
    HOUSE_ROOM_M,
    OPENING_WIDTH_M,
    ROOM_DEPTH_M,
    house_layout,
    procedural_house,
    procedural_layout,
    procedural_office,
    sample_start_goal,
)
from vlmnav.sim.worlds import load_world, world_from_map

SEEDS = range(6)
FOUR = ndimage.generate_binary_structure(2, 1)


@pytest.fixture(scope="module", params=SEEDS)
def layout(request):
    return procedural_layout(request.param)


def test_same_seed_same_office_other_seed_other_office():
    a, b, c = procedural_office(4), procedural_office(4), procedural_office(5)
    assert (a.states == b.states).all()
    assert not (a.states == c.states).all()


def test_dimensions_are_realistic(layout):
    res = layout.resolution
    eps = res / 2 + 1e-9  # rounding of metres to cells
    for r in layout.corridors:
        width = min(r.x1 - r.x0, r.y1 - r.y0) * res
        assert CORRIDOR_WIDTH_M[0] - eps <= width <= CORRIDOR_WIDTH_M[1] + eps
    for r in layout.rooms:
        sides = sorted([(r.x1 - r.x0) * res, (r.y1 - r.y0) * res])
        assert 3.0 - eps <= sides[0] and sides[1] <= max(7.0, ROOM_DEPTH_M[1]) + eps
    for d in layout.doors:
        assert DOOR_WIDTH_M[0] - eps <= d.width_cells * res <= DOOR_WIDTH_M[1] + eps
    assert 0.1 - eps <= layout.wall_cells * res <= 0.2 + eps


def test_doors_are_real_gaps_in_walls(layout):
    # In the rendered map a door is a free gap whose two jambs are wall cells.
    states = layout.grid().states
    for d in layout.doors:
        r = d.rect
        assert (states[r.slices] == FREE).all()
        if r.x1 - r.x0 > r.y1 - r.y0:  # a door in a wall running along x
            assert (states[r.x0 - 1, r.y0 : r.y1] == OCCUPIED).all()
            assert (states[r.x1, r.y0 : r.y1] == OCCUPIED).all()
        else:
            assert (states[r.x0 : r.x1, r.y0 - 1] == OCCUPIED).all()
            assert (states[r.x0 : r.x1, r.y1] == OCCUPIED).all()


def assert_connected_walled_in_and_reachable(grid, spaces):
    """One free region, a wall all round, and a robot of 0.3 m radius can stand in every
    one of ``spaces``, all in one region."""
    _, n = ndimage.label(grid.states == FREE, structure=FOUR)
    assert n == 1
    border = np.concatenate([grid.states[0], grid.states[-1], grid.states[:, 0], grid.states[:, -1]])
    assert (border == OCCUPIED).all()
    passable = passable_cells(grid, 0.3)
    labels, _ = ndimage.label(passable, structure=FOUR)
    main = labels[tuple(np.argwhere(passable)[0])]
    for r in spaces:
        assert (labels[r.slices] == main).any()


def test_free_space_is_connected_walled_in_and_every_room_is_reachable(layout):
    assert_connected_walled_in_and_reachable(layout.grid(), layout.rooms)


def test_dead_end_rooms_two_door_rooms_and_corridor_loops(layout):
    doors = np.bincount([d.room for d in layout.doors], minlength=len(layout.rooms))
    assert (doors >= 1).all()
    assert (doors == 1).mean() >= 0.5  # most rooms are dead ends
    # A loop of free space encloses solid that does not touch the outer wall.
    grid = layout.grid()
    solid, n = ndimage.label(grid.states == OCCUPIED, structure=np.ones((3, 3)))
    outer = set(np.unique(np.concatenate([solid[0], solid[-1], solid[:, 0], solid[:, -1]])))
    assert n - len(outer) >= 1


def test_two_door_rooms_exist_across_seeds():
    two = 0
    for seed in SEEDS:
        lay = procedural_layout(seed)
        two += int((np.bincount([d.room for d in lay.doors]) >= 2).sum())
    assert two >= len(SEEDS)


def test_sizes_and_bad_arguments():
    assert procedural_office(1, 20.0, 14.0, 0.05).shape == (400, 280)
    with pytest.raises(ConfigError, match="12 x 12"):
        procedural_office(1, 10.0, 30.0)
    with pytest.raises(ConfigError, match="resolution"):
        procedural_office(1, 30.0, 30.0, 0.5)
    with pytest.raises(ConfigError, match="integer"):
        procedural_office("1")


def test_sample_start_goal_gives_pairs_that_need_a_detour():
    world = load_world("procedural:2", Settings())
    rng = np.random.default_rng(0)
    start, goal = sample_start_goal(world, rng, min_geodesic_m=15.0, min_detour_ratio=1.4)
    grid = world.truth_2d
    s, g = grid.world_to_cell(start), grid.world_to_cell(goal)
    assert world.passable[s] and world.passable[g]
    geodesic = distance_field(world.passable, [s])[g] * grid.resolution
    straight = math.dist(start, goal)
    assert geodesic >= 15.0 and geodesic >= 1.4 * straight
    again = sample_start_goal(world, np.random.default_rng(0), 15.0, 1.4)
    assert again == (start, goal)


def two_rooms_through_a_narrow_gap() -> Grid2D:
    """20 x 8 m at 5 cm: two rooms side by side, the wall between them (x = 10 m) open
    only by a 0.65 m gap at y = 4 m, where a robot of radius 0.3 m fits on this map but
    a 0.2 m local map (DYNUS's) is closed; in each room a wall stub from the south wall up
    to y = 5 m, so that pairs inside one room need a detour."""
    s = np.full((400, 160), OCCUPIED, np.uint8)
    s[4:396, 4:156] = FREE
    s[198:202, :] = OCCUPIED
    s[198:202, 74:87] = FREE  # 13 cells: 0.65 m
    s[98:102, :100] = OCCUPIED
    s[298:302, :100] = OCCUPIED
    return Grid2D(s, 0.05)


def test_sample_start_goal_gives_no_pair_the_local_planner_cannot_reach():
    coarse = Settings().updated(motion={"local_resolution_m": 0.2})
    world = world_from_map("two rooms", two_rooms_through_a_narrow_gap(), coarse)
    crossing = 0
    for seed in range(8):
        start, goal = sample_start_goal(world, np.random.default_rng(seed), min_geodesic_m=6.0, settings=coarse)
        # the gap is the only way between the rooms: every pair stays in one of them
        assert (start[0] < 10.0) == (goal[0] < 10.0), (seed, start, goal)
        start, goal = sample_start_goal(world, np.random.default_rng(seed), min_geodesic_m=6.0)
        crossing += (start[0] < 10.0) != (goal[0] < 10.0)
    # the default local map passes the gap, as the optimum does: pairs cross it
    assert crossing > 0


@pytest.fixture(scope="module", params=SEEDS)
def house(request):
    return house_layout(request.param)


def test_house_dimensions_are_realistic(house):
    res = house.resolution
    eps = res / 2 + 1e-9
    assert house.grid().shape == (200, 150)  # default 20 x 15 m
    for r in house.rooms:
        # a side is only cut when both parts keep HOUSE_ROOM_M[0]; a piece beside the
        # hall may stay uncut up to its whole length
        assert min(r.x1 - r.x0, r.y1 - r.y0) * res >= HOUSE_ROOM_M[0] - eps
    for r in house.corridors:
        assert HALL_WIDTH_M[0] - eps <= min(r.x1 - r.x0, r.y1 - r.y0) * res <= HALL_WIDTH_M[1] + eps
    for d in house.doors:
        width = d.width_cells * res
        door = DOOR_WIDTH_M[0] - eps <= width <= DOOR_WIDTH_M[1] + eps
        assert door or OPENING_WIDTH_M[0] - eps <= width <= OPENING_WIDTH_M[1] + eps
    # rooms and the hall tile the inside without touching: a wall between any two
    spaces = house.rooms + house.corridors
    for i, a in enumerate(spaces):
        for b in spaces[i + 1 :]:
            apart_x = a.x1 + house.wall_cells <= b.x0 or b.x1 + house.wall_cells <= a.x0
            apart_y = a.y1 + house.wall_cells <= b.y0 or b.y1 + house.wall_cells <= a.y0
            assert apart_x or apart_y


def test_house_doors_are_real_gaps_between_two_spaces(house):
    states = house.grid().states
    spaces = house.rooms + house.corridors
    for d in house.doors:
        r = d.rect
        assert (states[r.slices] == FREE).all()
        along_x = r.x1 - r.x0 > r.y1 - r.y0
        jambs = (states[r.x0 - 1, r.y0 : r.y1], states[r.x1, r.y0 : r.y1]) if along_x else (
            states[r.x0 : r.x1, r.y0 - 1], states[r.x0 : r.x1, r.y1])
        assert all((j == OCCUPIED).all() for j in jambs)
        # the door joins exactly the two spaces it names, one on each side
        room = house.rooms[d.room]
        into = house.corridors[0] if d.into == -1 else house.rooms[d.into]
        for space in (room, into):
            g = space.grown(1)
            assert (g.x0 < r.x1 and r.x0 < g.x1) and (g.y0 < r.y1 and r.y0 < g.y1)
    assert len(spaces) >= 4


def test_house_is_connected_and_every_room_reachable(house):
    assert_connected_walled_in_and_reachable(house.grid(), house.rooms + house.corridors)


def test_houses_are_mostly_room_to_room_with_halls_on_some_seeds():
    layouts = [house_layout(s) for s in range(12)]
    doors = [d for lay in layouts for d in lay.doors]
    assert np.mean([d.into >= 0 for d in doors]) > 0.6
    # about one in five is an open-plan passage (where the wall is long enough)
    wide = np.mean([d.width_cells * 0.1 > DOOR_WIDTH_M[1] + 0.05 for d in doors])
    assert 0.08 < wide < 0.3
    halls = sum(len(lay.corridors) for lay in layouts)
    assert 2 <= halls <= 10  # a hall with probability 1/2: 12 seeds give 2..10 all but ~0.6 %
    # the spanning tree joins n spaces with n - 1 doors; extra doors make loops on some seeds
    extra = [len(lay.doors) - (len(lay.rooms) + len(lay.corridors) - 1) for lay in layouts]
    assert min(extra) >= 0 and max(extra) >= 1


def test_house_seeds_and_bad_arguments():
    assert (procedural_house(4).states == procedural_house(4).states).all()
    assert not (procedural_house(4).states == procedural_house(5).states).all()
    assert procedural_house(1, 12.0, 9.0, 0.05).shape == (240, 180)
    with pytest.raises(ConfigError, match="8 x 8"):
        procedural_house(1, 6.0, 30.0)
    with pytest.raises(ConfigError, match="resolution"):
        procedural_house(1, 20.0, 15.0, 0.5)
    with pytest.raises(ConfigError, match="integer"):
        procedural_house(1.5)
