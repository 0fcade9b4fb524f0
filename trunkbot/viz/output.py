"""The commands' one door to the drawings: ``--render`` (GIF, PNG or HTML) and ``--plot``.

A run is drawn after it has finished, from what it recorded; nothing here can change it.
"""

from __future__ import annotations

import logging
from pathlib import Path

from trunkbot.errors import UsageError
from trunkbot.viz.show import Show

log = logging.getLogger(__name__)


def render_show(show: Show, path: str | Path, *, telemetry=None, events=None,
                gripper=None, key_frames: list[int] | None = None) -> Path:
    """``.html``: the 3-D page (with the plots when ``telemetry`` is given); ``.gif``: an
    animation; ``.png``: key frames (``key_frames`` indices, default: the phase ends)."""
    out = Path(path)
    suffix = out.suffix.lower()
    if suffix == ".html":
        from trunkbot.viz.page import write_page

        png = None
        if telemetry is not None and telemetry.t_s.size:
            from trunkbot.viz.plots import plot_png

            try:  # the page itself needs no matplotlib; its plots do
                png = plot_png(telemetry, events=events, dpi=70)
            except UsageError as exc:
                log.info("the page has no plots: %s", exc)
        return write_page(show, out, events=events, plot_png=png, gripper=gripper)
    from trunkbot.viz.execution import write_gif, write_key_frames

    if suffix == ".gif":
        return write_gif(show, out)
    return write_key_frames(show, out, key_frames)


def write_plot(telemetry, path: str | Path, *, events=None, title: str = "") -> Path:
    from trunkbot.viz.plots import save_plot

    return save_plot(telemetry, path, events=events, title=title)


def draw_run(model, ex, plan_traj, *, render: str | None, plot: str | None, title: str,
             scene=None, world=None, food_label: str = "food") -> None:
    """``--render`` and ``--plot`` of a finished run (``ex``: trunkbot.execute.Execution).

    The executed motion is what the servos did; ``plan_traj`` the trajectory it was asked to
    play (drawn as the ghost, shifted by the ease-in)."""
    from trunkbot.viz.events import run_events
    from trunkbot.viz.show import from_run

    events = run_events(ex)
    telemetry = ex.report.telemetry
    if render:
        suffix = Path(render).suffix.lower()
        # a page stays under 2 MB: at most 400 frames (a long run gets fewer per second)
        fps, frames = (25.0, 400) if suffix == ".html" else (12.0, 240)
        show = from_run(model, ex.executed(), title=title, plan=plan_traj,
                        plan_offset_s=ex.report.ease_in_s, scene=scene, world=world,
                        fps=fps, max_frames=frames, food_label=food_label)
        render_show(show, render, telemetry=telemetry, events=events,
                    gripper=getattr(model.config, "gripper", None))
    if plot:
        write_plot(telemetry, plot, events=events, title=title)
