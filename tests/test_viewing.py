"""Looking at a run: the HTML page in a real browser, the GIF's wrap, the plots, the key-pose
grid — and drawing never changes the run.

The browser tests need Debian's `chromium` (CI installs it); where it is missing they skip,
saying so. Expected positions come from the model's FK of the recorded motion and the page's
camera, projected here with a pinhole camera of our own, not from the page's code.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from PIL import Image
from scipy import ndimage

from trunkbot.config import load_config
from trunkbot.model import TrunkModel
from trunkbot.motion.motion_file import read_motion

REPO = Path(__file__).resolve().parents[1]
W, H = 960, 600
PANEL_PX = 60  # the page's control panel at the bottom: not part of the 3-D view


def trunkbot(*args: str, timeout: float = 600) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "trunkbot", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=REPO)


def feed_apple(*extra: str) -> subprocess.CompletedProcess:
    return trunkbot("feed", "apple", "--scene", "table", "--dry-run", "--json",
                    "--no-progress", *extra)


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> dict[str, object]:
    """The same dry-run feed four times: bare, bare again, with a page, plot and recording,
    and with a GIF."""
    d = tmp_path_factory.mktemp("viewing")
    paths = {"html": d / "apple.html", "plot": d / "apple-plot.png", "rec": d / "apple.csv",
             "gif": d / "apple.gif"}
    jobs = {"bare": (), "again": (),
            "page": ("--render", str(paths["html"]), "--plot", str(paths["plot"]), "--record",
                     str(paths["rec"])),
            "gif": ("--render", str(paths["gif"]))}
    with ThreadPoolExecutor(max_workers=2) as pool:
        done = dict(zip(jobs, pool.map(lambda a: feed_apple(*a), jobs.values()), strict=True))
    for name, res in done.items():
        assert res.returncode == 0, f"{name}: {res.stderr}"
    return {"res": done, **paths}


def _result(res: subprocess.CompletedProcess) -> dict:
    out = json.loads(res.stdout)
    for key in ("render", "plot", "record"):
        out.pop(key, None)
    return out


def _leaves(d, path=""):
    if isinstance(d, dict):
        for k, v in d.items():
            yield from _leaves(v, f"{path}/{k}")
    elif isinstance(d, list):
        for i, v in enumerate(d):
            yield from _leaves(v, f"{path}[{i}]")
    else:
        yield path, d


def _differences(a: dict, b: dict) -> list:
    la, lb = dict(_leaves(a)), dict(_leaves(b))
    return [(k, la.get(k), lb.get(k)) for k in sorted(set(la) | set(lb)) if la.get(k) != lb.get(k)]


def test_drawing_never_changes_the_run(runs):
    res = runs["res"]
    bare = _result(res["bare"])
    # virtual time: every run the same, byte for byte in the JSON — with --render (a page, a
    # GIF), --plot and --record or without
    for name in ("again", "page", "gif"):
        assert _result(res[name]) == bare, f"{name}: {_differences(bare, _result(res[name]))}"
    assert res["again"].stdout == res["bare"].stdout


def test_the_page_is_one_small_offline_file(runs):
    text = runs["html"].read_text("utf-8")
    assert len(text.encode()) <= 2_000_000
    assert "default-src 'none'" in text  # the page may not load anything at all
    assert '<script src=' not in text and '<link ' not in text
    assert "three.js" in text and "MIT" in text  # the vendored library, with its licence


# ---------------------------------------------------------------------- the browser
def _chromium() -> str:
    for name in ("chromium", "chromium-browser", "google-chrome"):
        path = shutil.which(name)
        if path:
            return path
    why = "chromium is not installed (apt-get install chromium); CI installs it"
    if os.environ.get("TRUNKBOT_REQUIRE_BROWSER"):
        pytest.fail(f"{why} — but TRUNKBOT_REQUIRE_BROWSER is set (CI): the install failed")
    pytest.skip(why)


def screenshot(page: Path, fragment: str, out: Path, netlog: Path | None = None) -> np.ndarray:
    """The page at ``#fragment`` as pixels (H, W, 3), through headless Chromium."""
    profile = out.with_suffix(".profile")
    cmd = [_chromium(), "--headless", "--no-sandbox", "--disable-gpu",
           "--enable-unsafe-swiftshader", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run",
           f"--user-data-dir={profile}", f"--window-size={W},{H}", "--hide-scrollbars",
           "--virtual-time-budget=4000", f"--screenshot={out}"]
    if netlog is not None:
        cmd.append(f"--log-net-log={netlog}")
    cmd.append(f"{page.resolve().as_uri()}#{fragment}")
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert out.exists(), f"chromium wrote no screenshot: {res.stderr[-2000:]}"
    return np.asarray(Image.open(out).convert("RGB")).astype(int)


