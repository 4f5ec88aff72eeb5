"""The learned subgoal scorer: what a network trained on floor plans expects of each candidate.

For every candidate the network (:mod:`~vlmnav.scoring.learned.network`) reads the
candidate's crops of the observed map and a few numbers (:mod:`~vlmnav.scoring.learned.inputs`)
and predicts, as Learning over Subgoals Planning does (LSP: Stein, Bradley, Roy, CoRL 2018):

* ``p`` -- the probability that the unknown space beyond the candidate leads to the goal;
* ``success_m`` -- the cost from the candidate on to the goal through it if it does, as a
  multiple of the route estimated through space not seen occupied
  (:func:`~vlmnav.scoring.offline.estimated_routes`);
* ``explore_m`` -- the cost of exploring beyond it and coming back if it does not;

and, beside them, ``to_go_m``: the true distance from the candidate on to the goal,
through known space or unknown, the number the oracle chooses by.

Two decision rules use them (``learned.decision``, :func:`decision_costs`): ``lsp``, the
least expected cost over orderings of the candidates
(:func:`~vlmnav.scoring.learned.ordering.first_subgoal_costs`), and ``to_go``, the known
geodesic plus the predicted distance on. Beliefs are a softmax over the costs, with a
temperature calibrated on held-out decisions of buildings never trained on: a belief is
the chance that the candidate's way is the fastest. The model was trained (``vlmnav
train``) on HouseExpo floor plans and procedural buildings only; it reads nothing but
the planning view.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from vlmnav.candidates.view import PlanningView
from vlmnav.errors import ConfigError
from vlmnav.perception.geodesic import GridGraph
from vlmnav.perception.projection import crop_padded
from vlmnav.perception.window import block_stack
from vlmnav.scoring.base import CandidateScore, ScoreResult
from vlmnav.scoring.learned.inputs import SCALAR_NAMES, SubgoalInputs, encode_view, network_input
from vlmnav.scoring.learned.network import SubgoalModel, load_subgoal_model
from vlmnav.scoring.learned.ordering import first_subgoal_costs
from vlmnav.scoring.offline import estimated_routes, softmax_beliefs
from vlmnav.settings import LearnedScorerSettings, Settings

_ROUTE = SCALAR_NAMES.index("route_m")
_TO_GOAL = SCALAR_NAMES.index("to_goal_m")
_GEODESIC = SCALAR_NAMES.index("geodesic_m")
_PROJECTION = SCALAR_NAMES.index("projection")


@dataclass
class SubgoalPredictions:
    """One view's predictions and costs, per candidate (metres; ``p`` a probability).

    ``base_m`` is what ``success_m`` and ``to_go_m`` are multiples of (the route
    estimate, or the straight line where seen walls block every way); ``to_go_m`` the
    predicted true distance on to the goal (``None``: a model without that output);
    ``cost_m`` the cost of heading for the candidate first as the decision rule
    reckons it (straight on's preference included).
    """

    p: np.ndarray
    success_m: np.ndarray
    explore_m: np.ndarray
    base_m: np.ndarray
    robot_m: np.ndarray
    between_m: np.ndarray
    cost_m: np.ndarray
    to_go_m: np.ndarray | None = None


def interpret_outputs(raw: np.ndarray, base_m: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``(p, success_m, explore_m)`` from the network's raw outputs ``(n, 3)``: a logit, the
    log of ``success_m / base_m`` and ``log(1 + explore_m)``.

    >>> p, s, e = interpret_outputs(np.array([[0.0, np.log(1.5), np.log(7.0)]]), np.array([10.0]))
    >>> float(p[0]), round(float(s[0]), 6), round(float(e[0]), 6)
    (0.5, 15.0, 6.0)
    """
    raw = np.asarray(raw, np.float64)
    p = 1.0 / (1.0 + np.exp(-np.clip(raw[:, 0], -30, 30)))
    success = base_m * np.exp(np.clip(raw[:, 1], -1.0, 4.0))
    explore = np.expm1(np.clip(raw[:, 2], 0.0, 8.0))
    return p, success, explore


def decision_costs(
    raw: np.ndarray, scalars: np.ndarray, between_m: np.ndarray, s: LearnedScorerSettings
) -> SubgoalPredictions:
    """One decision's predictions and costs from the network's raw outputs ``(n, 3 or 4)``,
    the candidates' raw scalars and the known distances between them, as ``s`` says:

    * ``lsp``: the least expected cost of an ordering that begins with the candidate
      (:func:`~vlmnav.scoring.learned.ordering.first_subgoal_costs`); when no candidate
      is at least ``min_success`` likely to lead to the goal, straight on is the cheapest;
    * ``to_go`` (a network with a fourth output): the known geodesic plus the predicted
      true distance on;

    then straight on (P / K) ``straight_on_margin_m`` cheaper.

    >>> from vlmnav.settings import LearnedScorerSettings
    >>> scalars = np.zeros((2, len(SCALAR_NAMES)), np.float32)
    >>> scalars[:, _ROUTE] = 10.0; scalars[:, _GEODESIC] = [2.0, 3.0]; scalars[1, _PROJECTION] = 1.0
    >>> raw = np.array([[5.0, 0.0, 0.0, 0.0], [5.0, 0.0, 0.0, np.log(0.5)]])    # both surely the way
    >>> lsp = decision_costs(raw, scalars, np.zeros((2, 2)), LearnedScorerSettings(decision="lsp", straight_on_margin_m=0))
    >>> [round(float(c), 2) for c in lsp.cost_m]            # 2 + 10 and 3 + 10, nearly surely
    [12.0, 13.0]
    >>> to_go = decision_costs(raw, scalars, np.zeros((2, 2)), LearnedScorerSettings(decision="to_go", straight_on_margin_m=0))
    >>> [round(float(c), 2) for c in to_go.cost_m]          # 2 + 10 and 3 + 5
    [12.0, 8.0]
    >>> default = decision_costs(raw, scalars, np.zeros((2, 2)), LearnedScorerSettings())
    >>> [round(float(c), 2) for c in default.cost_m]        # lsp, straight on 4 m cheaper
    [12.0, 9.0]
    """
    base = success_base_m(scalars)
    p, success, explore = interpret_outputs(raw, base)
    robot = scalars[:, _GEODESIC].astype(np.float64)
    straight_on = scalars[:, _PROJECTION] > 0.5
    to_go = base * np.exp(np.clip(raw[:, 3], -3.0, 4.0)) if raw.shape[1] > 3 else None
    if s.decision == "to_go":
        if to_go is None:
            raise ConfigError("the to_go decision needs a subgoal model with a fourth output (vlmnav train)")
        cost = robot + to_go
    else:
        cost = first_subgoal_costs(p, success, explore, robot, between_m)
        if straight_on.any() and p.max() < s.min_success:
            cost = np.where(straight_on, cost.min() - 1.0, cost)
    if s.straight_on_margin_m:
        cost = cost - s.straight_on_margin_m * straight_on
    return SubgoalPredictions(p, success, explore, base, robot, between_m, cost, to_go)


def success_base_m(scalars: np.ndarray) -> np.ndarray:
    """What the predicted cost on is a multiple of: the estimated route, or the straight
    line to the goal where seen walls block every way (at least 0.5 m)."""
    route = scalars[:, _ROUTE].astype(np.float64)
    return np.maximum(np.where(np.isfinite(route), route, scalars[:, _TO_GOAL]), 0.5)


def between_candidates_m(view: PlanningView) -> np.ndarray:
    """Known distances between the candidates (metres): shortest ways through the
    blocks of the VLM window that hold a cell the robot reaches, at most the way back
    through the robot (``geodesic_i + geodesic_j``).

    >>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> import math
    >>> d = between_candidates_m(view)      # C1, C2 on the strip's long sides, P at its east end
    >>> # no wall between them: the straight lines, on 0.4 m blocks
    >>> pairs = [(0, 1), (0, 2), (1, 2)]
    >>> straight = [math.dist(view.candidates[i].world, view.candidates[j].world) for i, j in pairs]
    >>> all(s - 0.6 <= d[i, j] <= 1.09 * s + 0.6 for s, (i, j) in zip(straight, pairs))
    True
    """
    cands = view.candidates
    n = len(cands)
    geo = np.array([c.geodesic_m for c in cands])
    through_robot = geo[:, None] + geo[None, :]
    np.fill_diagonal(through_robot, 0.0)
    if n < 2:
        return through_robot
    w = view.window
    k, size = w.k, w.size_cells
    part = (slice(w.cell0[0], w.cell0[0] + k * size), slice(w.cell0[1], w.cell0[1] + k * size))
    blocks = block_stack(crop_padded(view.passable, part, False), k).any(axis=0)
    ends = []
    for c in cands:
        bx, by = w.block_of_cell(c.cell)
        ends.append((min(max(bx, 0), size - 1), min(max(by, 0), size - 1)))
    for b in ends:
        blocks[b] = True
    d = GridGraph(blocks).distances_each(ends) * w.grid.resolution
    ix, iy = np.array(ends).T
    out = np.minimum(d[:, ix, iy], through_robot)
    out = np.minimum(out, out.T)
    np.fill_diagonal(out, 0.0)
    return out


class LearnedScorer:
    """Beliefs from a network trained on floor plans, combined as LSP does.

    Parameters
    ----------
    settings
        ``settings.learned`` holds the scorer's parameters (the model file, straight
        on's preference); ``settings.offline`` how routes are estimated.
    model
        A :class:`~vlmnav.scoring.learned.network.SubgoalModel` to use instead of the
        one ``settings.learned.model`` names (default: the bundled one).

    Examples
    --------
    >>> from vlmnav.maps.grid import FREE, UNKNOWN, Grid2D
    >>> from vlmnav.candidates.view import build_planning_view
    >>> s = np.full((200, 40), UNKNOWN, np.uint8); s[:100, 5:35] = FREE
    >>> view = build_planning_view(Grid2D(s, 0.1), (2.0, 2.0), (12.0, 2.0))
    >>> result = LearnedScorer().score(view)
    >>> sorted(result.beliefs) == view.labels, round(sum(result.beliefs.values()), 6)
    (True, 1.0)
    >>> "expected on to the goal" in result.scores[0].justifications[0]
    True
    """

    name = "learned"

    def __init__(self, settings: Settings | None = None, model: SubgoalModel | None = None) -> None:
        self.settings = settings or Settings()
        self.model = model or load_subgoal_model(self.settings.learned.model)

    def encode(self, view: PlanningView) -> SubgoalInputs:
        """The candidates as the network sees them."""
        return encode_view(view, estimated_routes(view, self.settings.offline), self.model.spec)

    def predict(self, view: PlanningView, inputs: SubgoalInputs | None = None) -> SubgoalPredictions:
        """The network's predictions and the expected costs of every candidate."""
        inputs = self.encode(view) if inputs is None else inputs
        local, wide, scalars = network_input(inputs.local, inputs.wide, inputs.scalars, self.model.spec)
        raw = self.model.outputs(local, wide, scalars)
        return decision_costs(raw, inputs.scalars, between_candidates_m(view), self.settings.learned)

    def score(self, view: PlanningView) -> ScoreResult:
        if not view.candidates:
            return ScoreResult(scores=[], source=self.name, fallback_reason="no candidates")
        pr = self.predict(view)
        beliefs = softmax_beliefs(pr.cost_m, self.model.temperature_m)
        scores = [
            CandidateScore(
                label=c.label,
                belief=float(b),
                median=float(b),
                justifications=[describe(pr, i)],
            )
            for i, (c, b) in enumerate(zip(view.candidates, beliefs, strict=True))
        ]
        return ScoreResult(scores=scores, source=self.name)


def describe(pr: SubgoalPredictions, i: int) -> str:
    """The justification of candidate ``i``: the learned evidence in words.

    >>> pr = SubgoalPredictions(np.array([0.62]), np.array([14.2]), np.array([3.0]), np.array([11.0]),
    ...                         np.array([4.5]), np.zeros((1, 1)), np.array([22.4]), np.array([17.9]))
    >>> describe(pr, 0)
    '17.9 m expected on to the goal (11.0 m estimated through space not seen occupied); 62 % likely to lead there through the unknown beyond, 14 m if it does, 3 m to explore and come back if not; 4.5 m from the robot; cost 22.4 m'
    """
    on = "" if pr.to_go_m is None else (
        f"{pr.to_go_m[i]:.1f} m expected on to the goal ({pr.base_m[i]:.1f} m estimated through space "
        "not seen occupied); "
    )
    return (
        on + f"{pr.p[i]:.0%}".replace("%", " %")
        + f" likely to lead there through the unknown beyond, {pr.success_m[i]:.0f} m if it does, "
        f"{pr.explore_m[i]:.0f} m to explore and come back if not; {pr.robot_m[i]:.1f} m from the robot; "
        f"cost {pr.cost_m[i]:.1f} m"
    )
