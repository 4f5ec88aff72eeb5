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
