"""The HTML report in a real browser: headless Chromium shows the table and the figures.

The browser comes from the system's packages: the session fixture installs
Debian's ``chromium`` with apt-get when it is missing and it may (root), and skips,
saying why, only when no browser can be had.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from vlmnav.bench.report import write_report
from vlmnav.bench.runner import finished_rows, run_specs
from vlmnav.bench.suite import expand_suite, parse_suite

BROWSERS = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")


def _find_browser() -> str | None:
    return next((path for name in BROWSERS if (path := shutil.which(name))), None)


@pytest.fixture(scope="session")
def chromium() -> str:
    found = _find_browser()
    if found:
        return found
    if not shutil.which("apt-get") or os.geteuid() != 0:
        pytest.skip("no Chromium found, and apt-get is missing or this is not root: cannot install one")
    env = {**os.environ, "DEBIAN_FRONTEND": "noninteractive"}
    install = ["apt-get", "install", "-y", "--no-install-recommends", "chromium"]
    done = subprocess.run(install, capture_output=True, text=True, env=env, timeout=900)
    if done.returncode != 0:  # the package lists may be missing or stale
        subprocess.run(["apt-get", "update"], capture_output=True, env=env, timeout=600)
        done = subprocess.run(install, capture_output=True, text=True, env=env, timeout=900)
    found = _find_browser()
    if not found:
        pytest.skip(f"no Chromium, and `apt-get install chromium` failed: {done.stderr.strip()[-300:]}")
    return found


# After the page and its images have loaded, write what the page shows into the DOM.
_PROBE = """<script>
window.addEventListener("load", () => {
  const probe = document.createElement("pre");
  probe.id = "probe";
  probe.textContent = JSON.stringify({
    summaryRows: document.querySelectorAll("#summary tbody tr").length,
    summaryCells: [...document.querySelectorAll("#summary tbody tr:first-child td")].map(td => td.textContent),
    images: [...document.images].map(img => [img.getAttribute("src"), img.naturalWidth, img.naturalHeight]),
  });
  document.body.appendChild(probe);
});
</script>"""


def _shown(chromium: str, page: Path, profile: Path) -> dict:
    """What Chromium shows of ``page``, measured by :data:`_PROBE` in a copy next to it."""
    probe_page = page.with_name("probe.html")
    probe_page.write_text(page.read_text().replace("</body>", _PROBE + "</body>"))
    command = [
        chromium, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
        "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
        "--virtual-time-budget=10000", "--dump-dom", probe_page.as_uri(),
    ]
    dom = subprocess.run(command, capture_output=True, text=True, timeout=120).stdout
    found = re.search(r'<pre id="probe">(.*?)</pre>', dom, re.S)
    assert found, f"the probe did not run; Chromium printed: {dom[:500]!r}"
    return json.loads(found.group(1).replace("&quot;", '"').replace("&amp;", "&"))


DEMO_LIKE = """
name: paper-like
trials: 2
settings: {sim: {start_jitter_m: 0.3}, planner: {blocking: true}}
worlds:
  - procedural: {seed: 3, width_m: 24, height_m: 16}
    sample: {count: 1, seed: 0, min_geodesic_m: 10, min_detour_ratio: 1.3}
planners: [dynus, default]
"""


def test_report_shows_table_and_figures_in_chromium(chromium: str, tmp_path: Path):
    # The demo's code path (suite -> runner -> report) on a tiny suite of the same shape.
    out = tmp_path / "run"
    run_specs(expand_suite(parse_suite(DEMO_LIKE)), out, jobs=2, progress=False)
    offline = next(r for r in finished_rows(out) if r["planner"] == "default")
    files = write_report(out, episode=offline["id"])
    shown = _shown(chromium, files.html, tmp_path / "profile")
    assert shown["summaryRows"] == 2
    assert shown["summaryCells"][:3] == ["paper-like", "dynus", "2/2"]
    expected = [name for name, _ in files.path_figures + files.decision_figures]
    assert [src for src, _, _ in shown["images"]] == expected and len(expected) >= 3
    # every figure decoded: its natural size is the PNG's
    from PIL import Image

    for src, width, height in shown["images"]:
        with Image.open(files.folder / src) as png:
            assert (width, height) == png.size and width > 0
