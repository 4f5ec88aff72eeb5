"""Makes the pictures of one decision that the README and the docs show.

    python docs/images/make_images.py [OUT]      # OUT defaults to docs/images

The Willow Garage office (``willow-2d``), the paper's route (30, 10) -> (36, 42), cut
to what a 10 m range sensor sees from the start, decided by the offline scorer (no
model, no network): ``map.png`` is the annotated map a VLM would be sent,
``decision.png`` that map beside each candidate's belief and MAD. Both are stored
with a 64-colour palette, which keeps every colour of the legend.
"""

import sys
from pathlib import Path

from PIL import Image

from vlmnav.maps import load_map
from vlmnav.maps.visibility import observe_2d
from vlmnav.planner import Planner
from vlmnav.render.figure import decision_figure
from vlmnav.render.image import render_window

out = Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parent
out.mkdir(parents=True, exist_ok=True)
robot, goal = (30.0, 10.0), (36.0, 42.0)
seen = observe_2d(load_map("willow-2d"), robot, range_m=10)
decision = Planner().decide(seen, robot_xy=robot, goal_xy=goal)
render_window(decision.view).quantize(64).save(out / "map.png", optimize=True)
decision_figure(decision.view, decision.scores, out / "decision.png")
Image.open(out / "decision.png").convert("RGB").quantize(64).save(out / "decision.png", optimize=True)
print(decision.source, decision.label, "->", out / "map.png", out / "decision.png")
