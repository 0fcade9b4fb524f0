"""Pictures of a planned feed: its key poses with the food, the mouth and the table, one row
each, like the thesis's figure sequences (figs 4.1–4.13). Uses `trunkbot.viz.frames`."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trunkbot.behaviors.feeding import FeedPlan
from trunkbot.model import TrunkModel
from trunkbot.viz.frames import Frame, Marker, render_frames


def plan_frames(model: TrunkModel, plan: FeedPlan) -> list[Frame]:
    frames = []
    traj = plan.trajectory
    for k, key in enumerate(plan.key_poses):
        idx = int(np.argmin(np.abs(traj.times - key.t_s)))
        markers = [Marker(plan.mouth_m, "mouth", color="tab:purple")]
        food = plan.food_m[idx]
        if np.all(np.isfinite(food)):
            markers.insert(0, Marker(food, plan.food.kind, radius_m=plan.food.radius_m,
                                     color="tab:orange", length_m=plan.food.length_m))
        phase = key.scene or traj.phase_at(key.t_s) or ""
        frames.append(Frame(model.fk(key.angles), model.radii,
                            title=f"{k + 1}. {key.name} (t={key.t_s:.1f} s, {phase})",
                            markers=markers))
    return frames


def render_plan(model: TrunkModel, plan: FeedPlan, path: str | Path) -> Path:
    title = (f"trunkbot plan {plan.food.kind}: {plan.grasp} from the {plan.side}, "
             f"mouth by {plan.mouth_mode}, {plan.duration_s:.1f} s")
    return render_frames(plan_frames(model, plan), path, table=plan.table,
                         title=title)
