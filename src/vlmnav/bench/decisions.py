"""A labelled decision set: snapshots where planners had to decide, with the true answer.

Each :class:`Snapshot` is one decision as a planner met it in a simulated episode: the
robot's observed 2D map (cropped to what it knows, and a cell of unknown around), the
robot, the goal, and every candidate as :func:`~vlmnav.candidates.view.build_planning_view`
builds it from that map, each labelled from the ground truth: ``true_route_m``, the
known geodesic to it plus the true shortest path on to the goal with the robot's
clearance (what :class:`~vlmnav.scoring.oracle.OracleScorer` minimises), and
``regret_m``, that minus the best candidate's.

:func:`build_decision_set` makes the set with one seeded call: episodes of the structural
offline scorer and of greedy frontier on the bundled suites ``dev-maps`` (the 17 real
buildings), ``paper`` (the Willow Garage office) and ``procedural`` (offices), every
decision with at least two candidates recorded (a straight-on decision repeated half a
metre on with the same candidates counts once), at most ``per_episode`` of them per
episode, evenly spread. It writes ``decisions.json`` (the index, the labels) and
``decisions.npz`` (the maps, compressed); :func:`load_decision_set` reads them back.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.bench.store import ResultsWriter, latest_rows, read_rows
from vlmnav.bench.suite import EpisodeSpec, expand_suite, load_suite
from vlmnav.candidates.view import PlanningView, ViewRepeats, build_planning_view
from vlmnav.errors import ConfigError
from vlmnav.maps.grid import UNKNOWN, Grid2D
from vlmnav.planner.planner import Planner
from vlmnav.scoring.greedy import GreedyFrontierScorer
from vlmnav.scoring.offline import OfflineScorer
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings

#: Bumped whenever what a snapshot holds or how it is labelled changes.
DECISION_SET_VERSION = 1
SUITES = ("dev-maps", "paper", "procedural")
BEHAVIOURS = ("structural", "greedy-frontier")
#: A view this close to the last one recorded, with the same labels, is the same decision.
REPEAT_M = 1.0


@dataclass
class Snapshot:
    """One decision: the observed map, the robot, the goal, the labelled candidates."""

    id: str
    world: str
    behaviour: str
    robot_xy: tuple[float, float]
    goal_xy: tuple[float, float]
    resolution: float
    origin: tuple[float, float]
    candidates: list[dict[str, Any]]
    states: np.ndarray = field(repr=False)
    exclude_xy: list[tuple[float, float]] = field(default_factory=list)

    @property
    def grid(self) -> Grid2D:
        return Grid2D(self.states, self.resolution, self.origin)

    @property
    def best(self) -> str:
        """The label of the candidate of least true route."""
        return min(self.candidates, key=lambda c: c["true_route_m"])["label"]

    @property
    def straight_on_best(self) -> bool:
        """Is straight on (P/K) the best candidate, to within half a metre of true route?"""
        return any(c["kind"] == "projection" and c["regret_m"] <= 0.5 for c in self.candidates)

    def view(self, settings: Settings | None = None) -> PlanningView:
        """The planning view, rebuilt from the stored map as the planner built it."""
        return build_planning_view(self.grid, self.robot_xy, self.goal_xy, settings or Settings(), self.exclude_xy)

    def index_entry(self) -> dict[str, Any]:
        d = asdict(self)
        d.pop("states")
        return d


def label_candidates(view: PlanningView, oracle: OracleScorer) -> list[dict[str, Any]] | None:
    """Each candidate of ``view`` with its true route and regret; ``None`` when no
    candidate has a true route to the goal."""
    routes = oracle.true_route_m(view)
    finite = [r for r in routes.values() if math.isfinite(r)]
    if not finite:
        return None
    best = min(finite)
    return [
        {
            "label": c.label, "kind": c.kind, "world": [float(c.world[0]), float(c.world[1])],
            "geodesic_m": float(c.geodesic_m), "true_route_m": routes[c.label],
            "regret_m": routes[c.label] - best,
        }
        for c in view.candidates
    ]


class _Recorder:
    """Scores with ``behaviour`` and keeps each view worth a snapshot, labelled."""

    def __init__(self, behaviour, truth: Grid2D, settings: Settings) -> None:
        self.behaviour = behaviour
        self.name = behaviour.name
        self.oracle = OracleScorer(truth, settings)
        self.kept: list[tuple[PlanningView, list[dict[str, Any]]]] = []
        self.repeats = ViewRepeats(REPEAT_M)

    def score(self, view: PlanningView):
        if len(view.candidates) >= 2 and not self.repeats.repeats(view):
            labels = label_candidates(view, self.oracle)
            if labels is not None and all(math.isfinite(c["true_route_m"]) for c in labels):
                self.repeats.note(view)
                self.kept.append((view, labels))
        return self.behaviour.score(view)


def _crop(grid: Grid2D, k: int) -> tuple[np.ndarray, tuple[float, float]]:
    """The known part of ``grid`` with a cell of unknown around it: the states, the origin.

    The crop starts on a multiple of ``k`` cells from the map's corner, where the planning
    window's blocks lie (:mod:`vlmnav.perception.window`): the view rebuilt from it is the
    one the planner built."""
    known = np.argwhere(grid.states != UNKNOWN)
    start = (known.min(axis=0) - 1) // k * k  # may lie before the map: unknown there
    end = known.max(axis=0) + 2
    states = np.full(tuple(end - start), UNKNOWN, np.uint8)
    src_lo, src_hi = np.maximum(start, 0), np.minimum(end, grid.shape)
    dst = src_lo - start
    states[dst[0]:dst[0] + src_hi[0] - src_lo[0], dst[1]:dst[1] + src_hi[1] - src_lo[1]] = (
        grid.states[src_lo[0]:src_hi[0], src_lo[1]:src_hi[1]]
    )
    r = grid.resolution
    return states, (grid.origin[0] + start[0] * r, grid.origin[1] + start[1] * r)


def snapshots_of_episode(spec: EpisodeSpec, behaviour: str, per_episode: int) -> list[Snapshot]:
    """The snapshots of one episode of ``behaviour`` on ``spec``'s world and pair."""
    from vlmnav.sim.episode import run_episode
    from vlmnav.sim.planners import SubgoalPlanner
    from vlmnav.sim.worlds import load_world

    settings = Settings.model_validate(spec.settings)
    world = load_world(spec.world_spec, settings)
    scorer = OfflineScorer(settings) if behaviour == "structural" else GreedyFrontierScorer()
    recorder = _Recorder(scorer, world.truth_2d, settings)
    planner = SubgoalPlanner(behaviour, Planner(settings, scorer=recorder))
    run_episode(world, spec.start, spec.goal, planner, settings, seed=spec.seed)
    kept = recorder.kept
    if len(kept) > per_episode:
        kept = [kept[i] for i in np.linspace(0, len(kept) - 1, per_episode).round().astype(int)]
    out = []
    for view, labels in kept:
        states, origin = _crop(view.map, view.window.k)
        key = f"{spec.id}:{behaviour}:{view.robot_xy[0]:.3f},{view.robot_xy[1]:.3f}"
        out.append(Snapshot(
            id=hashlib.sha256(key.encode()).hexdigest()[:12], world=spec.world, behaviour=behaviour,
            robot_xy=tuple(float(v) for v in view.robot_xy), goal_xy=tuple(float(v) for v in view.goal_xy),
            resolution=float(view.map.resolution), origin=origin, candidates=labels, states=states,
            exclude_xy=[(float(x), float(y)) for x, y in view.excluded_xy],
        ))
    return out


