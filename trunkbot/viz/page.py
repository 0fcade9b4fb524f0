"""`--render FILE.html`: one self-contained page with the motion in 3-D.

The page inlines everything it needs — three.js (vendored under assets/, MIT), the viewer
script and the motion's numbers — so it opens from ``file://`` with no network, and its
Content-Security-Policy forbids any request (``default-src 'none'``). It shows the trunk as a
tapered tube of its flesh radii, the plan as a ghost, the scene, a time slider with the
phases, play/pause, speed and an orbit camera; ``#t=SECONDS`` opens it paused at that time
(``&hide=ghost,trunk,scene`` hides layers, ``&view=wrap`` starts at a wrap's close-up,
``&ui=0`` hides the controls).
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
from importlib import resources
from pathlib import Path

import numpy as np

from trunkbot.errors import UsageError
from trunkbot.viz.show import Show

log = logging.getLogger(__name__)

MAX_PAGE_BYTES = 2_000_000
FOV_DEG = 35.0
# The default camera looks at the motion from the front, left and above (x forward, y left,
# z up): the trunk hangs down in front of the head, and the food lies ahead of it.
VIEW_DIRECTION = np.array([0.8, 0.9, 1.1])


def _bounds(show: Show) -> tuple[np.ndarray, np.ndarray]:
    pts = [show.points.reshape(-1, 3)]
    pts += [i.path for i in show.items]
    pts += [c[None] for c, _ in show.head]
    if show.mouth is not None:
        pts.append(show.mouth[None])
    allp = np.vstack(pts)
    r = float(show.radii.max())
    return allp.min(axis=0) - r, allp.max(axis=0) + r


def camera_for(show: Show, aspect: float = 16 / 9) -> dict[str, object]:
    """Where the page's camera starts: looking at the middle of everything that is drawn, far
    enough for all of it to fit (a sphere around the bounds fits the narrower field)."""
    lo, hi = _bounds(show)
    target = (lo + hi) / 2
    radius = float(np.linalg.norm(hi - lo)) / 2
    half = math.radians(FOV_DEG) / 2
    narrow = min(half, math.atan(math.tan(half) * aspect))
    distance = radius / math.sin(narrow) * 1.05
    d = VIEW_DIRECTION / np.linalg.norm(VIEW_DIRECTION)
    return {"position": _r(target + d * distance), "target": _r(target), "up": [0, 0, 1],
            "fov_deg": FOV_DEG}


def wrap_camera(show: Show) -> dict[str, object] | None:
    """A close look at a wrap: from the food's open side (``show.wrap_out``) and a little
    above, at the food where it lies, near enough to see the trunk around it."""
    if show.wrap_out is None or not show.items:
        return None
    food = show.items[0].path[0]
    level = np.asarray(show.wrap_out, dtype=float) * [1.0, 1.0, 0.0]
    if np.linalg.norm(level) < 1e-6:
        return None
    d = level / np.linalg.norm(level) + np.array([0.0, 0.0, 0.45])  # above the table top
    d /= np.linalg.norm(d)
    distance = max(show.items[0].radius_m, 0.02) * 10 + 0.5
    return {"position": _r(food + d * distance), "target": _r(food), "up": [0, 0, 1],
            "fov_deg": FOV_DEG}


def _r(a, digits: int = 4):
    return np.round(np.asarray(a, dtype=float), digits).tolist()


def page_data(show: Show, *, events: list[dict] | None = None,
              plot_png: bytes | None = None, gripper=None) -> dict[str, object]:
    lo, hi = _bounds(show)
    data: dict[str, object] = {
        "title": show.title,
        "times": _r(show.times, 3),
        "points": _r(show.points),
        "radii": _r(show.radii),
        "ghost": _r(show.ghost) if show.ghost is not None else None,
        "phases": [{"name": n, "start_s": round(s, 3), "end_s": round(e, 3)}
                   for n, s, e in show.phases],
        "labels": show.labels,
        "items": [{"label": i.label, "color": i.color, "radius_m": i.radius_m,
                   "length_m": i.length_m, "path": _r(i.path),
                   "axis": _r(i.axis, 3) if i.axis is not None else None,
                   "eaten_s": i.eaten_s} for i in show.items],
        "table": ({"top_z_m": show.table.top_z_m, "edge_x_m": show.table.edge_x_m}
                  if show.table is not None else None),
        "head": [{"center_m": _r(c), "radius_m": r} for c, r in show.head],
        "mouth": _r(show.mouth) if show.mouth is not None else None,
        "bounds": {"lo": _r(lo), "hi": _r(hi)},
        "camera": camera_for(show),
        "wrap_camera": wrap_camera(show),
        "events": events or [],
        "gripper": None,
    }
    if gripper is not None and show.tip_frames is not None:
        data["gripper"] = {
            "tip_frames": _r(show.tip_frames, 4),
            "opening_rad": _r(show.gripper_rad, 4) if show.gripper_rad is not None else None,
            "open_rad": math.radians(float(getattr(gripper, "open_deg", 60.0))),
            "finger_m": 0.04}
    if plot_png is not None:
        data["plot"] = "data:image/png;base64," + base64.b64encode(plot_png).decode("ascii")
    return data


def _asset(name: str) -> str:
    return resources.files("trunkbot.viz").joinpath("assets", name).read_text("utf-8")


PAGE = """<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8">
<meta http-equiv="Content-Security-Policy" content="default-src 'none'; \
script-src 'unsafe-inline'; style-src 'unsafe-inline'; img-src data: blob:">
<meta name="viewport" content="width=device-width, initial-scale=1">
<title>{title}</title>
<style>
html, body {{ margin: 0; height: 100%; overflow: hidden; font: 13px sans-serif; }}
#view {{ display: block; }}
#title {{ position: fixed; top: 8px; left: 12px; font-weight: bold; color: #333; }}
#help {{ position: fixed; top: 26px; left: 12px; color: #777; font-size: 11px; }}
#panel {{ position: fixed; left: 0; right: 0; bottom: 0; padding: 6px 12px 8px;
         background: rgba(255,255,255,0.82); border-top: 1px solid #ccc; }}
