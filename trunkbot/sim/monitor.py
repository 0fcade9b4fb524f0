"""What the physics did, for the ``executed.physics`` JSON: tracking, torque, sag, food, contacts.

`PhysicsMonitor` watches a `trunkbot.sim.physics.PhysicsWorld` step by step (tracking error and
torque of every servo) and every ``SAMPLE_S`` of simulated time (the tip against the
kinematic plan, the food, the contacts). The food's fate:

- ``held``: it left the table in the trunk and stayed off it (``eaten`` when the mouth took
  it: within the scene's ``mouth_tol_m`` of the mouth);
- ``slipped``: the trunk touched it but never lifted it off the table;
- ``dropped``: lifted, then back on the table (or below its top);
- ``untouched``: the trunk never touched it.
"""

from __future__ import annotations

import math

import numpy as np

from trunkbot.model import TrunkModel
from trunkbot.sim.motor import PULSES_PER_RAD

_any = np.logical_or.reduce  # ndarray.any without its Python wrapper (runs at every step)
SAMPLE_S = 0.01
LIFTED_M = 0.01  # the food's centre this far above where it lay, off the table: lifted
SELF_CONTACT_TOL_M = 0.003  # spheres of segments apart (not neighbours) this far into each other


class PhysicsMonitor:
    def __init__(self, world, model: TrunkModel) -> None:
        self.w = world
        self.model = model
        n = len(world.servos)
        self.worst_err = np.zeros(n)
        self.worst_err_t = np.zeros(n)
        self.worst_frac = np.zeros(n)
        self.worst_frac_t = np.zeros(n)
        self.sag = (0.0, 0.0)  # (m, t)
        self.overloads: list[dict[str, object]] = []
        self.table_contact: dict[str, object] | None = None
        self.self_contact: dict[str, object] | None = None
        self._next_sample = 0.0
        m = world.model
        self.tip_site = m.site("tip").id
        self.seg_bodies = np.array([m.body(f"seg{i}").id for i in range(model.n)])
        self.trunk_geoms = {m.geom(f"flesh{i}").id: i for i in range(model.n + 1)}
        self.table_geom = m.geom("table").id if world.scene.bodies is not None else None
        # pairs of spheres that are apart in the straight pose can touch only by bending into
        # each other: those are segment-to-segment contacts
        radii = model.radii
        pts = model.fk(model.straight())
        gap = np.linalg.norm(pts[:, None] - pts[None], axis=2) - radii[:, None] - radii[None]
        i, j = np.nonzero(np.triu(gap > 0.0, k=2))
        self.pairs = (i, j)
        self.food_body = None
        sb = world.scene.bodies
        if sb is not None and world.scene.food is not None and sb.foods:
            f = sb.foods[world.scene.food]
            self.food_body = m.body(f.name).id
            self.food_geom = m.geom(f.name).id
            self.food_joint = m.body_jntadr[self.food_body]
            self.food_rest = f.position.copy()
            self.food_radius = f.radius_m
            self.table_top = sb.table_top_z_m
        self.touched = self.lifted = self.dropped = self.eaten = False
        self._held: tuple | None = None  # the eaten food's (qpos slice, qpos, qvel slice)
        self.fate_t: float | None = None
        self.eaten_t: float | None = None
        self.food_to_mouth_min = math.inf
        self.trunk_to_food = (math.inf, -1, 0.0)  # closest flesh surface: (m, point, t)
        self.food_path: list[tuple[float, np.ndarray]] = []

    # ------------------------------------------------------------------ per step
    def on_step(self, t: float, error: np.ndarray, torque: np.ndarray, all_on: bool) -> None:
        """After a step: each servo's tracking ``error`` (profile − present, pulses) and the
        magnitude of its ``torque`` (N·m); ``all_on``: every servo has been driven."""
        err = np.abs(error) if all_on else np.where(self.w.ever_on, np.abs(error), 0.0)
        worse = err > self.worst_err
        if _any(worse):
            self.worst_err[worse] = err[worse]
            self.worst_err_t[worse] = t
        frac = torque / self.w.stall
        worse = frac > self.worst_frac
        if _any(worse):
            self.worst_frac[worse] = frac[worse]
            self.worst_frac_t[worse] = t

    def note_overload(self, t: float, k: int) -> None:
        self.overloads.append({"servo": self.w.labels[k], "t_s": round(t, 3)})

    # ------------------------------------------------------------------ per sample
    def on_sync(self, t: float, target: np.ndarray, homing: np.ndarray) -> None:
        if t + 1e-9 < self._next_sample:
            return
        self._next_sample = t + SAMPLE_S
        w, d = self.w, self.w.data
        nt = w.n_trunk
        planned = ((target[:nt] - w.centre[:nt] - homing[:nt]) * w.direction[:nt]
                   / PULSES_PER_RAD).reshape(-1, 2)
        tip = d.site_xpos[self.tip_site]
        sag = float(np.linalg.norm(self.model.fk(planned)[-1] - tip))
        if sag > self.sag[0]:
            self.sag = (sag, t)
        self._contacts(t)
        if self.self_contact is None:
            pts = np.vstack([d.xpos[self.seg_bodies], tip[None]])
            i, j = self.pairs
            gap = (np.linalg.norm(pts[i] - pts[j], axis=1) - self.model.radii[i]
                   - self.model.radii[j])
            if gap.size and gap.min() < -SELF_CONTACT_TOL_M:
                k = int(np.argmin(gap))
                self.self_contact = {"points": [int(i[k]), int(j[k])],
                                     "depth_m": round(float(-gap[k]), 4), "t_s": round(t, 3)}
        if self.food_body is not None:
            self._food(t)

    def _contacts(self, t: float) -> None:
        d = self.w.data
        self._food_on_table = False
        self._food_touched = False
        if d.ncon == 0:
            return
        con = d.contact  # field arrays over the active contacts
        g1, g2, dist = con.geom1, con.geom2, con.dist
        if self.food_body is not None:
            fg = self.food_geom
            other = np.concatenate([g2[g1 == fg], g1[g2 == fg]])
            self._food_on_table = bool(np.any(other == self.table_geom))
            self._food_touched = any(int(o) in self.trunk_geoms for o in other)
        if self.table_contact is None and self.table_geom is not None:
            tg = self.table_geom
            for k in np.flatnonzero(((g1 == tg) | (g2 == tg)) & (-dist > SELF_CONTACT_TOL_M)):
                other = int(g2[k] if g1[k] == tg else g1[k])
                if other in self.trunk_geoms:
                    self.table_contact = {"point": f"P{self.trunk_geoms[other]}",
                                          "depth_m": round(float(-dist[k]), 4),
                                          "t_s": round(t, 3)}
                    break

    def _food(self, t: float) -> None:
        d, sc = self.w.data, self.w.scene
        pos = d.xpos[self.food_body].copy()
        self.food_path.append((t, pos))
        if self.eaten:
            return
        self.touched |= self._food_touched
        pts = np.vstack([d.xpos[self.seg_bodies], d.site_xpos[self.tip_site][None]])
        gap = np.linalg.norm(pts - pos, axis=1) - self.model.radii - self.food_radius
        k = int(np.argmin(gap))
        if gap[k] < self.trunk_to_food[0]:
            self.trunk_to_food = (float(gap[k]), k, t)
        up = pos[2] - self.food_rest[2]
        if not self.lifted and up > LIFTED_M and not self._food_on_table:
            self.lifted, self.fate_t = True, t
        if self.lifted and not self.dropped and (
                self._food_on_table or pos[2] < self.table_top + self.food_radius - 0.005):
            self.dropped, self.fate_t = True, t
        if sc.mouth is not None:
            dist = float(np.linalg.norm(pos - sc.mouth))
            self.food_to_mouth_min = min(self.food_to_mouth_min, dist)
            if self.lifted and not self.dropped and dist <= sc.mouth_tol_m:
                self.eaten, self.eaten_t = True, t
                self._mouth_takes_it()

    def _mouth_takes_it(self) -> None:
        """The mouth holds the food where it is: no more contacts; `hold` pins it each step."""
        m, d = self.w.model, self.w.data
        m.geom_contype[self.food_geom] = 0
        m.geom_conaffinity[self.food_geom] = 0
        q = m.jnt_qposadr[self.food_joint]
        v = m.jnt_dofadr[self.food_joint]
        self._held = (slice(q, q + 7), d.qpos[q: q + 7].copy(), slice(v, v + 6))
        self.hold()

    def hold(self) -> None:
        """After a step: the food the mouth took stays put (called by the world)."""
        if self._held is not None:
            qs, qpos, vs = self._held
            self.w.data.qpos[qs] = qpos
            self.w.data.qvel[vs] = 0.0

    def food_track(self, times: np.ndarray) -> np.ndarray | None:
        """The food's centre (T, 3) m at ``times`` (T,) s, from the physics samples."""
        if not self.food_path:
            return None
        t = np.array([p[0] for p in self.food_path])
        xyz = np.array([p[1] for p in self.food_path])
        return np.stack([np.interp(times, t, xyz[:, a]) for a in range(3)], axis=1)

    # ------------------------------------------------------------------ report
    def fate(self) -> str:
        if self.food_body is None:
            return "none"
        if self.lifted and not self.dropped:
            return "held"
        if self.dropped:
            return "dropped"
        return "slipped" if self.touched else "untouched"

    def report(self) -> dict[str, object]:
        w = self.w
        deg = 360.0 / 4096.0
        servos = []
        for k, label in enumerate(w.labels):
            servos.append({
                "servo": label,
                "worst_tracking_deg": round(float(self.worst_err[k] * deg), 3),
                "worst_tracking_t_s": round(float(self.worst_err_t[k]), 3),
                "worst_torque_fraction": round(float(self.worst_frac[k]), 3),
                "worst_torque_t_s": round(float(self.worst_frac_t[k]), 3),
            })
        # the gripper's servo is reported apart: closed on food it stalls on purpose
        gripper = servos[w.n_trunk] if len(servos) > w.n_trunk else None
        servos = servos[:w.n_trunk]
        worst = int(np.argmax(self.worst_err[:w.n_trunk]))
        strongest = int(np.argmax(self.worst_frac[:w.n_trunk]))
        out: dict[str, object] = {
            "engine": "mujoco", "version": w.version, "timestep_s": w.dt,
            "servos": servos,
            "worst_tracking": servos[worst],
            "worst_torque": servos[strongest],
            "tip_sag_max_m": round(self.sag[0], 5), "tip_sag_t_s": round(self.sag[1], 3),
            "overloads": self.overloads,
            "table_contact": self.table_contact,
            "segment_contact": self.self_contact,
        }
        if gripper is not None:
            gap = w.finger_gap_m()
            out["gripper"] = {"servo": gripper["servo"],
                              "worst_torque_fraction": gripper["worst_torque_fraction"],
                              "finger_gap_final_m": None if gap is None else round(gap, 4)}
        if self.food_body is not None:
            out["food"] = {
                "fate": self.fate(), "t_s": None if self.fate_t is None else round(self.fate_t, 3),
                "eaten": self.eaten,
                "eaten_t_s": None if self.eaten_t is None else round(self.eaten_t, 3),
                "trunk_gap_min_m": (round(self.trunk_to_food[0], 5)
                                    if math.isfinite(self.trunk_to_food[0]) else None),
                "trunk_gap_min_at": (f"P{self.trunk_to_food[1]} t={self.trunk_to_food[2]:.2f} s"
                                     if self.trunk_to_food[1] >= 0 else None),
                "to_mouth_min_m": (round(self.food_to_mouth_min, 5)
                                   if math.isfinite(self.food_to_mouth_min) else None),
                "final_m": [round(float(v), 4) for v in self.food_path[-1][1]]
                if self.food_path else None,
            }
        return out