def project(points: np.ndarray, camera: dict, width: int, height: int) -> np.ndarray:
    """Pixels (K, 2) of world points (K, 3) through a pinhole camera looking from
    ``position`` at ``target`` with ``up``, vertical field ``fov_deg``."""
    pos, target = np.array(camera["position"]), np.array(camera["target"])
    f = (target - pos) / np.linalg.norm(target - pos)
    r = np.cross(f, camera["up"])
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    d = points - pos
    x, y, z = d @ r, d @ u, d @ f
    tan = math.tan(math.radians(camera["fov_deg"]) / 2)
    ndc_x, ndc_y = x / (z * tan * width / height), y / (z * tan)
    return np.stack([(ndc_x + 1) / 2 * width, (1 - ndc_y) / 2 * height], axis=1)


def _page_data(page: Path) -> dict:
    text = page.read_text("utf-8")
    start = text.index("window.TRUNKBOT = ") + len("window.TRUNKBOT = ")
    return json.JSONDecoder().raw_decode(text[start:])[0]


def _view(img: np.ndarray) -> np.ndarray:
    return img[: H - PANEL_PX]


def test_the_trunk_is_drawn_where_its_fk_puts_it(runs, tmp_path):
    page = runs["html"]
    t = 3.0
    with_trunk = screenshot(page, f"t={t}&hide=ghost", tmp_path / "a.png")
    without = screenshot(page, f"t={t}&hide=ghost,trunk", tmp_path / "b.png")
    # the canvas is not blank: the scene and the trunk are drawn
    background = np.array([0xF4, 0xF6, 0xF8])
    drawn = np.abs(_view(with_trunk) - background).max(axis=2) > 20
    assert drawn.mean() > 0.03, "the 3-D view is (nearly) blank"
    trunk = np.abs(_view(with_trunk) - _view(without)).max(axis=2) > 25
    assert trunk.sum() > 2000, "no trunk in the picture"
    # where the model puts the trunk at t: FK of the recorded present positions
    cfg = load_config(None)
    model = TrunkModel(cfg)
    _, rec = read_motion(runs["rec"])
    pts = model.fk(rec.sample(t))
    px = project(pts, _page_data(page)["camera"], W, H)
    inside = [trunk[round(y), round(x)] for x, y in px
              if 0 <= x < W and 0 <= y < H - PANEL_PX]
    assert len(inside) >= 0.8 * len(px), "the trunk's points project off the view"
    assert np.mean(inside) >= 0.8, f"only {np.mean(inside):.0%} of P0..PN land on the trunk"
    # and the trunk's pixels are near its centre line (within its fattest flesh radius)
    ys, xs = np.nonzero(trunk)
    scale = np.linalg.norm(px[0] - px[-1]) / np.linalg.norm(pts[0] - pts[-1])  # px per m
    near = max(model.radii) * scale * 1.6 + 6
    line = np.vstack([np.linspace(px[i], px[i + 1], 20) for i in range(len(px) - 1)])
    sample = np.random.default_rng(0).choice(xs.size, size=min(3000, xs.size), replace=False)
    d = np.min(np.hypot(xs[sample, None] - line[None, :, 0],
                        ys[sample, None] - line[None, :, 1]), axis=1)
    assert np.mean(d <= near) >= 0.95


def test_moving_the_time_changes_the_picture(runs, tmp_path):
    a = screenshot(runs["html"], "t=1.0", tmp_path / "t1.png")
    b = screenshot(runs["html"], "t=6.5", tmp_path / "t6.png")
    changed = np.abs(_view(a) - _view(b)).max(axis=2) > 25
    assert changed.mean() > 0.01


def _page_requests(netlog: Path) -> list[str]:
    """URLs the page (not the browser itself) asked the network for, from a Chromium NetLog:
    the browser's own requests (updates, time) have no origin as initiator."""
    log = json.loads(netlog.read_text())
    types = {v: k for k, v in log["constants"]["logEventTypes"].items()}
    return [e["params"]["url"] for e in log["events"]
            if types.get(e["type"]) == "URL_REQUEST_START_JOB" and "url" in e.get("params", {})
            and e["params"].get("initiator") != "not an origin"]


def test_the_page_makes_no_network_request(runs, tmp_path):
    screenshot(runs["html"], "t=2", tmp_path / "n.png", netlog=tmp_path / "net.json")
    assert _page_requests(tmp_path / "net.json") == []
    # the check sees a page that does ask: an image from the network
    probe = tmp_path / "probe.html"
    probe.write_text('<!DOCTYPE html><img src="http://127.0.0.1:9/x.png">')
    screenshot(probe, "", tmp_path / "p.png", netlog=tmp_path / "probe.json")
    assert any("127.0.0.1:9" in u for u in _page_requests(tmp_path / "probe.json"))


# ---------------------------------------------------------------------- the GIF's wrap
FOOD_RGB = np.array([0xF2, 0x8E, 0x2B])


def _flesh(img: np.ndarray) -> np.ndarray:
    """Grey flesh: neutral, mid-dark (not the white background, the light grid, the table's
    green or the food's orange)."""
    spread = img.max(axis=2) - img.min(axis=2)
    mean = img.mean(axis=2)
    return (spread < 16) & (mean > 90) & (mean < 200)


