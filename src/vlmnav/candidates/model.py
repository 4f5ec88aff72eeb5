"""The candidate subgoal: what the VLM chooses among."""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Literal

CandidateKind = Literal["frontier", "goal", "projection"]


@dataclass(frozen=True)
class Candidate:
    """One candidate subgoal.

    ``label`` is ``C1``, ``C2``, ... for frontiers, ``G`` for the reachable goal,
    ``P`` for the goal's projection on the window border and ``K`` for the
    projection stopped by a wall. ``cell`` is ``(ix, iy)`` on the full-resolution
    2D map, ``map_rc`` is ``(row, col)`` on the VLM map (row 0 at the top).
    ``geodesic_m`` is the length of the shortest known-free path from the robot
    and ``goal_cost_m`` an optimistic cost to the goal (``geodesic_m`` plus the
    straight line from the candidate to the goal). ``known_way_out`` marks straight on
    where no frontier is in view: where a known way leaves the window (out of an
    explored room, say), a place to drive to, not a direction to head in.
    """

    label: str
    kind: CandidateKind
    cell: tuple[int, int]
    world: tuple[float, float]
    map_rc: tuple[int, int]
    geodesic_m: float
    goal_cost_m: float
    cluster_size: int = 0
    cluster_length_m: float = 0.0
    known_way_out: bool = False

    def to_dict(self) -> dict:
        d = asdict(self)
        for key in ("cell", "world", "map_rc"):
            d[key] = list(d[key])
        return d

    @classmethod
    def from_dict(cls, d: dict) -> Candidate:
        return cls(
            **{
                **d,
                "cell": tuple(d["cell"]),
                "world": tuple(d["world"]),
                "map_rc": tuple(d["map_rc"]),
            }
        )
