"""Every tunable parameter of vlmnav, in one typed place.

Defaults come from the paper (Schwartz, Kondo, How: window of 60 x 60 cells
covering 24 x 24 m, n = 3 samples, image format, GPT-4.1) and from the DYNUS
configuration of the paper's office world (flight band, 10 m sensor range,
1.0 m/s, 3.0 m/s^2, 4.0 m/s^3). Each pipeline stage reads its own section.

Settings load from YAML or TOML with :func:`load_settings`; unknown keys are
rejected so that a typo in a config file is an error, not a silent default, and so
are infinite and NaN numbers (``.inf`` in YAML, ``inf`` in TOML): every number is a
finite one.

>>> s = Settings()
>>> (s.window.size_cells, s.window.size_m, s.vlm.samples)
(60, 24.0, 3)
>>> Settings.model_validate({"robot": {"radius_m": 0.25}}).robot.radius_m
0.25
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Annotated, Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from vlmnav.errors import ConfigError, yaml_problem


class _Section(BaseModel):
    # allow_inf_nan=False: no section takes an infinite or NaN number (a window of .inf
    # metres, a band without a top), nested in a tuple or a dict too
    model_config = ConfigDict(extra="forbid", frozen=True, allow_inf_nan=False)


class RobotSettings(_Section):
    """The robot's body: how big it is and which height band it occupies."""

    radius_m: float = Field(0.3, gt=0, le=10, description="Obstacles are inflated by this radius.")
    z_min_m: float = Field(1.0, description="Bottom of the height band the robot sweeps.")
    z_max_m: float = Field(2.0, description="Top of the height band the robot sweeps.")
    min_free_fraction: float = Field(
        0.5,
        gt=0,
        le=1,
        description=(
            "A 2D cell is free only if at least this fraction of the voxels of its height "
            "band have been observed free (and none is occupied)."
        ),
    )

    @model_validator(mode="after")
    def _band_ordered(self) -> RobotSettings:
        if not self.z_max_m > self.z_min_m:
            raise ValueError(f"z_max_m ({self.z_max_m}) must be above z_min_m ({self.z_min_m})")
        return self


class WindowSettings(_Section):
    """The map the VLM sees (paper eq. 1)."""

    size_cells: int = Field(60, ge=8, le=512, description="S_cells: cells per side.")
    size_m: float = Field(
        24.0,
        gt=0,
        le=200,
        description="S_m: desired metres per side (the paper's 24; at most 200, blocks of metres).",
    )
    mode: Literal["robot", "fit"] = Field(
        "robot",
        description="'robot': centred on the robot (paper). 'fit': robot, goal and known map in view.",
    )
    free_fraction: float = Field(
        0.5, gt=0, le=1, description="A down-sampled block is free if this fraction of it is free."
    )


class CandidateSettings(_Section):
    """Frontier candidates (paper III-D)."""

    min_cluster_length_m: float = Field(
        0.6, ge=0, description="Frontier clusters shorter than this (about the robot width) are dropped."
    )
    min_distance_m: float = Field(
        0.5,
        ge=0,
        description="Frontier candidates nearer the robot than this are left out: the robot "
        "stands on them already (a 3D sensor's blind zone makes such frontiers).",
    )
    exclude_radius_m: float = Field(
        1.0,
        ge=0,
        description="Candidates this near a place the robot's local planner could not reach "
        "(passed as exclude_xy) are left out.",
    )
    max_cluster_length_m: float = Field(
        6.0,
        gt=0,
        description="Longer frontier clusters (a sensor's range arc in a hall) are cut into pieces.",
    )
    dedup_distance_m: float = Field(
        3.0, ge=0, description="Candidates closer than this through known free space may be merged."
    )
    dedup_detour_ratio: float = Field(
        1.3,
        ge=1,
        description="...but only if their geodesic distance is at most this times their straight-line one.",
    )
    max_candidates: int = Field(8, ge=1, le=26, description="Cap on the number of candidates.")
    goal_snap_m: float = Field(
        1.0,
        ge=0,
        description="A goal inside a seen obstacle is planned for at the nearest point the robot "
        "fits (not within its radius of a seen obstacle) this near it; the decision notes it.",
    )
    straight_on_cell_m: float = Field(
        0.1,
        gt=0,
        description="Straight on is searched on cells of about this size (finer maps are "
        "pooled by an integer factor): the search covers the whole window every decision.",
    )
    straight_on_far_cell_m: float = Field(
        0.2,
        gt=0,
        description="Cell size of the search beyond the window (over the seen part of the "
        "map), when seen walls block every way on near it.",
    )


