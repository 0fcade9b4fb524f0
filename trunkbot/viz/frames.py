"""2-D pictures of a `Show`: the trunk as a smooth tapered tube, drawn far-to-near.

Each view is an orthographic projection (``right``, ``up`` unit vectors; the viewer looks along
``-(right × up)``). The flesh is the tube of the flesh radii along a smooth curve through the
joints, cut into short pieces; each piece is the outline of two consecutive spheres (the
convex hull of their circles), and the pieces, the food and the head are painted in order of
depth, so what is nearer covers what is farther — a wrap reads as a wrap. Nearer flesh is
drawn lighter. A food hidden behind flesh keeps a dashed outline.

Matplotlib is an optional dependency (``pip install 'trunkbot[pictures]'``), imported only
when a picture is asked for.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from trunkbot.errors import UsageError
from trunkbot.viz.show import HEAD_COLOR, MOUTH_COLOR, Show

FLESH_RGB = np.array([0.60, 0.60, 0.58])
TABLE_COLOR = "#2ca02c"
GHOST_COLOR = "#4c78a8"
PER_SEGMENT = 4  # tube pieces between two joints
ARC = 14  # points on each half circle of a piece's outline


@dataclass(frozen=True)
class View:
    name: str
    right: np.ndarray  # (3,) unit
    up: np.ndarray  # (3,) unit
    zoom_m: float | None = None  # half-width around the first food (a close-up)

    @property
    def out(self) -> np.ndarray:
        """Towards the viewer."""
        return np.cross(self.right, self.up)

    def project(self, p: np.ndarray) -> np.ndarray:
        return np.stack([p @ self.right, p @ self.up], axis=-1)

    def depth(self, p: np.ndarray) -> np.ndarray:
        return p @ self.out

    def axis_labels(self) -> tuple[str, str]:
        def name(v: np.ndarray) -> str:
            k = int(np.argmax(np.abs(v)))
            return f"{'-' if v[k] < 0 else ''}{'xyz'[k]} (m)"

        return name(self.right), name(self.up)


SIDE = View("side (from the right: x forward, z up)", np.array([1.0, 0, 0]),
            np.array([0, 0, 1.0]))
TOP = View("top (x forward, y left)", np.array([1.0, 0, 0]), np.array([0, 1.0, 0]))


def wrap_view(out: np.ndarray) -> View:
    """The close-up of a wrap: seen from the food's open side (``out``, from the wrapping
    points to the food), the food in front and the trunk around and behind it; z stays up."""
    o = np.asarray(out, dtype=float)
    up = np.array([0.0, 0.0, 1.0]) - o[2] * o
    if np.linalg.norm(up) < 1e-6:  # looking straight down: x up the picture
        up = np.array([1.0, 0.0, 0.0]) - o[0] * o
    up /= np.linalg.norm(up)
    return View("close-up of the wrap, from the food's open side", np.cross(up, o), up,
                zoom_m=0.14)


def pyplot():
    try:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        raise UsageError("pictures need matplotlib: pip install 'trunkbot[pictures]'") from None
    return plt


# ------------------------------------------------------------------- geometry
def smooth_tube(points: np.ndarray, radii: np.ndarray, per_segment: int = PER_SEGMENT
                ) -> tuple[np.ndarray, np.ndarray]:
    """A centripetal-free (uniform) Catmull-Rom curve through ``points`` (K, 3) with the radii
    linear between joints: ((M, 3) centres, (M,) radii), M = (K-1) * per_segment + 1."""
    p = np.asarray(points, dtype=float)
    ext = np.vstack([2 * p[0] - p[1], p, 2 * p[-1] - p[-2]])
    s = np.linspace(0.0, 1.0, per_segment, endpoint=False)[:, None]
    out = []
    for i in range(p.shape[0] - 1):
        p0, p1, p2, p3 = ext[i], ext[i + 1], ext[i + 2], ext[i + 3]
        out.append(0.5 * (2 * p1 + (-p0 + p2) * s + (2 * p0 - 5 * p1 + 4 * p2 - p3) * s ** 2
                          + (-p0 + 3 * p1 - 3 * p2 + p3) * s ** 3))
    out.append(p[-1:])
    r = np.interp(np.linspace(0, p.shape[0] - 1, (p.shape[0] - 1) * per_segment + 1),
                  np.arange(p.shape[0]), np.asarray(radii, dtype=float))
    return np.vstack(out), r


def hull_of_circles(c1: np.ndarray, r1: np.ndarray, c2: np.ndarray, r2: np.ndarray
                    ) -> np.ndarray:
    """Outlines (P, 2*ARC, 2) of the convex hulls of circle pairs (c1 (P, 2), r1 (P,)) and
    (c2, r2): the outer tangents and the two far arcs; one circle when it holds the other."""
    d = c2 - c1
    dist = np.linalg.norm(d, axis=1)
    theta = np.arctan2(d[:, 1], d[:, 0])
    ratio = np.clip((r1 - r2) / np.maximum(dist, 1e-12), -1.0, 1.0)
    phi = np.arccos(ratio)  # angle from the centre line to the tangent point
    u = np.linspace(0.0, 1.0, ARC)[None, :]
    a1 = theta[:, None] + phi[:, None] + u * (2 * np.pi - 2 * phi[:, None])  # far side of 1
    a2 = theta[:, None] - phi[:, None] + u * (2 * phi[:, None])  # far side of 2
    ring1 = c1[:, None, :] + r1[:, None, None] * np.stack([np.cos(a1), np.sin(a1)], axis=-1)
    ring2 = c2[:, None, :] + r2[:, None, None] * np.stack([np.cos(a2), np.sin(a2)], axis=-1)
    out = np.concatenate([ring1, ring2], axis=1)
    inside = dist <= np.abs(r1 - r2)
    if np.any(inside):  # one circle holds the other: the bigger circle alone
        big_c = np.where((r1 >= r2)[:, None], c1, c2)[inside]
        big_r = np.maximum(r1, r2)[inside]
        a = np.linspace(0, 2 * np.pi, 2 * ARC)[None, :]
        out[inside] = big_c[:, None, :] + big_r[:, None, None] * np.stack(
            [np.cos(a), np.sin(a)], axis=-1)
    return out


def _circle(c: np.ndarray, r: float) -> np.ndarray:
    a = np.linspace(0, 2 * np.pi, 2 * ARC)
    return c[None, :] + r * np.stack([np.cos(a), np.sin(a)], axis=-1)


# ------------------------------------------------------------------- one view
class ViewArtists:
    """One view's drawing, made once and then moved frame by frame (fast enough for a GIF)."""

    def __init__(self, ax, show: Show, view: View, legend: bool = True) -> None:
        from matplotlib.collections import PolyCollection
        from matplotlib.lines import Line2D
        from matplotlib.patches import Patch

        self.ax, self.show, self.view = ax, show, view
        self.body = PolyCollection([], closed=True, linewidths=0, zorder=2)
        ax.add_collection(self.body)
        self.hidden = [ax.plot([], [], "--", color=i.color, lw=1.2, zorder=4)[0]
                       for i in show.items]
        (self.ghost,) = ax.plot([], [], "--", color=GHOST_COLOR, lw=1.0, alpha=0.8, zorder=3)
        lo, hi = self._limits()
        if show.table is not None:
            self._draw_table(lo, hi)
        base = view.project(show.points[0, 0])
        self.marks = ax.plot(*base, "ks", ms=4, zorder=5)
        if show.mouth is not None:
            m = view.project(show.mouth)
            self.marks += ax.plot(*m, "o", color=MOUTH_COLOR, ms=6, mec="white", zorder=6)
            self.marks.append(ax.annotate("mouth", m, xytext=(5, 5), textcoords="offset points",
                                          fontsize=7, color=MOUTH_COLOR, zorder=6))
        ax.set_xlim(lo[0], hi[0])
        ax.set_ylim(lo[1], hi[1])
        ax.set_aspect("equal")
        ax.grid(alpha=0.25)
        xl, yl = view.axis_labels()
        ax.set_xlabel(xl, fontsize=8)
        ax.set_ylabel(yl, fontsize=8)
        ax.tick_params(labelsize=7)
        ax.set_title(view.name, fontsize=8)
        if legend:
            handles = [Patch(color=FLESH_RGB, label="trunk")]
            handles += [Patch(color=i.color, label=i.label) for i in show.items]
            if show.head:
                handles.append(Patch(color=HEAD_COLOR, label="head"))
            handles.append(Line2D([], [], marker="o", ls="", color=MOUTH_COLOR, label="mouth"))
            if show.table is not None:
                handles.append(Line2D([], [], color=TABLE_COLOR, label="table edge"))
            if show.ghost is not None:
                handles.append(Line2D([], [], ls="--", color=GHOST_COLOR, label="plan"))
            ax.legend(handles=handles, loc="upper right", fontsize=6, framealpha=0.8)

    def _limits(self) -> tuple[np.ndarray, np.ndarray]:
        s, v = self.show, self.view
        if v.zoom_m is not None and s.items:
            c = v.project(s.items[0].path[0])
            return c - v.zoom_m, c + v.zoom_m
        pts = [s.points.reshape(-1, 3)] + [i.path for i in s.items]
        pts += [c[None] for c, _ in s.head]
        if s.mouth is not None:
            pts.append(s.mouth[None])
        uv = v.project(np.vstack(pts))
        r = float(s.radii.max())
        lo, hi = uv.min(axis=0) - r, uv.max(axis=0) + r
        if s.table is not None and v.up[2] > 0.5:  # the table top in view
            lo[1] = min(lo[1], s.table.top_z_m - 0.05)
        centre, half = (lo + hi) / 2, (hi - lo).max() / 2 * 1.08
        return centre - half, centre + half

    def _draw_table(self, lo, hi) -> None:
        t, v, ax = self.show.table, self.view, self.ax
        span = np.abs(hi - lo).max() * 3
        edge = t.edge_x_m if t.edge_x_m is not None else -span
        far, wide = span, span
        xs, ys, zs = (edge, far), (-wide, wide), (t.top_z_m - 0.03, t.top_z_m)
        corners = np.array([[x, y, z] for x in xs for y in ys for z in zs])
        uv = v.project(corners)
        from matplotlib.patches import Polygon

        hull = _convex_hull(uv)
        ax.add_patch(Polygon(hull, closed=True, color=TABLE_COLOR, alpha=0.12, lw=0, zorder=1))
        if t.edge_x_m is None:
            return
        ends = v.project(np.array([[edge, -wide, t.top_z_m], [edge, wide, t.top_z_m]]))
        ax.plot(ends[:, 0], ends[:, 1], color=TABLE_COLOR, lw=1.6, zorder=1)
        mid = v.project(np.array([edge, 0.0, t.top_z_m]))
        if np.linalg.norm(ends[1] - ends[0]) < 1e-6:  # seen end on (side view): a corner
            ax.plot(*mid, marker="|", color=TABLE_COLOR, ms=10, zorder=1)
            label = mid
        else:  # along the edge, near the bottom of the panel (clear of the trunk)
            k = np.linspace(0.0, 1.0, 201)[:, None]
            line = ends[0] + k * (ends[1] - ends[0])
            seen = line[np.all((line >= lo) & (line <= hi), axis=1)]
            label = seen[np.argmin(seen[:, 1])] if seen.size else mid
            label = label + np.array([0.0, 0.06 * (hi[1] - lo[1])])
        label = np.clip(label, lo + 0.02, hi - 0.02)
        ax.annotate("table edge", label, xytext=(3, -10), textcoords="offset points",
                    fontsize=7, color=TABLE_COLOR, zorder=1)

    def update(self, k: int) -> None:
        s, v = self.show, self.view
        centres, radii = smooth_tube(s.points[k], s.radii)
        polys = hull_of_circles(v.project(centres[:-1]), radii[:-1], v.project(centres[1:]),
                                radii[1:])
        depth = v.depth((centres[:-1] + centres[1:]) / 2)
        # lighter when nearer, on one scale for every frame (a straight trunk is not striped)
        shade = 0.8 + 0.3 * np.clip((depth - depth.min()) / 0.4, 0.0, 1.0)
        colors = [(*np.clip(FLESH_RGB * f, 0, 1), 1.0) for f in shade]
        shapes, depths = list(polys), list(depth)
        item_outlines = []
        t = float(s.times[k])
        for item in s.items:
            outline = self._item_outline(item, k)
            item_outlines.append(outline)
            eaten = item.eaten_s is not None and t >= item.eaten_s
            shapes.append(outline)
            depths.append(float(v.depth(item.path[k])))
            colors.append((*_rgb(item.color), 0.45 if eaten else 1.0))
        for c, r in s.head:
            shapes.append(_circle(v.project(c), r))
            depths.append(float(v.depth(c)))
            colors.append((*_rgb(HEAD_COLOR), 0.9))
        order = np.argsort(depths, kind="stable")
        self.body.set_verts([shapes[i] for i in order])
        self.body.set_facecolors([colors[i] for i in order])
        for line, outline in zip(self.hidden, item_outlines, strict=True):
            line.set_data(outline[:, 0], outline[:, 1])
        if s.ghost is not None:
            g = v.project(s.ghost[k])
            self.ghost.set_data(g[:, 0], g[:, 1])

    def _item_outline(self, item, k: int) -> np.ndarray:
        v = self.view
        p = item.path[k]
        r = max(item.radius_m, 0.006)
        if item.length_m <= 0:
            return _circle(v.project(p), r)
        half = item.axis_at(k) * item.length_m / 2
        a, b = v.project(p - half)[None], v.project(p + half)[None]
        return hull_of_circles(a, np.array([r]), b, np.array([r]))[0]

    @property
    def moving(self) -> list:
        return [self.body, self.ghost, *self.hidden, *self.marks]


