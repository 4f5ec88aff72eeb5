"""What one simulated episode measured, and the episode log that reports read back.

:class:`EpisodeResult` holds the metrics that docs/simulator.md lists (success, path
length, travel time, the true optimum, ratio, SPL, decisions, VLM calls, tokens,
cost, decision latency, waiting time) and the episode log: the timed trajectory
with its speeds, the robot's pose at every step, and every decision with its
candidates and beliefs. It round-trips through JSON (:meth:`EpisodeResult.to_dict`,
:meth:`EpisodeResult.from_dict`).

:func:`save_episode_log` writes it atomically, as one JSON object (``.json``) or
as JSON Lines (``.jsonl``: a ``"episode"`` line with the metrics, a
``"trajectory"`` line, then one ``"decision"`` line per decision), and
:func:`load_episode_log` reads either back.

>>> r = EpisodeResult(planner="dynus", world="demo", start=(0.0, 0.0), goal=(3.0, 4.0), seed=1,
...                   success=True, reason="goal reached", path_length_m=5.5, optimal_length_m=5.0)
>>> r.ratio, round(r.spl, 4)
(1.1, 0.9091)
>>> EpisodeResult.from_dict(r.to_dict()) == r
True
"""

from __future__ import annotations

import json
import math
import os
import tempfile
from dataclasses import dataclass, field, fields
from pathlib import Path

from vlmnav.errors import VlmnavError

#: Keys of :meth:`EpisodeResult.summary`, the one-line form of an episode.
SUMMARY_KEYS = (
    "planner", "world", "start", "goal", "seed", "success", "reason", "path_length_m",
    "optimal_length_m", "ratio", "spl", "travel_time_s", "sim_time_s", "decisions",
    "vlm_calls", "input_tokens", "output_tokens", "cost_usd", "decision_latency_mean_s",
    "decision_latency_max_s", "wait_time_s", "steps", "wall_time_s",
)


@dataclass
class EpisodeResult:
    """Metrics and log of one episode.

    ``start`` is the start asked for, ``start_actual`` where the robot really began
    (after the seeded start jitter). ``path_length_m`` is the length of the
    executed path, ``optimal_length_m`` the shortest path on the ground truth with
    the same inflation and geometry (``None`` when the goal is unreachable).
    ``travel_time_s`` is the duration of the executed path time-parameterized
    under the motion limits, from rest to rest between the places where the robot
    stood still; ``sim_time_s`` the simulated time at the end: the travel time, the
    cycles in which the robot could not move, and ``wait_time_s``, the time it stood
    waiting for a decision.
    ``decisions`` counts every subgoal decision, ``vlm_calls`` those that asked the
    VLM. ``path_xy`` is the executed path, every vertex the robot drove through;
    ``trajectory`` holds its timed samples ``t``, ``xy``, ``speed``;
    ``poses`` the robot's ``[t, x, y]`` at every step, and the decision log's times, on
    the loop's clock (driving at full speed, standing and waiting: a lower bound of
    the simulated time); ``optimal_xy`` the vertices of the
    shortest path from ``start_actual`` (empty when unreachable); ``decision_log`` one dict per
    decision (:meth:`vlmnav.planner.decision.Decision.to_dict` without the view,
    plus when it was asked, when it arrived, why, and where the robot was).
    """

    planner: str
    world: str
    start: tuple[float, float]
    goal: tuple[float, float]
    seed: int | None
    success: bool
    reason: str
    path_length_m: float = 0.0
    optimal_length_m: float | None = None
    start_actual: tuple[float, float] | None = None
    travel_time_s: float = 0.0
    sim_time_s: float = 0.0
    decisions: int = 0
    vlm_calls: int = 0
    input_tokens: int = 0
    output_tokens: int = 0
    cost_usd: float | None = 0.0
    decision_latency_mean_s: float | None = None
    decision_latency_max_s: float | None = None
    wait_time_s: float = 0.0
    steps: int = 0
    wall_time_s: float = 0.0
    path_xy: list[list[float]] = field(default_factory=list)
    optimal_xy: list[list[float]] = field(default_factory=list)
    trajectory: dict = field(default_factory=dict)
    poses: list[list[float]] = field(default_factory=list)
    decision_log: list[dict] = field(default_factory=list)

    @property
    def ratio(self) -> float | None:
        """Path length over the optimum, for a successful episode (else ``None``)."""
        if not self.success or not self.optimal_length_m:
            return None
        return self.path_length_m / self.optimal_length_m

    @property
    def spl(self) -> float:
        """Success weighted by path length: ``success * optimal / max(actual, optimal)``."""
        if not self.success or self.optimal_length_m is None:
            return 0.0
        longest = max(self.path_length_m, self.optimal_length_m)
        return 1.0 if longest == 0 else self.optimal_length_m / longest

    def summary(self) -> dict:
        """The metrics without the log (JSON-ready)."""
        return self._json({k: getattr(self, k) for k in SUMMARY_KEYS})

    def to_dict(self) -> dict:
        """Everything, JSON-ready; ``ratio`` and ``spl`` are included for readers."""
        d = {f.name: getattr(self, f.name) for f in fields(self)}
        d["ratio"] = self.ratio
        d["spl"] = self.spl
        return self._json(d)

    @staticmethod
    def _json(d: dict) -> dict:
        # _finite copies every container, so the log's records are not shared with the
        # result (dataclasses.asdict would copy them once more, at a tenth of an episode's
        # time for a long one)
        for key in ("start", "goal", "start_actual"):
            if d.get(key) is not None:
                d[key] = [float(v) for v in d[key]]
        return _finite(d)

    @classmethod
    def from_dict(cls, d: dict) -> EpisodeResult:
        names = {f.name for f in fields(cls)}
        missing = {"planner", "world", "start", "goal", "success", "reason"} - set(d)
        if missing:
            raise VlmnavError(f"not an episode record: missing {', '.join(sorted(missing))}")
        kwargs = {k: v for k, v in d.items() if k in names}
        for key in ("start", "goal", "start_actual"):
            if kwargs.get(key) is not None:
                kwargs[key] = tuple(float(v) for v in kwargs[key])
        kwargs.setdefault("seed", None)
        return cls(**kwargs)