class RenderSettings(_Section):
    """How the window is drawn for the VLM."""

    format: Literal["image", "string"] = Field("image", description="Map format sent to the VLM.")
    image_px: int = Field(768, ge=240, description="Side of the rendered map image in pixels.")


class VLMSettings(_Section):
    """Sampling the vision-language model."""

    model: str | None = Field(
        None,
        description="Model spec 'provider:name', e.g. 'openai:gpt-4.1-2025-04-14'. None: offline scorer.",
    )
    samples: int = Field(3, ge=1, le=32, description="n: samples per decision, sent concurrently.")
    temperature: float | None = Field(
        1.0, ge=0, le=2, description="Sampling temperature (reasoning models accept only 1)."
    )
    max_output_tokens: int = Field(4096, ge=64)
    request_timeout_s: float = Field(60.0, gt=0, description="Timeout of one request.")
    decision_deadline_s: float = Field(
        90.0, gt=0, description="A decision returns by then, with the fallback if need be."
    )
    max_retries: int = Field(3, ge=0, description="Retries per request on 429 / 5xx / connection errors.")
    backoff_initial_s: float = Field(0.5, ge=0)
    backoff_max_s: float = Field(8.0, ge=0, description="At least backoff_initial_s.")
    max_concurrency: int = Field(8, ge=1, description="Requests in flight at once.")
    base_url: str | None = Field(None, description="Override of the provider's endpoint.")
    developer_role: Literal["auto", "developer", "system"] = Field(
        "auto",
        description=(
            "Chat Completions role of the developer prompt. 'auto': 'developer' on OpenAI's API, "
            "'system' on other OpenAI-compatible servers (vLLM, Ollama, llama.cpp), whose chat "
            "templates may reject 'developer'."
        ),
    )
    transcript: Path | None = Field(None, description="JSONL file every request and answer is appended to.")
    cache_dir: Path | None = Field(None, description="Content-addressed answer cache.")
    prices_per_mtok: dict[str, tuple[Annotated[float, Field(ge=0)], Annotated[float, Field(ge=0)]]] = Field(
        default_factory=lambda: {
            # USD per million (input, output) tokens, list prices when this was written.
            "gpt-4.1-2025-04-14": (2.0, 8.0),
            "gpt-4.1": (2.0, 8.0),
            "gpt-4.1-mini": (0.4, 1.6),
            "gpt-4o": (2.5, 10.0),
            "gpt-4.1-nano": (0.1, 0.4),
            "gpt-4o-mini": (0.15, 0.6),
            "o4-mini": (1.1, 4.4),
            "gpt-5": (1.25, 10.0),
            "gpt-5-mini": (0.25, 2.0),
            "claude-sonnet-4-5": (3.0, 15.0),
            "claude-haiku-4-5": (1.0, 5.0),
            "gemini-2.5-pro": (1.25, 10.0),
            "gemini-2.5-flash": (0.3, 2.5),
        },
        description=(
            "Price table for cost estimates: model name -> (input, output) USD per 1M tokens. "
            "A dated snapshot (gpt-4.1-2025-04-14) uses its base name's entry."
        ),
    )

    @field_validator("transcript", "cache_dir")
    @classmethod
    def _home(cls, path: Path | None) -> Path | None:
        return None if path is None else path.expanduser()

    @model_validator(mode="after")
    def _backoff_ordered(self) -> VLMSettings:
        if self.backoff_max_s < self.backoff_initial_s:
            raise ValueError(
                f"backoff_max_s ({self.backoff_max_s}) must be at least backoff_initial_s "
                f"({self.backoff_initial_s})"
            )
        return self