def test_the_gif_shows_the_wrap_around_the_food(runs):
    out = _result(runs["res"]["gif"])
    ex = out["executed"]
    gif = Image.open(runs["gif"])
    n = gif.n_frames
    t = ex["grasp_t_s"] + 0.2  # wrapped, not yet lifted far
    gif.seek(round(t / ex["duration_s"] * (n - 1)))
    img = np.asarray(gif.convert("RGB")).astype(int)
    panel = img[:, 2 * img.shape[1] // 3:]  # the third panel: the close-up of the wrap
    orange = np.abs(panel - FOOD_RGB).max(axis=2) < 40
    blobs, count = ndimage.label(orange)
    assert count > 0, "no food in the wrap's close-up"
    sizes = ndimage.sum(orange, blobs, range(1, count + 1))
    food = blobs == 1 + int(np.argmax(sizes))  # the food itself, not its legend patch
    assert food.sum() > 200, "no food in the wrap's close-up"
    ys, xs = np.nonzero(food)
    cy, cx = ys.mean(), xs.mean()
    r = math.sqrt(food.sum() / math.pi)
    # the food is seen whole (round, nothing drawn over it) ...
    extent = max(np.ptp(xs), np.ptp(ys)) / 2
    assert food.sum() >= 0.8 * math.pi * extent ** 2
    # ... and flesh lies around it on at least three sides (up, down, left, right)
    flesh = _flesh(panel)
    yy, xx = np.mgrid[: panel.shape[0], : panel.shape[1]]
    dist = np.hypot(yy - cy, xx - cx)
    ang = np.degrees(np.arctan2(cy - yy, xx - cx))
    band = (dist > 1.1 * r) & (dist < 2.2 * r)
    sides = 0
    for centre in (0, 90, 180, -90):
        sector = band & (np.abs((ang - centre + 180) % 360 - 180) <= 45)
        if sector.any() and flesh[sector].mean() >= 0.25:
            sides += 1
    assert sides >= 3, f"flesh on {sides} sides of the food only"


# ---------------------------------------------------------------------- plots and grids
def test_the_plot_shows_every_joint(runs):
    img = Image.open(runs["plot"])
    n = load_config(None).n_joints
    assert img.width >= 800 and img.height >= 60 * n  # a row per joint, readable
    px = np.asarray(img.convert("RGB")).astype(int)
    blue = (np.abs(px - [31, 119, 180]).max(axis=2) < 30).mean()  # head: goal and present
    orange = (np.abs(px - [255, 127, 14]).max(axis=2) < 30).mean()  # pitch
    assert blue > 0.002 and orange > 0.002


def test_a_plan_picture_is_a_grid_that_fits_a_screen(tmp_path):
    png = tmp_path / "apple.png"
    res = trunkbot("plan", "apple", "--scene", "table", "--load-check", "warn", "--render",
                   str(png))
    assert res.returncode == 0, res.stderr
    img = Image.open(png)
    assert img.width <= 1920 and img.height <= 1200, img.size
    assert img.width > img.height * 0.9  # not one long column


def test_reach_and_plan_write_pages(tmp_path):
    page = tmp_path / "reach.html"
    res = trunkbot("reach", "0.3", "0.1", "-0.5", "--render", str(page))
    assert res.returncode == 0, res.stderr
    data = _page_data(page)
    assert len(data["times"]) == 1 and data["items"][0]["label"] == "target"
    plan = tmp_path / "plan.html"
    res = trunkbot("plan", "banana", "--scene", "table", "--load-check", "warn", "--render",
                   str(plan))
    assert res.returncode == 0, res.stderr
    d = _page_data(plan)
    assert [p["name"] for p in d["phases"]] == ["rest->food", "food->mouth", "mouth->rest"]
    banana = d["items"][0]
    # a long food keeps its orientation: it turns while carried, it never vanishes
    axes = np.array(banana["axis"])
    assert np.allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-2)
    assert np.degrees(np.arccos(np.clip(axes @ [1.0, 0, 0], -1, 1))).max() > 10
    assert np.all(np.isfinite(np.array(banana["path"])))


def test_replay_draws_what_the_servos_did_beside_the_file(tmp_path):
    motion, page, plot = tmp_path / "nut.csv", tmp_path / "nut.html", tmp_path / "nut.png"
    res = trunkbot("plan", "nut", "--at", "0.2", "0.08", "-0.45", "--config", "prototype8",
                   "--out", str(motion))
    assert res.returncode == 0, res.stderr
    res = trunkbot("replay", str(motion), "--config", "prototype8", "--dry-run", "--json",
                   "--no-progress", "--render", str(page), "--plot", str(plot))
    assert res.returncode == 0, res.stderr
    data = _page_data(page)
    executed = np.array(data["points"])
    ghost = np.array(data["ghost"])  # the file, beside what the servos did
    assert executed.shape == ghost.shape and executed.shape[1] == 9  # prototype8: P0..P8
    # after the ease-in from where the servos stood, they followed the file: the two trunks
    # nearly coincide
    eased = max([p["end_s"] for p in data["phases"] if p["name"] == "ease-in"], default=0.0)
    after = np.array(data["times"]) >= eased
    assert after.sum() > 10
    assert np.abs(executed[after] - ghost[after]).max() < 0.02
    assert Image.open(plot).height >= 60 * 8
