"""Run the episodes of a suite in parallel, on this machine or on a Ray cluster.

Results go to ``DIR/results.jsonl`` (:mod:`vlmnav.bench.store`), one row per
episode, and the episode logs to ``DIR/episodes/<id>.json``. Only the driver
process writes: workers return the row and the log, the driver writes the log
(atomically) and then appends the row, so a row on disk always has its log. A
re-run skips every episode whose id already has a row, and refuses a folder that
holds an episode of other settings in the place of one of its own
(:func:`check_same_episodes`). An episode that raises is
recorded with its error (``success`` false, ``reason`` ``"error: ..."``) and the
run goes on; errors are not re-run unless asked (``retry_errors``), since most
are deterministic.

The process pool uses the ``spawn`` start method, as Ray workers do: each worker
imports vlmnav afresh, so the two executors run the very same code path.
"""

from __future__ import annotations

import concurrent.futures as cf
import json
import multiprocessing
import os
import threading
import time
import traceback
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any, Literal

from vlmnav.bench.store import ResultsError, ResultsWriter, latest_rows, read_rows
from vlmnav.bench.suite import EpisodeSpec
from vlmnav.bench.summary import pair_key
from vlmnav.errors import ConfigError, VlmnavError, missing_extra

RESULTS_FILE = "results.jsonl"
EPISODES_DIR = "episodes"

#: Row fields that describe the episode (the rest are the simulator's metrics).
SPEC_FIELDS = (
    "id", "suite", "world", "pair", "pair_name", "trial", "planner", "planner_name",
    "seed", "start", "goal", "world_spec", "world_id", "settings",
)


class WorkerDied(VlmnavError):
    """A worker process of a run died, which ends the run (its finished rows are kept)."""


def default_jobs() -> int:
    """Cores this process may run on."""
    return len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)


@lru_cache(maxsize=2)
def _cached_world(spec: str, settings_json: str):
    # Loading the Willow Garage grid and building its ground-truth graph takes a
    # while; a worker keeps the last worlds it loaded for its next episodes.
    from vlmnav.settings import Settings
    from vlmnav.sim.worlds import load_world

    return load_world(spec, Settings.model_validate(json.loads(settings_json)))


def run_episode_spec(spec_data: dict[str, Any]) -> tuple[dict[str, Any], dict[str, Any] | None]:
    """Run one episode; the results row and the episode log (``None`` after an error).

    Never raises for a failing episode: the error becomes the row's ``reason`` and
    ``error`` (the traceback), so a benchmark outlives a bad episode.
    """
    spec = EpisodeSpec.model_validate(spec_data)
    started = time.perf_counter()
    try:
        from vlmnav.sim.episode import run_episode
        from vlmnav.sim.planners import make_sim_planner

        settings = spec.settings_model()
        settings_json = json.dumps(spec.settings, sort_keys=True)
        world = _cached_world(spec.world_spec, settings_json)
        planner = make_sim_planner(spec.planner_name, settings, world=world)
        result = run_episode(world, spec.start, spec.goal, planner, settings, spec.seed)
    except Exception as exc:  # an episode must never take the benchmark down
        return error_row(spec, exc, time.perf_counter() - started), None
    log = result.to_dict()
    metrics = {**result.summary(), "start_actual": log["start_actual"]}
    return result_row(spec, metrics, log_path=f"{EPISODES_DIR}/{spec.id}.json"), log


def result_row(spec: EpisodeSpec, metrics: dict[str, Any], log_path: str | None) -> dict[str, Any]:
    """A results row: the episode's description, then every metric of the simulator.

    The simulator's ``planner``, ``world``, ``start``, ``goal`` and ``seed`` are the
    spec's (``start_actual`` is where the jittered robot really began); the row keeps
    the spec's names: ``planner`` is the suite's label, ``world`` the world's name.
    """
    row = spec.model_dump(mode="json")
    row.update({k: v for k, v in metrics.items() if k not in SPEC_FIELDS})
    row["error"] = None
    row["log"] = log_path
    return row


def error_row(spec: EpisodeSpec, exc: BaseException, wall_time_s: float) -> dict[str, Any]:
    """The row of an episode that raised: not a success, with the error named."""
    row = spec.model_dump(mode="json")
    row.update(
        success=False,
        reason=f"error: {type(exc).__name__}: {exc}",
        wall_time_s=wall_time_s,
        error="".join(traceback.format_exception(exc)),
        log=None,
    )
    return row


def is_error(row: dict[str, Any]) -> bool:
    return bool(row.get("error"))


