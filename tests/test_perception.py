"""3D -> 2D, reachability and the down-sampled window, on hand-made maps with worked answers."""

import itertools

import numpy as np
import pytest
from scipy import ndimage

from vlmnav.errors import ConfigError, MapError, PoseError
from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.perception.projection import flatten_band, passable_cells, reachable_map
from vlmnav.perception.window import downsample, downsample_factor, fit_window, robot_window


def room_with_table():
    """A 4 x 4 m room, 0.1 m voxels, 2.0 m high; a 1 x 1 m table whose top is at z 0.7-0.8 m
    (layer 7) on four legs at its corners."""
    s = np.full((40, 40, 20), FREE, np.uint8)
    s[0, :, :] = s[-1, :, :] = s[:, 0, :] = s[:, -1, :] = OCCUPIED
    s[15:25, 15:25, 7] = OCCUPIED  # table top
    for x, y in itertools.product((15, 24), (15, 24)):
        s[x, y, :7] = OCCUPIED  # legs
    return VoxelGrid(s, 0.1)


def test_table_ground_robot_fits_under_tall_robot_does_not():
    v = room_with_table()
    # a 0.4 m tall ground robot sweeps layers 0..3 (centres 0.05..0.35 m): only the legs block it
    low = flatten_band(v, 0.0, 0.4)
    assert low.states[20, 20] == FREE
    assert low.states[15, 15] == OCCUPIED
    # a 1.2 m tall robot sweeps layer 7, the table top: the whole table is an obstacle
    tall = flatten_band(v, 0.0, 1.2)
    assert (tall.states[15:25, 15:25] == OCCUPIED).all()
    assert tall.states[10, 10] == FREE


def test_band_needs_enough_observed_free_voxels():
    s = np.full((3, 1, 10), UNKNOWN, np.uint8)
    s[0, 0, :] = FREE  # fully observed
    s[1, 0, :4] = FREE  # 4 of the 10 band layers observed
    s[2, 0, :6] = FREE  # 6 of 10
    g = flatten_band(VoxelGrid(s, 0.1), 0.0, 1.0, min_free_fraction=0.5)
    assert g.states[:, 0].tolist() == [FREE, UNKNOWN, FREE]


def test_a_band_of_many_fine_layers_counts_them_all():
    # 1 mm voxels: 300 layers in the band, more than a byte counts
    s = np.full((4, 1, 300), FREE, np.uint8)
    s[1, 0, :140] = UNKNOWN  # 160 of 300 observed free
    s[2, 0, :160] = UNKNOWN  # 140 of 300
    s[3, 0, 299] = OCCUPIED
    g = flatten_band(VoxelGrid(s, 0.001), 0.0, 0.3, min_free_fraction=0.5)
    assert g.states[:, 0].tolist() == [FREE, FREE, UNKNOWN, OCCUPIED]


def test_band_layers_beyond_the_voxel_array_count_as_unobserved():
    # a 1.0-2.0 m band of 0.1 m voxels is 10 layers (centres 1.05 .. 1.95 m); the default
    # fraction 0.5 needs 5 of them seen free, wherever the array ends
    def column(top_layers, free_layers, origin_z=0.0):
        s = np.full((1, 1, top_layers), UNKNOWN, np.uint8)
        s[0, 0, free_layers] = FREE
        return int(flatten_band(VoxelGrid(s, 0.1, (0.0, 0.0, origin_z)), 1.0, 2.0).states[0, 0])

    assert column(11, slice(10, 11)) == UNKNOWN  # array to 1.1 m: 1 of 10 seen
    assert column(30, slice(10, 11)) == UNKNOWN  # the same in an array to 3.0 m
    assert column(14, slice(10, 14)) == UNKNOWN  # array to 1.4 m, all 4 seen: 4 of 10
    assert column(15, slice(10, 15)) == FREE     # array to 1.5 m, all 5 seen: 5 of 10
    assert column(16, slice(10, 16)) == FREE     # 6 of 10
    # array from 1.5 m up (origin z 1.5): layers 0 .. 4 are the band's top 5 of 10
    assert column(5, slice(0, 5), origin_z=1.5) == FREE
    assert column(4, slice(0, 4), origin_z=1.5) == UNKNOWN
    # occupied anywhere in the part of the band the array holds still blocks
    s = np.full((1, 1, 12), FREE, np.uint8)
    s[0, 0, 11] = OCCUPIED
    assert int(flatten_band(VoxelGrid(s, 0.1), 1.0, 2.0).states[0, 0]) == OCCUPIED


