"""Voxel grids in .npz files: keys, known mask, floor, round trip, bad input."""

from __future__ import annotations

import json

import numpy as np
import pytest

from vlmnav.errors import MapError, VlmnavError
from vlmnav.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    VoxelGrid,
    bundled_map_path,
    read_voxel_npz,
    write_voxel_npz,
)

F, X, U = int(FREE), int(OCCUPIED), int(UNKNOWN)  # free, occupied (X), unknown


def npz(path, **arrays):
    np.savez(path, **arrays)
    return path


def occupancy_2x1x3():
    occ = np.zeros((2, 1, 3), bool)
    occ[0, 0, 1] = True  # voxel (0, 0, 1)
    return occ


def test_without_known_mask_everything_else_is_free(tmp_path):
    p = npz(tmp_path / "v.npz", occupancy=occupancy_2x1x3(), resolution=0.25, origin=[1.0, 2.0, -0.5])
    v = read_voxel_npz(p)
    assert v.states[:, 0, :].tolist() == [[F, X, F], [F, F, F]]
    assert v.resolution == 0.25 and v.origin == (1.0, 2.0, -0.5)
    # voxel (0, 0, 1) spans z in [-0.25, 0.0]: its centre is -0.125
    assert v.z_of_layer(1) == -0.125
    assert v.meta == {"source": str(p), "floor_added": False}


def test_known_mask(tmp_path):
    known = np.zeros((2, 1, 3), bool)
    known[1, 0, :] = True  # only column x = 1 observed; the occupied voxel is at x = 0
    p = npz(tmp_path / "v.npz", occupancy=occupancy_2x1x3(), known=known, resolution=0.1, origin=[0, 0, 0])
    # unobserved -> unknown; an occupied voxel is known whatever the mask says
    assert read_voxel_npz(p).states[:, 0, :].tolist() == [[U, X, U], [F, F, F]]


def test_add_floor(tmp_path):
    p = npz(tmp_path / "v.npz", occupancy=occupancy_2x1x3(), resolution=0.1, origin=[0, 0, 0])
    v = read_voxel_npz(p, add_floor=True)
    assert v.states[:, 0, :].tolist() == [[X, X, F], [X, F, F]]
    assert v.meta["floor_added"] is True


def test_integer_occupancy_accepted(tmp_path):
    p = npz(tmp_path / "v.npz", occupancy=occupancy_2x1x3().astype(np.uint8), resolution=0.1, origin=[0, 0, 0])
    assert read_voxel_npz(p).states[0, 0, 1] == X


def test_round_trip_keeps_unknown(tmp_path):
    rng = np.random.default_rng(3)
    states = rng.integers(0, 3, size=(4, 3, 5)).astype(np.uint8)
    g = VoxelGrid(states, 0.2, (-1.0, 0.5, 0.0))
    write_voxel_npz(g, tmp_path / "g.npz")
    with np.load(tmp_path / "g.npz") as f:
        assert sorted(f.files) == ["known", "occupancy", "origin", "resolution"]
        assert f["occupancy"].dtype == bool and np.array_equal(f["occupancy"], states == X)
    back = read_voxel_npz(tmp_path / "g.npz")
    assert np.array_equal(back.states, states) and back.resolution == 0.2 and back.origin == g.origin


def test_willow_grid_facts():
    meta = json.loads((bundled_map_path("willow").parent / "metadata.json").read_text())
    v = read_voxel_npz(bundled_map_path("willow"))  # the file itself: no floor
    assert list(v.shape) == meta["shape_xyz"] == [607, 507, 30]
    assert v.resolution == meta["resolution"] == 0.1
    assert list(v.origin) == meta["origin"] == [-0.6, -5.9, 0.0]
    assert np.count_nonzero(v.states == X) == meta["voxels_collision"]
    assert np.count_nonzero(v.states == U) == 0  # no known mask: a ground-truth grid