class PlannerSettings(_Section):
    """When the high-level planner decides again (docs/robot.md, 'When to decide again')."""

    scorer: Literal["auto", "vlm", "offline", "learned", "structural", "greedy", "oracle"] = Field(
        "auto",
        description="'auto': the VLM when a model is configured, else the offline scorer; 'offline': "
        "the one offline.method names; 'learned', 'structural': that one.",
    )
    subgoal_reached_m: float = Field(0.5, gt=0, description="A subgoal this close is reached.")
    redecide_period_s: float | None = Field(
        None, gt=0, description="Decide again after this much time even if nothing changed."
    )
    blocking: bool = Field(False, description="True: the robot waits for each decision.")
    stale_after_m: float | None = Field(
        12.0,
        gt=0,
        description="A decision that arrives when the robot is farther than this from where it "
        "was asked is dropped, and asked again: the robot has left the view it was decided in "
        "(12 m: half the paper's 24 m window). None: never dropped.",
    )


class MotionSettings(_Section):
    """Dynamic limits and the DYNUS-like local planner (docs/simulator.md, 'The baseline: DYNUS alone')."""

    max_velocity: float = Field(1.0, gt=0)
    max_acceleration: float = Field(3.0, gt=0)
    max_jerk: float = Field(4.0, gt=0)
    horizon_m: float = Field(8.0, gt=0, description="DYNUS projects the goal this far ahead.")
    local_resolution_m: float | None = Field(
        None,
        gt=0,
        description=(
            "Local map resolution; None: the robot's map's own, on which the local planner "
            "keeps the optimum's clearance rule. DYNUS uses 0.2 m, which cannot both keep a "
            "0.3 m robot off the walls and pass a 0.9 m door (sim/dynus.py)."
        ),
    )
    local_inflation_m: float = Field(
        0.0,
        ge=0,
        description=(
            "Clearance the local planner keeps from believed walls beyond the robot's radius "
            "(DYNUS: 0.1 m for a drone; 0 keeps the optimum's rule, so it passes every gap "
            "the optimum passes)."
        ),
    )
    local_min_extent_m: float = Field(15.0, gt=0)
    local_margin_m: float = Field(3.0, ge=0)
    corner_deviation_m: float = Field(
        0.1, gt=0, description="Time parameterization: how far a corner may be cut; sets corner speeds."
    )
    subgoal_free_box_m: float = Field(
        0.4,
        ge=0,
        description=(
            "DYNUS forces a box of this half-size around its local subgoal free; here the search "
            "heads for the box's clear cell nearest the subgoal, on its side of any wall."
        ),
    )
    look_around_m: float | None = Field(
        1.0,
        gt=0,
        description=(
            "When the way on enters unknown cells right beside the robot (a 3D LiDAR's "
            "vertical blind zone), so that it cannot drive any of it, it drives this far "
            "through known free space, the way that costs least on to the target, to see "
            "them from farther off. None: it stands (until stuck)."
        ),
    )


