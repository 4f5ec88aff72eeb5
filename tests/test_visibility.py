"""Line of sight: rays walk every cell they cross, walls block, range is a disk."""

import math

import numpy as np
import pytest

from vlmnav.errors import MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import load_map
from vlmnav.maps.visibility import (
    cast_rays_2d,
    dense_ray_count,
    lidar_scan_3d,
    observe_2d,
    observe_3d,
    range_scan_2d,
    segments_clear,
    shortcut_path,
    visible_cells_2d,
)
from vlmnav.perception.geodesic import shortest_path
from vlmnav.perception.projection import flatten_band
from vlmnav.settings import SensorSettings


def test_open_field_sees_exactly_the_disk_of_cell_centres_within_range():
    # Sensor at the centre of cell (20, 20), range 5 cells: the cells (i, j) with
    # (i - 20)^2 + (j - 20)^2 <= 25. Counting lattice points in a radius-5 disk
    # (Gauss circle problem): 1 + 4*5 + 4*(4 + 4 + 4 + 3) ... = 81.
    occupied = np.zeros((41, 41), bool)
    seen = visible_cells_2d(occupied, (20.5, 20.5), 5.0)
    i, j = np.mgrid[:41, :41]
    disk = (i - 20) ** 2 + (j - 20) ** 2 <= 25
    assert int(disk.sum()) == 81
    assert (seen == disk).all()


def test_long_range_open_field_skips_no_cell_with_dense_rays():
    # 10 m at 0.1 m cells: every cell centre within 100 cells is under some ray.
    occupied = np.zeros((221, 221), bool)
    seen = visible_cells_2d(occupied, (110.5, 110.5), 100.0)
    i, j = np.mgrid[:221, :221]
    assert (seen == ((i - 110) ** 2 + (j - 110) ** 2 <= 100**2)).all()
    assert dense_ray_count(100.0) == math.ceil(4 * math.pi * 100)


def test_a_wall_blocks_what_is_behind_it():
    # Sensor at cell (2, 2); wall cells x = 5, y = 0..4 in a 12 x 12 grid.
    occ = np.zeros((12, 12), bool)
    occ[5, 0:5] = True
    seen = visible_cells_2d(occ, (2.5, 2.5), 30.0)
    assert seen[5, 2]  # the wall itself is seen (first cell hit)
    assert not seen[6:, 2].any()  # straight behind it: hidden
    # (11, 10): the line from (2.5, 2.5) to (11.5, 10.5) has slope 8/9 and is at
    # y = 2.5 + 2.5 * 8/9 = 4.72 at x = 5, inside wall cell (5, 4): hidden.
    # Every ray that reaches cell (11, 10) crosses x in [5, 6) below y = 5 too.
    assert not seen[11, 10]
    # (8, 11): slope 9/6, y = 2.5 + 2.5 * 1.5 = 6.25 at x = 5, above the wall: seen.
    assert seen[8, 11]


def test_diagonal_wall_of_corner_touching_cells_does_not_leak():
    # A wall of cells (k, k) touching only at corners: exact traversal never slips
    # between two of them (a ray through their shared vertex is measure zero).
    n = 40
    occ = np.eye(n, dtype=bool)
    seen = visible_cells_2d(occ, (30.5, 5.5), 60.0)  # below the diagonal (x > y)
    i, j = np.mgrid[:n, :n]
    assert not seen[j > i].any()
    assert seen[(i > j)].all()


def test_lidar_does_not_slip_through_a_diagonal_wall_of_corner_touching_voxels():
    # The 2D test's diagonal wall, a voxel thick, extruded to 3 m: the LiDAR's rays may
    # cross it only through shared vertical edges (measure zero), so nothing beyond it
    # is seen at any height. Half-voxel marching alone slipped through at corners.
    n = 60
    s = np.full((n, n, 30), FREE, np.uint8)
    s[np.arange(n), np.arange(n), :] = OCCUPIED
    truth = VoxelGrid(s, 0.1)
    obs = observe_3d(truth, (4.05, 1.05, 1.5), 10.0, 720, 32, (-15.0, 15.0))
    i, j = np.mgrid[:n, :n]
    beyond = obs.states[j > i]  # (cells, layers)
    assert (beyond == UNKNOWN).all()
    # and the near side is seen: the band at the sensor's height, out to the wall
    near = (i > j) & (np.hypot(i + 0.5 - 40.5, j + 0.5 - 10.5) < 60)
    assert (obs.states[near][:, 15] != UNKNOWN).mean() > 0.99