def _finite(value):
    """NaN and infinities are not JSON: they become ``None``."""
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, dict):
        return {k: _finite(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_finite(v) for v in value]
    return value


def save_episode_log(result: EpisodeResult, path: str | Path) -> Path:
    """Write ``result`` to ``path`` atomically: ``.jsonl`` as JSON Lines, anything else as JSON.

    The file appears complete or not at all (written to a temporary file in the same
    folder, then renamed), so a reader never sees half an episode.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    d = result.to_dict()
    if path.suffix.lower() == ".jsonl":
        decisions = d.pop("decision_log")
        trajectory = {"path_xy": d.pop("path_xy"), "optimal_xy": d.pop("optimal_xy"), **d.pop("trajectory")}
        lines = [{"type": "episode", **d}, {"type": "trajectory", **trajectory}]
        lines += [{"type": "decision", **x} for x in decisions]
        text = "".join(json.dumps(line, allow_nan=False) + "\n" for line in lines)
    else:
        text = json.dumps(d, allow_nan=False, indent=1) + "\n"
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8") as f:
            f.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def load_episode_log(path: str | Path) -> EpisodeResult:
    """Read an episode written by :func:`save_episode_log` (either format)."""
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise VlmnavError(f"cannot read episode log {path}: {exc}") from None
    try:
        if path.suffix.lower() == ".jsonl":
            records = [json.loads(line) for line in text.splitlines() if line.strip()]
            episode = next((r for r in records if r.get("type") == "episode"), None)
            if episode is None:
                raise VlmnavError(f"episode log {path} has no 'episode' line")
            d = {k: v for k, v in episode.items() if k != "type"}
            trajectory = next((r for r in records if r.get("type") == "trajectory"), {})
            d["path_xy"] = trajectory.get("path_xy", [])
            d["optimal_xy"] = trajectory.get("optimal_xy", [])
            d["trajectory"] = {
                k: v for k, v in trajectory.items() if k not in ("type", "path_xy", "optimal_xy")
            }
            d["decision_log"] = [
                {k: v for k, v in r.items() if k != "type"} for r in records if r.get("type") == "decision"
            ]
        else:
            d = json.loads(text)
    except json.JSONDecodeError as exc:
        raise VlmnavError(f"episode log {path} is not valid JSON: {exc}") from None
    if not isinstance(d, dict):
        raise VlmnavError(f"episode log {path} does not hold an episode object")
    return EpisodeResult.from_dict(d)
