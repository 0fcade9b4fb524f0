"""Pictures of a `Show`: an animated GIF, or a PNG grid of key frames.

For a run the show is what the servos did (present positions read back from the chain), not
the plan, so the picture shows the motion as it happened — ease-in, lag and stops included;
the plan is the dashed line beside it. A wrap gets a third panel, the close-up from above of
the trunk around the food.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from trunkbot.errors import UsageError
from trunkbot.motion.trajectory import Trajectory
from trunkbot.viz.frames import ViewArtists, pyplot, save, views_for
from trunkbot.viz.show import Show

GIF_FPS = 12
MAX_GIF_FRAMES = 240
KEY_FRAMES = 6
PANEL_IN = 4.0  # inches per panel
GRID_COLUMNS = 5  # key poses side by side; a plan's ten fit a screen in two rows


def key_times(traj: Trajectory, count: int = KEY_FRAMES) -> list[float]:
    """The moments worth a picture: the start, the end of every phase (the ease-in done, the
    grasp, the food in the mouth, the stop) and the end; the longest gaps are split until
    there are ``count`` (more when the motion has more phases)."""
    return _keys([traj.start_s] + [p.end_s for p in traj.phases] + [traj.end_s], count)


def _keys(times: list[float], count: int) -> list[float]:
    keys: list[float] = []
    for t in sorted(times):
        if not keys or t - keys[-1] > 0.05:
            keys.append(float(t))
    while len(keys) < count and len(keys) >= 2:
        gaps = np.diff(keys)
        k = int(np.argmax(gaps))
        keys.insert(k + 1, keys[k] + float(gaps[k]) / 2)
    return keys


def write_gif(show: Show, out: Path) -> Path:
    """An animation at the show's frame times (one frame each), every view side by side."""
    plt = pyplot()
    try:
        from PIL import Image
    except ImportError:
        raise UsageError("animations need pillow: pip install 'trunkbot[pictures]'") from None
    views = views_for(show)
    fig, axes = plt.subplots(1, len(views), figsize=(PANEL_IN * len(views), PANEL_IN + 0.9),
                             dpi=80, squeeze=False)
    artists = [ViewArtists(ax, show, v) for ax, v in zip(axes[0], views, strict=True)]
    fig.suptitle(show.title, fontsize=9)
    label = fig.text(0.01, 0.01, "", fontsize=8, family="monospace")
    fig.tight_layout(rect=(0, 0.04, 1, 1))
    # Blitting: the axes, ticks and labels are drawn once; each frame redraws what moves.
    moving = [a for v in artists for a in v.moving] + [label]
    for artist in moving:
        artist.set_animated(True)
    canvas = fig.canvas
    canvas.draw()
    background = canvas.copy_from_bbox(fig.bbox)
    images = []
    for k, t in enumerate(show.times):
        canvas.restore_region(background)
        for v in artists:
            v.update(k)
        label.set_text(f"t = {t:5.2f} s  {show.phase_at(float(t))}")
        for artist in moving:
            fig.draw_artist(artist)
        rgb = Image.fromarray(np.asarray(canvas.buffer_rgba())[:, :, :3])
        images.append(rgb.quantize(colors=128, method=Image.Quantize.FASTOCTREE))
    plt.close(fig)
    step = float(np.median(np.diff(show.times))) if show.times.size > 1 else 0.1
    try:
        images[0].save(out, save_all=True, append_images=images[1:],
                       duration=max(20, int(1000 * step)), loop=0, optimize=False)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the animation ({exc.strerror}); choose another "
                         f"--render path") from None
    return out


def write_key_frames(show: Show, out: Path, indices: list[int] | None = None) -> Path:
    """A PNG grid: each key frame a column group (side view above, top view below), at most
    ``GRID_COLUMNS`` across, so ten key poses make a picture that fits a screen."""
    if out.suffix.lower() != ".png":
        raise UsageError(f"{out}: a picture is written as PNG; give a name ending in .png")
    if indices is None:
        indices = [show.frame_at(t) for t in _show_key_times(show)]
    plt = pyplot()
    views = views_for(show, False)
    n = len(indices)
    rows = math.ceil(n / GRID_COLUMNS)
    cols = math.ceil(n / rows)
    size = 2.6 if n > 2 else PANEL_IN
    fig, axes = plt.subplots(rows * len(views), cols, dpi=90, squeeze=False,
                             figsize=(size * cols + 0.3, size * rows * len(views) + 0.6))
    for j in range(rows * cols):
        r, c = divmod(j, cols)
        for v_i, view in enumerate(views):
            ax = axes[r * len(views) + v_i][c]
            if j >= n:
                ax.axis("off")
                continue
            k = indices[j]
            ViewArtists(ax, show, view).update(k)
            ax.text(0.02, 0.02, view.name.split(" (")[0], transform=ax.transAxes, fontsize=6,
                    color="0.3")
            if v_i == 0:
                name = show.labels[k] if show.labels else show.phase_at(float(show.times[k]))
                ax.set_title(f"{j + 1}. {name}\nt = {show.times[k]:.2f} s", fontsize=7)
            else:
                ax.set_title("")
    fig.suptitle(show.title, fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 1 - 0.45 / fig.get_figheight()))
    try:
        save(fig, out, "picture")
    finally:
        plt.close(fig)
    return out


def _show_key_times(show: Show) -> list[float]:
    if show.times.size == 1:
        return [float(show.times[0])]
    ends = [e for _, _, e in show.phases]
    return _keys([float(show.times[0]), *ends, float(show.times[-1])], KEY_FRAMES)