def _job(args) -> list[Snapshot]:
    spec_json, behaviour, per_episode = args
    return snapshots_of_episode(EpisodeSpec.model_validate_json(spec_json), behaviour, per_episode)


def build_decision_set(out: str | Path, seed: int = 0, per_episode: int = 8, jobs: int = 2) -> dict[str, Any]:
    """Build the decision set into ``out`` (see the module docstring); its summary."""
    if per_episode < 1 or jobs < 1:
        raise ConfigError(f"per_episode and jobs must be at least 1, got {per_episode} and {jobs}")
    specs = []
    for name in SUITES:
        suite = load_suite(name)
        update: dict[str, Any] = {"seed": seed}
        if suite.sample is not None:
            update["sample"] = suite.sample.model_copy(update={"seed": seed})
        suite = suite.model_copy(update=update)
        specs += expand_suite(suite, planners=["dynus"], trials=1)
    work = [(s.model_dump_json(), b, per_episode) for s in specs for b in BEHAVIOURS]
    with ProcessPoolExecutor(jobs) as pool:
        snapshots = [snap for batch in pool.map(_job, work) for snap in batch]
    return write_decision_set(snapshots, out, {"seed": seed, "per_episode": per_episode, "suites": list(SUITES)})


def summarize(snapshots: list[Snapshot]) -> dict[str, Any]:
    """Counts: snapshots, buildings, and the share where straight on is not the best."""
    n = len(snapshots)
    return {
        "snapshots": n,
        "worlds": len({s.world for s in snapshots}),
        "straight_on_not_best": sum(not s.straight_on_best for s in snapshots) / n if n else None,
        "mean_candidates": float(np.mean([len(s.candidates) for s in snapshots])) if n else None,
    }


