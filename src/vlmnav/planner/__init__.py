"""The decision stage: :class:`Planner` turns a map, a robot and a goal into a :class:`Decision`."""

from vlmnav.planner.decision import Decision
from vlmnav.planner.planner import Planner

__all__ = ["Decision", "Planner"]
