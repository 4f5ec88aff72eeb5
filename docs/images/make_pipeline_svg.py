"""Writes docs/images/pipeline.svg, the pipeline diagram of docs/how-it-works.md (plain SVG: no fonts, scripts or network).

    python docs/images/make_pipeline_svg.py
"""

from pathlib import Path

W, H, BW, BH = 1000, 400, 214, 104
xs = [20, 272, 524, 776]
y1, y2 = 20, 250
boxes = [
    (xs[0], y1, "Robot's map", ["3D voxel grid or 2D grid", "(unknown / free / occupied),", "robot position, goal"], "#eef2f7"),
    (xs[1], y1, "1. 3D → 2D", ["height band, inflation by the", "robot radius, reachable cells", "(8-connected, no corner cutting)"], "#ffffff"),
    (xs[2], y1, "2. Window (eq. 1)", ["60 × 60 cells over 24 × 24 m;", "a k × k block is occupied if", "any cell is, free if half is"], "#ffffff"),
    (xs[3], y1, "3. Candidates", ["frontier clusters, goal G or", "straight on P / K; de-duplicated,", "labelled, at most 8"], "#ffffff"),
    (xs[3], y2, "4. Render", ["the paper's legend: a PNG", "with a row/column frame,", "or a string"], "#ffffff"),
    (xs[2], y2, "5–7. Score", ["VLM: paper prompt, schema,", "n concurrent samples,", "median and MAD"], "#fff7e0"),
    (xs[1], y2, "8. Decision", ["subgoal; each candidate's", "belief, MAD and rationale;", "timings, tokens, cost, source"], "#ffffff"),
    (xs[0], y2, "Trajectory planner", ["DYNUS (/<ns>/term_goal),", "your own, or the simulator's", "DYNUS-like local planner"], "#eef2f7"),
]
out = [f'<svg xmlns="http://www.w3.org/2000/svg" viewBox="0 0 {W} {H}" width="{W}" height="{H}" '
       'font-family="DejaVu Sans, Helvetica, Arial, sans-serif" role="img" '
       'aria-label="The vlmnav pipeline, from the robot\'s map to the trajectory planner">',
       '<title>The vlmnav pipeline</title>',
       '<defs><marker id="arrow" viewBox="0 0 10 10" refX="9" refY="5" markerWidth="7" markerHeight="7" '
       'orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" fill="#333"/></marker></defs>',
       f'<rect x="0" y="0" width="{W}" height="{H}" fill="#ffffff"/>']
def esc(t):
    return t.replace("&", "&amp;").replace("<", "&lt;").replace(">", "&gt;")
for x, y, title, lines, fill in boxes:
    out.append(f'<rect x="{x}" y="{y}" width="{BW}" height="{BH}" rx="8" fill="{fill}" stroke="#333" stroke-width="1.5"/>')
    out.append(f'<text x="{x + BW / 2}" y="{y + 24}" text-anchor="middle" font-size="15" font-weight="bold" fill="#111">{esc(title)}</text>')
    for i, line in enumerate(lines):
        out.append(f'<text x="{x + BW / 2}" y="{y + 48 + 18 * i}" text-anchor="middle" font-size="12" fill="#222">{esc(line)}</text>')
def arrow(x1, y1_, x2, y2_, dashed=False):
    d = ' stroke-dasharray="6 4"' if dashed else ""
    out.append(f'<line x1="{x1}" y1="{y1_}" x2="{x2}" y2="{y2_}" stroke="#333" stroke-width="1.8"{d} marker-end="url(#arrow)"/>')
def note(x, y, text, anchor="middle"):
    out.append(f'<text x="{x}" y="{y}" text-anchor="{anchor}" font-size="12" fill="#444">{esc(text)}</text>')
cy1, cy2 = y1 + BH / 2, y2 + BH / 2
for a, b in ((0, 1), (1, 2), (2, 3)):
    arrow(xs[a] + BW, cy1, xs[b] - 2, cy1)
arrow(xs[3] + BW / 2, y1 + BH, xs[3] + BW / 2, y2 - 2)
for a, b in ((3, 2), (2, 1), (1, 0)):
    arrow(xs[a], cy2, xs[b] + BW + 2, cy2)
# direct drive: candidates -> decision, bypassing render and score
out.append(f'<path d="M {xs[3] + 20} {y1 + BH} C {xs[3] + 4} 200, {xs[2] - 4} 200, {xs[1] + BW / 2 + 40} {y2 - 2}" '
           'fill="none" stroke="#555" stroke-width="1.5" stroke-dasharray="6 4" marker-end="url(#arrow)"/>')
note(580, 144, "goal reachable through known free space:")
note(580, 160, "drive straight to it, no scorer asked")
note(xs[2] + BW / 2, y2 + BH + 22, "no usable answer in time: the offline")
note(xs[2] + BW / 2, y2 + BH + 38, "scorer decides, and the decision says why")
arrow(xs[0] + 40, y2 - 2, xs[0] + 40, y1 + BH + 2, dashed=True)
note(xs[0] + 52, y1 + BH + 50, "next map update; a subgoal", anchor="start")
note(xs[0] + 52, y1 + BH + 66, "it cannot reach comes back", anchor="start")
note(xs[0] + 52, y1 + BH + 82, "as exclude_xy", anchor="start")
out.append("</svg>")
(Path(__file__).resolve().parent / "pipeline.svg").write_text("\n".join(out) + "\n", encoding="utf-8")
