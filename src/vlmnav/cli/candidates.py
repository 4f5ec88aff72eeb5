"""``vlmnav candidates``: the candidate subgoals of one map, robot and goal.

Also home of the map options every single-decision command shares
(:func:`add_map_arguments`, :func:`load_occupancy`).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vlmnav.candidates.view import PlanningView, build_planning_view
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import OCCUPIED, UNKNOWN, Grid2D, VoxelGrid
from vlmnav.maps.load import load_map
from vlmnav.settings import Settings, load_settings


def add_map_arguments(parser: argparse.ArgumentParser) -> None:
    """MAP, --robot, --goal, --observed-radius and --config."""
    parser.add_argument(
        "map",
        metavar="MAP",
        help="map_server .yaml (unknown cells stay unknown), voxel .npz, or a bundled map name "
        "such as 'willow'",
    )
    parser.add_argument("--robot", nargs=2, type=float, metavar=("X", "Y"), required=True)
    parser.add_argument("--goal", nargs=2, type=float, metavar=("X", "Y"), required=True)
    parser.add_argument(
        "--observed-radius",
        type=float,
        metavar="R",
        help="keep only what a 360-degree range sensor at the robot sees within R metres "
        "(walls block the view), to try a complete map as if partly explored",
    )
    parser.add_argument("--config", type=Path, metavar="FILE", help="settings file (YAML or TOML)")


def load_occupancy(args: argparse.Namespace, settings: Settings) -> Grid2D | VoxelGrid:
    """The map named on the command line, cut to the sensor's view with --observed-radius."""
    occupancy = load_map(args.map)
    if args.observed_radius is not None:
        if not args.observed_radius > 0:
            raise ConfigError(f"--observed-radius must be positive, got {args.observed_radius:g}")
        occupancy = observed_part(occupancy, tuple(args.robot), args.observed_radius, settings)
    return occupancy


def observed_part(
    occupancy: Grid2D | VoxelGrid, robot_xy, radius_m: float, settings: Settings
) -> Grid2D | VoxelGrid:
    """What a 360-degree range sensor at ``robot_xy`` would see of a complete map.

    Line of sight is traced on the 2D map of the robot's height band (for a voxel
    grid: the columns whose band holds an occupied voxel block the view); every
    cell or voxel column out of sight becomes unknown.
    """
    from vlmnav.candidates.view import to_2d
    from vlmnav.maps.visibility import visible_cells_2d

    flat = to_2d(occupancy, settings)
    flat.cell_of(robot_xy, "robot")  # raises when the robot is off the map
    sensor = (
        (robot_xy[0] - flat.origin[0]) / flat.resolution,
        (robot_xy[1] - flat.origin[1]) / flat.resolution,
    )
    seen = visible_cells_2d(flat.states == OCCUPIED, sensor, radius_m / flat.resolution)
    states = occupancy.states.copy()
    states[~seen] = UNKNOWN
    if isinstance(occupancy, VoxelGrid):
        return VoxelGrid(states, occupancy.resolution, occupancy.origin, dict(occupancy.meta))
    return occupancy.with_states(states)


def settings_from_args(args: argparse.Namespace) -> Settings:
    return load_settings(getattr(args, "config", None))


def register(subparsers) -> None:
    p = subparsers.add_parser(
        "candidates",
        help="list the candidate subgoals of a map",
        description="Frontier candidates, the goal or its projection, on the VLM's map window.",
    )
    add_map_arguments(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")
    p.add_argument("--out", type=Path, metavar="PNG", help="write the annotated map window")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    settings = settings_from_args(args)
    occupancy = load_occupancy(args, settings)
    view = build_planning_view(occupancy, tuple(args.robot), tuple(args.goal), settings)
    if args.out is not None:
        from vlmnav.render.image import render_window_png

        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_bytes(render_window_png(view))
    if args.json:
        json.dump(view.to_dict(), sys.stdout, indent=2)
        print()
    else:
        print_table(view)
        if args.out is not None:
            print(f"annotated map: {args.out}")
    return 0


def print_table(view: PlanningView) -> None:
    from rich.console import Console
    from rich.table import Table

    w = view.window
    table = Table(
        title=f"{len(view.candidates)} candidate{'' if len(view.candidates) == 1 else 's'}; window {w.size_cells} x {w.size_cells} cells of "
        f"{w.grid.resolution:g} m (k = {w.k}); robot at (row, col) {view.robot_rc}; "
        f"target {view.target.label} at {view.target.map_rc}",
        title_justify="left",
    )
    for col in ("label", "kind", "x [m]", "y [m]", "(row, col)", "from robot [m]", "frontier [m]"):
        table.add_column(col, justify="right" if "[" in col else "left")
    for c in view.candidates:
        table.add_row(
            c.label,
            c.kind,
            f"{c.world[0]:.2f}",
            f"{c.world[1]:.2f}",
            f"({c.map_rc[0]}, {c.map_rc[1]})",
            f"{c.geodesic_m:.1f}",
            f"{c.cluster_length_m:.1f}" if c.kind == "frontier" else "",
        )
    Console().print(table)
    if view.goal_note:
        print(f"note: {view.goal_note}")
    if view.robot_on_unknown:
        print("note: the robot's own cell is unknown in the map; only its footprint is taken as free")
    if view.goal_reachable:
        print("the goal is reachable through known free space: a planner drives straight to it")
