"""The range sensor and the robot's belief map."""

import numpy as np
import pytest

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import load_map
from vlmnav.maps.visibility import observe_3d, visible_cells_2d
from vlmnav.perception.projection import flatten_band
from vlmnav.settings import SensorSettings, Settings
from vlmnav.sim.sensor import BeliefMap, Observation, RangeSensor
from vlmnav.sim.worlds import optimal_path, world_from_map


@pytest.fixture(scope="module")
def willow_2d():
    return load_map("willow-2d")


def _poses_along(path_xy: np.ndarray, step_m: float) -> np.ndarray:
    seg = np.hypot(*np.diff(path_xy, axis=0).T)
    s = np.concatenate([[0.0], np.cumsum(seg)])
    q = np.arange(0.0, s[-1], step_m)
    return np.stack([np.interp(q, s, path_xy[:, 0]), np.interp(q, s, path_xy[:, 1])], axis=1)


@pytest.fixture(scope="module")
def willow_route(willow_2d):
    world = world_from_map("willow-2d", willow_2d, Settings())
    path, _ = optimal_path(world, (30.0, 10.0), (36.0, 42.0))
    return _poses_along(path, 1.0)


def _los_union(grid: Grid2D, poses, n_rays: int, range_m: float) -> np.ndarray:
    blocking = grid.states != FREE
    union = np.zeros(grid.shape, bool)
    for x, y in poses:
        origin = ((x - grid.origin[0]) / grid.resolution, (y - grid.origin[1]) / grid.resolution)
        union |= visible_cells_2d(blocking, origin, range_m / grid.resolution, n_rays)
    return union


def test_noise_free_belief_is_the_truth_on_exactly_the_cells_seen(willow_2d, willow_route):
    sensor = RangeSensor(SensorSettings(), seed=0)
    belief = BeliefMap(willow_2d)
    for pose in willow_route:
        belief.update(sensor.scan(willow_2d, pose))
    union = _los_union(willow_2d, willow_route, 720, 10.0)
    known = belief.known
    assert (known == union).all()
    assert (belief.grid.states[known] == willow_2d.states[known]).all()
    assert belief.scans == len(willow_route)


def test_noisy_belief_never_holds_a_cell_the_sensor_could_not_have_seen(willow_2d, willow_route):
    settings = SensorSettings(range_noise_m=0.1, dropout=0.3)
    sensor = RangeSensor(settings, seed=3)
    belief = BeliefMap(willow_2d)
    for pose in willow_route:
        belief.update(sensor.scan(willow_2d, pose))
    union = _los_union(willow_2d, willow_route, 720, 10.0)
    known = belief.known
    assert not (known & ~union).any()
    assert known.sum() > 0.8 * union.sum()  # 30 % dropout over many scans still covers most
    # Short returns put obstacles in front of walls (thicker walls), never free cells in walls:
    # a wall cell can only be seen as a return, and returns never land behind it.
    wrong_free = (belief.grid.states == FREE) & (willow_2d.states == OCCUPIED)
    assert not wrong_free.any()
    assert ((belief.grid.states == OCCUPIED) & (willow_2d.states == FREE)).any()


def test_belief_in_3d_never_holds_a_voxel_the_lidar_could_not_have_seen():
    truth = load_map("willow")
    settings = SensorSettings(rays=360, rings=16, range_noise_m=0.05, dropout=0.1)
    sensor = RangeSensor(settings, seed=1)
    belief = BeliefMap(truth)
    union = np.zeros(truth.shape, bool)
    for pose in [(30.0, 10.0), (30.0, 13.0), (31.5, 16.0)]:
        belief.update(sensor.scan(truth, pose))  # 2D pose: LiDAR at settings.height_m = 1.5 m
        seen = observe_3d(truth, (*pose, 1.5), 10.0, 360, 16, (-15.0, 15.0)).states != UNKNOWN
        union |= seen
    assert not (belief.known & ~union).any()
    assert isinstance(belief.grid, VoxelGrid) and belief.grid.shape == truth.shape


def test_incremental_band_map_equals_flattening_the_whole_belief():
    truth = load_map("willow")
    sensor = RangeSensor(SensorSettings(rays=360, rings=16), seed=0)
    belief = BeliefMap(truth)
    belief.update(sensor.scan(truth, (30.0, 10.0)))
    first = belief.band_2d(1.0, 2.0, 0.5)
    for pose in [(30.0, 14.0), (31.0, 18.0)]:
        belief.update(sensor.scan(truth, pose))
    for band in [(1.0, 2.0, 0.5), (1.2, 1.8, 1.0)]:  # a kept band and a new one
        incremental = belief.band_2d(*band)
        whole = flatten_band(belief.grid, *band)
        assert (incremental.states == whole.states).all()
        assert incremental.origin == whole.origin == (-0.6, -5.9)
    assert (belief.band_2d(1.0, 2.0, 0.5).states != first.states).any()
    flat = load_map("willow-2d")
    assert (BeliefMap(flat).band_2d(1.0, 2.0).states == UNKNOWN).all()


def test_same_seed_same_scans_other_seed_other_scans(willow_2d):
    settings = SensorSettings(range_noise_m=0.05, dropout=0.2)
    a = RangeSensor(settings, seed=11).scan(willow_2d, (30.0, 10.0))
    b = RangeSensor(settings, seed=11).scan(willow_2d, (30.0, 10.0))
    c = RangeSensor(settings, seed=12).scan(willow_2d, (30.0, 10.0))
    assert (a.free == b.free).all() and (a.occupied == b.occupied).all()
    assert not ((a.free == c.free).all() and (a.occupied == c.occupied).all())