def test_closed_box_sees_exactly_the_box_minus_its_hidden_corners():
    occ = np.zeros((30, 30), bool)
    occ[10, 10:21] = occ[20, 10:21] = occ[10:21, 10] = occ[10:21, 20] = True
    seen = visible_cells_2d(occ, (13.2, 17.7), 100.0)
    box = np.zeros_like(occ)
    box[10:21, 10:21] = True
    for corner in [(10, 10), (10, 20), (20, 10), (20, 20)]:
        box[corner] = False  # reachable only through a wall cell
    assert (seen == box).all()


def test_rays_stop_at_the_first_blocking_cell_and_the_edge_of_the_grid():
    occ = np.zeros((10, 3), bool)
    occ[7, :] = True
    cast = cast_rays_2d(occ, (1.5, 1.5), 50.0, n_rays=64)
    # Every ray's seen prefix is free except possibly its last step, which is the hit.
    window = occ[cast.window].ravel()
    steps = cast.seen_steps()
    returns = cast.return_steps()
    assert not window[cast.cells[steps & ~returns]].any()
    assert window[cast.cells[returns]].all()
    # Rays that do not hit the wall leave the 3-cell-wide grid: no return.
    assert cast.hit.sum() < cast.hit.size
    assert (cast.n_seen >= 1).all()


def test_observe_2d_keeps_true_states_and_unknown_blocks():
    s = np.full((30, 5), FREE, np.uint8)
    s[10, :] = UNKNOWN  # an unmapped band: nothing is seen through it
    s[20, :] = OCCUPIED
    truth = Grid2D(s, 0.1, (-1.0, 2.0))
    obs = observe_2d(truth, (-1.0 + 0.25, 2.25), 10.0)
    assert obs.resolution == 0.1 and obs.origin == (-1.0, 2.0)
    assert (obs.states[:10, 2] == FREE).all()
    assert (obs.states[10:, :] == UNKNOWN).all()  # the unknown cell is "seen" as unknown


def test_willow_2d_scan_sees_the_corridor_not_the_next_room():
    grid = load_map("willow-2d")
    seen = range_scan_2d(grid, (30.0, 10.0), 10.0, 720).seen_mask()
    obs = np.where(seen, grid.states, UNKNOWN)
    assert obs[grid.world_to_cell((30.0, 10.0))] == FREE
    # Nothing farther than 10 m (plus half a cell's diagonal) is seen.
    xs, ys = np.nonzero(seen)
    cx, cy = grid.world_to_cell((30.0, 10.0))
    assert (np.hypot(xs - cx, ys - cy) <= 100 + 1).all()
    # Seen occupied cells are real walls; seen free cells are really free.
    assert (grid.states[seen & (obs == OCCUPIED)] == OCCUPIED).all()
    assert 1000 < seen.sum() < math.pi * 100**2


def test_lidar_window_opening_shows_the_room_behind_only_at_its_height():
    # A wall at x = 30 (voxels) 3 m tall with an opening from 1.4 to 2.6 m (the
    # Willow corridor-side office windows). The LiDAR at 1.5 m sees into the
    # room behind through it, but not the room's band below 1.4 m.
    s = np.full((60, 40, 30), FREE, np.uint8)
    s[30, :, :] = OCCUPIED
    s[30, 10:30, 14:26] = FREE
    truth = VoxelGrid(s, 0.1)
    obs = observe_3d(truth, (1.5, 2.0, 1.5), 10.0, 720, 16, (-15.0, 15.0))
    behind = obs.states[35, 20]  # x 3.5-3.6 m, 2.0-2.1 m from the sensor
    assert behind[15] == FREE  # z 1.5-1.6 m, straight through the opening
    # The lowest ray over the sill (top z = 1.4 m, x 3.0-3.1 m) drops at most
    # 0.1 / 1.6 per metre, so at x = 3.6 m it is at 1.5 - 2.1 * 0.0625 = 1.37 m:
    # layer 13 (1.3-1.4 m) is seen (by the -3 degree ring), layers below are not.
    assert behind[13] == FREE
    assert (behind[:13] == UNKNOWN).all()
    # The true band map calls the wall occupied (1.0-1.4 m is solid) -- what the
    # planner must respect -- while the 3D sensor looked past it.
    band = flatten_band(truth, 1.0, 2.0)
    assert band.states[30, 20] == OCCUPIED


