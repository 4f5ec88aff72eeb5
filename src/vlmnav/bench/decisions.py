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
episode, evenly spread. It writes ``decisions.json.gz`` (the index, the labels) and
``decisions.npz.xz`` (the maps); :func:`load_decision_set` reads them back. The set
built with seed 0 ships with the package (:data:`BUNDLED_SET`, about 1 MB).
"""

from __future__ import annotations

import contextlib
import gzip
import hashlib
import io
import json
import lzma
import math
from concurrent.futures import ProcessPoolExecutor, ThreadPoolExecutor, as_completed
from dataclasses import asdict, dataclass, field
from importlib import resources
from importlib.resources.abc import Traversable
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

#: Bumped whenever what a snapshot holds, how it is labelled or how it is stored changes.
DECISION_SET_VERSION = 2
INDEX_FILE = "decisions.json.gz"
#: Where ``vlmnav decisions eval --out DIR`` appends its rows.
RESULTS_FILE = "results.jsonl"
MAPS_FILE = "decisions.npz.xz"
#: The set ``vlmnav decisions build --seed 0`` makes, shipped with the package.
BUNDLED_SET = resources.files("vlmnav").joinpath("data", "decisions")
SUITES = ("dev-maps", "paper", "procedural")
BEHAVIOURS = ("structural", "greedy-frontier")
#: A view this close to the last one recorded, with the same labels, is the same decision.
REPEAT_M = 1.0
#: A choice this close to the best candidate's true route counts as the best (top-1).
TOP1_M = 0.5


@dataclass
class Snapshot:
    """One decision: the observed map, the robot, the goal, the labelled candidates."""

    id: str
    world: str
    world_spec: str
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
        """Is straight on (P/K) the best candidate, to within :data:`TOP1_M` of true route?"""
        return any(c["kind"] == "projection" and c["regret_m"] <= TOP1_M for c in self.candidates)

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
            id=hashlib.sha256(key.encode()).hexdigest()[:12], world=spec.world, world_spec=spec.world_spec,
            behaviour=behaviour,
            robot_xy=tuple(float(v) for v in view.robot_xy), goal_xy=tuple(float(v) for v in view.goal_xy),
            resolution=float(view.map.resolution), origin=origin, candidates=labels, states=states,
            exclude_xy=[(float(x), float(y)) for x, y in view.excluded_xy],
        ))
    return out


def _job(args) -> list[Snapshot]:
    spec_json, behaviour, per_episode = args
    return snapshots_of_episode(EpisodeSpec.model_validate_json(spec_json), behaviour, per_episode)


def decision_set_specs(seed: int = 0) -> list[EpisodeSpec]:
    """The episodes the set is taken from: one of each pair of :data:`SUITES`, pairs and
    episodes seeded by ``seed``."""
    specs = []
    for name in SUITES:
        suite = load_suite(name)
        update: dict[str, Any] = {"seed": seed}
        if suite.sample is not None:
            update["sample"] = suite.sample.model_copy(update={"seed": seed})
        suite = suite.model_copy(update=update)
        specs += expand_suite(suite, planners=["dynus"], trials=1)
    return specs


def build_decision_set(out: str | Path, seed: int = 0, per_episode: int = 8, jobs: int = 2) -> dict[str, Any]:
    """Build the decision set into ``out`` (see the module docstring); its summary."""
    if per_episode < 1 or jobs < 1:
        raise ConfigError(f"per_episode and jobs must be at least 1, got {per_episode} and {jobs}")
    specs = decision_set_specs(seed)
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
    """:data:`INDEX_FILE` and :data:`MAPS_FILE` in ``out``; the summary.

    The maps hold three states, mostly in long runs: xz packs them three times smaller
    than the zip deflate of ``np.savez_compressed``."""
    ids = [s.id for s in snapshots]
    if len(set(ids)) != len(ids):
        raise ValueError(f"{len(ids) - len(set(ids))} snapshots share an id with another")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    summary = summarize(snapshots)
    index = {"version": DECISION_SET_VERSION, "made_by": made_by, "summary": summary,
             "snapshots": [s.index_entry() for s in snapshots]}
    buffer = io.BytesIO()
    np.savez(buffer, **{s.id: s.states for s in snapshots})
    (out / MAPS_FILE).write_bytes(lzma.compress(buffer.getvalue(), preset=9))
    # mtime=0: the same set gives the same bytes
    with gzip.GzipFile(out / INDEX_FILE, "wb", mtime=0) as f:
        f.write((json.dumps(index, indent=1) + "\n").encode("utf-8"))
    return summary


def load_decision_set(folder: str | Path | Traversable = BUNDLED_SET) -> list[Snapshot]:
    """The snapshots in ``folder`` (default: the bundled set); :class:`ConfigError` naming
    what is missing or of another version.

    >>> snapshots = load_decision_set()
    >>> len(snapshots) >= 300, len({s.world for s in snapshots}) >= 15
    (True, True)
    """
    folder = Path(folder) if isinstance(folder, str) else folder
    try:
        index = json.loads(gzip.decompress(folder.joinpath(INDEX_FILE).read_bytes()))
    except (OSError, ValueError, EOFError) as exc:
        raise ConfigError(f"cannot read the decision set in {str(folder)!r}: {exc}") from None
    if index.get("version") != DECISION_SET_VERSION:
        raise ConfigError(
            f"the decision set in {str(folder)!r} is version {index.get('version')!r}; this vlmnav reads "
            f"version {DECISION_SET_VERSION}: build it again (vlmnav decisions build)"
        )
    try:
        maps = np.load(io.BytesIO(lzma.decompress(folder.joinpath(MAPS_FILE).read_bytes())), allow_pickle=False)
    except (OSError, ValueError, lzma.LZMAError) as exc:
        raise ConfigError(f"cannot read the maps of the decision set in {str(folder)!r}: {exc}") from None
    with maps:
        try:
            return [
                Snapshot(**{**entry, "robot_xy": tuple(entry["robot_xy"]), "goal_xy": tuple(entry["goal_xy"]),
                            "origin": tuple(entry["origin"]), "exclude_xy": [tuple(p) for p in entry["exclude_xy"]]},
                         states=maps[entry["id"]])
                for entry in index["snapshots"]
            ]
        except (KeyError, TypeError) as exc:
            raise ConfigError(f"the decision set in {str(folder)!r} is incomplete: {exc!r} missing") from None


# -- evaluating a scorer on the set ------------------------------------------------

#: Scorers ``vlmnav decisions eval`` knows: the planner's, and two references.
EVAL_SCORERS = ("offline", "structural", "learned", "greedy-frontier", "straight-on", "oracle", "vlm")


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
    scores = {s.label: s for s in decision.scores}
    return {
        "choice": decision.label or None,
        "beliefs": {k: float(scores[k].belief) if k in scores else 0.0 for k in labels},
        "mad": {k: float(scores[k].mad) for k in labels if k in scores},
        "justifications": {k: list(scores[k].justifications) for k in labels if k in scores},
        "analysis": decision.analysis,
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


def compare_results(
    a: list[dict[str, Any]], b: list[dict[str, Any]], level: float = 0.95, resamples: int = 2000, seed: int = 0,
) -> dict[str, Any]:
    """Two runs' choices on the snapshots both decided: each run's summary, the mean of
    ``b``'s regret minus ``a``'s (positive: ``a`` chose better) with its bootstrap interval,
    and how often each chose better by more than :data:`TOP1_M`.

    The interval resamples buildings, each with all its snapshots (the decisions of one
    building are not independent draws), seeded: the same rows give the same interval.

    >>> row = lambda i, world, regret: {"id": i, "world": world, "best": "C1", "regret_m": regret,
    ...                                 "belief_best": 1.0, "beliefs": {"C1": 1.0}}
    >>> a = [row(str(i), f"w{i % 4}", 0.0) for i in range(8)]
    >>> b = [row(str(i), f"w{i % 4}", 2.0 if i < 4 else 0.0) for i in range(8)]
    >>> c = compare_results(a, b)
    >>> c["snapshots"], c["worlds"], c["regret_difference_m"], c["a_better"], c["b_better"]
    (8, 4, 1.0, 4, 0)
    """
    by_id = {r["id"]: r for r in b}
    common = [r for r in a if r["id"] in by_id]
    if not common:
        raise ConfigError("the two runs share no snapshot: were they run on the same set?")
    theirs = [by_id[r["id"]] for r in common]
    diff = np.array([o["regret_m"] - r["regret_m"] for r, o in zip(common, theirs, strict=True)])
    worlds = sorted({r["world"] for r in common})
    group = np.array([worlds.index(r["world"]) for r in common])
    sums, counts = np.bincount(group, diff, len(worlds)), np.bincount(group, minlength=len(worlds))
    picks = np.random.default_rng(seed).integers(0, len(worlds), size=(resamples, len(worlds)))
    means = sums[picks].sum(axis=1) / counts[picks].sum(axis=1)
    tail = (1.0 - level) / 2
    return {
        "snapshots": len(common), "worlds": len(worlds),
        "a": summarize_results(common), "b": summarize_results(theirs),
        "regret_difference_m": float(diff.mean()),
        "interval_m": [float(np.quantile(means, tail)), float(np.quantile(means, 1.0 - tail))],
        "level": level,
        "a_better": int(np.sum(diff > TOP1_M)), "b_better": int(np.sum(diff < -TOP1_M)),
    }


#: Settings a run may change when it goes on: where its records go, how many requests at once.
_RUN_FREE_SETTINGS = {"vlm": ("transcript", "cache_dir", "max_concurrency")}


def _check_run(out: Path, run: dict[str, Any]) -> None:
    """Write ``out/run.json``, or check that the run already there is ``run``."""
    def decisive(r: dict[str, Any]) -> dict[str, Any]:
        settings = {k: dict(v) for k, v in r["settings"].items()}
        for section, names in _RUN_FREE_SETTINGS.items():
            for name in names:
                settings.get(section, {}).pop(name, None)
        return {**r, "settings": settings}

    path = out / "run.json"
    if path.is_file():
        try:
            before = json.loads(path.read_text(encoding="utf-8"))
            differs = decisive(before) != decisive(run)
        except (ValueError, KeyError, TypeError, AttributeError):
            raise ConfigError(f"{path} is not a decision-eval run record: use another --out") from None
        if differs:
            raise ConfigError(
                f"{out} holds a run of scorer {before.get('scorer')!r} with other settings or on another set: "
                "use another --out to start a new run"
            )
        return
    out.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(run, indent=1) + "\n", encoding="utf-8")


def read_run(out: str | Path) -> dict[str, Any]:
    """The ``run.json`` of a decision-eval folder: scorer, settings, set."""
    path = Path(out) / "run.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as exc:
        raise ConfigError(f"{path}: not a decision-eval folder ({exc})") from None


def read_results(out: str | Path) -> list[dict[str, Any]]:
    """The rows of a decision-eval folder, the latest of each snapshot (a resumed run's included)."""
    return list(latest_rows(read_rows(Path(out) / RESULTS_FILE)).values())


def default_parallel(scorer: str, settings: Settings) -> int:
    """Snapshots decided at once: for a VLM, as many as keep ``vlm.max_concurrency``
    requests in flight (each decision sends ``vlm.samples`` at once); for the local
    scorers, which are bound by the CPU, one worker process per core."""
    from vlmnav.bench.runner import default_jobs

    if scorer == "vlm":
        return max(1, settings.vlm.max_concurrency // settings.vlm.samples)
    return 1 if scorer in ("oracle", "straight-on") else default_jobs()


def _eval_planner(scorer: str, settings: Settings) -> Planner | None:
    """The planner that decides for ``scorer`` (``None``: the choice needs no planner)."""
    if scorer in ("oracle", "straight-on"):
        return None
    from vlmnav.scoring.factory import make_scorer

    name = {"greedy-frontier": "greedy"}.get(scorer, scorer)
    return Planner(settings, scorer=make_scorer(name, settings))


#: A worker process's planner, built once per (scorer, settings) it is sent.
_WORKER_PLANNERS: dict[tuple[str, str], Planner | None] = {}


def _evaluate_in_worker(chunk: list[Snapshot], scorer: str, settings_json: str) -> list[dict[str, Any]]:
    settings = Settings.model_validate_json(settings_json)
    key = (scorer, settings_json)
    if key not in _WORKER_PLANNERS:
        _WORKER_PLANNERS[key] = _eval_planner(scorer, settings)
    return [evaluate_snapshot(s, scorer, _WORKER_PLANNERS[key], settings) for s in chunk]


def evaluate_decision_set(
    snapshots: list[Snapshot],
    scorer: str,
    settings: Settings | None = None,
    out: str | Path | None = None,
    progress=None,
    parallel: int | None = None,
    set_folder: str | None = None,
) -> tuple[list[dict[str, Any]], dict[str, Any]]:
    """Every snapshot decided by ``scorer`` (one of :data:`EVAL_SCORERS`); the rows, in the
    order of ``snapshots``, and their summary.

    ``parallel`` snapshots are decided at once (default: :func:`default_parallel`): a VLM's
    on threads, each decision with its own deadline, retries, transcript lines and cache
    entries, as in an episode; a local scorer's in as many worker processes. With ``out``,
    each row is appended to ``out/results.jsonl`` as it is made and rows already there are
    kept: a stopped run goes on where it was. ``out/run.json`` says who decided, with what
    settings, on which set (``set_folder``; ``None``: the bundled one), and a run that goes
    on must be the same (:class:`ConfigError` otherwise). ``progress`` is called once per
    snapshot, done or kept.
    """
    if scorer not in EVAL_SCORERS:
        raise ConfigError(f"unknown scorer {scorer!r}; choose one of {', '.join(EVAL_SCORERS)}")
    settings = settings or Settings()
    parallel = default_parallel(scorer, settings) if parallel is None else parallel
    if parallel < 1:
        raise ConfigError(f"parallel must be at least 1, got {parallel}")
    writer = None
    if out is not None:
        _check_run(Path(out), {"scorer": scorer, "set": set_folder, "settings": settings.model_dump(mode="json")})
        writer = ResultsWriter(Path(out) / RESULTS_FILE)
    rows: dict[str, dict[str, Any]] = {}
    with writer or contextlib.nullcontext():
        # a stopped run's rows stand (a torn last line is cut when the writer opens)
        done = {} if writer is None else latest_rows(read_rows(writer.path))
        todo = []
        for s in snapshots:
            if s.id in done:
                rows[s.id] = done[s.id]
                if progress is not None:
                    progress()
            else:
                todo.append(s)
        in_processes = scorer != "vlm" and parallel > 1 and len(todo) > 1
        if in_processes:
            pool = ProcessPoolExecutor(parallel)
            size = max(1, math.ceil(len(todo) / (8 * parallel)))  # a few chunks per worker: even loads
            settings_json = settings.model_dump_json()
            futures = [pool.submit(_evaluate_in_worker, todo[i:i + size], scorer, settings_json)
                       for i in range(0, len(todo), size)]
        else:
            pool = ThreadPoolExecutor(parallel, thread_name_prefix="vlmnav-eval")
            planner = _eval_planner(scorer, settings)
            futures = [pool.submit(lambda s: [evaluate_snapshot(s, scorer, planner, settings)], s) for s in todo]
        try:
            for future in as_completed(futures):
                for row in future.result():
                    rows[row["id"]] = row
                    if writer is not None:  # only this thread writes: rows land whole, one by one
                        writer.append(row)
                    if progress is not None:
                        progress()
        finally:  # stopped (Ctrl-C, an error): what was not started is not sent
            pool.shutdown(wait=True, cancel_futures=True)
    ordered = [rows[s.id] for s in snapshots]
    return ordered, summarize_results(ordered)
