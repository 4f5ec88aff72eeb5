"""The decision viewer: its steps against the results it shows, and the page driven in headless Chromium."""

import json
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from vlmnav.bench.decisions import evaluate_decision_set, snapshots_of_episode, write_decision_set
from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import expand_suite, load_suite, parse_suite
from vlmnav.bench.viewer import eval_page, write_viewer
from vlmnav.errors import VlmnavError
from vlmnav.settings import Settings

pytest_plugins = ["conftest_vlm"]

SMALL = """
name: small
trials: 1
worlds:
  - procedural: {seed: 3, width_m: 24, height_m: 16}
    sample: {count: 1, seed: 0, min_geodesic_m: 10, min_detour_ratio: 1.3}
planners: [dynus, offline]
"""


def page_data(path: Path) -> dict:
    text = path.read_text(encoding="utf-8")
    return json.loads(re.search(r'<script id="data" type="application/json">(.*?)</script>', text, re.S).group(1))


@pytest.fixture(scope="module")
def eval_run(tmp_path_factory):
    """A decision set of one procedural episode, and the offline scorer's run on it."""
    root = tmp_path_factory.mktemp("eval")
    spec = expand_suite(load_suite("procedural"), planners=["dynus"], trials=1)[0]
    snaps = snapshots_of_episode(spec, "structural", 4) + snapshots_of_episode(spec, "greedy-frontier", 4)
    write_decision_set(snaps, root / "set", {"test": True})
    rows, _ = evaluate_decision_set(snaps, "offline", out=root / "run", set_folder=str(root / "set"))
    return root, snaps, rows


@pytest.fixture(scope="module")
def episode_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("bench")
    run_specs(expand_suite(parse_suite(SMALL)), out, jobs=2, progress=False)
    return out


def test_an_eval_page_shows_each_result_with_the_sets_labels(eval_run):
    root, snaps, rows = eval_run
    page = write_viewer(root / "run")
    assert page == root / "run" / "viewer.html"
    data = page_data(page)
    assert len(data["steps"]) == len(snaps)
    for step, snap, row in zip(data["steps"], snaps, rows, strict=True):
        assert step["choice"] == row["choice"] and step["best"] == snap.best
        assert step["regret_m"] == pytest.approx(row["regret_m"])
        assert [c["label"] for c in step["candidates"]] == [c["label"] for c in snap.candidates]
        for c, label in zip(step["candidates"], snap.candidates, strict=True):
            assert c["regret_m"] == pytest.approx(label["regret_m"]) and c["belief"] == pytest.approx(
                row["beliefs"][c["label"]])
            assert c["justifications"] == row["justifications"].get(c["label"], [])
        assert step["image"].startswith("data:image/png;base64,")
    # the worst first, and a limit
    worst = eval_page(root / "run", limit=2, order="regret")
    assert [s.regret_m for s in worst.steps] == sorted((r["regret_m"] for r in rows), reverse=True)[:2]
    assert "showing 2" in worst.subtitle


def test_an_episode_page_labels_each_decision_on_the_true_map_and_draws_the_path_so_far(episode_run):
    from vlmnav.sim.results import load_episode_log

    rows = finished_rows(episode_run)
    offline = next(r for r in rows if r["planner"] == "offline")
    page = write_viewer(episode_run)  # the first episode that decides: the offline one
    data = page_data(page)
    log = load_episode_log(episode_run / offline["log"])
    scored = [d for d in log.decision_log if d["source"] != "direct"]
    assert len(data["steps"]) == len(scored) >= 1
    assert [s["choice"] for s in data["steps"]] == [d["subgoal"]["label"] for d in scored]
    path = data["path"]
    assert len(path["points"]) == len(log.trajectory["xy"]) == len(path["colors"])
    driven = [s["path_points"] for s in data["steps"]]
    assert driven == sorted(driven) and driven[0] <= 2 and driven[-1] > driven[0]
    for step in data["steps"]:  # the oracle's labels: the best has no regret
        regrets = [c["regret_m"] for c in step["candidates"]]
        assert min(regrets) == 0.0 and next(c for c in step["candidates"] if c["label"] == step["best"])[
            "regret_m"] == 0.0
    with pytest.raises(VlmnavError, match="no episode with an id starting with"):
        write_viewer(episode_run, episode="zzz")
    with pytest.raises(VlmnavError, match="neither a decision-eval folder"):
        write_viewer(episode_run / "episodes")