def _band_coverage(rings):
    # An open floor; the LiDAR at 1.5 m; the robot band 1.0-2.0 m is voxel layers 10..19.
    truth = VoxelGrid(np.full((201, 201, 30), FREE, np.uint8), 0.1)
    obs = observe_3d(truth, (10.05, 10.05, 1.5), 10.0, 720, rings, (-15.0, 15.0))
    x = (np.arange(201) - 100) * 0.1
    d = np.hypot(x[:, None], x[None, :])
    return obs.states[:, :, 10:20], flatten_band(obs, 1.0, 2.0, 0.5).states, d


def test_lidar_band_coverage_with_16_rings():
    # 16 rings over -15..15 degrees: 2 degrees apart. The band is inside the field of view
    # from d = 0.5 / tan(15 deg) = 1.87 m, and rings are less than a voxel (0.1 m) apart
    # vertically until d * tan(2 deg) = 0.1, i.e. d = 2.86 m: from 1.9 to 2.8 m every
    # band voxel is observed. flatten_band needs half the band (5 layers): the rings
    # cover that from d = 0.25 / tan(15 deg) = 0.93 m until only the +-1 and +-3 degree
    # rings stay in the band (d > 0.5 / tan(5 deg) = 5.7 m): four layers, too few.
    band, flat, d = _band_coverage(16)
    assert (band[(d >= 1.9) & (d <= 2.8)] == FREE).all()
    assert (flat[(d >= 0.95) & (d <= 5.4)] == FREE).all()
    # (a ray crossing a layer boundary inside a column adds a fifth layer now and then)
    assert np.mean(flat[(d >= 6.0) & (d <= 9.9)] == FREE) < 0.1


def test_lidar_band_coverage_with_the_default_32_rings():
    # 32 rings: 30/31 = 0.968 degrees apart, less than a voxel vertically until
    # d = 0.1 / tan(0.968 deg) = 5.9 m. At 9.9 m the band spans +-atan(0.5 / 9.9) =
    # +-2.9 degrees, which holds the rings at +-0.48, +-1.45 and +-2.42 degrees: six
    # layers, enough: the robot's 2D map is observed free out to the 10 m range.
    assert SensorSettings().rings == 32
    band, flat, d = _band_coverage(32)
    assert (band[(d >= 1.9) & (d <= 5.8)] == FREE).all()
    assert (flat[(d >= 0.95) & (d <= 9.9)] == FREE).all()
    assert not (flat[d < 0.9] == FREE).all()  # right under the sensor the band is out of view


def test_lidar_on_willow_never_sees_through_the_truth():
    truth = load_map("willow")
    cast = lidar_scan_3d(truth, (30.0, 10.0, 1.5), 10.0, 360, 16, (-15.0, 15.0))
    window = truth.states[cast.window].ravel()
    passed = cast.seen_steps() & ~cast.return_steps()
    assert (window[cast.cells[passed]] == FREE).all()
    assert (window[cast.cells[cast.return_steps()]] == OCCUPIED).all()
    assert cast.hit.mean() > 0.5  # indoors most rays end on a wall or the floor


def test_lidar_in_a_grid_of_more_than_64_layers_sees_what_it_sees_in_a_shorter_one():
    # Willow (0.1 m) with free layers added on top, to 6 m (60 layers: one 64-bit word per
    # column) and to 10 m (100 layers: each voxel looked up). From 1.5 m, +-15 degrees over
    # 10 m reach at most 1.5 + 10 sin 15 = 4.1 m, so both must see exactly the same voxels.
    truth = load_map("willow")
    nz = truth.states.shape[2]
    assert nz < 42

    def tall(layers):
        s = np.full((*truth.states.shape[:2], layers), FREE, np.uint8)
        s[:, :, :nz] = truth.states
        return VoxelGrid(s, truth.resolution, truth.origin)

    short, high = tall(60), tall(100)
    a = lidar_scan_3d(short, (30.0, 10.0, 1.5), 10.0, 360, 16, (-15.0, 15.0))
    b = lidar_scan_3d(high, (30.0, 10.0, 1.5), 10.0, 360, 16, (-15.0, 15.0))
    assert (a.n_seen == b.n_seen).all() and (a.hit == b.hit).all() and a.hit.mean() > 0.5
    seen_a = observe_3d(short, (30.0, 10.0, 1.5), 10.0, 360, 16, (-15.0, 15.0)).states
    seen_b = observe_3d(high, (30.0, 10.0, 1.5), 10.0, 360, 16, (-15.0, 15.0)).states
    assert (seen_b[:, :, :60] == seen_a).all() and (seen_b[:, :, 42:] == UNKNOWN).all()
    assert (seen_a == OCCUPIED).sum() > 1000