@pytest.mark.parametrize(
    "arrays, message",
    [
        ({"resolution": 0.1, "origin": [0, 0, 0]}, r"missing key\(s\) occupancy \(has: origin, resolution\)"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "origin": [0, 0, 0]}, r"missing key\(s\) resolution"),
        ({"occupancy": np.zeros((2, 2), bool), "resolution": 0.1, "origin": [0, 0, 0]}, "must be a non-empty 3D array"),
        ({"occupancy": np.zeros((2, 0, 2), bool), "resolution": 0.1, "origin": [0, 0, 0]}, "must be a non-empty 3D array"),
        ({"occupancy": np.zeros((2, 2, 2)), "resolution": 0.1, "origin": [0, 0, 0]}, "must be boolean .* got dtype float64"),
        ({"occupancy": np.full((2, 2, 2), 2), "resolution": 0.1, "origin": [0, 0, 0]}, "must be boolean"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "known": np.zeros((2, 2, 1), bool), "resolution": 0.1, "origin": [0, 0, 0]}, r"'known' has shape \(2, 2, 1\), 'occupancy' has \(2, 2, 2\)"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "resolution": np.nan, "origin": [0, 0, 0]}, "resolution must be a finite positive"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "resolution": 0.0, "origin": [0, 0, 0]}, "resolution must be a finite positive"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "resolution": [0.1, 0.2], "origin": [0, 0, 0]}, "'resolution' must be one number"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "resolution": 0.1, "origin": [0, 0]}, "'origin' must be three numbers"),
        ({"occupancy": np.zeros((2, 2, 2), bool), "resolution": 0.1, "origin": [0, np.inf, 0]}, "origin must be 3 finite numbers"),
    ],
)
def test_bad_npz(tmp_path, arrays, message):
    p = npz(tmp_path / "bad.npz", **arrays)
    with pytest.raises(VlmnavError, match=message) as info:
        read_voxel_npz(p)
    assert isinstance(info.value, MapError) and "bad.npz" in str(info.value)


def test_not_an_npz(tmp_path):
    (tmp_path / "x.npz").write_bytes(b"PK\x03\x04 definitely not a zip")
    with pytest.raises(MapError, match=r"x\.npz.* is not a readable \.npz archive"):
        read_voxel_npz(tmp_path / "x.npz")
    # text: numpy's own error would call it pickled data and suggest loading it unsafely
    (tmp_path / "junk.npz").write_text("junk\n")
    with pytest.raises(MapError, match="neither a zip archive of arrays nor a .npy array") as info:
        read_voxel_npz(tmp_path / "junk.npz")
    assert "pickle" not in str(info.value)
    with pytest.raises(MapError, match="does not exist"):
        read_voxel_npz(tmp_path / "missing.npz")
    with pytest.raises(MapError, match="cannot be opened"):
        read_voxel_npz(tmp_path / ("z" * 300 + ".npz"))


def test_a_plain_array_or_a_damaged_member_is_not_a_readable_npz(tmp_path):
    with open(tmp_path / "array.npz", "wb") as f:  # np.save under an .npz name
        np.save(f, np.zeros((2, 2, 2), bool))
    with pytest.raises(MapError, match=r"array\.npz.* is not a readable \.npz archive"):
        read_voxel_npz(tmp_path / "array.npz")
    s = np.zeros((20, 20, 20), np.uint8)
    s[:5] = 1
    s[3, 4, 5] = 2
    write_voxel_npz(VoxelGrid(s, 0.1), tmp_path / "good.npz")
    data = bytearray((tmp_path / "good.npz").read_bytes())
    data[400:420] = bytes(b ^ 0xFF for b in data[400:420])  # bit rot in a compressed member
    (tmp_path / "damaged.npz").write_bytes(bytes(data))
    with pytest.raises(MapError, match=r"damaged\.npz.* is not a readable \.npz archive"):
        read_voxel_npz(tmp_path / "damaged.npz")


def test_write_rejects_non_voxel_grid(tmp_path):
    with pytest.raises(MapError, match="needs a VoxelGrid"):
        write_voxel_npz(np.zeros((2, 2, 2)), tmp_path / "x.npz")


def test_a_voxel_file_is_written_where_it_is_asked_for(tmp_path):
    v = VoxelGrid(np.full((2, 3, 4), F, np.uint8), 0.1)
    path = tmp_path / "scan.bin"  # numpy's savez would have written scan.bin.npz
    write_voxel_npz(v, path)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["scan.bin"]
    assert np.array_equal(read_voxel_npz(path).states, v.states)