def write_decision_set(snapshots: list[Snapshot], out: str | Path, made_by: dict[str, Any]) -> dict[str, Any]:
    """``decisions.json`` and ``decisions.npz`` in ``out``; the summary."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(snapshots)
    index = {"version": DECISION_SET_VERSION, "made_by": made_by, "summary": summary,
             "snapshots": [s.index_entry() for s in snapshots]}
    np.savez_compressed(out / "decisions.npz", **{s.id: s.states for s in snapshots})
    (out / "decisions.json").write_text(json.dumps(index, indent=1) + "\n", encoding="utf-8")
    return summary


def load_decision_set(folder: str | Path) -> list[Snapshot]:
    """The snapshots in ``folder``; :class:`ConfigError` naming what is missing or of another version."""
    folder = Path(folder)
    try:
        index = json.loads((folder / "decisions.json").read_text(encoding="utf-8"))
        maps = np.load(folder / "decisions.npz", allow_pickle=False)
    except (OSError, ValueError) as exc:
        raise ConfigError(f"cannot read the decision set in {str(folder)!r}: {exc}") from None
    if index.get("version") != DECISION_SET_VERSION:
        raise ConfigError(
            f"the decision set in {str(folder)!r} is version {index.get('version')!r}; this vlmnav reads "
            f"version {DECISION_SET_VERSION}: build it again (vlmnav decisions build)"
        )
    with maps:
        return [
            Snapshot(**{**entry, "robot_xy": tuple(entry["robot_xy"]), "goal_xy": tuple(entry["goal_xy"]),
                        "origin": tuple(entry["origin"]), "exclude_xy": [tuple(p) for p in entry["exclude_xy"]]},
                     states=maps[entry["id"]])
            for entry in index["snapshots"]
        ]


# -- evaluating a scorer on the set ------------------------------------------------

#: Scorers ``vlmnav decisions eval`` knows: the planner's, and two references.
EVAL_SCORERS = ("offline", "structural", "learned", "greedy-frontier", "straight-on", "oracle", "vlm")
#: A choice this close to the best candidate's true route counts as the best (top-1).
TOP1_M = 0.5


def _choose(snapshot: Snapshot, scorer: str, planner: Planner | None, settings: Settings) -> dict[str, Any]:
    """One snapshot decided by ``scorer``: the choice and the beliefs, with the model's cost."""
    labels = [c["label"] for c in snapshot.candidates]
    if scorer in ("oracle", "straight-on"):
        if scorer == "oracle":
            choice = snapshot.best
        else:  # the baseline's own heading: P or K, where there is one
            choice = next((c["label"] for c in snapshot.candidates if c["kind"] == "projection"), None)
        return {"choice": choice, "beliefs": {k: float(k == choice) for k in labels}, "cost_usd": 0.0}
    decision = planner.decide_view(snapshot.view(settings))
    beliefs = {s.label: float(s.belief) for s in decision.scores}
    return {
        "choice": decision.label or None, "beliefs": {k: beliefs.get(k, 0.0) for k in labels},
        "source": decision.source, "fallback_reason": decision.fallback_reason,
        "latency_s": decision.model_latency_s if decision.model_latency_s is not None
        else decision.timings.get("scoring_s"),
        "input_tokens": decision.input_tokens, "output_tokens": decision.output_tokens,
        "cost_usd": decision.cost_usd, "vlm_calls": int(decision.samples_requested > 0),
    }