@pytest.mark.parametrize("name", ["willow", "willow-2d"])
def test_a_noisy_return_is_the_last_step_within_its_measured_range(name):
    # The definition, computed the slow way on the same draws: each return moves to the
    # last step of its ray whose distance is within the measured range (never past the
    # true return), a return in the sensor's own cell is none, then returns drop out.
    truth = load_map(name)
    settings = SensorSettings(range_noise_m=0.1, dropout=0.05)
    res = truth.resolution
    for seed, pose in enumerate([(30.0, 10.0), (20.0, 25.0), (36.0, 40.0)]):
        sensor = RangeSensor(settings, seed=seed)
        cast = sensor.cast(truth, pose)
        noisy = sensor._corrupt(cast, res)
        rng = np.random.default_rng(seed)
        distance = cast.step_distance()
        rays = np.nonzero(cast.hit)
        true_range = distance[(*rays, cast.n_seen[rays] - 1)]
        measured = np.minimum(true_range + rng.normal(0.0, 0.1 / res, true_range.shape), true_range)
        steps = np.arange(cast.n_steps) < cast.n_seen[rays][:, None]
        reached = np.count_nonzero(steps & (distance[rays] <= measured[:, None]), axis=1)
        reached[reached < 2] = 0
        n_seen = cast.n_seen.copy()
        n_seen[rays] = reached
        n_seen[rng.random(n_seen.shape) < 0.05] = 0
        assert (noisy.n_seen == n_seen).all()
        assert (noisy.hit == (cast.hit & (n_seen > 0))).all()
        moved = rays[0].size - np.count_nonzero(noisy.n_seen[rays] == cast.n_seen[rays])
        assert moved > 0.3 * rays[0].size  # half the draws fall short; some stay in the cell


def test_heavy_range_noise_never_reveals_what_is_behind_a_wall():
    s = np.full((60, 20), FREE, np.uint8)
    s[30, :] = OCCUPIED
    truth = Grid2D(s, 0.1)
    sensor = RangeSensor(SensorSettings(range_noise_m=0.5), seed=0)
    belief = BeliefMap(truth)
    for _ in range(20):
        belief.update(sensor.scan(truth, (1.0, 1.0)))
    assert not belief.known[31:].any()
    assert belief.known[:30].any()


def test_dropout_one_sees_nothing_and_noise_free_sensor_sees_the_box():
    s = np.full((9, 9), OCCUPIED, np.uint8)
    s[2:7, 2:7] = FREE  # a 5 x 5 room with walls one cell thick inside solid
    truth = Grid2D(s, 0.1)
    blind = RangeSensor(SensorSettings(dropout=1.0), seed=0).scan(truth, (0.45, 0.45))
    assert not blind.seen_mask().any()
    obs = RangeSensor(seed=0).scan(truth, (0.45, 0.45))
    seen = obs.seen_mask()
    expected = np.zeros((9, 9), bool)
    expected[1:8, 1:8] = True
    for corner in [(1, 1), (1, 7), (7, 1), (7, 7)]:
        expected[corner] = False  # hidden behind the walls they join
    assert (seen == expected).all()
    assert (obs.occupied.sum(), obs.free.sum()) == (20, 25)


def test_belief_counts_passes_against_returns():
    truth = Grid2D(np.full((3, 1), FREE, np.uint8), 1.0)
    belief = BeliefMap(truth)

    def obs(free, occupied):
        return Observation((0.5, 0.5), (0, 0), np.array(free)[:, None], np.array(occupied)[:, None], (3, 1))

    belief.update(obs([True, False, False], [False, True, False]))
    assert belief.grid.states[:, 0].tolist() == [FREE, OCCUPIED, UNKNOWN]
    belief.update(obs([True, True, False], [False, False, False]))  # 1 return, 1 pass: a tie
    assert belief.grid.states[1, 0] == OCCUPIED
    belief.update(obs([True, True, False], [False, False, False]))  # passes win
    assert belief.grid.states[1, 0] == FREE
    with pytest.raises(MapError, match="does not fit"):
        BeliefMap(Grid2D(np.zeros((4, 1), np.uint8), 1.0)).update(obs([True] * 3, [False] * 3))


def test_belief_places_observation_windows_in_the_grid():
    truth = VoxelGrid(np.full((4, 5, 6), FREE, np.uint8), 0.1)
    for offset, shape in [((1, 2, 0), (2, 2, 6)), ((1, 2, 3), (2, 2, 2))]:
        belief = BeliefMap(truth)
        free = np.zeros(shape, bool)
        occupied = np.zeros(shape, bool)
        free[1, 0, 1] = True
        occupied[0, 1, 0] = True
        belief.update(Observation((0.0, 0.0, 0.0), offset, free, occupied, truth.shape))
        states = belief.grid.states
        ox, oy, oz = offset
        assert states[1 + ox, 0 + oy, 1 + oz] == FREE
        assert states[0 + ox, 1 + oy, 0 + oz] == OCCUPIED
        assert (states != UNKNOWN).sum() == 2


def test_pose_handling():
    truth = VoxelGrid(np.full((20, 20, 30), FREE, np.uint8), 0.1)
    sensor = RangeSensor(SensorSettings(height_m=2.2))
    assert sensor.position(truth, (1.0, 1.0)) == (1.0, 1.0, 2.2)
    assert sensor.position(truth, (1.0, 1.0, 0.5)) == (1.0, 1.0, 0.5)
    assert sensor.position(truth.footprint(), (1.0, 1.0, 0.5)) == (1.0, 1.0)
    with pytest.raises(PoseError):
        sensor.position(truth, (1.0,))
    with pytest.raises(PoseError, match="outside the map"):
        sensor.scan(truth, (5.0, 1.0))
