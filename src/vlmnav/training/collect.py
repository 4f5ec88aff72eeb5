"""Training data: decisions recorded in simulated episodes, with their true labels.

An episode runs in a training world (a HouseExpo plan, a procedural office or house
whose seed no evaluation uses) with a *behaviour* planner choosing the subgoals: the
oracle, today's structural offline scorer, or the learned scorer being trained (the
states it leads itself into, as DAgger collects them). With probability ``epsilon`` a
decision takes a random candidate instead, so that the data also holds the states
after a wrong turn. At every decision the candidates are encoded exactly as the
learned scorer encodes them (:func:`~vlmnav.scoring.learned.inputs.encode_view`) and
labelled from the truth (:func:`~vlmnav.training.labels.subgoal_labels`).

Each episode's records go to one compressed ``.npz`` file, written whole when the
episode ends (a killed collection loses only the episodes under way; files already
there are skipped when it runs again).
"""

from __future__ import annotations

import json
import math
import zlib
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vlmnav.candidates.view import ViewRepeats
from vlmnav.errors import MapError
from vlmnav.planner.planner import Planner
from vlmnav.scoring.base import CandidateScore, ScoreResult
from vlmnav.scoring.learned.inputs import InputSpec, encode_view
from vlmnav.scoring.learned.network import SubgoalModel, load_subgoal_model
from vlmnav.scoring.learned.scorer import LearnedScorer, between_candidates_m
from vlmnav.scoring.offline import OfflineScorer, estimated_routes
from vlmnav.scoring.oracle import OracleScorer
from vlmnav.settings import Settings
from vlmnav.sim.episode import run_episode
from vlmnav.sim.planners import SubgoalPlanner
from vlmnav.sim.procedural import sample_start_goal
from vlmnav.sim.worlds import World, load_world
from vlmnav.training.floorplans import PREFIX, plan_world, read_index
from vlmnav.training.labels import subgoal_labels

#: Behaviours that can drive a collection episode.
BEHAVIOURS = ("oracle", "structural", "learned")


@dataclass(frozen=True)
class EpisodeJob:
    """One collection episode: where, from where to where, who drives, where it is written."""

    world: str
    seed: int
    behaviour: str
    epsilon: float
    out: str
    distances_m: tuple[float, ...] = (10.0, 6.0)
    floorplans: str | None = None
    model: str | None = None


def training_world(spec: str, floorplans: str | Path | None, settings: Settings) -> World:
    """A world by spec: ``houseexpo:<id>`` (a plan of the corpus at ``floorplans``) or any
    spec :func:`~vlmnav.sim.worlds.load_world` takes."""
    if spec.startswith(PREFIX):
        if floorplans is None:
            raise MapError(f"world {spec!r} needs the floor-plan corpus (--floorplans)")
        plan_id = spec[len(PREFIX):]
        plan = next((p for p in _index(str(floorplans)) if p.id == plan_id), None)
        if plan is None:
            raise MapError(f"no plan {plan_id!r} in the floor-plan corpus {floorplans}")
        return plan_world(floorplans, plan, settings)
    return load_world(spec, settings)


_INDEXES: dict[str, list] = {}


def _index(root: str) -> list:
    if root not in _INDEXES:
        _INDEXES[root] = read_index(root)
    return _INDEXES[root]


def sample_pair(world: World, seed: int, distances_m: tuple[float, ...], settings: Settings):
    """A start/goal pair whose straight line crosses walls (detour ratio >= 1.3), at least
    the first of ``distances_m`` apart that the world has; ``None`` when none is."""
    rng = np.random.default_rng([seed, zlib.crc32(world.name.encode())])
    for d in distances_m:
        try:
            return sample_start_goal(world, rng, d, 1.3, settings=settings)
        except MapError:
            continue
    return None