def evaluate_snapshot(snapshot: Snapshot, scorer: str, planner: Planner | None, settings: Settings) -> dict[str, Any]:
    """The result of one snapshot: the choice, its regret, the belief given to the best."""
    out = {"id": snapshot.id, "world": snapshot.world, "best": snapshot.best, **_choose(snapshot, scorer, planner, settings)}
    regret = {c["label"]: c["regret_m"] for c in snapshot.candidates}
    out["regret_m"] = regret.get(out["choice"], max(regret.values()))  # no choice: the worst
    out["belief_best"] = out["beliefs"].get(snapshot.best, 0.0)
    return out


def summarize_results(rows: list[dict[str, Any]]) -> dict[str, Any]:
    """Top-1 (regret at most :data:`TOP1_M`), regret, and the beliefs' log-loss and Brier score
    against the best candidate."""
    if not rows:
        return {"snapshots": 0}
    regret = np.array([r["regret_m"] for r in rows])
    best = np.array([r["belief_best"] for r in rows])
    brier = [sum((b - float(k == r["best"])) ** 2 for k, b in r["beliefs"].items()) for r in rows]
    costs = [r.get("cost_usd") for r in rows]
    return {
        "snapshots": len(rows),
        "top1": float(np.mean(regret <= TOP1_M)),
        "mean_regret_m": float(regret.mean()),
        "median_regret_m": float(np.median(regret)),
        "over_5m": float(np.mean(regret > 5.0)),
        "log_loss": float(np.mean(-np.log(np.clip(best, 1e-6, 1.0)))),
        "brier": float(np.mean(brier)),
        "vlm_calls": int(sum(r.get("vlm_calls", 0) for r in rows)),
        "cost_usd": None if any(c is None for c in costs) else float(sum(c or 0.0 for c in costs)),
    }


def evaluate_decision_set(
    snapshots: list[Snapshot],
    scorer: str,
    settings: Settings | None = None,
    out: str | Path | None = None,
    progress=None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every snapshot decided by ``scorer`` (one of :data:`EVAL_SCORERS`); the rows and their summary.

    With ``out``, each row is appended to ``out/results.jsonl`` as it is made and rows
    already there are kept: a stopped run goes on where it was.
    """
    if scorer not in EVAL_SCORERS:
        raise ConfigError(f"unknown scorer {scorer!r}; choose one of {', '.join(EVAL_SCORERS)}")
    settings = settings or Settings()
    planner = None
    if scorer not in ("oracle", "straight-on"):
        from vlmnav.scoring.factory import make_scorer

        name = {"greedy-frontier": "greedy"}.get(scorer, scorer)
        planner = Planner(settings, scorer=make_scorer(name, settings))
    writer = None if out is None else ResultsWriter(Path(out) / "results.jsonl")
    rows = []
    with writer or contextlib.nullcontext():
        # a stopped run's rows stand (a torn last line is cut when the writer opens)
        done = {} if writer is None else latest_rows(read_rows(writer.path))
        for s in snapshots:
            row = done.get(s.id)
            if row is None:
                row = evaluate_snapshot(s, scorer, planner, settings)
                if writer is not None:
                    writer.append(row)
            rows.append(row)
            if progress is not None:
                progress()
    return rows, summarize_results(rows)
