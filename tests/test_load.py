"""load_map and the bundled maps: every map loads, with the facts its index records."""

from __future__ import annotations

import json
from importlib import resources
from pathlib import Path

import numpy as np
import pytest
import yaml
from PIL import Image
from scipy import ndimage

from vlmnav.errors import MapError
from vlmnav.maps import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    Grid2D,
    VoxelGrid,
    bundled_map_path,
    list_bundled_maps,
    load_map,
    write_map_yaml,
    write_voxel_npz,
)

DATA = Path(str(resources.files("vlmnav").joinpath("data")))
DEV_INDEX = json.loads((DATA / "maps" / "dev" / "index.json").read_text())
WILLOW_META = json.loads((DATA / "maps" / "willow_garage_office3d" / "metadata.json").read_text())
# shared/ sits beside the repository (and beside CI's clone); the bundled PNGs must match its PGMs
SHARED_MAPS = Path(__file__).resolve().parents[2] / "shared" / "maps"


def test_catalogue():
    maps = list_bundled_maps()
    names = [m.name for m in maps]
    assert names[:3] == ["willow", "willow-2d", "willow-2d-z1.5"]
    assert names[3:] == [e["name"] for e in DEV_INDEX] and len(names) == 20
    readme = (DATA / "README.md").read_text()
    for m in maps:
        assert m.license and m.attribution and m.kind
        assert f"`{m.name}`" in readme  # every map listed with its license in data/README.md
        assert bundled_map_path(m.name).is_file()
        json.dumps(m.to_dict())
    for m in maps[:3]:
        assert "CC BY 3.0" in m.license and "Nate Koenig" in m.attribution
    for e in DEV_INDEX:
        source = (DATA / "maps" / "dev" / e["name"] / "source.md").read_text()
        assert e["license"].split(" (")[0] in source and e["commit"] in source


@pytest.mark.parametrize("entry", DEV_INDEX, ids=[e["name"] for e in DEV_INDEX])
def test_dev_maps_match_their_index(entry):
    g = load_map(entry["name"])
    assert isinstance(g, Grid2D)
    assert g.shape == (entry["width_px"], entry["height_px"])
    assert g.resolution == entry["resolution"]
    doc = yaml.safe_load(bundled_map_path(entry["name"]).read_text())
    assert doc["image"] == "map.png"
    assert g.origin == (doc["origin"][0], doc["origin"][1])
    # free area recorded (rounded to 0.1 m^2) by the collection's converter
    free_m2 = np.count_nonzero(g.states == FREE) * g.resolution**2
    assert free_m2 == pytest.approx(entry["free_area_m2"], abs=0.051)
    # the collection's conventions: image border unknown, no free cell next to unknown
    assert (g.states[0] == UNKNOWN).all() and (g.states[:, -1] == UNKNOWN).all()
    near_unknown = ndimage.binary_dilation(g.states == UNKNOWN, np.ones((3, 3), bool))
    assert not (near_unknown & (g.states == FREE)).any()


def test_willow_3d_has_a_floor_and_the_2d_map_is_its_band():
    v = load_map("willow")
    assert isinstance(v, VoxelGrid) and v.shape == (607, 507, 30) and v.meta["floor_added"]
    assert (v.states[:, :, 0] == OCCUPIED).all()
    assert not (load_map("willow", add_floor=False).states[:, :, 0] == OCCUPIED).all()
    g = load_map("willow-2d")
    assert g.shape == (607, 507) and g.resolution == 0.1 and g.origin == (-0.6, -5.9)
    # office_2d: occupied if any voxel centred in z in [1.0, 2.0] m is: centres 0.05 + 0.1 iz,
    # so layers 10 (1.05 m) .. 19 (1.95 m)
    band = (v.states[:, :, 10:20] == OCCUPIED).any(axis=2)
    assert np.array_equal(g.states == OCCUPIED, band)
    assert np.array_equal(g.states == FREE, ~band)
    # the slice keeps only z = 1.45 and 1.55 m: layers 14 and 15
    s = load_map("willow-2d-z1.5")
    assert np.array_equal(s.states == OCCUPIED, (v.states[:, :, 14:16] == OCCUPIED).any(axis=2))


def test_willow_starts_and_goal_from_metadata():
    g = load_map("willow-2d")
    nx, ny = g.shape
    for name, c in WILLOW_META["candidates"].items():
        cell = g.world_to_cell(c["world_xy"])
        assert list(cell) == c["cell_ix_iy"], name
        assert [ny - 1 - cell[1], cell[0]] == c["pgm_row_col"], name  # picture row 0 = max y
        assert g.states[cell] == FREE, name


def test_load_files_by_path(tmp_path):
    g = Grid2D(np.array([[2, 1], [1, 0]], np.uint8), 0.2, (1.0, 1.0))
    write_map_yaml(g, tmp_path / "m.yaml")
    assert np.array_equal(load_map(tmp_path / "m.yaml").states, g.states)
    (tmp_path / "m.yml").write_text((tmp_path / "m.yaml").read_text())
    assert np.array_equal(load_map(str(tmp_path / "m.yml")).states, g.states)
    v = VoxelGrid(np.ones((2, 2, 3), np.uint8), 0.1)
    write_voxel_npz(v, tmp_path / "v.npz")
    assert load_map(tmp_path / "v.npz").states[:, :, 0].tolist() == [[1, 1], [1, 1]]
    assert (load_map(tmp_path / "v.npz", add_floor=True).states[:, :, 0] == OCCUPIED).all()


def test_load_errors(tmp_path):
    with pytest.raises(MapError, match=r"no map file or bundled map named 'hospital'; bundled maps: willow, willow-2d, .*aws_hospital"):
        load_map("hospital")
    (tmp_path / "notes.txt").write_text("hello")
    with pytest.raises(MapError, match="expected a map_server .yaml/.yml or a voxel .npz"):
        load_map(tmp_path / "notes.txt")
    with pytest.raises(MapError, match="does not exist"):
        load_map(tmp_path / "absent.yaml")
    with pytest.raises(MapError, match="add_floor applies to voxel grids"):
        load_map("willow-2d", add_floor=True)


def test_package_data_is_small():
    total = sum(p.stat().st_size for p in (DATA / "maps").rglob("*") if p.is_file())
    assert total < 1_000_000, total


@pytest.mark.skipif(not SHARED_MAPS.is_dir(), reason="shared/maps is not beside the repository")
def test_bundled_pngs_are_pixel_identical_to_the_shared_pgms():
    pairs = [
        (SHARED_MAPS / "dev" / e["name"] / "map.pgm", DATA / "maps" / "dev" / e["name"] / "map.png")
        for e in DEV_INDEX
    ]
    for stem in ("office_2d", "office_2d_slice_z1.5"):
        pairs.append(
            (
                SHARED_MAPS / "willow_garage_office3d" / f"{stem}.pgm",
                DATA / "maps" / "willow_garage_office3d" / f"{stem}.png",
            )
        )
    for pgm_path, png_path in pairs:
        a, b = np.asarray(Image.open(pgm_path)), np.asarray(Image.open(png_path))
        assert a.dtype == b.dtype == np.uint8 and np.array_equal(a, b), png_path
    npz = SHARED_MAPS / "willow_garage_office3d" / "office_occupancy_3d_0.1m.npz"
    assert npz.read_bytes() == bundled_map_path("willow").read_bytes()
    assert len(pairs) == 19