class SensorSettings(_Section):
    """The simulated range sensor."""

    range_m: float = Field(10.0, gt=0, description="DYNUS's LiDAR range.")
    rays: int = Field(720, ge=8, description="Rays per revolution (2D) or per ring (3D).")
    vertical_fov_deg: tuple[float, float] = Field(
        (-15.0, 15.0), description="3D LiDAR field of view (lowest, highest), degrees in [-90, 90]."
    )
    rings: int = Field(
        32,
        ge=1,
        description=(
            "3D LiDAR rings, evenly spread over the field of view. 32 over +-15 deg at 1.5 m observe "
            "every voxel of a 1.0-2.0 m band from 1.9 to 5.9 m and half of it (enough for a free 2D "
            "cell) from 0.93 m to the 10 m range; 16 rings only to about 5.7 m."
        ),
    )
    height_m: float = Field(1.5, description="Height of the 3D LiDAR (DYNUS flies at 1.5 m).")
    range_noise_m: float = Field(
        0.0, ge=0, description="Std. dev. of a return's range noise (returns never land behind a wall)."
    )
    dropout: float = Field(0.0, ge=0, le=1, description="Probability that a ray gives no return at all.")

    @model_validator(mode="after")
    def _fov_ordered(self) -> SensorSettings:
        lo, hi = self.vertical_fov_deg
        if not -90 <= lo < hi <= 90:
            raise ValueError(
                f"vertical_fov_deg ({lo:g}, {hi:g}) must be (lowest, highest) with -90 <= lowest < highest <= 90"
            )
        return self


class SimSettings(_Section):
    """Episode budgets and sensing noise."""

    step_m: float = Field(0.5, gt=0, description="Distance driven between two sensor updates.")
    max_steps: int = Field(4000, ge=1)
    max_sim_time_s: float = Field(1800.0, gt=0)
    start_jitter_m: float = Field(0.0, ge=0)
    goal_tolerance_m: float = Field(0.5, gt=0)
    decision_latency_s: float | None = Field(
        None,
        ge=0,
        description="Simulated time every decision takes. None: the model's own latency "
        "(measured live, recorded in replays), 0 for local scorers.",
    )
    extrude_height_m: float | None = Field(
        None, gt=0, description="Extrude 2D worlds to 3D walls this high and sense them in 3D."
    )
    stuck_steps: int = Field(
        60, ge=2, description="End the episode when the robot stayed within stuck_radius_m this many steps."
    )
    stuck_radius_m: float = Field(1.0, gt=0)
    walled_off_scans: int = Field(
        10,
        ge=1,
        description="When the robot's map walls the goal off, it stands and scans this many times "
        "before the episode stops (a noisy return can close a door for a scan or two).",
    )
    stall_steps: int | None = Field(
        12,
        ge=2,
        description="High-level planners: when the robot stayed within stuck_radius_m this many "
        "steps heading for its subgoal (or straight on), that place counts as unreachable and "
        "the planner decides again without it. None: never (the robot may oscillate until "
        "stuck_steps ends the episode, as DYNUS alone can).",
    )