@dataclass
class RunSummary:
    """What a call of :func:`run_specs` did."""

    out_dir: Path
    total: int
    skipped: int
    ran: int = 0
    succeeded: int = 0
    errors: int = 0
    wall_time_s: float = 0.0
    error_reasons: list[str] = field(default_factory=list)


def pending_specs(specs: list[EpisodeSpec], rows: list[dict[str, Any]], retry_errors: bool = False) -> list[EpisodeSpec]:
    """The specs without a finished row (and those that errored, with ``retry_errors``).

    >>> from vlmnav.bench.suite import expand_suite, parse_suite
    >>> specs = expand_suite(parse_suite(
    ...     "name: t\\ntrials: 3\\nworlds: [{map: aws_small_house, pairs: [{start: [-6, -3], goal: [6, -3]}]}]\\n"
    ...     "planners: [dynus]"))
    >>> rows = [{"id": specs[0].id, "error": None}, {"id": specs[1].id, "error": "boom"}]
    >>> [s.trial for s in pending_specs(specs, rows)], [s.trial for s in pending_specs(specs, rows, True)]
    ([2], [1, 2])
    """
    done = latest_rows(rows)
    seen: set[str] = set()
    todo = []
    for spec in specs:
        if spec.id in seen:
            continue
        seen.add(spec.id)
        row = done.get(spec.id)
        if row is None or (retry_errors and is_error(row)):
            todo.append(spec)
    return todo


def _places(item: dict[str, Any]) -> list[tuple]:
    """The places of an episode in a results folder: its pair (suite, world, start, goal:
    :func:`~vlmnav.bench.summary.pair_key`), trial and planner label, the world once by its
    name and once by its ``world_id`` (rows written before there was one have only the first)."""
    rest = (item.get("trial"), item.get("planner"))
    places = [("name", *pair_key(item, by_id=False), *rest)]
    if item.get("world_id") is not None:
        places.append(("id", *pair_key(item, by_id=True), *rest))
    return places


