"""Worlds: loading, band maps, pose checks and optimal paths on the true map."""

import math

import numpy as np
import pytest

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import load_map
from vlmnav.maps.visibility import shortcut_path
from vlmnav.perception.geodesic import polyline_length
from vlmnav.settings import Settings
from vlmnav.sim.worlds import extrude_2d, load_world, optimal_path, validate_pose, world_from_map


@pytest.fixture(scope="module")
def willow():
    return load_world("willow", Settings())


def test_willow_is_the_3d_office_with_its_band_map_and_attribution(willow):
    assert willow.is_3d and willow.truth.shape == (607, 507, 30)
    # The README's 2D map is the same rule (occupied if any voxel centred in 1.0-2.0 m is).
    band_map = load_map("willow-2d")
    assert (willow.truth_2d.states == band_map.states).all()
    assert willow.truth_2d.origin == band_map.origin == (-0.6, -5.9)
    assert "CC BY 3.0" in willow.license and "Nate Koenig" in willow.source
    assert willow.describe()["kind"] == "3d"


def test_paper_route_optimal_length_is_35_2_m(willow):
    # The Willow README: (30, 10) -> (36, 42), 0.3 m inflation, shortest 2D path 35.49 m
    # (the paper's 35.5 m), measured along the grid path pulled taut, which bends at cell
    # centres. Bending at the corners of the cells the robot fits on, it is 35.20 m.
    path, length = optimal_path(willow, (30.0, 10.0), (36.0, 42.0), 0.3)
    assert length == pytest.approx(35.2, abs=0.05)
    assert tuple(path[0]) == (30.0, 10.0) and tuple(path[-1]) == (36.0, 42.0)
    assert length >= math.dist((30.0, 10.0), (36.0, 42.0))  # 32.56 m straight line
    grid = willow.truth_2d
    s, g = (grid.cell_of(xy) for xy in ((30.0, 10.0), (36.0, 42.0)))
    taut = grid.origin + (shortcut_path(willow.passable, willow.graph.path(s, g)[0]) + 0.5) * grid.resolution
    taut[0], taut[-1] = (30.0, 10.0), (36.0, 42.0)
    assert polyline_length(taut) == pytest.approx(35.49, abs=0.01)
    assert length < polyline_length(taut) - 0.2
    # No point of it lies inside a cell where the robot does not fit (it may touch one).
    units = (path - grid.origin) / grid.resolution
    for a, b in zip(units[:-1], units[1:], strict=True):
        points = a + np.linspace(0, 1, 2001)[:, None] * (b - a)
        cells = np.floor(points).astype(int)
        inside = ((points - cells) > 1e-9).all(axis=1)
        assert willow.passable[cells[inside, 0], cells[inside, 1]].all()


def test_less_inflation_gives_a_shorter_path(willow):
    # README: 35.25 m with 0.2 m inflation (doorways are wider for a thinner robot).
    _, thin = optimal_path(willow, (30.0, 10.0), (36.0, 42.0), 0.2)
    _, wide = optimal_path(willow, (30.0, 10.0), (36.0, 42.0), 0.3)
    assert thin < wide
    assert thin == pytest.approx(35.25, abs=1.0)


def test_validate_pose_rejects_walls_near_walls_and_outside(willow):
    assert validate_pose(willow, (30.0, 10.0), "start") == willow.truth_2d.world_to_cell((30.0, 10.0))
    grid = willow.truth_2d
    wall = np.argwhere(grid.states == OCCUPIED)[0]
    wall_xy = grid.cell_to_world(tuple(wall))
    with pytest.raises(PoseError, match="inside a wall"):
        validate_pose(willow, wall_xy, "goal")
    # A free cell within 0.3 m of a wall: the robot does not fit.
    near = np.argwhere((grid.states == FREE) & ~willow.passable)[0]
    with pytest.raises(PoseError, match="robot radius"):
        validate_pose(willow, grid.cell_to_world(tuple(near)), "start")
    with pytest.raises(PoseError, match="outside the map"):
        validate_pose(willow, (100.0, 10.0), "goal")
    with pytest.raises(PoseError, match="start"):
        optimal_path(willow, (100.0, 10.0), (36.0, 42.0))


def test_unreachable_goal_gives_none():
    s = np.full((40, 20), OCCUPIED, np.uint8)
    s[1:19, 1:19] = FREE
    s[21:39, 1:19] = FREE  # two rooms, wall x 19..20 between them, no door
    world = world_from_map("two rooms", Grid2D(s, 0.1), Settings())
    assert optimal_path(world, (1.0, 1.0), (3.0, 1.0)) is None
    path, length = optimal_path(world, (0.5, 0.5), (1.5, 1.5))
    assert length == pytest.approx(math.sqrt(2), abs=1e-9)  # straight diagonal, pulled taut


def test_extrusion_keeps_the_map_in_every_layer_and_its_band_map():
    s = np.array([[FREE, OCCUPIED, UNKNOWN]], np.uint8)
    grid = Grid2D(s, 0.1, (2.0, -1.0))
    vox = extrude_2d(grid, 3.0)
    assert vox.shape == (1, 3, 30) and vox.origin == (2.0, -1.0, 0.0)
    assert (vox.states == s[:, :, None]).all()
    with pytest.raises(MapError, match="height"):
        extrude_2d(grid, 0.0)
    settings = Settings().updated(sim={"extrude_height_m": 3.0})
    world = world_from_map("extruded", load_map("aws_small_house"), settings)
    assert isinstance(world.truth, VoxelGrid) and world.truth.shape[2] == 60  # 3 m at 0.05 m
    assert (world.truth_2d.states == load_map("aws_small_house").states).all()
    assert "extruded" in world.source


def test_load_world_specs():
    world = load_world("procedural:5:30x20")
    assert world.truth.shape == (300, 200) and world.truth_2d is world.truth
    assert "seed 5" in world.source
    assert (load_world("procedural:5:30x20").truth.states == world.truth.states).all()
    assert load_world("procedural:8").truth.shape == (400, 300)  # default 40 x 30 m
    house = load_world("procedural-house:5")
    assert house.truth.shape == (200, 150) and "house generator, seed 5" in house.source
    assert load_world("procedural-house:5:12x10").truth.shape == (120, 100)
    for bad in ("procedural:x", "procedural:5:30", "procedural:5:5x5", "procedural-house:5:6x6",
                "procedural-hut:5"):
        with pytest.raises(MapError, match="procedural"):
            load_world(bad)
    with pytest.raises(MapError, match="bundled maps"):
        load_world("no-such-building")
    hospital = load_world("aws_hospital")
    assert not hospital.is_3d and "Apache-2.0" in hospital.license


def test_a_map_file_whose_name_starts_with_procedural_is_a_map_file(tmp_path, monkeypatch):
    from vlmnav.maps import write_map_yaml

    grid = Grid2D(np.full((40, 30), FREE, np.uint8), 0.1)
    (tmp_path / "procedural").mkdir()
    write_map_yaml(grid, tmp_path / "procedural_office.yaml")
    write_map_yaml(grid, tmp_path / "procedural" / "floor2.yaml")
    monkeypatch.chdir(tmp_path)
    for name in ("procedural_office.yaml", "procedural/floor2.yaml"):
        assert load_world(name).truth.shape == (40, 30)
    with pytest.raises(MapError, match="bad procedural world 'procedural'"):
        load_world("procedural")
