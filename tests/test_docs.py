"""The README and the documentation: every code block a user would copy runs as written.

Which blocks run, by the language of their fence:

* ``python``: run by this interpreter (``python -c``) in a fresh temporary folder;
* ``bash``, ``sh``, ``shell``: run by ``bash -euo pipefail`` in a fresh temporary folder, with
  this interpreter's ``bin`` folder (``vlmnav``) first on ``PATH``;
* ``yaml``, ``toml``: a settings file, read by :func:`vlmnav.settings.load_settings`; a
  ``yaml`` block marked ``<!-- check: suite -->`` is a suite file, read by
  :func:`vlmnav.bench.suite.load_suite` (the map and model files it names are provided);
* ``text``, ``markdown``, ``json``, ``pycon``: shown, not copied to run; not checked.

A block that cannot run here (it needs an API key, ROS, a file of the user's own, or hours of
CPU) is marked by an HTML comment on the line before its fence, ``<!-- not-run: REASON -->``,
and the reason is required. Every other block must run, and a fence without a language is an
error. The pages are README.md and every page of ``docs/``, with their ``--8<--`` includes
(CHANGELOG.md, research/README.md, the bundled maps' README) read in.
"""

from __future__ import annotations

import os
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

import pytest
import yaml

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
DOCS = ROOT / "docs"
RUN = {"python", "bash", "sh", "shell", "yaml", "toml"}
SHOWN = {"text", "markdown", "json", "pycon"}
FENCE = re.compile(r"^(\s*)```(\S*)\s*$")
MARK = re.compile(r"^\s*<!--\s*(not-run|check):\s*(.*?)\s*-->\s*$")
INCLUDE = re.compile(r'^--8<--\s+"([^"]+)"\s*$', re.M)
EARLIER = re.compile(
    r"this release|previous release|earlier release|until this|the last release|"
    r"this commit|this session",
    re.I,
)


@dataclass(frozen=True)
class Block:
    page: str
    line: int
    lang: str
    code: str
    mark: tuple[str, str] | None  # ("not-run", reason) or ("check", what)

    @property
    def id(self) -> str:
        return f"{self.page}:{self.line}"


def pages() -> dict[str, str]:
    """README.md and the documentation's pages (includes read in), by path from the root."""
    out = {"README.md": README.read_text(encoding="utf-8")}
    for path in sorted(DOCS.rglob("*.md")):
        text = path.read_text(encoding="utf-8")
        for include in INCLUDE.findall(text):
            out[include] = (ROOT / include).read_text(encoding="utf-8")
        out[str(path.relative_to(ROOT))] = INCLUDE.sub("", text)
    return out


def blocks_of(page: str, text: str) -> list[Block]:
    lines = text.split("\n")
    found, i = [], 0
    while i < len(lines):
        m = FENCE.match(lines[i])
        if not m:
            i += 1
            continue
        indent, lang = m.group(1), m.group(2)
        j = i + 1
        while j < len(lines) and lines[j].strip() != "```":
            j += 1
        assert j < len(lines), f"{page}:{i + 1}: a code block is not closed"
        code = "\n".join(line[len(indent):] for line in lines[i + 1 : j]) + "\n"
        k = i - 1
        while k >= 0 and not lines[k].strip():
            k -= 1
        mark = MARK.match(lines[k]) if k >= 0 else None
        found.append(Block(page, i + 1, lang, code, (mark.group(1), mark.group(2)) if mark else None))
        i = j + 1
    return found


ALL = [b for page, text in pages().items() for b in blocks_of(page, text)]
RUNNABLE = [b for b in ALL if b.lang in RUN and (b.mark is None or b.mark[0] != "not-run")]


def test_every_block_says_what_it_is():
    for b in ALL:
        assert b.lang, f"{b.id}: a fence without a language (python, bash, yaml, text, ...)"
        assert b.lang in RUN | SHOWN, f"{b.id}: fence language {b.lang!r} is neither run nor shown"
        if b.mark is not None:
            kind, what = b.mark
            assert what, f"{b.id}: <!-- {kind}: ... --> needs a reason"
            if kind == "not-run":
                assert b.lang in RUN, f"{b.id}: a {b.lang} block is never run; drop its not-run mark"
            else:
                assert (b.lang, what) == ("yaml", "suite"), f"{b.id}: unknown check {what!r}"


def test_the_pages_have_runnable_blocks():
    # a parser that found nothing would make every other test here pass vacuously
    assert len(RUNNABLE) >= 15
    assert {b.page for b in RUNNABLE} >= {"README.md", "docs/getting-started.md", "docs/maps.md"}


def _env() -> dict[str, str]:
    env = dict(os.environ)
    env["PATH"] = str(Path(sys.executable).parent) + os.pathsep + env.get("PATH", "")
    env.pop("OPENAI_API_KEY", None)  # no block may reach a model
    env["MPLBACKEND"] = "Agg"
    return env


