"""The planners the simulator compares, behind one interface.

A simulated planner sees only what the robot knows: its belief map, its
position and the goal. It never receives the :class:`~vlmnav.sim.worlds.World`;
the one exception is the ``oracle``, whose scorer is built with the true 2D map
for evaluation (docs/simulator.md, 'High-level planners in the loop').

* ``dynus`` -- the baseline: no high-level decision, the DYNUS-like local planner
  always heads for the terminal goal (:class:`DynusPlanner`).
* ``greedy-frontier``, ``offline``, ``learned``, ``structural``, ``vlm``, ``oracle`` --
  :class:`vlmnav.planner.Planner` with that scorer chooses subgoals (``offline``: the
  one ``offline.method`` names); the same local planner drives to them
  (:class:`SubgoalPlanner`).

>>> from vlmnav.settings import Settings
>>> make_sim_planner("dynus", Settings()).high_level
False
>>> p = make_sim_planner("greedy-frontier", Settings())
>>> p.name, p.high_level, p.scorer_name
('greedy-frontier', True, 'greedy')
"""

from __future__ import annotations

from typing import TYPE_CHECKING

from vlmnav.errors import ConfigError
from vlmnav.maps.grid import Grid2D, VoxelGrid
from vlmnav.planner.decision import Decision
from vlmnav.planner.planner import Planner
from vlmnav.scoring.factory import make_scorer
from vlmnav.settings import Settings

if TYPE_CHECKING:
    from vlmnav.sim.worlds import World

#: Simulated planner name -> scorer name (``None``: no high-level planner).
PLANNERS: dict[str, str | None] = {
    "dynus": None,
    "greedy-frontier": "greedy",
    "offline": "offline",
    "learned": "learned",
    "structural": "structural",
    "vlm": "vlm",
    "oracle": "oracle",
}


class DynusPlanner:
    """DYNUS alone: the local planner's target is always the terminal goal."""

    name = "dynus"
    high_level = False
    scorer_name = None


class SubgoalPlanner:
    """A high-level planner: :class:`~vlmnav.planner.Planner` with one scorer.

    :meth:`decide` receives the robot's belief (2D or 3D), its position and the goal,
    and returns the :class:`~vlmnav.planner.decision.Decision`; it never raises for
    what a map or a model does (the planner falls back and says why).

    The planner's view leaves out frontier candidates the robot already stands on
    (``candidates.min_distance_m``): chosen, they would be reached at once and the
    robot would ask again from the same place, for ever.
    """

    high_level = True

    def __init__(self, name: str, planner: Planner) -> None:
        self.name = name
        self.planner = planner
        self.scorer_name = planner.scorer.name

    def decide(self, belief: Grid2D | VoxelGrid, robot_xy, goal_xy, exclude_xy=()) -> Decision:
        return self.planner.decide(belief, robot_xy, goal_xy, exclude_xy)


def make_sim_planner(
    name: str,
    settings: Settings | None = None,
    world: World | None = None,
    model: str | None = None,
) -> DynusPlanner | SubgoalPlanner:
    """The simulated planner called ``name`` (one of :data:`PLANNERS`).

    ``model`` is the VLM spec (``openai:NAME``, ``replay:PATH``, ...) for ``vlm``;
    without it ``settings.vlm.model`` is used, and if neither is set that is an
    error. ``world`` is needed by ``oracle`` only, which alone sees the truth.
    """
    settings = settings or Settings()
    if name not in PLANNERS:
        raise ConfigError(f"unknown planner {name!r}; choose one of {', '.join(PLANNERS)}")
    scorer_name = PLANNERS[name]
    if scorer_name is None:
        return DynusPlanner()
    truth = None
    if scorer_name == "vlm":
        model = model or settings.vlm.model
        if not model:
            raise ConfigError("the vlm planner needs a model: pass --model SPEC (e.g. openai:gpt-4.1)")
        settings = settings.updated(vlm={"model": model})
    elif scorer_name == "oracle":
        if world is None:
            raise ConfigError("the oracle planner needs the simulated world (it alone sees the truth)")
        truth = world.truth_2d
    scorer = make_scorer(scorer_name, settings, truth=truth)
    return SubgoalPlanner(name, Planner(settings, scorer=scorer))