def _flat(data: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in data.items():
        if isinstance(value, dict):
            out.update(_flat(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def _differences(row: dict[str, Any], spec: dict[str, Any]) -> list[str]:
    """What differs between a finished row and a spec of the same place, ``"FIELD THEN there,
    NOW now"``; the VLM's settings only for the VLM planner (the others' ids leave them out)."""
    keys = ["world_spec", "start", "goal", "planner_name", "seed"]
    if row.get("start") != spec["start"] or row.get("goal") != spec["goal"]:
        keys.remove("seed")  # drawn from the pair: a moved pair has another
    found = [f"{key} {row[key]!r} there, {spec[key]!r} now" for key in keys if key in row and row[key] != spec[key]]
    if row.get("map_sha256") and spec.get("map_sha256") and row["map_sha256"] != spec["map_sha256"]:
        found.append(f"the map's files changed (sha256 {row['map_sha256'][:12]} there, {spec['map_sha256'][:12]} now)")
    if "settings" in row:
        then, now = _flat(row["settings"]), _flat(spec["settings"])
        for key in sorted(then.keys() | now.keys()):
            if key.startswith("vlm.") and spec["planner_name"] != "vlm":
                continue
            if then.get(key) != now.get(key):
                found.append(f"{key} {then.get(key, 'unset')!r} there, {now.get(key, 'unset')!r} now")
    return found


def _named_place(item: dict[str, Any]) -> tuple | None:
    """Where a pair the suite names stands in a folder (suite, world, pair name, trial,
    planner); ``None`` for a pair named by its index (``WORLD#N``), which moves when pairs
    are inserted before it."""
    if item.get("pair_name") in (None, f"{item.get('world')}#{item.get('pair')}"):
        return None
    world = item.get("world_id") or item.get("world")
    return (item.get("suite"), world, item.get("pair_name"), item.get("trial"), item.get("planner"))


def check_same_episodes(specs: list[EpisodeSpec], rows: list[dict[str, Any]], path: Path) -> None:
    """Refuse a results file that holds another episode in the place of one of ``specs``.

    A place is a suite, world, start/goal pair, trial and planner label (:func:`_places`),
    or for a pair the suite names, that name in place of the start and goal. Another
    episode there ran with other settings, another seed, another map or the named pair
    moved, and a summary of the folder would average the two runs together. So does the
    same episode run on a map whose files have changed since (``map_sha256``). New places
    (more pairs, trials or planners) are welcome: they extend the folder.

    Raises
    ------
    ResultsError
        In one line: how many episodes differ, the first of them and what differs.
    """
    held: dict[tuple, dict[str, Any]] = {}
    latest = latest_rows(rows)
    for row in latest.values():
        for place in [*_places(row), _named_place(row)]:
            if place is not None:
                held[place] = row
    clashes = []
    for spec in specs:
        data = spec.model_dump(mode="json")
        places = [p for p in [*_places(data), _named_place(data)] if p is not None]
        row = next((held[p] for p in places if p in held and held[p]["id"] != spec.id), None)
        same = latest.get(spec.id)
        if row is None and same is not None and same.get("map_sha256") not in (None, spec.map_sha256):
            row = same
        if row is not None:
            clashes.append((row, data))
    if not clashes:
        return
    row, data = clashes[0]
    what = "; ".join(_differences(row, data)[:3]) or "another episode id"
    raise ResultsError(
        f"{path} already holds {len(clashes)} of this run's episodes, run differently; the first: "
        f"world {data['world']!r}, pair {data['pair_name']!r}, trial {data['trial']}, planner "
        f"{data['planner']!r} ({what}); a summary would mix the two runs: use another --out, "
        f"or delete {path.parent} to start over"
    )


Executor = Literal["process", "ray"]


def run_specs(
    specs: list[EpisodeSpec],
    out_dir: str | Path,
    jobs: int | None = None,
    executor: Executor = "process",
    address: str | None = None,
    retry_errors: bool = False,
    progress: bool = True,
    on_row: Callable[[dict[str, Any]], None] | None = None,
) -> RunSummary:
    """Run the episodes of ``specs`` that ``out_dir`` does not hold yet.

    Parameters
    ----------
    specs : list of EpisodeSpec
        From :func:`~vlmnav.bench.suite.expand_suite`.
    out_dir : path
        Gets ``results.jsonl`` and ``episodes/``; created if missing.
    jobs : int, optional
        Worker processes (process pool, default: the cores) or CPUs of a local
        Ray instance. Ignored with ``address``: the cluster decides.
    executor : {"process", "ray"}
    address : str, optional
        A Ray cluster to connect to (``ray.init(address=...)``), e.g. ``"auto"``
        or ``"ray://head:10001"``; every node needs vlmnav installed and the map
        files at the same paths.
    retry_errors : bool
        Run again the episodes whose last row is an error.
    progress : bool
        Show a progress bar with the time remaining.
    on_row : callable, optional
        Called with each row once it is on the disk.
    """
    from vlmnav.sim.results import EpisodeResult, save_episode_log

    if executor not in ("process", "ray"):
        raise ConfigError(f"unknown executor {executor!r}; choose 'process' or 'ray'")
    if jobs is not None and jobs < 1:
        raise ConfigError(f"--jobs must be at least 1, got {jobs}")
    if address and executor != "ray":
        raise ConfigError("--address needs --executor ray")
    out = Path(out_dir)
    started = time.perf_counter()
    with ResultsWriter(out / RESULTS_FILE) as writer:
        rows = read_rows(writer.path)
        check_same_episodes(specs, rows, writer.path)
        todo = pending_specs(specs, rows, retry_errors)
        summary = RunSummary(out, total=len({s.id for s in specs}), skipped=len({s.id for s in specs}) - len(todo))
        if todo:
            jobs = min(jobs or default_jobs(), len(todo))
            outcomes = _ray_outcomes(todo, jobs, address) if executor == "ray" else _pool_outcomes(todo, jobs)
            try:
                with _ProgressBar(len(todo), summary.skipped, progress) as advance:
                    for row, log in outcomes:
                        if log is not None:
                            save_episode_log(EpisodeResult.from_dict(log), out / row["log"])
                        writer.append(row)
                        summary.ran += 1
                        if is_error(row):
                            summary.errors += 1
                            summary.error_reasons.append(f"{row['id']}: {row['reason']}")
                        elif row.get("success"):
                            summary.succeeded += 1
                        if on_row is not None:
                            on_row(row)
                        advance(row)
            except KeyboardInterrupt:
                raise KeyboardInterrupt(
                    f"interrupted after {summary.ran} of {len(todo)} episodes; the finished ones are "
                    f"kept in {writer.path}: run the same command again to resume"
                ) from None
            except cf.BrokenExecutor:
                # a worker killed from outside (the out-of-memory killer, say) breaks the whole
                # pool; the rows on disk are whole, so a rerun picks up where this one stopped
                raise WorkerDied(
                    f"a worker process died (killed, or out of memory?) after {summary.ran} of "
                    f"{len(todo)} episodes, which stopped the run; the finished episodes are kept in "
                    f"{writer.path}: run the same command again to resume"
                ) from None
    summary.wall_time_s = time.perf_counter() - started
    return summary


Outcome = tuple[dict[str, Any], dict[str, Any] | None]


def _exit_with(parent_pid: int, period_s: float = 1.0) -> None:
    """Pool worker initializer: end this worker once ``parent_pid`` is gone (a driver killed
    with SIGKILL cannot stop its workers, which would otherwise finish their episode, or
    wait, for nothing)."""

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(period_s)
        os._exit(1)

    threading.Thread(target=watch, name="vlmnav-parent-watch", daemon=True).start()


def _pool_outcomes(todo: list[EpisodeSpec], jobs: int) -> Iterator[Outcome]:
    context = multiprocessing.get_context("spawn")
    with cf.ProcessPoolExecutor(
        max_workers=jobs, mp_context=context, initializer=_exit_with, initargs=(os.getpid(),)
    ) as pool:
        futures = [pool.submit(run_episode_spec, spec.model_dump(mode="json")) for spec in todo]
        try:
            for future in cf.as_completed(futures):
                yield future.result()
        finally:
            # on Ctrl-C or a broken pool, do not start what is still queued
            for future in futures:
                future.cancel()


def _ray_outcomes(todo: list[EpisodeSpec], jobs: int, address: str | None) -> Iterator[Outcome]:
    try:
        import ray
    except ImportError:
        raise missing_extra("ray", "ray") from None
    started_here = not ray.is_initialized()
    if started_here:
        if address:
            ray.init(address=address, log_to_driver=False)
        else:
            ray.init(num_cpus=jobs, include_dashboard=False, log_to_driver=False)
    try:
        task = ray.remote(num_cpus=1, max_retries=0)(run_episode_spec)
        pending = [task.remote(spec.model_dump(mode="json")) for spec in todo]
        try:
            while pending:
                done, pending = ray.wait(pending, num_returns=1)
                yield ray.get(done[0])
        finally:
            for ref in pending:
                ray.cancel(ref, force=True)
    finally:
        if started_here:
            ray.shutdown()


def progress_on_stderr(*extra, disable: bool = False):
    """A rich progress bar on stderr, so that stdout keeps only the results: each task's
    description, a bar, done / total, the ``extra`` columns, the time elapsed and the time
    remaining."""
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]{task.description}"), BarColumn(), MofNCompleteColumn(), *extra,
        TimeElapsedColumn(), TextColumn("ETA"), TimeRemainingColumn(),
        console=Console(stderr=True), disable=disable,
    )


class _ProgressBar:
    """A rich progress bar with successes, errors and the time remaining; a no-op when off."""

    def __init__(self, total: int, skipped: int, enabled: bool):
        self.total, self.skipped, self.enabled = total, skipped, enabled
        self.ok = self.failed = self.errors = 0

    def __enter__(self) -> Callable[[dict[str, Any]], None]:
        if not self.enabled:
            return lambda row: None
        from rich.progress import TextColumn

        self._progress = progress_on_stderr(TextColumn("{task.fields[counts]}"))
        self._progress.__enter__()
        self._task = self._progress.add_task("episodes", total=self.total, counts=self._counts())
        return self._advance

    def _counts(self) -> str:
        skipped = f", {self.skipped} done before" if self.skipped else ""
        return f"ok {self.ok} failed {self.failed} errors {self.errors}{skipped}"

    def _advance(self, row: dict[str, Any]) -> None:
        if is_error(row):
            self.errors += 1
        elif row.get("success"):
            self.ok += 1
        else:
            self.failed += 1
        self._progress.update(self._task, advance=1, counts=self._counts())

    def __exit__(self, *exc_info) -> None:
        if self.enabled:
            self._progress.__exit__(*exc_info)


def finished_rows(out_dir: str | Path, specs: Iterable[EpisodeSpec] | None = None) -> list[dict[str, Any]]:
    """The latest row of every episode in a benchmark folder, by suite, world, pair,
    trial and planner (worlds and planners in their suite's order); with ``specs``, of
    those episodes only (a folder extended by an earlier, larger run holds others, which
    a table of this run must not pool in), in their order. Never in file order: that is
    the order in which parallel workers finished, and tables and figures would change
    from run to run."""
    rows = list(latest_rows(read_rows(Path(out_dir) / RESULTS_FILE)).values())
    if specs is None:
        return sorted(rows, key=_episode_order)
    order = {s.id: i for i, s in enumerate(specs)}
    return sorted((r for r in rows if r.get("id") in order), key=lambda r: order[r["id"]])


def _episode_order(row: dict[str, Any]) -> tuple:
    def number(value: Any) -> float:
        return value if isinstance(value, int | float) and not isinstance(value, bool) else -1

    # worlds and planners in the suite's order (rows written before it was kept: by name)
    return (
        str(row.get("suite", "")), number(row.get("world_index")), str(row.get("world", "")),
        number(row.get("pair")), number(row.get("trial")), number(row.get("planner_index")),
        str(row.get("planner", "")), str(row.get("id", "")),
    )