class OfflineScorerSettings(_Section):
    """The offline structural scorer (docs/offline-scorer.md).

    These parameters say how the evidence is measured; how it is weighed is the
    fitted detour model (``model``; the bundled one was fitted by
    research/fit_offline.py on procedurally generated offices and houses with
    seeds from 1000 on, never on the maps or seeds it is evaluated on).
    """

    region_m: float = Field(
        36.0, gt=0, description="Side of the square, containing the window, in which routes are estimated."
    )
    wall_completion_m: float = Field(
        2.0, ge=0, description="Unknown gaps up to this long in a straight seen wall are taken as wall."
    )
    enclosure_reach_m: float = Field(
        5.0, gt=0, description="A side is open when a ray on it runs farther than this without a wall."
    )
    enclosure_rays: int = Field(32, ge=8, le=128, description="Rays cast around a candidate (a multiple of 4).")
    clearance_cell_m: float = Field(
        0.2, gt=0, description="Cell size, metres, of the map on which passage widths are measured."
    )
    opening_widths_m: tuple[Annotated[float, Field(gt=0)], ...] = Field(
        (0.6, 0.9, 1.1, 1.3, 1.6, 2.0, 2.4), min_length=1, description="Passage widths tried, metres."
    )
    door_width_m: float = Field(
        1.3,
        gt=0,
        description="A candidate in a narrower gap, or reached only through one, is at or behind a door.",
    )
    passage_reach_m: float = Field(
        3.0, gt=0, description="Rays measuring the gap a candidate stands in go this far."
    )
    unknown_radius_m: float = Field(
        5.0, gt=0, description="Unknown space beyond a frontier is measured within this radius."
    )
    unknown_reference_m2: float = Field(
        50.0, gt=0, description="Unknown area beyond a frontier at which it no longer looks like a pocket."
    )
    goal_near_m: float = Field(
        6.0,
        gt=0,
        description="Room, door and pocket features fade out as a candidate comes this close to the goal.",
    )
    model: str | None = Field(
        None,
        description="A fitted detour model (JSON, research/fit_offline.py) to use instead of the "
        "bundled one.",
    )
    method: Literal["learned", "structural"] = Field(
        "structural",
        description="The offline scorer: the learned subgoal model (section 'learned') or the "
        "structural scorer of this section.",
    )

    @model_validator(mode="after")
    def _rays_by_side(self) -> OfflineScorerSettings:
        if self.enclosure_rays % 4:
            raise ValueError(f"enclosure_rays ({self.enclosure_rays}) must be a multiple of 4")
        return self


class LearnedScorerSettings(_Section):
    """The learned subgoal scorer (``vlmnav.scoring.learned``): Learning over Subgoals
    Planning with a network trained on floor plans (``vlmnav train``)."""

    model: str | None = Field(
        None, description="A trained subgoal model (.npz, vlmnav train) to use instead of the bundled one."
    )
    straight_on_margin_m: float = Field(
        4.0,
        description="Metres taken off straight on's expected cost (P/K, the way the baseline heads): "
        "a frontier must promise that much more to be chosen over it.",
    )
    decision: Literal["lsp", "to_go"] = Field(
        "lsp",
        description="'lsp': the least expected cost over orderings of the candidates; 'to_go': the "
        "known geodesic plus the predicted true distance on (a model with that output).",
    )
    min_success: float = Field(
        0.0, ge=0, le=1,
        description="lsp: when no candidate is at least this likely to lead to the goal, straight on.",
    )


class RosSettings(_Section):
    """The ROS 2 node (``vlmnav ros node``): topics, the map it reads, the goal it sends.

    A topic name without a leading ``/`` is relative to the namespace (``--namespace NX01``:
    ``term_goal`` is ``/NX01/term_goal``). Defaults are DYNUS's topics."""

    namespace: str = Field("", description="The robot's namespace, e.g. 'NX01' ('' for none).")
    map_source: Literal["occupancy", "voxels"] = Field(
        "occupancy",
        description="'occupancy': a nav_msgs/OccupancyGrid on map_topic; 'voxels': DYNUS's "
        "sensor_msgs/PointCloud2 clouds of voxel centres (occupied, free, unknown).",
    )
    map_topic: str = Field("map", description="The nav_msgs/OccupancyGrid.")
    map_durability: Literal["transient_local", "volatile"] = Field(
        "transient_local",
        description="The map reader's durability: map servers and SLAM publish transient local; a "
        "transient-local reader does not match a volatile publisher.",
    )
    occupied_topic: str = Field("occupied_grid", description="Occupied voxel centres (PointCloud2).")
    free_topic: str = Field("free_grid", description="Free voxel centres (PointCloud2), where published.")
    unknown_topic: str = Field("unknown_grid", description="Unknown voxel centres (PointCloud2), where published.")
    voxel_size_m: float = Field(0.2, gt=0, description="The voxel clouds' voxel size (DYNUS: 0.2 m).")
    pose_topic: str = Field("odom", description="The robot's pose.")
    pose_type: Literal["odometry", "pose_stamped"] = Field(
        "odometry", description="nav_msgs/Odometry or geometry_msgs/PoseStamped on pose_topic."
    )
    goal_topic: str = Field("vlmnav/goal", description="A geometry_msgs/PoseStamped here replaces the goal.")
    term_goal_topic: str = Field("term_goal", description="Where the trajectory planner's goal goes.")
    decision_topic: str = Field("vlmnav/decision", description="Each decision as JSON (std_msgs/String).")
    image_topic: str = Field("vlmnav/image", description="The map the scorer saw (sensor_msgs/Image).")
    status_topic: str = Field(
        "vlmnav/status", description="After each map update: the target and why, as JSON (std_msgs/String)."
    )
    goal_z_m: float | None = Field(
        None, description="The z of the goal sent; None: the robot's own z at the time (it keeps its height)."
    )
    frame_id: str | None = Field(
        None,
        description="The frame of maps and poses; None: the first map's. Messages in another frame "
        "are skipped (vlmnav does no TF).",
    )


