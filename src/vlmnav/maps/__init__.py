"""Map model and map I/O: 2D and 3D occupancy grids, map_server files, OccupancyGrid
messages and ROS 2 bags, voxel ``.npz`` files, and the maps bundled with vlmnav."""

from vlmnav.maps.grid import (
    FREE,
    OCCUPIED,
    UNKNOWN,
    CellState,
    Grid2D,
    VoxelGrid,
    from_image_order,
    to_image_order,
)
from vlmnav.maps.load import BundledMap, bundled_map_path, list_bundled_maps, load_map
from vlmnav.maps.mapserver import (
    MapMetadata,
    pixels_to_occupancy,
    read_map_metadata,
    read_map_server_message,
    read_map_yaml,
    write_map_yaml,
)
from vlmnav.maps.ros import (
    OccupancyGridMessage,
    from_occupancy_grid,
    occupancy_to_states,
    read_bag_occupancy_grids,
    states_to_occupancy,
    to_occupancy_grid,
    to_rosbags_occupancy_grid,
)
from vlmnav.maps.voxels import read_voxel_npz, write_voxel_npz

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "BundledMap",
    "CellState",
    "Grid2D",
    "MapMetadata",
    "OccupancyGridMessage",
    "VoxelGrid",
    "bundled_map_path",
    "from_image_order",
    "from_occupancy_grid",
    "list_bundled_maps",
    "load_map",
    "occupancy_to_states",
    "pixels_to_occupancy",
    "read_bag_occupancy_grids",
    "read_map_metadata",
    "read_map_server_message",
    "read_map_yaml",
    "read_voxel_npz",
    "states_to_occupancy",
    "to_image_order",
    "to_occupancy_grid",
    "to_rosbags_occupancy_grid",
    "write_map_yaml",
    "write_voxel_npz",
]