def test_segments_and_shortcuts_never_cross_walls():
    # An L-shaped corridor: the grid path turns the corner, the shortcut keeps to it.
    free = np.zeros((30, 30), bool)
    free[2:8, 2:28] = True
    free[2:28, 22:28] = True
    found = shortest_path(free, (3, 3), (26, 25))
    assert found is not None
    cells = shortcut_path(free, found[0])
    assert len(cells) < len(found[0])
    for a, b in zip(cells[:-1] + 0.5, cells[1:] + 0.5, strict=True):
        assert segments_clear(free, a, b[None])[0]
    # Straight across the inside corner is blocked.
    assert not segments_clear(free, (3.5, 3.5), np.array([[26.5, 25.5]]))[0]


def test_bad_inputs_raise_clear_errors():
    occ = np.zeros((5, 5), bool)
    with pytest.raises(PoseError, match="outside"):
        visible_cells_2d(occ, (7.0, 1.0), 3.0)
    with pytest.raises(MapError, match="range"):
        visible_cells_2d(occ, (1.0, 1.0), -3.0)
    with pytest.raises(MapError, match="2D"):
        visible_cells_2d(np.zeros((3, 3, 3), bool), (1.0, 1.0), 3.0)
    with pytest.raises(MapError, match="n_rays"):
        visible_cells_2d(occ, (1.0, 1.0), 3.0, n_rays=0)
    grid = Grid2D(np.full((5, 5), FREE, np.uint8), 0.1)
    with pytest.raises(PoseError, match="outside the map"):
        observe_2d(grid, (3.0, 0.1), 1.0)
    v = VoxelGrid(np.full((5, 5, 5), FREE, np.uint8), 0.1)
    with pytest.raises(MapError, match="field of view"):
        observe_3d(v, (0.2, 0.2, 0.2), 1.0, 16, 4, (20.0, -20.0))


def _touches_a_blocked_cell(passable, a, b) -> bool:
    """Does the closed segment a-b meet the closed square of a non-passable cell?
    (Liang-Barsky clipping against every cell, independent of the traversal.)"""
    d = np.subtract(b, a)
    for cx, cy in np.argwhere(~passable):
        t0, t1, inside = 0.0, 1.0, True
        for p, q in ((-d[0], a[0] - cx), (d[0], cx + 1 - a[0]), (-d[1], a[1] - cy), (d[1], cy + 1 - a[1])):
            if abs(p) < 1e-15:
                inside = inside and q >= -1e-12
            elif p < 0:
                t0 = max(t0, q / p)
            else:
                t1 = min(t1, q / p)
        if inside and t0 <= t1 + 1e-12:
            return True
    return False


def test_segments_through_cell_corners_check_both_cells_beside_them():
    ok = np.ones((3, 3), bool)
    ok[0, 1] = False  # beside the corner (1, 1) of the diagonal from (0, 0) to (2, 2)
    assert segments_clear(ok, (0.5, 0.5), [[2.5, 2.5]]).tolist() == [False]
    assert segments_clear(ok, (2.5, 2.5), [[0.5, 0.5]]).tolist() == [False]
    # so the taut path keeps the grid's rule: no diagonal past a blocked corner
    cells = np.array([[0, 0], [1, 0], [1, 1], [2, 2]])
    assert shortcut_path(ok, cells).tolist() == [[0, 0], [1, 0], [2, 2]]
    rng = np.random.default_rng(1)
    for _ in range(300):
        passable = rng.random((6, 6)) > 0.25
        a, b = rng.integers(0, 6, 2) + 0.5, rng.integers(0, 6, 2) + 0.5
        expected = not _touches_a_blocked_cell(passable, a, b)
        assert segments_clear(passable, a, [b])[0] == expected
        assert segments_clear(passable, b, [a])[0] == expected
