"""Fixtures shared across test modules."""

from pathlib import Path

import pytest


@pytest.fixture(scope="session")
def willow_npz() -> Path:
    """The Willow Garage 3D voxel grid as shipped inside the package."""
    from importlib.resources import files

    path = Path(str(files("vlmnav") / "data" / "maps" / "willow_garage_office3d" / "office_occupancy_3d_0.1m.npz"))
    assert path.is_file(), path
    return path
