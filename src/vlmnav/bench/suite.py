"""Benchmark suites: which worlds, routes, planners and trials to run, read from YAML.

A suite file names worlds (a bundled map, a map file relative to the suite file,
or a seeded procedural office), the start/goal pairs of each world (explicit, or
sampled by a seeded rule), the planners with their settings, the number of trials
per pair and the episode budgets. :func:`expand_suite` turns it into the flat,
deterministic list of :class:`EpisodeSpec` the runner executes, each with a
stable id so that a re-run can skip what is already done.

Seeds. Trial ``t`` of pair ``p`` of a world gets the same seed for every planner
(common random numbers): the planners of one trial start from the same jittered
pose under the same sensor noise, so their difference is the planners' alone.

Settings. Each episode's settings are the defaults, then the suite's ``settings``,
its ``budgets``, the world's ``settings``, the planner's ``settings`` and last the
command line's overrides (``--model``), each replacing fields of whole sections.

>>> suite = parse_suite('''
... name: tiny
... trials: 2
... worlds:
...   - map: aws_small_house
...     pairs: [{start: [-6.0, -3.0], goal: [6.0, -3.0]}]
... planners: [dynus, offline]
... ''')
>>> specs = expand_suite(suite)
>>> [(s.planner, s.trial) for s in specs]
[('dynus', 0), ('dynus', 1), ('offline', 0), ('offline', 1)]
>>> specs[0].seed == specs[2].seed != specs[1].seed
True
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any, Literal, get_args

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vlmnav.errors import ConfigError, MapError, PoseError, yaml_problem
from vlmnav.maps.load import map_sha256
from vlmnav.settings import Settings

#: Planner names a suite may use; ``default`` is the VLM when a model is configured, else offline.
PlannerName = Literal["dynus", "greedy-frontier", "offline", "learned", "structural", "vlm", "oracle", "default"]
PLANNERS: tuple[str, ...] = get_args(PlannerName)

#: Map file suffixes; any other world ``map`` string is the name of a bundled map.
MAP_SUFFIXES = (".yaml", ".yml", ".npz")


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True)


class Pair(_Model):
    """A start and a goal in world coordinates (metres), with an optional name."""

    start: tuple[float, float]
    goal: tuple[float, float]
    name: str | None = None


class SampleRule(_Model):
    """Draw ``count`` start/goal pairs at random, reproducibly from ``seed``.

    Both ends lie in free space the robot fits in, connected to each other; the
    geodesic distance is at least ``min_geodesic_m`` and at least
    ``min_detour_ratio`` times the straight-line distance (a ratio above 1 means
    the straight line crosses walls, so a planner has to find its way round).
    """

    count: int = Field(ge=1, le=1000)
    seed: int = Field(0, ge=0)
    min_geodesic_m: float = Field(10.0, ge=0)
    min_detour_ratio: float = Field(1.0, ge=1.0)


class ProceduralWorld(_Model):
    """A procedural office (:func:`vlmnav.sim.procedural.procedural_office`): seed and size."""

    seed: int = Field(ge=0)
    width_m: float = Field(40.0, ge=12)
    height_m: float = Field(30.0, ge=12)


class WorldEntry(_Model):
    """One world of a suite and its pairs.

    Exactly one of ``map`` (a bundled map name, a ``.yaml``/``.yml``/``.npz`` file
    relative to the suite file, or a generated world as :func:`~vlmnav.sim.worlds.load_world`
    names it, ``procedural-house:SEED[:WxH]`` say) and ``procedural`` (an office). Pairs come from ``pairs``,
    ``sample``, both, or, when the world gives neither, the suite's ``sample``.
    """

    map: str | None = None
    procedural: ProceduralWorld | None = None
    name: str | None = None
    pairs: list[Pair] = Field(default_factory=list)
    sample: SampleRule | None = None
    settings: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _from_string(cls, data: Any) -> Any:
        # `- aws_hospital` is short for `- map: aws_hospital`
        return {"map": data} if isinstance(data, str) else data

    @field_validator("pairs")
    @classmethod
    def _distinct_pair_names(cls, pairs: list[Pair]) -> list[Pair]:
        # results and figures find a named pair by its name
        names = [p.name for p in pairs if p.name is not None]
        repeated = sorted({x for x in names if names.count(x) > 1})
        if repeated:
            raise ValueError(f"pair names must differ, repeated: {repeated}")
        return pairs

    @model_validator(mode="after")
    def _one_source(self) -> WorldEntry:
        if (self.map is None) == (self.procedural is None):
            raise ValueError("a world needs exactly one of 'map' and 'procedural'")
        return self

    @property
    def key(self) -> str:
        """The world as written in the suite: seeds and episode ids derive from it."""
        if self.map is not None:
            return self.map
        p = self.procedural
        size = "" if (p.width_m, p.height_m) == (40.0, 30.0) else f":{p.width_m:g}x{p.height_m:g}"
        return f"procedural:{p.seed}{size}"

    @property
    def identity(self) -> str:
        """What results match the world's episodes on (``EpisodeSpec.world_id``): its
        :attr:`key`, and a short hash of its own settings when it has any, so that two worlds
        on one map with different settings differ; unlike :attr:`label`, a new ``name`` keeps it.

        >>> WorldEntry(map="willow", name="office").identity
        'willow'
        >>> WorldEntry(map="willow", settings={"robot": {"radius_m": 0.5}}).identity
        'willow@7bd54b41'
        """
        return f"{self.key}@{episode_id(self.settings)[:8]}" if self.settings else self.key

    @property
    def label(self) -> str:
        if self.name:
            return self.name
        if self.map is not None and Path(self.map).suffix.lower() in MAP_SUFFIXES:
            path = Path(self.map)
            # data/maps/dev/NAME/map.yaml: the folder names the building
            return path.parent.name if path.stem == "map" and path.parent.name else path.stem
        return self.key


class PlannerEntry(_Model):
    """A planner, the label it is reported under, and its settings overrides."""

    name: PlannerName
    label: str | None = None
    settings: dict[str, dict[str, Any]] = Field(default_factory=dict)

    @model_validator(mode="before")
    @classmethod
    def _from_string(cls, data: Any) -> Any:
        return {"name": data} if isinstance(data, str) else data


class Budgets(_Model):
    """Limits that end an episode that cannot succeed (fields of ``settings.sim``)."""

    max_steps: int | None = Field(None, ge=1)
    max_sim_time_s: float | None = Field(None, gt=0)

    def as_settings(self) -> dict[str, dict[str, Any]]:
        values = self.model_dump(exclude_none=True)
        return {"sim": values} if values else {}


class Suite(_Model):
    """A benchmark suite (see the module docstring and docs/bench.md for the file format)."""

    name: str = Field(pattern=r"^[A-Za-z0-9][A-Za-z0-9_.-]*$")
    description: str = ""
    seed: int = Field(0, ge=0, description="Base of every episode seed.")
    trials: int = Field(1, ge=1, le=10000, description="Trials per start/goal pair and planner.")
    settings: dict[str, dict[str, Any]] = Field(default_factory=dict)
    budgets: Budgets = Budgets()
    sample: SampleRule | None = Field(None, description="Pair rule of worlds that give none.")
    worlds: list[WorldEntry] = Field(min_length=1)
    planners: list[PlannerEntry] = Field(min_length=1)
    base_dir: Path | None = Field(None, description="Folder map paths are relative to.")

    @field_validator("worlds")
    @classmethod
    def _distinct_worlds(cls, worlds: list[WorldEntry]) -> list[WorldEntry]:
        labels = [w.label for w in worlds]
        repeated = sorted({x for x in labels if labels.count(x) > 1})
        if repeated:
            raise ValueError(f"world names must differ, repeated: {repeated} (give each a 'name')")
        return worlds

    @field_validator("planners")
    @classmethod
    def _distinct_planners(cls, planners: list[PlannerEntry]) -> list[PlannerEntry]:
        labels = [p.label or p.name for p in planners]
        repeated = sorted({x for x in labels if labels.count(x) > 1})
        if repeated:
            raise ValueError(f"planner labels must differ, repeated: {repeated} (give each a 'label')")
        return planners

    @model_validator(mode="after")
    def _pairs_given(self) -> Suite:
        for w in self.worlds:
            if not w.pairs and w.sample is None and self.sample is None:
                raise ValueError(f"world {w.label!r} has no 'pairs' or 'sample', and the suite no 'sample'")
        return self


class EpisodeSpec(_Model):
    """Everything needed to run one episode, JSON-serializable, with a stable ``id``.

    ``world_spec`` is what :func:`vlmnav.sim.worlds.load_world` loads: a bundled map
    name, an absolute map path, or ``procedural:SEED[:WxH]``; ``world`` is the world's name
    and ``world_id`` what results are matched on (:attr:`WorldEntry.identity`);
    ``planner`` is the suite's label, ``planner_name`` the simulator's planner
    (``default`` already resolved); ``settings`` the full settings of the episode;
    ``map_sha256`` the hash of the world's map files (:func:`~vlmnav.maps.load.map_sha256`;
    ``None`` for a generated world), which a results folder is checked against;
    ``world_index`` and ``planner_index`` the places of the world and the planner in the
    suite, by which tables and figures are ordered (not part of the ``id``).
    """

    id: str
    suite: str
    world: str
    world_spec: str
    world_id: str
    pair: int
    pair_name: str
    start: tuple[float, float]
    goal: tuple[float, float]
    trial: int
    planner: str
    planner_name: str
    seed: int
    settings: dict[str, Any]
    map_sha256: str | None = None
    world_index: int = 0
    planner_index: int = 0

    def settings_model(self) -> Settings:
        return Settings.model_validate(self.settings)


def stable_int(*parts: Any, bits: int = 32) -> int:
    """A non-negative integer hashed from JSON-serializable ``parts``, the same on every machine.

    (Python's ``hash`` of a string changes between processes.)

    >>> stable_int("willow", 0, 3) == stable_int("willow", 0, 3)
    True
    >>> stable_int("willow", 0, 3) < 2**32
    True
    """
    digest = hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).digest()
    return int.from_bytes(digest[:8], "big") >> (64 - bits)


def builtin_suites() -> list[str]:
    """Names of the suites shipped with vlmnav.

    >>> builtin_suites()
    ['dev-maps', 'paper', 'procedural', 'willow-routes']
    """
    folder = resources.files("vlmnav").joinpath("data", "suites")
    return sorted(p.name[: -len(".yaml")] for p in folder.iterdir() if p.name.endswith(".yaml"))


def load_suite(spec: str | Path) -> Suite:
    """A suite by built-in name (:func:`builtin_suites`) or from a YAML file.

    Map paths inside a file are relative to the file's folder.
    """
    text = str(spec)
    path = Path(text)
    # a built-in name wins over a folder of that name (such as the results of a run of it)
    if text in builtin_suites() and not path.is_file():
        resource = resources.files("vlmnav").joinpath("data", "suites", f"{text}.yaml")
        return parse_suite(resource.read_text(encoding="utf-8"), base_dir=None, source=f"built-in suite {text!r}")
    if not path.is_file():
        raise ConfigError(
            f"no suite file or built-in suite named {text!r}; built-in suites: {', '.join(builtin_suites())}"
        )
    try:
        content = path.read_text(encoding="utf-8")
    except (OSError, UnicodeDecodeError) as exc:
        raise ConfigError(f"cannot read suite file {path}: {exc}") from None
    return parse_suite(content, base_dir=path.resolve().parent, source=str(path))


def parse_suite(text: str, base_dir: Path | None = None, source: str = "suite") -> Suite:
    """Parse and validate a suite from YAML text; errors name the suite and the field.

    The settings of the suite, of its worlds and of its planners are checked here
    too, so a typo fails before any episode runs.

    >>> parse_suite("name: x\\nworlds: [willow]\\nplanners: [dijkstra]")
    Traceback (most recent call last):
    ...
    vlmnav.errors.ConfigError: invalid suite: planners.0.name: Input should be 'dynus', 'greedy-frontier', 'offline', 'learned', 'structural', 'vlm', 'oracle' or 'default'
    """
    try:
        data = yaml.safe_load(text)
    except yaml.YAMLError as exc:
        raise ConfigError(f"cannot parse {source} as YAML: {yaml_problem(exc)}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"{source} must be a mapping with 'name', 'worlds' and 'planners'")
    if "base_dir" in data:
        raise ConfigError(f"{source}: 'base_dir' is not a suite field (map paths are relative to the file)")
    try:
        suite = Suite.model_validate({**data, "base_dir": base_dir})
    except ValidationError as exc:
        raise ConfigError(f"invalid {source}: {_problems(exc)}") from None
    for world in suite.worlds:
        _check_map(world, suite.base_dir, source)
        for planner in suite.planners:
            _merged_settings(suite, world, planner, {}, source)
    return suite


def _problems(exc: ValidationError) -> str:
    return "; ".join(
        f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']}" for e in exc.errors()
    )


def _check_map(world: WorldEntry, base_dir: Path | None, source: str) -> None:
    if world.map is None:
        return
    from vlmnav.sim.worlds import is_procedural, parse_procedural

    if is_procedural(world.map):
        # a generated world by its load_world spec: how a suite names a procedural house

        try:
            parse_procedural(world.map)
        except MapError as exc:
            raise ConfigError(f"{source}: world {world.label!r}: {exc}") from None
        return
    if Path(world.map).suffix.lower() in MAP_SUFFIXES:
        path = _map_path(world.map, base_dir)
        if not path.is_file():
            raise ConfigError(f"{source}: map file of world {world.label!r} not found: {path}")
        return
    from vlmnav.maps.load import list_bundled_maps

    names = [m.name for m in list_bundled_maps()]
    if world.map not in names:
        raise ConfigError(
            f"{source}: world {world.map!r} is neither a map file (.yaml, .yml, .npz) nor a "
            f"bundled map; bundled maps: {', '.join(names)}"
        )


def _map_path(text: str, base_dir: Path | None) -> Path:
    path = Path(text).expanduser()
    if not path.is_absolute():
        path = (base_dir or Path.cwd()) / path
    return path.resolve()


def world_spec(world: WorldEntry, base_dir: Path | None) -> str:
    """The argument of :func:`vlmnav.sim.worlds.load_world` for a world: its bundled
    name, its map file as an absolute path, or ``procedural:SEED[:WxH]``."""
    if world.map is not None and Path(world.map).suffix.lower() in MAP_SUFFIXES:
        return str(_map_path(world.map, base_dir))
    return world.key


def _merged_settings(
    suite: Suite,
    world: WorldEntry,
    planner: PlannerEntry,
    overrides: dict[str, dict[str, Any]],
    source: str,
) -> Settings:
    settings = Settings()
    layers = [
        ("suite settings", suite.settings),
        ("budgets", suite.budgets.as_settings()),
        (f"settings of world {world.label!r}", world.settings),
        (f"settings of planner {planner.label or planner.name!r}", planner.settings),
        ("command-line overrides", overrides),
    ]
    for what, layer in layers:
        if not layer:
            continue
        if not all(isinstance(v, dict) for v in layer.values()):
            raise ConfigError(f"{source}: {what} must map section names to mappings of fields")
        try:
            settings = settings.updated(**layer)
        except ConfigError as exc:
            raise ConfigError(f"{source}: {what}: {exc}") from None
    return settings


def resolve_planner_name(name: str, settings: Settings) -> str:
    """The simulator's planner for a suite planner name: ``default`` becomes ``vlm`` with a
    model configured, else ``offline``.

    >>> resolve_planner_name("default", Settings())
    'offline'
    >>> resolve_planner_name("default", Settings().updated(vlm={"model": "openai:gpt-4.1"}))
    'vlm'
    """
    if name != "default":
        return name
    from vlmnav.scoring.factory import resolve_scorer_name

    scorer = resolve_scorer_name(settings.updated(planner={"scorer": "auto"}))
    return "vlm" if scorer == "vlm" else "offline"


def episode_id(parts: dict[str, Any]) -> str:
    """16 hex digits of the SHA-256 of the canonical JSON of ``parts``."""
    return hashlib.sha256(json.dumps(parts, sort_keys=True).encode()).hexdigest()[:16]


def _hashed_settings(settings: Settings, planner_name: str) -> dict[str, Any]:
    # The VLM section matters only to the VLM planner: setting --model must not
    # invalidate the finished episodes of dynus or of the offline scorer.
    data = settings.model_dump(mode="json")
    if planner_name != "vlm":
        data.pop("vlm")
    return data


def expand_suite(
    suite: Suite,
    overrides: dict[str, dict[str, Any]] | None = None,
    planners: list[str] | None = None,
    trials: int | None = None,
    on_world: Callable[[int, WorldEntry], None] | None = None,
) -> list[EpisodeSpec]:
    """Every episode of a suite, in a fixed order: world, pair, planner, trial.

    Parameters
    ----------
    suite : Suite
    overrides : dict, optional
        Settings applied last, e.g. ``{"vlm": {"model": "openai:gpt-4.1"}}``.
    planners : list of str, optional
        Run only these planner labels.
    trials : int, optional
        Replace the suite's trial count. Trial ``t`` keeps its seed and id whatever
        the count, so more trials later add episodes without redoing the first ones.
    on_world : callable, optional
        Called with the index and entry of each world before its pairs are checked or
        sampled, which loads its map and searches it (seconds for a big building).

    Raises
    ------
    ConfigError
        An unknown planner label, or a ``vlm`` planner without a model.
    """
    overrides = overrides or {}
    chosen = _chosen_planners(suite, planners)
    place = {id(p): i for i, p in enumerate(suite.planners)}  # in the suite, chosen or not
    n_trials = suite.trials if trials is None else trials
    if n_trials < 1:
        raise ConfigError(f"trials must be at least 1, got {n_trials}")
    specs: list[EpisodeSpec] = []
    for index, world in enumerate(suite.worlds):
        if on_world is not None:
            on_world(index, world)
        spec_of_world = world_spec(world, suite.base_dir)
        try:
            map_hash = map_sha256(spec_of_world)
        except MapError as exc:
            raise ConfigError(f"suite {suite.name!r}: world {world.label!r}: {exc}") from None
        settings_by_planner = {}
        for planner in chosen:
            settings = _merged_settings(suite, world, planner, overrides, f"suite {suite.name!r}")
            name = resolve_planner_name(planner.name, settings)
            if name == "vlm" and not settings.vlm.model:
                raise ConfigError(
                    f"planner {planner.label or planner.name!r} is the VLM and needs a model: "
                    "pass --model PROVIDER:NAME or set vlm.model in the suite's settings"
                )
            settings_by_planner[planner.label or planner.name] = (name, settings, place[id(planner)])
        for p, pair in enumerate(world_pairs(suite, world, overrides)):
            pair_name = pair.name or f"{world.label}#{p}"
            for label, (name, settings, planner_index) in settings_by_planner.items():
                for trial in range(n_trials):
                    seed = stable_int(suite.seed, world.key, list(pair.start), list(pair.goal), trial)
                    identity = {
                        "suite": suite.name,
                        "world": world.key,
                        "start": list(pair.start),
                        "goal": list(pair.goal),
                        "trial": trial,
                        "planner": label,
                        "planner_name": name,
                        "seed": seed,
                        "settings": _hashed_settings(settings, name),
                    }
                    specs.append(
                        EpisodeSpec(
                            id=episode_id(identity),
                            suite=suite.name,
                            world=world.label,
                            world_spec=spec_of_world,
                            world_id=world.identity,
                            pair=p,
                            pair_name=pair_name,
                            start=pair.start,
                            goal=pair.goal,
                            trial=trial,
                            planner=label,
                            planner_name=name,
                            seed=seed,
                            settings=settings.model_dump(mode="json"),
                            map_sha256=map_hash,
                            world_index=index,
                            planner_index=planner_index,
                        )
                    )
    return specs


def _chosen_planners(suite: Suite, labels: list[str] | None) -> list[PlannerEntry]:
    if not labels:
        return list(suite.planners)
    by_label = {p.label or p.name: p for p in suite.planners}
    unknown = [x for x in labels if x not in by_label]
    if unknown:
        raise ConfigError(
            f"suite {suite.name!r} has no planner {', '.join(map(repr, unknown))}; "
            f"its planners: {', '.join(by_label)}"
        )
    return [by_label[x] for x in labels]


def world_pairs(
    suite: Suite, world: WorldEntry, overrides: dict[str, dict[str, Any]] | None = None
) -> list[Pair]:
    """The explicit pairs of a world, then its sampled ones (or the suite's rule when it gives none).

    The pairs are checked, and sampled, for every robot the world's episodes use: the
    settings of each planner of the suite with ``overrides`` (the command line's) applied.
    Sampled pairs are drawn for the widest robot, so every planner runs the same pairs,
    whichever of them a run chooses.

    Raises :class:`ConfigError` when a robot does not fit at an explicit pair's start or
    goal, or no path joins them, before any episode runs.
    """
    pairs = list(world.pairs)
    rule = world.sample or (suite.sample if not world.pairs else None)
    if not pairs and rule is None:
        return pairs
    from vlmnav.sim.worlds import load_world

    source = f"suite {suite.name!r}"
    spec = world_spec(world, suite.base_dir)
    # loaded once per robot: the robot radius decides where it fits and which ways are open
    loaded = [(settings, load_world(spec, settings)) for settings in _robot_settings(suite, world, overrides or {})]
    for _, robot_world in loaded:
        _check_pairs(suite, world, pairs, robot_world)
    if rule is not None:
        robot, widest = max(loaded, key=lambda item: item[1].radius_m)
        # the world's settings drive the sampler's check that the local planner gets through,
        # whatever each planner changes; only the robot is the widest one's
        sampler = _merged_settings(suite, world, PlannerEntry(name="dynus"), overrides or {}, source)
        sampler = sampler.updated(robot=robot.robot.model_dump(mode="json"))
        drawn = sampled_pairs(suite, world, rule, widest, sampler)
        for _, robot_world in loaded:
            if robot_world is not widest:
                _check_pairs(suite, world, drawn, robot_world, first=len(pairs))
        pairs += drawn
    return pairs


def _robot_settings(suite: Suite, world: WorldEntry, overrides: dict[str, dict[str, Any]]) -> list[Settings]:
    """The settings of the world's episodes that load different worlds (see
    :func:`world_fields`), the first planner's first: every planner of the suite counts,
    not just those a run chooses, so the pairs do not depend on the choice."""
    found: dict[str, Settings] = {}
    for planner in suite.planners:
        settings = _merged_settings(suite, world, planner, overrides, f"suite {suite.name!r}")
        found.setdefault(world_fields(settings), settings)
    return list(found.values())


def world_fields(settings: Settings) -> str:
    """The settings :func:`vlmnav.sim.worlds.load_world` reads, as canonical JSON: the robot
    (its radius and height band) and the extrusion height of a 2D map."""
    fields = {"robot": settings.robot.model_dump(mode="json"), "extrude_height_m": settings.sim.extrude_height_m}
    return json.dumps(fields, sort_keys=True)


def _check_pairs(suite: Suite, world: WorldEntry, pairs: list[Pair], loaded, first: int = 0) -> None:
    """Raise :class:`ConfigError` unless the robot of ``loaded`` fits at both ends of every pair
    and some path joins them; ``first`` is the index of ``pairs[0]`` among the world's pairs."""
    from vlmnav.sim.worlds import reachable

    for p, pair in enumerate(pairs, start=first):
        name = pair.name or f"{world.label}#{p}"
        try:
            found = reachable(loaded, pair.start, pair.goal)
        except PoseError as exc:
            raise ConfigError(f"suite {suite.name!r}, pair {name!r}: {exc}") from None
        if not found:
            raise ConfigError(
                f"suite {suite.name!r}, pair {name!r}: no path from start to goal for a robot of "
                f"radius {loaded.radius_m:g} m in world {world.label!r}"
            )


def sampled_pairs(suite: Suite, world: WorldEntry, rule: SampleRule, loaded, settings: Settings) -> list[Pair]:
    """Pairs drawn by the simulator's sampler on the ``loaded`` world, seeded by the rule,
    the suite's seed and the world, so two worlds never share a random stream."""
    from vlmnav.sim.procedural import sample_start_goal

    rng = np.random.default_rng(stable_int(suite.seed, world.key, rule.seed, bits=63))
    pairs = []
    for _ in range(rule.count):
        try:
            start, goal = sample_start_goal(
                loaded, rng, rule.min_geodesic_m, rule.min_detour_ratio, settings.robot.radius_m, settings=settings
            )
        except MapError as exc:
            raise ConfigError(f"suite {suite.name!r}, world {world.label!r}: {exc}; relax its 'sample' rule") from None
        pairs.append(Pair(start=_rounded(start), goal=_rounded(goal)))
    return pairs


def _rounded(xy) -> tuple[float, float]:
    # millimetres: the pair is written into results and ids as it is printed
    return (round(float(xy[0]), 3), round(float(xy[1]), 3))