def test_a_vlm_run_in_the_string_format_shows_the_text_it_read_and_its_justifications(eval_run, chat_server,
                                                                                       fake_keys, tmp_path):
    from vlm_servers import favour

    root, snaps, _ = eval_run
    picked = [s for s in snaps if any(c["label"] == "C1" for c in s.candidates)][:2]
    chat_server.script = [favour("C1")]
    live = Settings().updated(vlm={"model": "openai:gpt-4.1", "base_url": chat_server.base_url, "samples": 2},
                              render={"format": "string"})
    evaluate_decision_set(picked, "vlm", live, out=tmp_path / "run", set_folder=str(root / "set"))
    page = eval_page(tmp_path / "run")
    assert "(openai:gpt-4.1, string)" in page.title and len(page.steps) == 2
    from vlmnav.render.text import render_window_string

    for step, snap in zip(page.steps, picked, strict=True):
        assert step.choice == "C1" and step.map_text == render_window_string(snap.view(live))
        chosen = next(c for c in step.candidates if c.label == "C1")
        assert chosen.belief == 1.0 and chosen.mad == 0.0 and chosen.justifications == ["why C1", "why C1"]
    assert eval_page(root / "run").steps[0].map_text is None  # the offline scorer read no text


def test_the_view_command(eval_run, tmp_path):
    root, _, _ = eval_run
    r = subprocess.run([sys.executable, "-m", "vlmnav", "view", str(root / "run"), "--out", str(tmp_path / "v.html"),
                        "--limit", "3"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert len(page_data(tmp_path / "v.html")["steps"]) == 3 and "opens from the disk" in r.stderr
    r = subprocess.run([sys.executable, "-m", "vlmnav", "view", str(root / "run"), "--episode", "x"],
                       capture_output=True, text=True)
    assert r.returncode == 2 and "decision-eval folder: it has no episodes" in r.stderr


# -- in a browser ------------------------------------------------------------------------

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
#: Without the background-networking flags Chromium tries, and fails, to reach Google's hosts.
CHROMIUM_ARGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
                 "--disable-background-networking", "--disable-component-update", "--disable-sync"]


@pytest.fixture
def browser():
    if CHROMIUM is None:
        if os.environ.get("VLMNAV_REQUIRE_BROWSER"):
            pytest.fail("no chromium on PATH, and VLMNAV_REQUIRE_BROWSER is set (apt-get install chromium)")
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium)")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield browser
        finally:
            browser.close()


def _open(browser, path: Path):
    page = browser.new_page(viewport={"width": 1400, "height": 1000})
    errors: list[str] = []
    page.on("pageerror", lambda exc: errors.append(str(exc)))
    page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
    page.on("request", lambda req: errors.append(f"request to {req.url}") if not req.url.startswith(
        ("file:", "data:")) else None)
    page.goto(path.as_uri())
    return page, errors


def test_the_slider_and_the_arrow_keys_change_the_decision_shown(browser, eval_run):
    root, snaps, rows = eval_run
    data = page_data(write_viewer(root / "run"))
    page, errors = _open(browser, root / "run" / "viewer.html")
    title = page.locator("#title")

    def shown() -> int:
        return int(title.inner_text().split("/")[0])

    assert shown() == 1 and page.locator("#counter").inner_text() == f"1 / {len(snaps)}"
    assert page.eval_on_selector("#map", "img => img.complete && img.naturalWidth") > 0
    page.locator("#slider").fill("3")  # a range input: sets the value and fires "input"
    assert shown() == 3 and title.inner_text() == data["steps"][2]["title"]
    page.locator("#slider").press("ArrowRight")  # the focused slider moves itself, one step
    assert shown() == 4
    # with the focus elsewhere, the page's own keys
    page.evaluate("document.activeElement.blur()")
    page.keyboard.press("ArrowRight")
    assert shown() == 5 and page.locator("#counter").inner_text() == f"5 / {len(snaps)}"
    assert page.locator("#slider").input_value() == "5"
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    page.keyboard.press("ArrowLeft")
    assert shown() == 2
    # what the step shows is that step's decision: one row per candidate, the chosen one marked
    step = data["steps"][1]
    assert page.locator("#candidates tbody tr").count() == len(step["candidates"])
    assert page.locator("#candidates tr.chosen").get_attribute("data-label") == step["choice"]
    assert page.locator("#candidates tr.best").get_attribute("data-label") == step["best"]
    page.keyboard.press("End")
    assert shown() == len(snaps)
    page.keyboard.press("ArrowRight")  # no step after the last
    assert shown() == len(snaps)
    page.keyboard.press("Home")
    assert shown() == 1
    # the address names the step: a link to one decision
    page.goto((root / "run" / "viewer.html").as_uri() + "#5")
    page.reload()
    assert shown() == 5
    assert errors == []


def test_the_episode_page_draws_the_path_driven_so_far(browser, episode_run):
    data = page_data(write_viewer(episode_run))
    page, errors = _open(browser, episode_run / "viewer.html")
    page.wait_for_function("document.getElementById('path').width > 0")
    last = len(data["steps"])
    # a point driven before the last decision but not before the first: painted only at the last
    k = data["steps"][-1]["path_points"] - 1
    x, y = data["path"]["points"][k]
    pixel = f"(() => Array.from(document.getElementById('path').getContext('2d').getImageData({x}, {y}, 1, 1).data))()"
    first = page.evaluate(pixel)
    page.locator("#slider").fill(str(last))
    assert page.locator("#counter").inner_text() == f"{last} / {last}"
    at_last = page.evaluate(pixel)
    assert first != at_last
    assert errors == []
