"""Pictures of what the servos did: an animated GIF, or a PNG of key frames (phase ends).

The input is the executed trajectory (present positions read back from the chain), not the
plan, so the picture shows the motion as it happened — ease-in, lag and stops included. The
scene (food, mouth, table) is drawn when given; a grasped food item moves with the tip.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.config import TrunkConfig
from trunkbot.errors import UsageError
from trunkbot.model import TrunkModel
from trunkbot.motion.trajectory import Trajectory
from trunkbot.sim.world import SceneReport, SceneSpec
from trunkbot.viz.frames import Frame, Marker, draw_view, pyplot, render_frames, view_bounds

GIF_FPS = 12
MAX_GIF_FRAMES = 240
KEY_FRAMES = 6


def _frame(model: TrunkModel, traj: Trajectory, t: float, scene: SceneSpec | None,
           world: SceneReport | None) -> Frame:
    q = traj.sample(t)
    markers = [Marker(np.asarray(model.mouth), "mouth", 0.0, "tab:purple")]
    if scene is not None:
        food = np.asarray(scene.food_position)
        if world is not None and world.food_path.shape[0] == traj.times.size:
            k = int(np.clip(np.searchsorted(traj.times, t), 0, traj.times.size - 1))
            food = world.food_path[k]
        markers.append(Marker(food, "food", scene.food_radius_m, "tab:orange",
                              length_m=scene.food_length_m))
    phase = traj.phase_at(t) or ""
    return Frame(model.fk(q), model.radii, title=f"t = {t:5.2f} s  {phase}", markers=markers)


def key_times(traj: Trajectory, count: int = KEY_FRAMES) -> list[float]:
    """The moments worth a picture: the start, the end of every phase (the ease-in done, the
    grasp, the food in the mouth, the stop) and the end; the longest gaps are split until
    there are ``count`` (more when the motion has more phases)."""
    times = [traj.start_s] + [p.end_s for p in traj.phases] + [traj.end_s]
    keys: list[float] = []
    for t in sorted(times):
        if not keys or t - keys[-1] > 0.05:
            keys.append(float(t))
    while len(keys) < count and len(keys) >= 2:
        gaps = np.diff(keys)
        k = int(np.argmax(gaps))
        keys.insert(k + 1, keys[k] + float(gaps[k]) / 2)
    return keys


def render_execution(cfg: TrunkConfig, traj: Trajectory, path: str | Path, *,
                     scene: SceneSpec | None = None, world: SceneReport | None = None,
                     title: str = "") -> Path:
    """``.gif``: an animation at 12 frames/s of the executed motion; ``.png``: key frames."""
    out = Path(path)
    model = TrunkModel(cfg)
    table = scene.table if scene is not None else None
    if out.suffix.lower() == ".png":
        frames = [_frame(model, traj, t, scene, world) for t in key_times(traj)]
        return render_frames(frames, out, table=table, title=title)
    if out.suffix.lower() != ".gif":
        raise UsageError(f"{out}: --render takes a .gif (animation) or .png (key frames)")
    n = int(min(MAX_GIF_FRAMES, max(2, traj.duration_s * GIF_FPS)))
    times = np.linspace(traj.start_s, traj.end_s, n)
    frames = [_frame(model, traj, float(t), scene, world) for t in times]
    _write_gif(frames, out, table, title, duration_ms=max(20, int(1000 * traj.duration_s / n)))
    return out


def _write_gif(frames: list[Frame], out: Path, table: Table | None, title: str,
               duration_ms: int) -> None:
    plt = pyplot()
    try:
        from PIL import Image
    except ImportError:
        raise UsageError("animations need pillow: pip install 'trunkbot[pictures]'") from None
    lo, hi = view_bounds(frames, table)
    fig, (side, top) = plt.subplots(1, 2, figsize=(9, 4.4))
    views = [draw_view(side, frames[0], 0, 2, table, lo, hi),
             draw_view(top, frames[0], 0, 1, table, lo, hi)]
    top.set_title("top (x forward, y left)", fontsize=9)
    top.legend(loc="upper right", fontsize=8)
    fig.suptitle(title, fontsize=10)
    label = side.set_title(frames[0].title, fontsize=9, loc="left")
    fig.tight_layout()
    # Blitting: the axes, ticks and labels are drawn once; each frame redraws only what moves.
    moving = [a for view in views for a in view.moving] + [label]
    for artist in moving:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for frame in frames:
        canvas.restore_region(background)
        for view in views:
            view.update(frame)
        label.set_text(frame.title)
        for artist in moving:
            fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3])
        images.append(rgb.quantize(colors=128, method=Image.Quantize.FASTOCTREE))
    plt.close(fig)
    try:
        images[0].save(out, save_all=True, append_images=images[1:], duration=duration_ms,
                       loop=0, optimize=False)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the animation ({exc.strerror}); choose another "
                         f"--render path") from None
