"""The README's library example runs as written."""

import re
import subprocess
import sys
from pathlib import Path

README = Path(__file__).resolve().parents[1] / "README.md"


def test_library_example_runs():
    blocks = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)
    assert blocks, "the README has no python example"
    r = subprocess.run([sys.executable, "-c", blocks[0]], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0].split()
    assert first[0] == "offline"  # no model configured: the offline scorer decided
    assert len(r.stdout.splitlines()) >= 3  # the decision, then one line per candidate


def test_the_trajectory_goal_of_the_example_copes_with_no_chosen_candidate():
    # the example's trajectory_goal, applied to decisions without a chosen candidate: a
    # direct drive to a goal reachable beyond the window, and a frontier beyond the window
    import numpy as np

    from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
    from vlmnav.planner import Planner

    block = re.findall(r"```python\n(.*?)```", README.read_text(encoding="utf-8"), re.S)[0]
    code = re.search(r"^def trajectory_goal.*?(?=^\S)", block, re.S | re.M).group(0)
    namespace: dict = {}
    exec(code, namespace)
    trajectory_goal = namespace["trajectory_goal"]
    s = np.full((600, 40), UNKNOWN, np.uint8)  # a walled corridor seen from x = 0 to 50 m
    s[:500, 5:35] = FREE
    s[:500, 4] = s[:500, 35] = OCCUPIED
    planner = Planner()
    direct = planner.decide(Grid2D(s, 0.1), (2.0, 2.0), (40.0, 2.0))  # 38 m on: beyond the window
    assert direct.source == "direct" and direct.subgoal is None
    assert trajectory_goal(direct, (40.0, 2.0)) == (40.0, 2.0)
    first = planner.decide(Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0))
    beyond = planner.decide(Grid2D(s, 0.1), (2.0, 2.0), (55.0, 2.0), exclude_xy=[c.world for c in first.candidates])
    assert beyond.beyond_view and beyond.subgoal is None
    assert trajectory_goal(beyond, (55.0, 2.0)) == beyond.subgoal_xy  # the east end, 49.95 m
    assert beyond.subgoal_xy[0] > 49.0
