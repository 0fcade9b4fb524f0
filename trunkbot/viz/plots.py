"""`--plot FILE.png`: what each servo did, joint by joint, from the controller's telemetry.

One row per joint; columns: goal against present position (head and pitch), the tracking
error, and current (A) or load (% of max torque) as the servos reported them — or the physics
dry run's torque (N·m) when the run has one. The phases are shaded and named, and the events
(bus errors ridden out, reboots, the stop, the fault) are red lines.
"""

from __future__ import annotations

import io
from pathlib import Path

import numpy as np

from trunkbot.errors import UsageError
from trunkbot.viz.frames import pyplot

AXES = ("head", "pitch")
COLORS = ("tab:blue", "tab:orange")
PHASE_SHADES = ("#f0f0f0", "#ffffff")


def _figure(telemetry, events, title: str, dpi: int, torque_nm=None):
    plt = pyplot()
    t = np.asarray(telemetry.t_s)
    goal = np.degrees(np.asarray(telemetry.goal))
    present = np.degrees(np.asarray(telemetry.present))
    n = goal.shape[1] if goal.ndim == 3 else 0
    if t.size == 0 or n == 0:
        raise UsageError("--plot: the run recorded no cycle; there is nothing to plot")
    fig, axes = plt.subplots(n, 3, figsize=(13, 1.35 * n + 1.0), dpi=dpi, sharex=True,
                             squeeze=False)
    h_t = np.asarray(getattr(telemetry, "health_t_s", np.zeros(0)))
    current = np.asarray(getattr(telemetry, "current_a", np.zeros((0, n, 2))))
    load = np.asarray(getattr(telemetry, "load_pct", np.zeros((0, n, 2))))
    phases = _phase_spans(t, telemetry.phase)
    for j in range(n):
        a_pos, a_err, a_eff = axes[j]
        for ax in axes[j]:
            for k, (_, start, end) in enumerate(phases):
                ax.axvspan(start, end, color=PHASE_SHADES[k % 2], lw=0, zorder=0)
            for e in events or []:
                ax.axvline(e["t_s"], color="tab:red", lw=0.8, alpha=0.7)
            ax.tick_params(labelsize=6)
            ax.grid(alpha=0.3)
        for a, (axis, color) in enumerate(zip(AXES, COLORS, strict=True)):
            a_pos.plot(t, goal[:, j, a], "--", color=color, lw=0.8, label=f"{axis} goal")
            a_pos.plot(t, present[:, j, a], "-", color=color, lw=1.0, label=f"{axis} present")
            a_err.plot(t, present[:, j, a] - goal[:, j, a], color=color, lw=0.8, label=axis)
            if torque_nm is not None:
                a_eff.plot(t, np.asarray(torque_nm)[:, j, a], color=color, lw=0.8, label=axis)
            elif h_t.size and np.isfinite(current[:, j, a]).any():
                a_eff.plot(h_t, current[:, j, a], color=color, lw=0.8, label=axis)
            elif h_t.size and np.isfinite(load[:, j, a]).any():
                a_eff.plot(h_t, load[:, j, a], color=color, lw=0.8, label=axis)
        a_pos.set_ylabel(f"joint {j}\n(°)", fontsize=7)
        for ax in axes[j]:
            ax.legend(fontsize=5, loc="upper right", ncol=2)
    effort = ("torque (N·m, physics)" if torque_nm is not None else
              "current (A)" if np.isfinite(current).any() else
              "load (% of max torque)" if np.isfinite(load).any() else "current / load: none")
    for ax, name in zip(axes[0], ("goal (dashed) and present position", "tracking error (°)",
                                  effort), strict=True):
        ax.set_title(name, fontsize=8, pad=11)  # room for the phase names under it
    for name, start, end in phases:  # phase names above the top row
        for ax in axes[0]:
            ax.text((start + end) / 2, 1.0, name, transform=ax.get_xaxis_transform(),
                    ha="center", va="bottom", fontsize=6, color="0.35")
    for ax in axes[-1]:
        ax.set_xlabel("t (s)", fontsize=7)
    if events:
        text = "; ".join(f"{e['t_s']:.2f} s {e['kind']}: {e['text']}" for e in events)[:300]
        fig.text(0.01, 0.003, "events (red): " + text, fontsize=6, color="tab:red")
    fig.suptitle(title or "what the servos did", fontsize=10)
    fig.tight_layout(rect=(0, 0.015, 1, 1 - 0.3 / fig.get_figheight()))
    return plt, fig


def _phase_spans(t: np.ndarray, names: list[str]) -> list[tuple[str, float, float]]:
    spans: list[tuple[str, float, float]] = []
    for k, name in enumerate(names):
        if spans and spans[-1][0] == name:
            spans[-1] = (name, spans[-1][1], float(t[k]))
        else:
            spans.append((name, float(t[k]), float(t[k])))
    return [s for s in spans if s[0]]


def save_plot(telemetry, path: str | Path, *, events=None, title: str = "",
              torque_nm=None) -> Path:
    out = Path(path)
    plt, fig = _figure(telemetry, events, title, 80, torque_nm)
    try:
        fig.savefig(out)
    except OSError as exc:
        raise UsageError(f"{out}: cannot write the plot ({exc.strerror}); choose another "
                         f"--plot path") from None
    finally:
        plt.close(fig)
    return out


def plot_png(telemetry, *, events=None, title: str = "", dpi: int = 70,
             torque_nm=None) -> bytes:
    """The same plot as PNG bytes (for the HTML page)."""
    plt, fig = _figure(telemetry, events, title, dpi, torque_nm)
    buf = io.BytesIO()
    try:
        fig.savefig(buf, format="png")
    finally:
        plt.close(fig)
    return buf.getvalue()