def _provide_suite_files(suite_text: str, folder: Path) -> None:
    """The map files and models a suite example names, made from bundled ones."""
    from vlmnav.maps import load_map, write_map_yaml, write_voxel_npz

    data = yaml.safe_load(suite_text)
    for world in data.get("worlds", []):
        name = world.get("map") if isinstance(world, dict) else None
        if isinstance(name, str) and name.endswith((".yaml", ".yml")):
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            write_map_yaml(load_map("willow-2d"), folder / name)
        elif isinstance(name, str) and name.endswith(".npz"):
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            write_voxel_npz(load_map("willow"), folder / name)
    bundled = ROOT / "src" / "vlmnav" / "data" / "offline_model.json"
    for planner in data.get("planners", []):
        model = planner.get("settings", {}).get("offline", {}).get("model") if isinstance(planner, dict) else None
        if model:
            shutil.copy(bundled, folder / model)


@pytest.mark.parametrize("block", RUNNABLE, ids=lambda b: b.id)
def test_block_runs(block: Block, tmp_path):
    if block.lang == "python":
        r = subprocess.run([sys.executable, "-c", block.code], cwd=tmp_path, env=_env(),
                           capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, f"{block.id} failed:\n{r.stderr[-3000:]}"
    elif block.lang in ("bash", "sh", "shell"):
        r = subprocess.run(["bash", "-euo", "pipefail", "-c", block.code], cwd=tmp_path, env=_env(),
                           capture_output=True, text=True, timeout=240)
        assert r.returncode == 0, f"{block.id} failed:\n{r.stdout[-1500:]}\n{r.stderr[-3000:]}"
    elif block.mark == ("check", "suite"):
        from vlmnav.bench.suite import load_suite

        _provide_suite_files(block.code, tmp_path)
        (tmp_path / "suite.yaml").write_text(block.code, encoding="utf-8")
        load_suite(tmp_path / "suite.yaml")
    else:
        from vlmnav.settings import load_settings

        path = tmp_path / f"settings.{'toml' if block.lang == 'toml' else 'yaml'}"
        path.write_text(block.code, encoding="utf-8")
        load_settings(path)


def test_not_run_blocks_are_few():
    # each needs a key, ROS, a user's own file or hours of CPU: say so, and keep them rare
    skipped = [b for b in ALL if b.mark is not None and b.mark[0] == "not-run"]
    assert len(skipped) <= len(RUNNABLE)


# -- the README --------------------------------------------------------------------------


def test_readme_is_a_short_front_page():
    assert len(README.read_text(encoding="utf-8").splitlines()) <= 200


def test_readme_first_commands_do_the_set_up():
    first = next(b for b in blocks_of("README.md", README.read_text(encoding="utf-8")) if b.lang == "bash")
    assert first.code.split("\n")[:2] == ["pip install . && vlmnav demo", 'pip install ".[test]" && python -m pytest']


def test_readme_links_resolve():
    text = README.read_text(encoding="utf-8")
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if "://" not in target:
            assert (ROOT / target).exists(), f"README links to {target}, which does not exist"


def test_library_example_runs():
    block = next(b for b in ALL if b.page == "README.md" and b.lang == "python")
    r = subprocess.run([sys.executable, "-c", block.code], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    first = r.stdout.splitlines()[0].split()
    assert first[0] == "offline"  # no model configured: the offline scorer decided
    assert len(r.stdout.splitlines()) >= 3  # the decision, then one line per candidate


def test_pages_describe_the_software_as_it_is():
    # the history of the code lives in CHANGELOG.md, not in the pages that describe it
    for page, text in pages().items():
        if page in ("CHANGELOG.md", "docs/changelog.md"):
            continue
        for n, line in enumerate(text.splitlines(), 1):
            assert not EARLIER.search(line), f"{page}:{n} describes an earlier release: {line.strip()}"


# -- the robot example's trajectory_goal -------------------------------------------------


def test_the_trajectory_goal_of_the_robot_example_copes_with_no_chosen_candidate():
    # the example's trajectory_goal, applied to decisions without a chosen candidate: a
    # direct drive to a goal reachable beyond the window, and a frontier beyond the window
    import numpy as np

    from vlmnav.maps.grid import FREE, OCCUPIED, UNKNOWN, Grid2D
    from vlmnav.planner import Planner

    block = next(b for b in ALL if b.page == "docs/robot.md" and b.lang == "python").code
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


# -- what ships: benchmarks/ and research/ -----------------------------------------------

RESEARCH = sorted(p for p in (ROOT / "research").glob("*.py") if not p.name.startswith("_"))


def test_benchmarks_hold_no_research_script():
    for p in (ROOT / "benchmarks").glob("*.py"):
        assert not p.name.startswith(("fit_", "tune_", "probe_")), f"{p.name} belongs in research/"
    listed = (ROOT / "research" / "README.md").read_text(encoding="utf-8")
    assert RESEARCH
    for p in RESEARCH:
        assert f"`{p.name}`" in listed, f"research/README.md does not list {p.name}"


@pytest.mark.parametrize("script", RESEARCH, ids=lambda p: p.name)
def test_research_script_help_runs(script, tmp_path):
    r = subprocess.run([sys.executable, str(script), "--help"], cwd=tmp_path, env=_env(),
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert "usage:" in r.stdout


def test_the_pictures_are_made_by_their_script(tmp_path):
    r = subprocess.run([sys.executable, str(DOCS / "images" / "make_images.py"), str(tmp_path)],
                       env=_env(), capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    from PIL import Image

    for name in ("map.png", "decision.png"):
        made, shipped = Image.open(tmp_path / name), Image.open(DOCS / "images" / name)
        assert made.size == shipped.size, name
