"""The tip gripper's part of a feed: a post-processing of a `FeedPlan`, keyed off its key poses.

- pinch: the fingers open from the start (well before "above the food"), close at "grasp"
  (the trunk holds still for ``close_s`` while they close: a dwell inserted into the motion),
  stay closed while the food is carried and open "in the mouth" (another dwell);
- wrap: the trunk holds the food itself, the gripper stays open throughout.

The result is the same plan with a ``gripper`` channel on its trajectory (the commanded servo
angle, rad) and every later time shifted by the dwells. Closing commands the fully closed
angle: in current-based position mode the servo stops where the fingers meet the food, at Goal
Current (the controller checks that it did, `trunkbot.gripper`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from trunkbot.behaviors.feeding import FeedPlan, KeyPose, PhaseReport
from trunkbot.config import GripperConfig
from trunkbot.motion.trajectory import Phase, Trajectory

CLOSE_S = 0.6  # the dwell while the fingers close (or open in the mouth)
GRASP = "grasp"
MOUTH = ("in the mouth", "in_mouth")  # by IK / by the thesis keyframes


@dataclass(frozen=True)
class GripperEvent:
    t_s: float  # when the fingers have finished the action (the end of its dwell)
    action: str  # "open" or "close"

    def as_dict(self) -> dict[str, object]:
        return {"t_s": round(self.t_s, 6), "action": self.action}


def _key(plan: FeedPlan, name: str | tuple[str, ...]) -> KeyPose | None:
    names = (name,) if isinstance(name, str) else name
    return next((k for k in plan.key_poses if k.name in names), None)


def _insert_dwell(plan: FeedPlan, t: float, dwell_s: float, rate_hz: float) -> FeedPlan:
    """Hold the pose at ``t`` for ``dwell_s``: every sample, phase, key pose after it later."""
    traj = plan.trajectory
    times = traj.times
    pose = traj.sample(t)
    k = int(np.searchsorted(times, t, side="right"))
    extra = np.arange(1, max(1, round(dwell_s * rate_hz)) + 1) / max(1, round(dwell_s * rate_hz))
    ins_t = np.concatenate([[t] if k == 0 or times[k - 1] < t - 1e-12 else [], t + dwell_s * extra])
    new_t = np.concatenate([times[:k], ins_t, times[k:] + dwell_s])
    new_a = np.concatenate([traj.angles[:k], np.repeat(pose[None], ins_t.size, axis=0),
                            traj.angles[k:]])
    food = np.asarray(plan.food_m, dtype=float)
    food_at = food[max(k - 1, 0)]
    new_food = np.concatenate([food[:k], np.repeat(food_at[None], ins_t.size, axis=0),
                               food[k:]])
    grip = None
    if traj.gripper is not None:
        g_at = float(traj.sample_gripper(t))
        grip = np.concatenate([traj.gripper[:k], np.full(ins_t.size, g_at), traj.gripper[k:]])

    def shift(x: float) -> float:
        return x + dwell_s if x > t + 1e-12 else x

    phases = tuple(Phase(p.name, shift(p.start_s), p.end_s + dwell_s if p.end_s >= t - 1e-12
                         else p.end_s) for p in traj.phases)
    scenes = [PhaseReport(s.name, shift(s.start_s),
                          s.duration_s + (dwell_s if s.start_s <= t <= s.start_s + s.duration_s
                                          else 0.0), s.converged) for s in plan.scenes]
    keys = [replace(kp, t_s=shift(kp.t_s)) for kp in plan.key_poses]
    return replace(plan, trajectory=Trajectory(new_t, new_a, phases, grip), food_m=new_food,
                   key_poses=keys, scenes=scenes, eaten_s=shift(plan.eaten_s))


def add_gripper(plan: FeedPlan, gripper: GripperConfig, rate_hz: float,
                close_s: float = CLOSE_S) -> FeedPlan:
    """``plan`` with the gripper channel and, for a pinch, the dwells at grasp and mouth."""
    traj = plan.trajectory
    channel = np.full(traj.times.size, gripper.open_rad)
    plan = replace(plan, trajectory=replace(traj, gripper=channel))
    if plan.grasp != "pinch":
        return plan
    grasp, mouth = _key(plan, GRASP), _key(plan, MOUTH)
    if grasp is None:
        return plan
    plan = _insert_dwell(plan, grasp.t_s, close_s, rate_hz)
    mouth = _key(plan, MOUTH)
    if mouth is not None:
        plan = _insert_dwell(plan, mouth.t_s, close_s, rate_hz)
    times = plan.trajectory.times
    g_close = grasp.t_s
    # closing ramps over the grasp's dwell, opening over the mouth's; a ramp, not a step
    closed = np.interp(times, [g_close, g_close + close_s], [gripper.open_rad,
                                                             gripper.closed_rad])
    if mouth is not None:
        m = _key(plan, MOUTH)
        assert m is not None
        opening = np.interp(times, [m.t_s, m.t_s + close_s], [0.0, 1.0])
        closed = closed + opening * (gripper.open_rad - gripper.closed_rad)
    plan = replace(plan, trajectory=replace(plan.trajectory, gripper=closed))
    return plan


def gripper_events(plan: FeedPlan, close_s: float = CLOSE_S) -> list[GripperEvent]:
    """When the fingers have opened or closed: the plan JSON's ``gripper`` list."""
    events = [GripperEvent(0.0, "open")]
    if plan.grasp != "pinch":
        return events
    grasp, mouth = _key(plan, GRASP), _key(plan, MOUTH)
    if grasp is not None:
        events.append(GripperEvent(grasp.t_s + close_s, "close"))
    if mouth is not None:
        events.append(GripperEvent(mouth.t_s + close_s, "open"))
    return events
