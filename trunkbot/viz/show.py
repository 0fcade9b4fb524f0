"""What a picture or a page shows: the trunk's motion and the scene around it, in numbers.

`Show` is the one input of every drawing in trunkbot.viz (GIF, PNG, HTML): the executed
motion as FK points over time, the plan as a ghost, the phases, the food items with their
paths and orientations, the table, the head spheres and the mouth. The builders here read a
run (``from_run``), a plan (``from_plan``) or one pose (``from_pose``); drawing code then never
needs the model, the planner or the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from trunkbot.behaviors.foods import Table
from trunkbot.model import TrunkModel
from trunkbot.motion.trajectory import Trajectory

FOOD_COLOR = "#f28e2b"
MOUTH_COLOR = "#9467bd"
HEAD_COLOR = "#c9b8a8"


@dataclass
class Item:
    """A thing in the scene that may move: a food (sphere, or rod of ``length_m`` along
    ``axis``), or a target. ``path`` (T, 3) m and ``axis`` (T, 3) unit, one per frame."""

    label: str
    path: np.ndarray
    radius_m: float
    length_m: float = 0.0
    axis: np.ndarray | None = None  # (T, 3); None: along x
    color: str = FOOD_COLOR
    eaten_s: float | None = None  # from then on it is in the mouth (drawn faded)

    def axis_at(self, k: int) -> np.ndarray:
        return np.array([1.0, 0.0, 0.0]) if self.axis is None else self.axis[k]


@dataclass
class Show:
    """Frames ``times`` (T,) s; ``points`` (T, N+1, 3) m, what the servos did (or the plan when
    nothing ran); ``ghost`` (T, N+1, 3) m, the plan beside it; ``radii`` (N+1,) flesh radii."""

    title: str
    times: np.ndarray
    points: np.ndarray
    radii: np.ndarray
    ghost: np.ndarray | None = None
    phases: list[tuple[str, float, float]] = field(default_factory=list)
    items: list[Item] = field(default_factory=list)
    table: Table | None = None
    head: list[tuple[np.ndarray, float]] = field(default_factory=list)  # (centre (3,), r)
    mouth: np.ndarray | None = None
    tip_frames: np.ndarray | None = None  # (T, 3, 3): the gripper's orientation
    gripper_rad: np.ndarray | None = None  # (T,) the gripper's opening, when it has one
    labels: list[str] = field(default_factory=list)  # per frame (key-pose names)
    # A wrap: the unit direction (3,) from the wrapping points to the food at the grasp. Seen
    # from there the food is in front and the trunk around and behind it.
    wrap_out: np.ndarray | None = None

    def frame_at(self, t: float) -> int:
        return int(np.clip(np.searchsorted(self.times, t - 1e-9), 0, self.times.size - 1))

    def phase_at(self, t: float) -> str:
        for name, start, end in self.phases:
            if start - 1e-9 <= t <= end + 1e-9:
                return name
        return ""

    def subset(self, indices: list[int]) -> Show:
        """Only the frames ``indices`` (for key frames)."""
        ix = np.asarray(indices, dtype=int)

        def pick(a):
            return None if a is None else a[ix]

        items = [Item(i.label, i.path[ix], i.radius_m, i.length_m, pick(i.axis), i.color,
                      i.eaten_s) for i in self.items]
        return Show(self.title, self.times[ix], self.points[ix], self.radii, pick(self.ghost),
                    self.phases, items, self.table, self.head, self.mouth,
                    pick(self.tip_frames), pick(self.gripper_rad),
                    [self.labels[k] for k in ix] if self.labels else [], self.wrap_out)


def head_spheres(cfg) -> list[tuple[np.ndarray, float]]:
    """The elephant's head as spheres (world frame), from the config's ``head:`` section."""
    return [(np.asarray(h.center_m, dtype=float), float(h.radius_m))
            for h in getattr(cfg, "head", ()) or ()]


def carried_axis(model: TrunkModel, angles: np.ndarray, path: np.ndarray, carry: int
                 ) -> np.ndarray:
    """A long food's axis (T, 3): along x where it lies, turning with the carrying segment's
    frame while it moves with the trunk, and still again once it stops (eaten)."""
    axis = np.tile([1.0, 0.0, 0.0], (path.shape[0], 1))
    moved = np.flatnonzero(np.linalg.norm(np.diff(path, axis=0), axis=1) > 1e-12)
    if moved.size == 0:
        return axis
    first, last = int(moved[0]), int(moved[-1]) + 1  # the carry: samples first .. last
    frames = np.stack([model.pose(q).frames[carry - 1] for q in angles[first:last + 1]])
    turned = np.einsum("kij,jl,l->ki", frames, frames[0].T, axis[first])
    axis[first:last + 1] = turned
    axis[last + 1:] = turned[-1]
    return axis


def wrap_direction(points: np.ndarray, wrapping: list[int] | tuple[int, ...],
                   food: np.ndarray) -> np.ndarray | None:
    """From the wrapping points' centroid to the food, level (unit (3,), z = 0: the view
    stays above the table), None when degenerate."""
    d = np.asarray(food, dtype=float) - points[list(wrapping)].mean(axis=0)
    d[2] = 0.0
    n = float(np.linalg.norm(d))
    return d / n if n > 1e-6 else None


def _points(model: TrunkModel, angles: np.ndarray) -> np.ndarray:
    return np.stack([model.fk(q) for q in angles])


def _tip_frames(model: TrunkModel, angles: np.ndarray) -> np.ndarray:
    return np.stack([model.pose(q).frames[-1] for q in angles])


def sample_times(traj: Trajectory, fps: float, max_frames: int) -> np.ndarray:
    n = int(min(max_frames, max(2, round(traj.duration_s * fps) + 1)))
    return np.linspace(traj.start_s, traj.end_s, n)


def from_run(model: TrunkModel, executed: Trajectory, *, title: str,
             plan: Trajectory | None = None, plan_offset_s: float = 0.0,
             scene=None, world=None, fps: float = 25.0, max_frames: int = 600,
             food_label: str = "food") -> Show:
    """What the servos did (``executed``, present positions) with the ``plan`` as a ghost
    (its time shifted by ``plan_offset_s``, the ease-in); ``scene``/``world``: the simulated
    food (trunkbot.sim.world) when there is one."""
    cfg = model.config
    times = sample_times(executed, fps, max_frames)
    angles = np.stack([executed.sample(float(t)) for t in times])
    ghost = None
    if plan is not None:
        ghost = _points(model, np.stack([plan.sample(float(np.clip(t - plan_offset_s,
                                                                    plan.start_s, plan.end_s)))
                                         for t in times]))
    items: list[Item] = []
    wrap_out = None
    if scene is not None:
        path = np.tile(np.asarray(scene.food_position, dtype=float), (times.size, 1))
        if world is not None and world.food_path.shape[0] == executed.times.size:
            k = np.clip(np.searchsorted(executed.times, times - 1e-9), 0,
                        executed.times.size - 1)
            path = world.food_path[k]
        axis = None
        if scene.food_length_m > 0:
            carry = model.n if scene.carry_point is None else int(scene.carry_point)
            axis = carried_axis(model, angles, path, carry)
        eaten = world.mouth_t_s if world is not None and world.reached_mouth else None
        items.append(Item(food_label, path, scene.food_radius_m, scene.food_length_m, axis,
                          eaten_s=eaten))
        if scene.grasp == "wrap" and scene.grasp_points:
            t_grasp = world.grasp_t_s if world is not None and world.grasp_t_s is not None \
                else None
            if t_grasp is not None:
                q = executed.sample(float(t_grasp))
                wrap_out = wrap_direction(model.fk(q), scene.grasp_points, path[0])
    mouth = np.asarray(scene.mouth if scene is not None else model.mouth, dtype=float)
    gripper = getattr(cfg, "gripper", None)
    grip = getattr(executed, "gripper", None)
    return Show(title=title, times=times, points=_points(model, angles), radii=model.radii,
                ghost=ghost, phases=[(p.name, p.start_s, p.end_s) for p in executed.phases],
                items=items, table=scene.table if scene is not None else None,
                head=head_spheres(cfg), mouth=mouth,
                tip_frames=_tip_frames(model, angles) if gripper is not None else None,
                gripper_rad=(np.interp(times, executed.times, grip) if gripper is not None
                             and grip is not None else None), wrap_out=wrap_out)


def from_plan(model: TrunkModel, plan, *, title: str, fps: float = 25.0,
              max_frames: int = 600) -> Show:
    """A planned feed (trunkbot.behaviors.feeding.FeedPlan): the plan itself moves."""
    traj = plan.trajectory
    times = sample_times(traj, fps, max_frames)
    angles = np.stack([traj.sample(float(t)) for t in times])
    k = np.clip(np.searchsorted(traj.times, times - 1e-9), 0, traj.times.size - 1)
    path = np.asarray(plan.food_m, dtype=float)[k]
    path = fill_eaten(path, plan.mouth_m)
    axis = None
    if plan.food.length_m > 0:
        from trunkbot.behaviors.feeding import holding_frame

        axis = carried_axis(model, angles, path, holding_frame(model, plan.grasp))
    gripper = getattr(model.config, "gripper", None)
    grip = getattr(traj, "gripper", None)
    return Show(title=title, times=times, points=_points(model, angles), radii=model.radii,
                wrap_out=plan_wrap_direction(model, plan),
                phases=[(p.name, p.start_s, p.end_s) for p in traj.phases],
                items=[Item(plan.food.kind, path, plan.food.radius_m, plan.food.length_m,
                            axis, eaten_s=float(plan.eaten_s))],
                table=plan.table, head=head_spheres(model.config),
                mouth=np.asarray(plan.mouth_m, dtype=float),
                tip_frames=_tip_frames(model, angles) if gripper is not None else None,
                gripper_rad=(np.interp(times, traj.times, grip) if gripper is not None
                             and grip is not None else None))


def plan_wrap_direction(model: TrunkModel, plan) -> np.ndarray | None:
    """A planned wrap's view direction, at its "wrapped" key pose."""
    if plan.grasp != "wrap":
        return None
    from trunkbot.behaviors.grasp import contact_points

    for key in plan.key_poses:
        if key.name == "wrapped":
            return wrap_direction(model.fk(key.angles), contact_points(model, plan.grasp),
                                  plan.food_start_m)
    return None


def fill_eaten(path: np.ndarray, mouth: np.ndarray) -> np.ndarray:
    """A plan's food path is NaN once eaten: it stays where it was last (in the mouth)."""
    out = path.copy()
    last = np.asarray(mouth, dtype=float)
    for k in range(out.shape[0]):
        if np.all(np.isfinite(out[k])):
            last = out[k]
        else:
            out[k] = last
    return out


def from_pose(model: TrunkModel, angles: np.ndarray, *, title: str,
              target: np.ndarray | None = None) -> Show:
    """One pose (``trunkbot reach``), with its target."""
    items = []
    if target is not None:
        items.append(Item("target", np.asarray(target, dtype=float)[None], 0.0,
                          color="#d62728"))
    return Show(title=title, times=np.zeros(1), points=model.fk(angles)[None],
                radii=model.radii, items=items, head=head_spheres(model.config),
                mouth=np.asarray(model.mouth, dtype=float))