class Settings(_Section):
    """All of vlmnav's settings, one section per pipeline stage."""

    robot: RobotSettings = RobotSettings()
    window: WindowSettings = WindowSettings()
    candidates: CandidateSettings = CandidateSettings()
    render: RenderSettings = RenderSettings()
    vlm: VLMSettings = VLMSettings()
    planner: PlannerSettings = PlannerSettings()
    motion: MotionSettings = MotionSettings()
    sensor: SensorSettings = SensorSettings()
    sim: SimSettings = SimSettings()
    offline: OfflineScorerSettings = OfflineScorerSettings()
    learned: LearnedScorerSettings = LearnedScorerSettings()
    ros: RosSettings = RosSettings()

    def updated(self, **sections: dict) -> Settings:
        """Return a copy with some fields of some sections replaced.

        >>> Settings().updated(vlm={"samples": 5}).vlm.samples
        5
        """
        data = self.model_dump()
        for name, values in sections.items():
            if name not in data:
                raise ConfigError(f"unknown settings section {name!r}")
            if not isinstance(values, Mapping):
                raise ConfigError(
                    f"settings section {name!r} must be a mapping of fields to values, "
                    f"got {type(values).__name__}"
                )
            data[name].update(values)
        return validate_settings(data)


def validate_settings(data: dict) -> Settings:
    """Build :class:`Settings` from a plain mapping, raising :class:`ConfigError` on bad values."""
    try:
        return Settings.model_validate(data)
    except ValidationError as exc:
        problems = "; ".join(
            f"{'.'.join(str(p) for p in e['loc']) or '<root>'}: {e['msg']}" for e in exc.errors()
        )
        raise ConfigError(f"invalid settings: {problems}") from None


def load_settings(path: str | Path | None) -> Settings:
    """Read settings from a YAML (``.yaml``/``.yml``) or TOML (``.toml``) file.

    ``None`` gives the defaults. Keys left out keep their defaults.
    """
    if path is None:
        return Settings()
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"settings file not found: {path}")
    try:
        text = path.read_text(encoding="utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"settings file {path} is not UTF-8 text ({exc.reason} at byte {exc.start})") from None
    except OSError as exc:
        raise ConfigError(f"cannot read settings file {path}: {exc.strerror or exc}") from None
    try:
        if path.suffix.lower() == ".toml":
            data = tomllib.loads(text)
        elif path.suffix.lower() in (".yaml", ".yml"):
            data = yaml.safe_load(text) or {}
        else:
            raise ConfigError(f"settings file must end in .yaml, .yml or .toml: {path}")
    except yaml.YAMLError as exc:
        raise ConfigError(f"cannot parse settings file {path}: {yaml_problem(exc)}") from None
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"cannot parse settings file {path}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"settings file {path} must hold a mapping of sections")
    # a section whose keys are all commented out ("robot:" and comments) reads as null
    data = {name: {} if values is None else values for name, values in data.items()}
    return validate_settings(data)