#row {{ display: flex; gap: 10px; align-items: center; white-space: nowrap; }}
#row label {{ white-space: nowrap; }}
#time {{ flex: 1; min-width: 120px; }}
#readout {{ min-width: 15em; font-family: monospace; }}
#phases {{ position: relative; height: 18px; margin: 4px 0 0; }}
.phase {{ position: absolute; top: 0; height: 16px; color: white; font-size: 11px;
          overflow: hidden; white-space: nowrap; padding-left: 3px; box-sizing: border-box;
          border-right: 1px solid white; cursor: pointer; }}
.event {{ position: absolute; top: -3px; width: 2px; height: 22px; background: #d62728; }}
#plots {{ position: fixed; top: 8px; right: 12px; max-width: 60%; }}
#plots img {{ max-width: 100%; max-height: 70vh; background: white; border: 1px solid #ccc; }}
</style></head>
<body>
<canvas id="view"></canvas>
<div id="title">{title}</div>
<div id="help">drag: orbit · right-drag: pan · wheel: zoom · #t=SECONDS in the URL opens
 at that time</div>
{plots}
<div id="panel">
 <div id="row">
  <button id="play">play</button>
  <label>speed <select id="speed"><option>0.25</option><option>0.5</option>
   <option selected>1</option><option>2</option><option>4</option></select></label>
  <input id="time" type="range" value="0">
  <span id="readout"></span>
  <label><input id="show-trunk" type="checkbox" checked> trunk</label>
  <label id="ghost-label"><input id="show-ghost" type="checkbox" checked> plan (ghost)</label>
  <label><input id="show-scene" type="checkbox" checked> scene</label>
  <button id="view-all">whole view</button>
  <button id="view-wrap">wrap close-up</button>
 </div>
 <div id="phases"></div>
</div>
<script>{three}</script>
<script>window.TRUNKBOT = {data};</script>
<script>{viewer}</script>
</body></html>
"""


def write_page(show: Show, path: str | Path, *, events: list[dict] | None = None,
               plot_png: bytes | None = None, gripper=None) -> Path:
    """Write the page; refuses (UsageError) one that would exceed 2 MB."""
    out = Path(path)
    data = page_data(show, events=events, plot_png=plot_png, gripper=gripper)
    plots = ""
    if "plot" in data:
        plots = ('<details id="plots"><summary>plots: what the servos did</summary>'
                 f'<img alt="per-joint plots" src="{data.pop("plot")}"></details>')
    # "</" cannot end the inline script early: JSON escapes it as "<\\/"
    blob = json.dumps(data, separators=(",", ":")).replace("</", "<\\/")

    def page(plots: str) -> str:
        return PAGE.format(title=html.escape(show.title), plots=plots,
                           three=_asset("three.min.js"), data=blob, viewer=_asset("viewer.js"))

    text = page(plots)
    if plots and len(text.encode("utf-8")) > MAX_PAGE_BYTES:
        log.warning("%s: the plots do not fit in the page's 2 MB; use --plot FILE.png", out)
        text = page("")
    size = len(text.encode("utf-8"))
    if size > MAX_PAGE_BYTES:
        raise UsageError(f"{out}: the page would be {size / 1e6:.1f} MB (limit 2 MB); render a "
                         f"shorter motion or a .gif")
    try:
        out.write_text(text, encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the page ({exc.strerror}); choose another "
                         f"--render path") from None
    return out