def test_band_outside_grid_is_an_error():
    with pytest.raises(MapError, match=r"height band .* spans z in"):
        flatten_band(room_with_table(), 5.0, 6.0)
    # inside the grid but between two layers' centres (1.55 m and 1.65 m at 0.1 m)
    with pytest.raises(MapError, match="between two layers' centres, 0.1 m apart: widen it"):
        flatten_band(room_with_table(), 1.51, 1.54)


@pytest.mark.parametrize("fraction", [-1.0, 0.0, 1.5, float("nan")])
def test_a_free_fraction_outside_0_1_is_refused(fraction):
    # at 0 or below a column no ray has seen would read free
    with pytest.raises(ConfigError, match="min_free_fraction"):
        flatten_band(room_with_table(), 0.0, 0.4, min_free_fraction=fraction)


def test_unreachable_free_pocket_is_shown_unknown():
    s = np.full((60, 40), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    s[40:52, 10:22] = OCCUPIED
    s[42:50, 12:20] = FREE  # a sealed closet inside the walls
    rm = reachable_map(Grid2D(s, 0.1), (1.0, 1.0), radius_m=0.3)
    assert (rm.grid.states[42:50, 12:20] == UNKNOWN).all()
    assert rm.grid.states[10, 10] == FREE and rm.grid.states[30, 30] == FREE
    assert (rm.grid.states[s == OCCUPIED] == OCCUPIED).all()
    assert not rm.passable[42:50, 12:20].any()


def test_passable_keeps_radius_clearance():
    s = np.full((21, 21), FREE, np.uint8)
    s[10, 10] = OCCUPIED
    p = passable_cells(Grid2D(s, 0.1), 0.3)
    # cells whose centre is within 0.3 m of the obstacle's centre are not passable
    assert not p[13, 10] and p[14, 10] and not p[12, 12] and p[13, 12]


def test_robot_footprint_is_known_free():
    s = np.full((40, 40), UNKNOWN, np.uint8)
    rm = reachable_map(Grid2D(s, 0.1), (2.0, 2.0), radius_m=0.3)
    assert rm.grid.states[20, 20] == FREE and rm.passable[20, 20]


def test_robot_poses_that_cannot_plan():
    s = np.full((40, 40), FREE, np.uint8)
    s[20, 20] = OCCUPIED
    g = Grid2D(s, 0.1)
    with pytest.raises(PoseError, match="inside an obstacle"):
        reachable_map(g, (2.05, 2.05), 0.3)
    with pytest.raises(PoseError, match="outside the map"):
        reachable_map(g, (9.0, 1.0), 0.3)
    narrow = np.full((40, 5), FREE, np.uint8)
    narrow[:, 0] = narrow[:, -1] = OCCUPIED  # 0.3 m wide: a 0.3 m-radius robot has no room
    with pytest.raises(PoseError, match="no room"):
        reachable_map(Grid2D(narrow, 0.1), (2.0, 0.25), 0.3)


def test_robot_near_a_wall_is_snapped_to_free_space():
    s = np.full((40, 40), FREE, np.uint8)
    s[0, :] = OCCUPIED  # a wall at x = 0
    rm = reachable_map(Grid2D(s, 0.1), (0.15, 2.0), 0.3)  # centre 0.1 m from the wall
    assert rm.passable[rm.robot_cell] and rm.robot_cell[0] == 4


def test_downsample_factor_is_eq1():
    # S_m = k * S_cells * r: 24 m / (60 * 0.05 m) = 8, / (60 * 0.1 m) = 4
    assert downsample_factor(24.0, 60, 0.05) == 8
    assert downsample_factor(24.0, 60, 0.1) == 4
    assert downsample_factor(24.0, 60, 0.5) == 1


def test_block_rules():
    s = np.full((8, 4), UNKNOWN, np.uint8)
    s[0:4, 0:4] = FREE
    s[0, 0] = OCCUPIED  # one wall cell makes the block occupied
    s[4:6, 0:4] = FREE  # half free -> free (free_fraction 0.5)
    w = downsample(Grid2D(s, 0.1), (0, 0), k=4, size_cells=2)
    assert w.grid.states[0, 0] == OCCUPIED
    assert w.grid.states[1, 0] == FREE
    assert w.grid.states[0, 1] == UNKNOWN and w.grid.states[1, 1] == UNKNOWN  # off the map


@pytest.mark.parametrize("door_offset, wall_offset", list(itertools.product(range(4), range(4))))
def test_07m_doorway_stays_open_at_k4(door_offset, wall_offset):
    """Two rooms split by a 0.2 m wall with a 0.7 m door, at every alignment to the 4-cell blocks:
    the coarse map must connect the rooms through free blocks."""
    r = 0.1
    s = np.full((240, 240), FREE, np.uint8)
    s[0, :] = s[-1, :] = s[:, 0] = s[:, -1] = OCCUPIED
    wx = 120 + wall_offset
    s[wx : wx + 2, :] = OCCUPIED
    dy = 100 + door_offset
    s[wx : wx + 2, dy : dy + 7] = FREE  # 7 cells = 0.7 m
    rm = reachable_map(Grid2D(s, r), (10.0, 10.0), radius_m=0.3)
    assert rm.grid.states[200, 100] == FREE  # the far room is reachable at full resolution
    w = robot_window(rm.grid, rm.robot_cell, size_cells=60, size_m=24.0)
    assert w.k == 4
    free = w.grid.states == FREE
    labels, _ = ndimage.label(free, structure=ndimage.generate_binary_structure(2, 1))
    near = w.block_of_cell((60, 100))
    far = w.block_of_cell((200, 100))
    assert labels[near] != 0 and labels[near] == labels[far]


def test_walls_never_vanish_when_downsampling():
    s = np.full((240, 240), FREE, np.uint8)
    s[121, :] = OCCUPIED  # a 0.1 m wall, one cell thick
    w = robot_window(Grid2D(s, 0.1), (100, 120), size_cells=60, size_m=24.0)
    col = w.block_of_cell((121, 0))[0]
    assert (w.grid.states[col, :] == OCCUPIED).all()


def test_robot_window_is_centred_and_aligned():
    g = Grid2D(np.full((400, 400), FREE, np.uint8), 0.1)
    for cell in [(200, 200), (201, 203), (37, 390)]:
        w = robot_window(g, cell, size_cells=60, size_m=24.0)
        assert w.cell0[0] % 4 == 0 and w.cell0[1] % 4 == 0
        row, col = w.rc_of_cell(cell)
        assert abs(row - 29.5) <= 1 and abs(col - 29.5) <= 1


def test_fit_window_shows_robot_goal_and_known_map():
    s = np.full((600, 300), UNKNOWN, np.uint8)
    s[20:580, 100:140] = FREE
    g = Grid2D(s, 0.1)
    w = fit_window(g, [(30, 120), (590, 290)], size_cells=60, size_m=24.0)
    assert w.k >= 10  # 58 m of content on 60 cells
    for cell in [(30, 120), (590, 290), (20, 100), (579, 139)]:
        assert w.contains_cell(cell)


def test_rows_count_from_the_top():
    s = np.full((8, 8), FREE, np.uint8)
    s[0, 7] = OCCUPIED  # min x, max y: top-left of the picture
    w = downsample(Grid2D(s, 0.1), (0, 0), k=1, size_cells=8)
    assert w.image()[0, 0] == OCCUPIED
    assert w.rc_of_cell((0, 7)) == (0, 0)
    assert w.world_of_rc((0, 0)) == pytest.approx((0.05, 0.75))


@pytest.mark.parametrize(
    "make, needle",
    [
        (lambda: Grid2D(np.zeros((4, 4), np.float32), 0.1), "integers"),
        (lambda: Grid2D(np.zeros((4, 4, 4), np.uint8), 0.1), "2 dimensions"),
        (lambda: Grid2D([[0, 1]], 0.1), "numpy array"),
        (lambda: Grid2D(np.zeros((0, 4), np.uint8), 0.1), "empty"),
        (lambda: Grid2D(np.full((4, 4), 7, np.uint8), 0.1), "found 7"),
        (lambda: Grid2D(np.zeros((4, 4), np.uint8), float("nan")), "resolution"),
        (lambda: Grid2D(np.zeros((4, 4), np.uint8), 0.0), "resolution"),
        (lambda: Grid2D(np.zeros((4, 4), np.uint8), 0.1, (0.0, float("inf"))), "origin"),
        (lambda: VoxelGrid(np.zeros((4, 4), np.uint8), 0.1), "3 dimensions"),
        (lambda: VoxelGrid(np.zeros((4, 4, 4), np.uint8), "a"), "resolution"),
    ],
)
def test_bad_grids(make, needle):
    with pytest.raises(MapError, match=needle):
        make()


@pytest.mark.parametrize("radius_cells", [0.3 / 0.05, 0.3 / 0.1, 0.25 / 0.05, 2.5, 7.3])
@pytest.mark.parametrize("nx", [1, 2, 3, 6, 25])
def test_disk_dilation_is_every_cell_within_the_radius(radius_cells, nx):
    # expected from the exact Euclidean distance between cell centres (scipy's EDT); the
    # radii include 0.3 / 0.05 = 5.999999999999999 and masks narrower than the disk
    rng = np.random.default_rng(nx)
    mask = rng.random((nx, 30)) < 0.08
    mask[0, 0] = True
    within = ndimage.distance_transform_edt(~mask) <= radius_cells + 1e-9
    from vlmnav.perception.projection import dilate_disk, disk

    assert np.array_equal(dilate_disk(mask, radius_cells), within)
    r = int(round(radius_cells)) if abs(radius_cells - round(radius_cells)) < 1e-6 else int(radius_cells)
    assert disk(radius_cells).shape == (2 * r + 1, 2 * r + 1)


def test_a_map_narrower_than_the_robot_is_no_crash():
    s = np.ones((3, 200), np.uint8)
    s[:, 0] = OCCUPIED
    s[:, 150:] = UNKNOWN
    from vlmnav.planner import Planner

    # 0.15 m wide, narrower than the 0.3 m robot radius's disk; the map's edge is no wall
    d = Planner().decide(Grid2D(s, 0.05), robot_xy=(0.075, 2.0), goal_xy=(0.075, 9.0))
    assert d.source == "offline" and d.fallback_reason is None
    assert 0 <= d.subgoal_xy[0] <= 0.15 and 2.0 < d.subgoal_xy[1] <= 7.5


def test_a_fitted_window_of_one_cell_is_an_error():
    with pytest.raises(MapError, match="at least 2 cells"):
        fit_window(Grid2D(np.ones((5, 5), np.uint8), 0.1), [(0, 0)], size_cells=1, size_m=0.1)


@pytest.mark.parametrize("values", [[258, 1], [-255, 1], [-1, 0], [3]])
def test_states_out_of_range_are_refused_not_wrapped(values):
    with pytest.raises(MapError, match=f"found {values[0]}"):
        Grid2D(np.array([values]), 0.1)


def test_reachable_near_a_point_off_the_map():
    # 2 x 2 m all free, no wall: a 0.3 m robot reaches every cell. Cell x 23, 0.35 m past
    # the east edge, has reachable cells within the radius + 2 cells = 5 cells: the
    # nearest is the edge cell x 19 on its row, 4 cells off, in a straight line through
    # cells off the map, which are unknown, not walls; 2 m past the edge there is none
    rm = reachable_map(Grid2D(np.full((20, 20), FREE, np.uint8), 0.1), (1.0, 1.0), 0.3)
    assert rm.reachable_near((23, 10)) == (19, 10)
    assert rm.reachable_near((40, 10)) is None
    assert rm.reachable_near((-40, -40)) is None
