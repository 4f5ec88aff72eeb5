"""`vlmnav candidates` on the bundled Willow Garage map, as a user runs it."""

import json
import subprocess
import sys

import numpy as np
import pytest
from PIL import Image

from vlmnav.cli.main import main


def test_json_on_willow_with_observed_radius(capsys, tmp_path):
    out = tmp_path / "annotated.png"
    code = main(
        ["candidates", "willow", "--robot", "30", "10", "--goal", "36", "42",
         "--observed-radius", "10", "--json", "--out", str(out)]
    )
    assert code == 0
    data = json.loads(capsys.readouterr().out)
    cands = data["candidates"]
    assert 3 <= len(cands) <= 8
    for c in cands:
        assert set(c) >= {"label", "kind", "world"}
        # everything lies within the sensor's 10 m (plus the robot radius of snapping)
        assert np.hypot(c["world"][0] - 30, c["world"][1] - 10) <= 10.5
    assert data["target"]["label"] in {"P", "K"}  # the goal is 33 m away: outside the window
    img = Image.open(out)
    assert img.size[0] >= 720


def test_complete_map_without_observed_radius_goes_direct(capsys):
    assert main(["candidates", "willow-2d", "--robot", "30", "10", "--goal", "36", "42", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert data["goal"]["reachable"] is True


def test_table_output_and_config(capsys, tmp_path):
    cfg = tmp_path / "s.yaml"
    cfg.write_text("candidates:\n  max_candidates: 2\n")
    assert main(["candidates", "willow", "--robot", "30", "10", "--goal", "36", "42",
                 "--observed-radius", "10", "--config", str(cfg)]) == 0
    text = capsys.readouterr().out
    assert "2 candidates" in text and "C1" in text


ROBOT_GOAL = ["--robot", "30", "10", "--goal", "36", "42"]


@pytest.mark.parametrize(
    "argv, needle",
    [
        (["nosuchmap", *ROBOT_GOAL], "no map file or bundled map named 'nosuchmap'"),
        (["willow", "--robot", "-50", "10", "--goal", "36", "42"], "robot (-50, 10) is outside"),
        (["willow", *ROBOT_GOAL, "--observed-radius", "-1"], "--observed-radius must be positive"),
    ],
)
def test_errors_are_one_line(capsys, argv, needle):
    assert main(["candidates", *argv]) == 2
    err = capsys.readouterr().err
    assert err.startswith("vlmnav candidates: error:") and needle in err
    assert "Traceback" not in err and err.count("\n") == 1


def test_a_goal_beyond_the_map_is_planned_for(capsys):
    # willow spans x -0.6 .. 60.1 m: a goal at x = 500 m lies beyond it, in unknown space
    assert main(["candidates", "willow", "--robot", "30", "10", "--goal", "500", "42"]) == 0
    out = capsys.readouterr().out
    assert "1 candidate; window 60 x 60 cells" in out


def test_console_script_runs():
    r = subprocess.run(
        [sys.executable, "-m", "vlmnav", "candidates", "willow", "--robot", "30", "10",
         "--goal", "36", "42", "--observed-radius", "8", "--json"],
        capture_output=True, text=True, check=True,
    )
    assert json.loads(r.stdout)["candidates"]


def test_unusable_output_paths_and_config_files_are_one_line_errors(capsys, tmp_path):
    (tmp_path / "afile").write_text("")
    (tmp_path / "binary.yaml").write_bytes(b"\xff\xfe\x00")
    cases = [
        (["--out", str(tmp_path)], "cannot use"),                         # a folder, not a PNG
        (["--out", str(tmp_path / "afile" / "map.png")], "cannot use"),   # a file where a folder goes
        (["--config", str(tmp_path / "binary.yaml")], "is not UTF-8 text"),
    ]
    for extra, needle in cases:
        assert main(["candidates", "willow", *ROBOT_GOAL, "--observed-radius", "8", *extra]) == 2
        err = capsys.readouterr().err
        assert err.startswith("vlmnav candidates: error:") and needle in err, err
        assert "Traceback" not in err and err.count("\n") == 1


def test_running_out_of_memory_is_one_line(capsys, monkeypatch):
    import vlmnav.cli.candidates

    def too_big(args):
        raise MemoryError("Unable to allocate 91.4 TiB for an array with shape (3500000, 3500000) and data type bool")

    monkeypatch.setattr(vlmnav.cli.candidates, "run", too_big)
    assert main(["candidates", "willow-2d", "--robot", "30", "10", "--goal", "36", "42"]) == 2
    err = capsys.readouterr().err.strip()
    assert err == (
        "vlmnav candidates: error: out of memory (Unable to allocate 91.4 TiB for an array with shape "
        "(3500000, 3500000) and data type bool): the map, or the area planned on, is too large at its resolution"
    )