def _rgb(color: str) -> tuple[float, float, float]:
    from matplotlib.colors import to_rgb

    return to_rgb(color)


def _convex_hull(pts: np.ndarray) -> np.ndarray:
    """Andrew's monotone chain on (K, 2) points."""
    p = sorted(map(tuple, np.round(pts, 12)))
    if len(p) <= 2:
        return np.array(p)

    def cross(o, a, b):
        return (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])

    lower: list = []
    for q in p:
        while len(lower) >= 2 and cross(lower[-2], lower[-1], q) <= 0:
            lower.pop()
        lower.append(q)
    upper: list = []
    for q in reversed(p):
        while len(upper) >= 2 and cross(upper[-2], upper[-1], q) <= 0:
            upper.pop()
        upper.append(q)
    return np.array(lower[:-1] + upper[:-1])


def views_for(show: Show, wrap: bool = True) -> list[View]:
    """Side and top; a wrap (``show.wrap_out``) also gets its close-up."""
    if wrap and show.wrap_out is not None and show.items:
        return [SIDE, TOP, wrap_view(show.wrap_out)]
    return [SIDE, TOP]


def save(fig, out, what: str) -> None:
    try:
        fig.savefig(out, dpi=fig.dpi)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the {what} ({exc.strerror}); choose another "
                         f"--render path") from None
