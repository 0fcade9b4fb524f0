"""Pictures of a planned feed: its key poses with the food, the mouth and the table, like the
thesis's figure sequences (figs 4.1–4.13), as a grid; or the whole plan as a 3-D page."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from trunkbot.behaviors.feeding import FeedPlan
from trunkbot.model import TrunkModel
from trunkbot.viz.show import Item, Show, carried_axis, fill_eaten, from_plan, head_spheres


def plan_title(plan: FeedPlan) -> str:
    return (f"trunkbot plan {plan.food.kind}: {plan.grasp} from the {plan.side}, "
            f"mouth by {plan.mouth_mode}, {plan.duration_s:.1f} s")


def key_pose_show(model: TrunkModel, plan: FeedPlan) -> Show:
    """One frame per key pose, named (``labels``) after it and its scene."""
    traj = plan.trajectory
    times = np.array([k.t_s for k in plan.key_poses])
    angles = np.stack([k.angles for k in plan.key_poses])
    idx = np.clip(np.searchsorted(traj.times, times - 1e-9), 0, traj.times.size - 1)
    path = fill_eaten(np.asarray(plan.food_m, dtype=float), plan.mouth_m)[idx]
    axis = None
    if plan.food.length_m > 0:
        from trunkbot.behaviors.feeding import holding_frame

        axis = carried_axis(model, angles, path, holding_frame(model, plan.grasp))
    labels = [f"{k.name} ({k.scene or traj.phase_at(k.t_s) or ''})" for k in plan.key_poses]
    return Show(title=plan_title(plan), times=times,
                points=np.stack([model.fk(q) for q in angles]), radii=model.radii,
                phases=[(p.name, p.start_s, p.end_s) for p in traj.phases],
                items=[Item(plan.food.kind, path, plan.food.radius_m, plan.food.length_m, axis,
                            eaten_s=float(plan.eaten_s))],
                table=plan.table, head=head_spheres(model.config),
                mouth=np.asarray(plan.mouth_m, dtype=float), labels=labels)


def render_plan(model: TrunkModel, plan: FeedPlan, path: str | Path) -> Path:
    """``.png``: the key poses as a grid; ``.html``: the plan moving in 3-D."""
    from trunkbot.viz.output import render_show

    out = Path(path)
    if out.suffix.lower() == ".html":
        return render_show(from_plan(model, plan, title=plan_title(plan)), out,
                           gripper=getattr(model.config, "gripper", None))
    show = key_pose_show(model, plan)
    return render_show(show, out, key_frames=list(range(show.times.size)))
