"""Pictures of trunk poses: a side view (x–z), a top view (x–y) and a 3-D view, side by side.

Used by `trunkbot reach --render` and by the planners and the simulator for their key frames.
Matplotlib is an optional dependency (``pip install 'trunkbot[pictures]'``); it is imported
only when a picture is asked for.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.errors import UsageError


@dataclass
class Marker:
    """A point of interest drawn in every view: a target, the food, the mouth."""

    position: np.ndarray  # (3,) m
    label: str
    radius_m: float = 0.0  # drawn as a disc of this radius when > 0
    color: str = "tab:red"
    length_m: float = 0.0  # a long food: also drawn as a rod of this length along x


@dataclass
class Frame:
    """One pose to draw: points (N+1, 3) m with their sphere radii (N+1,) m."""

    points: np.ndarray
    radii: np.ndarray
    title: str = ""
    markers: list[Marker] = field(default_factory=list)


def pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsageError("pictures need matplotlib: pip install 'trunkbot[pictures]'") from None
    return plt


def view_bounds(frames: Sequence[Frame], table: Table | None) -> tuple[np.ndarray, np.ndarray]:
    pts = [f.points for f in frames] + [m.position[None] for f in frames for m in f.markers]
    allp = np.vstack(pts)
    r = max(float(f.radii.max()) for f in frames)
    lo, hi = allp.min(axis=0) - r, allp.max(axis=0) + r
    if table is not None:
        lo[2] = min(lo[2], table.top_z_m - 0.02)
    centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.1
    return centre - half, centre + half


def draw_view(ax, frame: Frame, u: int, v: int, table: Table | None, lo, hi
              ) -> ViewArtists:
    """Draw ``frame`` in the (u, v) plane of ``ax``; returns the artists to move later."""
    return ViewArtists(ax, frame, u, v, table, lo, hi)


def draw_table(ax, table: Table, u: int, v: int, lo, hi) -> None:
    """The table as it is: its top from the near edge on (side view), its area (top view)."""
    edge = lo[0] - 1.0 if table.edge_x_m is None else table.edge_x_m
    far = hi[0] + 1.0
    if v == 2:  # side view: x across, z up
        ax.fill_between([edge, far], table.top_z_m - 0.03, table.top_z_m, color="tab:green",
                        alpha=0.25, lw=0)
        ax.plot([edge, far], [table.top_z_m] * 2, color="tab:green", lw=1.5)
    elif u == 0 and v == 1 and table.edge_x_m is not None:  # top view: the table's area
        ax.axvspan(edge, far, color="tab:green", alpha=0.08, lw=0)


class ViewArtists:
    """One view's drawing, made once and then moved frame by frame (fast enough for a GIF).

    The flesh spheres are one EllipseCollection in data units; markers keep their artists.
    """

    def __init__(self, ax, first: Frame, u: int, v: int, table: Table | None, lo, hi
                 ) -> None:
        from matplotlib.collections import EllipseCollection
        from matplotlib.patches import Circle

        self.u, self.v = u, v
        d = 2 * np.asarray(first.radii)
        self.flesh = EllipseCollection(d, d, np.zeros_like(d), units="xy",
                                       offsets=first.points[:, [u, v]],
                                       offset_transform=ax.transData, facecolors="0.6",
                                       alpha=0.35, linewidths=0)
        ax.add_collection(self.flesh)
        (self.bones,) = ax.plot([], [], "-o", color="tab:brown", ms=2.5, lw=1.5)
        ax.plot(*first.points[0, [u, v]], "ks", ms=5)
        self.marker_discs = []
        self.marker_crosses = []
        self.marker_rods = []
        for m in first.markers:
            self.marker_rods.append(ax.plot([], [], "-", color=m.color, alpha=0.6, lw=6,
                                            solid_capstyle="round")[0]
                                    if m.length_m > 0 else None)
            disc = Circle((0, 0), m.radius_m, color=m.color, alpha=0.6) if m.radius_m > 0 \
                else None
            if disc is not None:
                ax.add_patch(disc)
            self.marker_discs.append(disc)
            self.marker_crosses.append(ax.plot([], [], "x", color=m.color, ms=7,
                                               label=m.label)[0])
        if table is not None:
            draw_table(ax, table, u, v, lo, hi)
        ax.set_xlim(lo[u], hi[u])
        ax.set_ylim(lo[v], hi[v])
        ax.set_aspect("equal")
        ax.grid(alpha=0.3)
        ax.set_xlabel(f"{'xyz'[u]} (m)")
        ax.set_ylabel(f"{'xyz'[v]} (m)")
        self.update(first)

    @property
    def moving(self) -> list:
        """The artists that change from frame to frame (for blitting)."""
        discs = [d for d in self.marker_discs if d is not None]
        rods = [r for r in self.marker_rods if r is not None]
        return [self.flesh, self.bones, *discs, *rods, *self.marker_crosses]

    def update(self, frame: Frame) -> None:
        uv = frame.points[:, [self.u, self.v]]
        self.flesh.set_offsets(uv)
        self.bones.set_data(uv[:, 0], uv[:, 1])
        for m, disc, rod, cross in zip(frame.markers, self.marker_discs, self.marker_rods,
                                       self.marker_crosses, strict=True):
            xy = (m.position[self.u], m.position[self.v])
            if disc is not None:
                disc.set_center(xy)
            if rod is not None:
                half = np.array([m.length_m / 2, 0.0, 0.0])
                ends = np.stack([m.position - half, m.position + half])[:, [self.u, self.v]]
                rod.set_data(ends[:, 0], ends[:, 1])
            cross.set_data([xy[0]], [xy[1]])


def render_frames(frames: Sequence[Frame], path: str | Path, *, table: Table | None = None,
                  title: str = "") -> Path:
    """Draw each frame as a row (side view, top view) and save a PNG."""
    out = Path(path)
    if out.suffix.lower() != ".png":
        raise UsageError(f"{out}: a picture is written as PNG; give a name ending in .png")
    plt = pyplot()
    lo, hi = view_bounds(frames, table)
    fig, axes = plt.subplots(len(frames), 2, figsize=(9, 4.2 * len(frames)), squeeze=False)
    for row, frame in zip(axes, frames, strict=True):
        draw_view(row[0], frame, 0, 2, table, lo, hi)
        # two lines: a long key-pose name must not run past the panel's edge
        row[0].set_title(f"{frame.title}\nside (x forward, z up)".lstrip("\n"), fontsize=9)
        draw_view(row[1], frame, 0, 1, table, lo, hi)
        row[1].set_title("\ntop (x forward, y left)", fontsize=9)
        handles = [row[0].plot([], [], "x", color=m.color, label=m.label)[0]
                   for m in frame.markers]
        if handles:
            row[1].legend(handles=handles, loc="best", fontsize=8)
    top = 1.0
    if title:  # half an inch for the title above the first row, whatever the rows
        height = fig.get_figheight()
        fig.suptitle(title, y=1.0 - 0.12 / height, va="top")
        top = 1.0 - 0.5 / height
    fig.tight_layout(rect=(0.0, 0.0, 1.0, top))
    try:
        fig.savefig(out, dpi=90)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the picture ({exc.strerror}); "
                         f"choose another --render path") from None
    finally:
        plt.close(fig)
    return out
