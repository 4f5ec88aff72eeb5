"""Settings: paper defaults, files, and errors that name the bad key."""

import pytest

from vlmnav.errors import ConfigError
from vlmnav.settings import Settings, load_settings


def test_paper_defaults():
    s = Settings()
    assert (s.window.size_cells, s.window.size_m) == (60, 24.0)
    assert s.vlm.samples == 3
    assert s.render.format == "image"
    assert (s.motion.max_velocity, s.motion.max_acceleration, s.motion.max_jerk) == (1.0, 3.0, 4.0)
    assert s.sensor.range_m == 10.0 and s.motion.horizon_m == 8.0


def test_yaml_and_toml(tmp_path):
    y = tmp_path / "s.yaml"
    y.write_text("robot:\n  radius_m: 0.2\nwindow:\n  mode: fit\n")
    s = load_settings(y)
    assert s.robot.radius_m == 0.2 and s.window.mode == "fit" and s.window.size_cells == 60
    t = tmp_path / "s.toml"
    t.write_text("[vlm]\nsamples = 5\n")
    assert load_settings(t).vlm.samples == 5


@pytest.mark.parametrize(
    "text, needle",
    [
        ("robot:\n  radius: 0.2\n", "robot.radius"),  # typo: unknown key
        ("vlm:\n  samples: 0\n", "vlm.samples"),
        ("robot:\n  z_min_m: 2.0\n  z_max_m: 1.0\n", "z_max_m"),
        ("- 1\n- 2\n", "mapping"),
        ("robot: [\n", "cannot parse"),
    ],
)
def test_bad_files(tmp_path, text, needle):
    p = tmp_path / "bad.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=needle):
        load_settings(p)


def test_missing_file_and_suffix(tmp_path):
    with pytest.raises(ConfigError, match="not found"):
        load_settings(tmp_path / "nope.yaml")
    p = tmp_path / "s.json"
    p.write_text("{}")
    with pytest.raises(ConfigError, match=".toml"):
        load_settings(p)


def test_updated_copy():
    s = Settings().updated(vlm={"samples": 7})
    assert s.vlm.samples == 7 and Settings().vlm.samples == 3
    with pytest.raises(ConfigError):
        Settings().updated(nosuch={"a": 1})


def test_a_yaml_syntax_error_is_one_line_naming_where(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("vlm:\n  samples: [1\n")
    with pytest.raises(ConfigError) as err:
        load_settings(bad)
    assert "\n" not in str(err.value) and "at line 3, column 1" in str(err.value)


@pytest.mark.parametrize(
    "text, needle",
    [
        ("window: {size_m: .inf}\n", "window.size_m: Input should be a finite number"),
        ("robot: {radius_m: .inf}\n", "robot.radius_m: Input should be a finite number"),
        ("robot: {z_max_m: .inf}\n", "robot.z_max_m: Input should be a finite number"),
        ("candidates: {straight_on_cell_m: .inf}\n", "candidates.straight_on_cell_m"),
        ("sensor: {height_m: .nan}\n", "sensor.height_m: Input should be a finite number"),
        ("sensor: {vertical_fov_deg: [-15, .nan]}\n", "sensor.vertical_fov_deg.1"),
        ("motion: {max_velocity: .inf}\n", "motion.max_velocity"),
        ("sim: {max_sim_time_s: .inf}\n", "sim.max_sim_time_s"),
        ("vlm: {decision_deadline_s: .inf}\n", "vlm.decision_deadline_s"),
        ("vlm: {prices_per_mtok: {m: [1.0, .inf]}}\n", "vlm.prices_per_mtok.m.1"),
        ("offline: {opening_widths_m: [0.9, .inf]}\n", "offline.opening_widths_m.1"),
        ("planner: {redecide_period_s: .inf}\n", "planner.redecide_period_s"),
    ],
)
def test_infinite_and_nan_numbers_are_refused_naming_the_field(tmp_path, text, needle):
    p = tmp_path / "s.yaml"
    p.write_text(text)
    with pytest.raises(ConfigError, match=needle.replace(".", r"\.").replace("[", r"\[")):
        load_settings(p)
    t = tmp_path / "s.toml"
    t.write_text("[window]\nsize_m = inf\n")
    with pytest.raises(ConfigError, match=r"window\.size_m"):
        load_settings(t)


@pytest.mark.parametrize(
    "section, values, needle",
    [
        ("robot", {"radius_m": 1e9}, "robot.radius_m: Input should be less than or equal to 10"),
        ("window", {"size_m": 1e6}, "window.size_m: Input should be less than or equal to 200"),
        ("robot", {"min_free_fraction": 0.0}, "robot.min_free_fraction: Input should be greater than 0"),
        ("sensor", {"vertical_fov_deg": (15.0, -15.0)}, "vertical_fov_deg (15, -15) must be (lowest, highest)"),
        ("sensor", {"vertical_fov_deg": (-100.0, 15.0)}, "-90 <= lowest < highest <= 90"),
        ("vlm", {"backoff_initial_s": 8.0, "backoff_max_s": 0.5}, "backoff_max_s (0.5) must be at least"),
        ("offline", {"opening_widths_m": (0.9, -1.0)}, "offline.opening_widths_m.1: Input should be greater than 0"),
        ("vlm", {"prices_per_mtok": {"m": (-1.0, 2.0)}}, "vlm.prices_per_mtok.m.0: Input should be greater than"),
    ],
)
def test_nonsense_values_are_refused(section, values, needle):
    with pytest.raises(ConfigError) as err:
        Settings().updated(**{section: values})
    assert needle in str(err.value)


def test_settings_a_robot_can_use_are_still_accepted():
    s = Settings().updated(
        robot={"radius_m": 10.0, "min_free_fraction": 1.0},
        window={"size_m": 200.0},
        sensor={"vertical_fov_deg": (-90.0, 90.0)},
        vlm={"backoff_initial_s": 2.0, "backoff_max_s": 2.0, "prices_per_mtok": {"free": (0.0, 0.0)}},
    )
    assert s.robot.radius_m == 10.0 and s.vlm.prices_per_mtok == {"free": (0.0, 0.0)}


def test_updated_with_a_section_that_is_no_mapping_is_a_config_error():
    for values in (None, "x", [("samples", 2)]):
        with pytest.raises(ConfigError, match="settings section 'vlm' must be a mapping"):
            Settings().updated(vlm=values)


def test_paths_starting_with_a_tilde_are_the_home_directory(tmp_path, monkeypatch):
    monkeypatch.setenv("HOME", str(tmp_path))
    p = tmp_path / "s.yaml"
    p.write_text("vlm: {transcript: ~/runs/t.jsonl, cache_dir: ~/cache}\n")
    s = load_settings(p)
    assert s.vlm.transcript == tmp_path / "runs" / "t.jsonl"
    assert s.vlm.cache_dir == tmp_path / "cache"


def test_a_section_with_every_key_commented_out_is_empty(tmp_path):
    p = tmp_path / "s.yaml"
    p.write_text("robot:\n#  radius_m: 0.25\nvlm: {samples: 5}\n")
    s = load_settings(p)
    assert s.robot == Settings().robot and s.vlm.samples == 5
