"""The safety property, checked where it matters — on the emulator's side of the serial line:
across randomized replays (any angles, any timing, jumps and samples beyond the limits
included) and feeds, interrupted or not, every goal a servo receives is within its position
limits, and consecutive goals within its speed and acceleration limits (to the rounding of
one tick per goal).
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_scene
from trunkbot.controller import Controller, ControllerSettings
from trunkbot.dry_run import dry_run_bus
from trunkbot.hardware.ticks import TICKS_PER_RAD
from trunkbot.motion.trajectory import Phase, Trajectory
from trunkbot.safety import stage_limits

PROTO = trunkbot.load("trunkbot/data/prototype8.yaml")
THESIS = trunkbot.load()


def run_on_the_emulator(cfg, traj: Trajectory, stop_at: float | None, start=None) -> dict:
    """Play ``traj`` (Ctrl-C at ``stop_at`` s), return every goal each servo received."""
    speed, accel = stage_limits(cfg)
    with dry_run_bus(cfg, start_angles=start) as dr:
        ctl = Controller(dr.bus, dr.joint_map, dr.clock, speed, accel,
                         ControllerSettings(rate_hz=cfg.bus.rate_hz))
        if stop_at is not None:
            ctl.on_cycle = lambda t, q, ph: ctl.stop.set("Ctrl-C") if t >= stop_at else None
        ctl.run(traj)
        received = {sid: np.array([g for _, g in goals], dtype=float)
                    for sid, goals in dr.chain.received_goals.items()}
        return {"received": received, "jm": dr.joint_map}


def assert_every_received_goal_within_the_limits(cfg, out: dict) -> None:
    speed, accel = stage_limits(cfg)
    jm = out["jm"]
    dt = 1.0 / cfg.bus.rate_hz
    for k, sid in enumerate(jm.ids):
        g = out["received"][int(sid)]
        lo, hi = jm.limits_ticks[k]
        assert g.size > 2
        assert g.min() >= lo and g.max() <= hi, (int(sid), g.min(), g.max())
        v_ticks = speed.reshape(-1)[k] * dt * TICKS_PER_RAD
        a_ticks = accel.reshape(-1)[k] * dt * dt * TICKS_PER_RAD
        assert np.abs(np.diff(g)).max() <= v_ticks + 1, int(sid)
        assert np.abs(np.diff(g, 2)).max() <= a_ticks + 2, int(sid)


@st.composite
def motions(draw):
    """A replayed file: 2-6 keyframes at random times, angles up to ±120° (beyond the ±60°
    limits), sampled at 50 or 100 Hz; some keyframes jump at once (one sample apart)."""
    n = PROTO.config.n_joints
    k = draw(st.integers(2, 6))
    gaps = [draw(st.sampled_from([0.01, 0.1, 0.4, 1.0])) for _ in range(k - 1)]
    times = np.concatenate([[0.0], np.cumsum(gaps)])
    keys = np.radians(np.array([draw(st.lists(st.floats(-120, 120), min_size=2 * n,
                                              max_size=2 * n)) for _ in range(k)]))
    rate = draw(st.sampled_from([50.0, 100.0]))
    t = np.arange(0.0, times[-1] + 1e-9, 1.0 / rate)
    if t[-1] < times[-1] - 1e-9:
        t = np.append(t, times[-1])
    flat = np.stack([np.interp(t, times, keys[:, i]) for i in range(2 * n)], axis=1)
    traj = Trajectory(t, flat.reshape(-1, n, 2), (Phase("file", 0.0, float(t[-1])),))
    stop = draw(st.one_of(st.none(), st.floats(0.05, float(t[-1]) + 0.5)))
    return traj, stop


@settings(max_examples=8, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(motions())
def test_replays_of_any_file_send_only_goals_within_the_limits(case):
    traj, stop = case
    cfg = PROTO.config
    out = run_on_the_emulator(cfg, traj, stop)
    assert_every_received_goal_within_the_limits(cfg, out)


@settings(max_examples=2, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow])
@given(st.sampled_from(["nut", "banana", "carrot", "apple", "cabbage"]),
       st.sampled_from(["table", "table-mirrored"]), st.one_of(st.none(), st.floats(0.5, 12)))
def test_feeds_send_only_goals_within_the_limits(kind, scene, stop):
    plan = plan_feed(THESIS.model, kind, scene=load_scene(scene),
                     options=FeedOptions(load_check="warn")).trajectory
    cfg = THESIS.config
    out = run_on_the_emulator(cfg, plan, stop, start=plan.angles[0])
    assert_every_received_goal_within_the_limits(cfg, out)
    assert math.isfinite(float(plan.end_s))
