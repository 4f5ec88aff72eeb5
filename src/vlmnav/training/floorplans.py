"""Floor plans to train on: the HouseExpo corpus as simulator worlds.

The corpus (``shared/floorplans/houseexpo`` in the project's data; HouseExpo, Li et
al. 2019, MIT License) holds 1-bit PNG plans at 0.05 m per pixel, white floor, black
wall or outside, row 0 at the top, and an ``index.tsv`` (``id``, ``width_px``,
``height_px``, ``free_cells``, ``file``). The houses vlmnav is developed and evaluated
on are not in it. Plans are split once and for all by a hash of their id
(:func:`plan_split`): a twentieth are validation plans, never trained on.

>>> plan_split("0004d52d1aeeb8ae6de39d6bd993e992"), plan_split("000514ade3bcc292a613a4c2755a5050")
('train', 'train')
"""

from __future__ import annotations

import csv
import zlib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from PIL import Image

from vlmnav.errors import MapError
from vlmnav.maps.grid import FREE, OCCUPIED, Grid2D, from_image_order
from vlmnav.settings import Settings
from vlmnav.sim.worlds import World, world_from_map

#: Metres per pixel of the corpus's plans.
PLAN_RESOLUTION_M = 0.05
#: One plan in this many is a validation plan.
VALIDATION_EVERY = 20
#: A world spec names a plan so: ``houseexpo:<id>``.
PREFIX = "houseexpo:"


@dataclass(frozen=True)
class FloorPlan:
    """One row of the corpus's index."""

    id: str
    width_px: int
    height_px: int
    free_cells: int
    file: str

    @property
    def floor_m2(self) -> float:
        return self.free_cells * PLAN_RESOLUTION_M**2


def plan_split(plan_id: str) -> str:
    """``"validation"`` for one plan in :data:`VALIDATION_EVERY` (by a CRC-32 of its id), else ``"train"``."""
    return "validation" if zlib.crc32(plan_id.encode()) % VALIDATION_EVERY == 0 else "train"


def read_index(root: str | Path) -> list[FloorPlan]:
    """The corpus's plans, in the index's order.

    Raises :class:`~vlmnav.errors.MapError` naming the file when the index is missing
    or malformed.
    """
    path = Path(root) / "index.tsv"
    try:
        with path.open(newline="") as f:
            rows = list(csv.DictReader(f, delimiter="\t"))
        return [
            FloorPlan(r["id"], int(r["width_px"]), int(r["height_px"]), int(r["free_cells"]), r["file"])
            for r in rows
        ]
    except OSError as exc:
        raise MapError(f"cannot read the floor-plan index {path}: {exc.strerror or exc}") from None
    except (KeyError, TypeError, ValueError) as exc:
        raise MapError(f"the floor-plan index {path} is malformed: {exc}") from None


def load_plan(root: str | Path, plan: FloorPlan) -> Grid2D:
    """A plan as a 2D map: floor free, everything else occupied, lower-left corner at (0, 0)."""
    path = Path(root) / plan.file
    try:
        with Image.open(path) as im:
            floor = np.asarray(im.convert("1"), bool)
    except OSError as exc:
        raise MapError(f"cannot read the floor plan {path}: {exc}") from None
    states = np.where(floor, FREE, OCCUPIED).astype(np.uint8)
    return Grid2D(from_image_order(states), PLAN_RESOLUTION_M)


def plan_world(root: str | Path, plan: FloorPlan, settings: Settings | None = None) -> World:
    """A simulator world of a plan, named ``houseexpo:<id>``."""
    return world_from_map(
        PREFIX + plan.id,
        load_plan(root, plan),
        settings,
        source=f"HouseExpo floor plan {plan.id} (Li et al. 2019)",
        license="MIT (HouseExpo, Copyright (c) 2019 Tingguang Li)",
    )


def choose_plans(
    plans: list[FloorPlan], split: str, count: int, min_floor_m2: float, seed: int
) -> list[FloorPlan]:
    """``count`` plans of ``split`` with at least ``min_floor_m2`` of floor, drawn
    reproducibly from ``seed`` (fewer when there are fewer)."""
    pool = [p for p in plans if plan_split(p.id) == split and p.floor_m2 >= min_floor_m2]
    rng = np.random.default_rng(seed)
    order = rng.permutation(len(pool))[:count]
    return [pool[i] for i in sorted(order)]
