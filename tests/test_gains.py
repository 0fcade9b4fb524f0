"""The config's position-loop gains: bring-up writes them through the real dynamixel-sdk, the
physics emulator's firmware loop uses them, and `check` says when a servo lacks them.

Expected values are physics, not the code: a segment held horizontal loads its servo with
m·g·l/2, which a proportional loop holds only by lagging (error ≈ load / (stall · P/128 / 885));
an integral gain removes that lag. A joint turning at speed ω meets a back-EMF of ω/ω_no-load of
full duty, which the P loop again pays for with lag and Feedforward 1st Gain supplies instead.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from _helpers import one_joint

from trunkbot.commands.check import inspect
from trunkbot.config import load_config
from trunkbot.errors import ConfigError
from trunkbot.hardware.bus import DynamixelBus
from trunkbot.hardware.control_table import TICKS_PER_TURN, model
from trunkbot.sim.clock import VirtualClock
from trunkbot.sim.emulated_trunk import emulated_chain
from trunkbot.sim.ports import InProcessPort

pytest.importorskip("mujoco")
from trunkbot.sim.physics import PhysicsWorld


class Brought:
    """The config's trunk in physics, brought up by trunkbot's own bus (the SDK's packets on
    the emulator's in-process port: no pty thread to starve, the SDK's timeouts in virtual
    time)."""

    def __init__(self, config: Path) -> None:
        self.cfg = load_config(config)
        self.clock = VirtualClock()
        self.chain = emulated_chain(self.cfg, self.clock)
        self.world = PhysicsWorld(self.cfg, self.chain)
        self.bus = DynamixelBus.from_config(self.cfg, port=InProcessPort(self.chain))
        self.bus.open()
        self.bus.verify_chain()
        self.bus.configure()
        self.present = self.bus.torque_on_safely()

    def run(self, goals_at, seconds: float) -> list[np.ndarray]:
        """Write ``goals_at(t)`` every 10 ms for ``seconds``; the errors (goal - present)."""
        errors = []
        t0 = self.clock.now()
        for _ in range(round(seconds / 0.01)):
            goals = np.asarray(goals_at(self.clock.now() - t0), dtype=np.int64)
            self.bus.write_goals(goals)
            self.clock.advance(0.01)
            errors.append(goals - self.bus.read_present())
        return errors

    def close(self) -> None:
        self.bus.close(hold=True)


GAINS = "gains:\n  XM430-W350: {position_p: 1600, position_i: 1500}\n"


def test_bring_up_writes_the_gains_and_the_servo_tracks_with_them(tmp_path):
    results = {}
    for name, gains in (("factory", ""), ("configured", GAINS)):
        rig = Brought(one_joint(tmp_path, 90.0, extra=gains))
        try:
            if gains:  # the servo holds what the config says, read back through the SDK
                for sid in (1, 2):
                    assert rig.bus.read_register(sid, "Position P Gain") == 1600
                    assert rig.bus.read_register(sid, "Position I Gain") == 1500
                    assert rig.bus.read_register(sid, "Feedforward 1st Gain") == 0  # unset
            hold = rig.present.copy()  # hold the segment horizontal against gravity
            errors = rig.run(lambda t, hold=hold: hold, 3.0)
            results[name] = abs(int(errors[-1][0]))
        finally:
            rig.close()
    # m·g·l/2 = 0.59 N·m of 4.1 N·m stall: the factory P = 800 holds it ~20 pulses low
    spec = model("XM430-W350")
    expected = 0.59 / spec.stall_torque_nm * 885 / (800 / 128)
    assert results["factory"] > 0.6 * expected
    # the integral takes the lag out, down to what friction lets it settle at
    assert results["configured"] <= 3


SPEED = 0.25  # of the no-load speed


def _ramp_lag(tmp_path: Path, ff1: int) -> float:
    """The mean lag (pulses) of a nearly massless joint turning at a steady SPEED."""
    gains = f"gains:\n  XM430-W350: {{feedforward_1st: {ff1}}}\n" if ff1 else ""
    rig = Brought(one_joint(tmp_path, 0.0, extra=gains, mass_kg=0.005))
    try:
        speed = SPEED * model("XM430-W350").no_load_speed_rpm / 60 * TICKS_PER_TURN  # pulses/s
        start = rig.present.copy()
        start[0] -= 900  # from -79° up through the straight pose, within the ±90° limits
        rig.run(lambda t: start, 1.0)

        def goals(t: float) -> np.ndarray:
            g = start.copy()
            g[0] = start[0] + round(speed * t)
            return g

        errors = rig.run(goals, 1.2)
        return float(np.mean([e[0] for e in errors[50:115]]))  # 0.5-1.15 s: steady speed
    finally:
        rig.close()


def test_feedforward_1st_gain_takes_the_back_emf_lag_off_a_moving_joint(tmp_path):
    plain = _ramp_lag(tmp_path, 0)
    # full duty turns the motor at no-load speed: at SPEED of it the P loop (800/128 PWM per
    # pulse) needs SPEED·885 PWM of error, ~35 pulses (friction adds a little)
    assert plain > 0.8 * SPEED * 885 / (800 / 128)
    # FF1/4 PWM per pulse/ms supplies that duty: FF1 = 4·885 / (no-load speed in pulses/ms)
    no_load = model("XM430-W350").no_load_speed_rpm / 60 * TICKS_PER_TURN / 1000
    fed = _ramp_lag(tmp_path, round(4 * 885 / no_load))
    assert abs(fed) < plain / 3


def test_check_reports_gains_a_servo_lacks_and_apply_writes_them(tmp_path):
    cfg = load_config(one_joint(tmp_path, 0.0, extra=GAINS))
    chain = emulated_chain(cfg, VirtualClock())
    bus = DynamixelBus.from_config(cfg, port=InProcessPort(chain))
    bus.open()
    try:
        result = inspect(bus, cfg.bus.rate_hz, apply=False)  # fresh servos: factory values
        differ = {(d["id"], d["register"]): (d["servo"], d["config"])
                  for d in result["gains_differ"]}
        assert differ[(1, "Position P Gain")] == (800, 1600)
        assert differ[(2, "Position I Gain")] == (0, 1500)
        assert any("Position P Gain differs on 2 servo(s)" in w for w in result["warnings"])
        # RAM, back at the factory value after every power-up: a note, not a problem
        assert not any("Gain" in p for p in result["problems"])
        result = inspect(bus, cfg.bus.rate_hz, apply=True)
        assert result["applied"] and result["ready"], result["problems"]
        assert result["gains_differ"] == []
        assert chain.servo(1).get("Position P Gain") == 1600  # the emulator's own register
        chain.servo(2).set("Position I Gain", 0)  # as after a power cycle
        result = inspect(bus, cfg.bus.rate_hz, apply=False)
        assert result["ready"]
        assert [(d["id"], d["register"]) for d in result["gains_differ"]] == [
            (2, "Position I Gain")]
    finally:
        bus.close(hold=True)


@pytest.mark.parametrize(("gains", "where"), [
    ("gains:\n  XM999-W1: {position_p: 900}\n", "gains.XM999-W1"),
    ("gains:\n  XM430-W350: {position_p: 20000}\n", "position_p"),
    ("gains:\n  XM430-W350: {position_q: 1}\n", "position_q"),
])
def test_a_bad_gain_names_its_key(tmp_path, gains, where):
    with pytest.raises(ConfigError) as info:
        load_config(one_joint(tmp_path, 0.0, extra=gains))
    message = str(info.value)
    assert where in message and "\n" not in message


def test_a_servos_own_gains_win_over_its_models(tmp_path):
    p = one_joint(tmp_path, 0.0, extra=GAINS)
    p.write_text(p.read_text().replace(
        "id: 2, model: XM430-W350}", "id: 2, model: XM430-W350, gains: {position_p: 900}}"))
    cfg = load_config(p)
    assert dict(cfg.servos[0].gains) == {"Position P Gain": 1600, "Position I Gain": 1500}
    assert dict(cfg.servos[1].gains) == {"Position P Gain": 900, "Position I Gain": 1500}


def test_the_shipped_trunk_sets_gains_for_every_servo_model_it_uses():
    cfg = load_config()
    for s in cfg.servos:
        gains = dict(s.gains)
        assert gains.get("Position I Gain", 0) > 0, s
        # within what a real X-series position loop runs with (P of a few hundred to ~2000)
        assert 400 <= gains["Position P Gain"] <= 2000, s