class RecordingScorer:
    """Scores with ``behaviour`` (a random candidate with probability ``epsilon``) and
    records every view's encoded candidates and labels (but a view with the same labels
    as the last one recorded, the robot within a metre of where it was then)."""

    name = "recording"

    def __init__(self, behaviour, world: World, goal, settings: Settings, spec, epsilon: float, seed: int) -> None:
        self.behaviour, self.settings, self.spec, self.epsilon = behaviour, settings, spec, epsilon
        self.truth = world.truth_2d
        self.passable = world.passable
        self.to_goal = OracleScorer(world.truth_2d, settings).distance_to_goal(goal)
        self.structural = behaviour if isinstance(behaviour, OfflineScorer) else OfflineScorer(settings)
        self.rng = np.random.default_rng(seed)
        self.records: list[dict[str, Any]] = []
        self.repeats = ViewRepeats(within_m=1.0)

    def score(self, view) -> ScoreResult:
        result = self.behaviour.score(view)
        if not view.candidates:
            return result
        if self.repeats.repeats(view):
            return self._explore(view, result)
        labels = subgoal_labels(view, self.truth, self.passable, self.to_goal)
        if labels is not None:
            self.repeats.note(view)
            inputs = encode_view(view, estimated_routes(view, self.settings.offline), self.spec)
            structural = result if self.structural is self.behaviour else self.structural.score(view)
            self.records.append({
                "local": inputs.local, "wide": inputs.wide, "scalars": inputs.scalars,
                "success": labels.success, "success_m": labels.success_m, "explore_m": labels.explore_m,
                "true_route_m": labels.true_route_m, "between_m": between_candidates_m(view),
                "structural_pick": view.labels.index(structural.best_label(view)) if structural.scores else -1,
            })
        return self._explore(view, result)

    def _explore(self, view, result: ScoreResult) -> ScoreResult:
        """``result``, or with probability ``epsilon`` all belief on a random candidate."""
        if self.epsilon > 0 and self.rng.random() < self.epsilon:
            pick = view.candidates[int(self.rng.integers(len(view.candidates)))].label
            scores = [CandidateScore(label=c.label, belief=float(c.label == pick)) for c in view.candidates]
            return ScoreResult(scores=scores, source=result.source)
        return result


def _behaviour(job: EpisodeJob, world: World, settings: Settings, model: SubgoalModel | None):
    if job.behaviour == "oracle":
        return OracleScorer(world.truth_2d, settings)
    if job.behaviour == "structural":
        return OfflineScorer(settings)
    if job.behaviour == "learned":
        return LearnedScorer(settings, model)
    raise ValueError(f"unknown behaviour {job.behaviour!r}; choose one of {', '.join(BEHAVIOURS)}")


def pack_records(records: list[dict[str, Any]], max_candidates: int) -> dict[str, np.ndarray]:
    """One episode's records as flat arrays: per candidate (``local``, ``wide``, ``scalars``,
    labels, ``decision``: its decision's index) and per decision (``between_m``, padded
    with ``nan`` to ``max_candidates``)."""
    if not records:
        return {}
    out = {key: np.concatenate([r[key] for r in records]) for key in (
        "local", "wide", "scalars", "success", "success_m", "explore_m", "true_route_m")}
    for key in ("success_m", "explore_m", "true_route_m", "scalars"):
        out[key] = out[key].astype(np.float32)
    out["decision"] = np.concatenate([np.full(len(r["success"]), i, np.int32) for i, r in enumerate(records)])
    between = np.full((len(records), max_candidates, max_candidates), np.nan, np.float32)
    for i, r in enumerate(records):
        n = len(r["success"])
        between[i, :n, :n] = r["between_m"]
    out["between_m"] = between
    out["structural_pick"] = np.array([r["structural_pick"] for r in records], np.int32)
    return out


def run_job(job: EpisodeJob) -> dict[str, Any]:
    """Run one collection episode and write its records to ``job.out``; its summary."""
    settings = Settings().updated(sim={"max_sim_time_s": 900.0})
    world = training_world(job.world, job.floorplans, settings)
    pair = sample_pair(world, job.seed, job.distances_m, settings)
    out = Path(job.out)
    if pair is None:
        summary = {**asdict(job), "success": False, "reason": "no start/goal pair", "decisions": 0}
        _write(out, summary, {})
        return summary
    start, goal = pair
    model = load_subgoal_model(job.model) if job.behaviour == "learned" else None
    recorder = RecordingScorer(
        _behaviour(job, world, settings, model), world, goal, settings, InputSpec(), job.epsilon, job.seed
    )
    planner = SubgoalPlanner(job.behaviour, Planner(settings, scorer=recorder))
    result = run_episode(world, start, goal, planner, settings, seed=job.seed)
    summary = {
        **asdict(job),
        "start": list(start),
        "goal": list(goal),
        "success": result.success,
        "reason": result.reason,
        "path_length_m": result.path_length_m,
        "optimal_length_m": result.optimal_length_m,
        "decisions": len(recorder.records),
        "wall_time_s": result.wall_time_s,
    }
    _write(out, summary, pack_records(recorder.records, settings.candidates.max_candidates))
    return summary


def _write(out: Path, summary: dict[str, Any], arrays: dict[str, np.ndarray]) -> None:
    """Write one episode's file whole (a temporary file renamed: never half a file)."""
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = out.with_name(out.name + ".tmp.npz")
    np.savez_compressed(tmp, summary=np.array(json.dumps(summary, default=_json)), **arrays)
    tmp.replace(out)


def _json(value):
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, (np.floating, np.integer)):
        return value.item()
    return str(value)
