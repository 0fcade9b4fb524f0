"""Physics for the emulated chain: every emulated servo drives its MuJoCo joint like firmware.

`PhysicsWorld` is the *plant* behind the emulated servos (`EmulatedServo.plant`). The servos keep
their own control table and profile generator (Position Trajectory); the world turns each
servo's profile into torque the way an X-series servo does (`trunkbot.sim.motor`, after BAM):

    PWM  = KPP·e + KPI·Σe + KDP·Δe + KFF1·v + KFF2·a
                                        (e = profile − present, pulses; v, a the profile's;
                                         gains from the servo's own registers, every sync)
    duty = clip(PWM, ±min(PWM Limit, |Goal PWM|)) / 885
    τ    = (kt/R)·V_in·duty − (kt²/R)·ω − friction(ω, τ)    on the joint, × the servo's direction

and steps MuJoCo (``TIMESTEP_S``) up to the emulator's clock whenever any servo is read or
written, so physics runs in the emulator's time (virtual or real) and identical inputs give
identical results. Present Position/Velocity/Current/Load/PWM/Moving/Input Voltage come from the
simulation. Overload latches like the firmware's: output held at its PWM limit for
``OVERLOAD_AFTER_S`` (the emulator's figure) sets the bit and, as Shutdown says, takes torque off.

Feedforward 1st/2nd Gain add the profile's velocity and acceleration to the PWM
(`trunkbot.sim.motor.feedforward_pwm`).

In current-based position mode (Operating Mode 5, the tip gripper's) the position loop's
output is a current command instead, clipped at ±Goal Current; the current loop delivers
``kt·I`` (cancelling back-EMF) within the PWM limit, so a servo stalled on something pushes
with Goal Current and Present Current reads it. The gripper's servo drives the two pads of
`trunkbot.export.mjcf` through the config's linkage (pad slide per radian, half the force on
each pad); what the pads hold, they hold by contact and friction.

A ``jam`` fault (`trunkbot.sim.grip.Jam`) holds a servo's joint where it was: the motor
pushes against it as it would against a seized gear train.

What is not modelled: the velocity loop of Velocity mode (its profile is tracked by the
position loop), PWM Slope, temperature. A joint whose servo never had torque on rests as on
its stand (held by a large friction), so a dry run starts at its rest pose rather than from a
trunk that fell before the bring-up; once torque has been on, torque off leaves the joint limp.

The food moves only through MuJoCo's contacts and friction; the mouth takes it (holds it where
it is) once it comes within ``mouth_tol_m`` of the mouth while lifted off the table.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass

import numpy as np

from trunkbot.config import TrunkConfig
from trunkbot.export.bodies import SceneBodies, trunk_bodies
from trunkbot.export.mjcf import TIMESTEP_S, to_mjcf
from trunkbot.hardware.control_table import HardwareError, OperatingMode
from trunkbot.model import TrunkModel
from trunkbot.sim.monitor import PhysicsMonitor
from trunkbot.sim.motor import (
    PULSES_PER_RAD,
    PWM_FULL,
    feedforward_pwm,
    loop_gains,
    position_loop,
)
from trunkbot.sim.present import register_snapshot
from trunkbot.sim.servo import OVERLOAD_AFTER_S, PULSES_PER_S_PER_VELOCITY_UNIT

log = logging.getLogger(__name__)

LAG_S = 0.02  # how far physics may lag the clock between reads
MAX_CATCHUP_STEPS = 500  # at most this much physics (1 s) inside one sync
_STAND_FRICTION_NM = 1e3  # a joint never driven rests as on its stand
_POSITION_MODES = (OperatingMode.POSITION, OperatingMode.EXTENDED_POSITION,
                   OperatingMode.CURRENT_BASED_POSITION)


@dataclass(frozen=True)
class PhysicsScene:
    """What lies around the trunk: the table and foods, which food is the feed's, the mouth."""

    bodies: SceneBodies | None = None
    food: int | None = 0  # index into bodies.foods of the food the feed is after
    mouth: np.ndarray | None = None  # (3,) m
    mouth_tol_m: float = 0.04


_NO_PINS = (np.array([], dtype=int), np.array([], dtype=int), np.array([]))


def _as_slice(index: np.ndarray) -> slice | np.ndarray:
    """``index`` as a slice if it is a run a, a+1, ..., b (else itself)."""
    if index.size and np.array_equal(index, np.arange(index[0], index[0] + index.size)):
        return slice(int(index[0]), int(index[0]) + index.size)
    return index


def _sign(x: float) -> int:
    return (x > 0) - (x < 0)


def _engine() -> tuple[object, str]:
    try:
        import mujoco
    except ImportError:
        from trunkbot.errors import UsageError

        raise UsageError("--physics needs MuJoCo: pip install 'trunkbot[physics]'") from None
    return mujoco, str(mujoco.__version__)


class PhysicsWorld:
    """The MuJoCo trunk of ``cfg`` driven by the emulated servos of ``chain``."""

    def __init__(self, cfg: TrunkConfig, chain, scene: PhysicsScene | None = None,
                 start_angles: np.ndarray | None = None, timestep_s: float = TIMESTEP_S,
                 supply_v: float | None = None) -> None:
        self.mj, self.version = _engine()
        self.scene = scene or PhysicsScene()
        bodies = trunk_bodies(cfg)
        self.bodies = bodies
        self.model = self.mj.MjModel.from_xml_string(to_mjcf(bodies, self.scene.bodies,
                                                             timestep_s))
        self.data = self.mj.MjData(self.model)
        self.dt = float(self.model.opt.timestep)
        m = self.model
        # One entry per servo: the trunk's (cfg.servos order), then the tip gripper's. `gear`
        # is the joint's coordinate per radian of the servo: ±1 (its direction) on a trunk
        # hinge, the linkage's metres per radian on the gripper's pad slide, whose twin
        # (`gripper_b`) gets the same force (`share`: each pad takes half the servo's torque).
        self.n_trunk = len(cfg.servos)
        self.servos = [chain.servo(s.id) for s in cfg.servos]
        self.labels = [f"joint {s.joint} {s.role} (id {s.id})" for s in cfg.servos]
        joints = [f"j{s.joint}_{s.role}" for s in cfg.servos]
        motors = [bodies.motors[s.joint][0 if s.role == "head" else 1] for s in cfg.servos]
        gear = [float(s.direction) for s in cfg.servos]
        centre = [2048.0 + s.offset_ticks for s in cfg.servos]
        g = bodies.gripper
        if g is not None and cfg.gripper is not None:
            self.servos.append(chain.servo(cfg.gripper.id))
            self.labels.append(f"gripper (id {cfg.gripper.id})")
            joints.append("gripper")
            motors.append(g.motor)
            gear.append(g.metres_per_rad)
            centre.append(2048.0 + g.closed_rad * PULSES_PER_RAD)  # pads touching: slide 0
        self.dof = np.array([m.jnt_dofadr[m.joint(j).id] for j in joints])
        self.qadr = np.array([m.jnt_qposadr[m.joint(j).id] for j in joints])
        # the same as slices where they run contiguously (they do: the trunk's joints come
        # first in the model), which read a view instead of copying
        self._qadr_index, self._dof_index = _as_slice(self.qadr), _as_slice(self.dof)
        self.gear = np.array(gear)
        self.share = np.where(np.arange(len(gear)) < self.n_trunk, 1.0, 0.5)
        self.twin = np.arange(self.n_trunk, len(gear))  # the servos driving a second pad
        twin = [m.joint("gripper_b").id] if self.twin.size else []
        self.twin_dof = np.array([m.jnt_dofadr[j] for j in twin], dtype=int)
        self.twin_qadr = np.array([m.jnt_qposadr[j] for j in twin], dtype=int)
        self.scale = PULSES_PER_RAD / self.gear  # ticks per unit of the joint (±P on a hinge)
        self.centre = np.array(centre)
        self.direction = np.sign(self.gear)
        self.motors = motors
        self.stall = np.array([p.stall_torque_nm for p in motors])
        self.k_volt = np.array([p.torque_per_volt for p in motors])
        self.k_emf = np.array([p.emf_damping_nms for p in motors])
        self.kt = np.array([p.torque_constant_nm_a for p in motors])
        self.coulomb = np.array([p.coulomb_nm for p in motors])
        self.static = np.array([p.static_nm for p in motors])
        self.stribeck = np.array([p.stribeck_rad_s for p in motors])
        self.load_fric = np.array([p.load_friction for p in motors])
        self.viscous = np.array([p.viscous_nms for p in motors])
        self.supply_v = np.array([supply_v if supply_v is not None else p.rated_voltage_v
                                  for p in motors])
        self._drive = self.k_volt * self.supply_v  # torque at full duty
        self._per_joint = self.share / self.gear  # joint force per N·m of the servo
        self._fric_per_joint = self.share / np.abs(self.gear)
        self._damping_key: tuple[bytes, bytes] | None = None  # see _advance
        self._registers_raw: list[bytearray] | None = None
        self._gains: tuple[np.ndarray, ...] = ()
        self._state: list[tuple[int, bool, bool]] | None = None  # see _advance
        self._state_arrays: tuple = ()
        self._emf = np.zeros(len(motors))
        # Goal Current's unit in A (0 on models without a current sensor)
        self.amp_unit = np.array([(s.spec.current_unit_ma or 0.0) / 1000.0
                                  for s in self.servos])
        n = len(self.servos)
        self.ever_on = np.zeros(n, dtype=bool)
        self._all_ever_on = False
        self.integral = np.zeros(n)
        self.last_error = np.zeros(n)
        self.saturated_s = np.zeros(n)
        self.torque = np.zeros(n)  # motor torque at the shaft, N·m (servo's own sense)
        self.duty = np.zeros(n)
        if start_angles is not None:
            q = np.asarray(start_angles, dtype=float).reshape(-1)
            self.data.qpos[self.qadr[:self.n_trunk]] = q
        for k in self.twin:  # the pads where the gripper servo's horn stands
            lo, hi = m.jnt_range[m.joint("gripper").id]
            slide = float(np.clip((self.servos[k]._pos - self.centre[k]) / self.scale[k], lo, hi))
            self.data.qpos[[self.qadr[k], *self.twin_qadr]] = slide
        self.mj.mj_forward(self.model, self.data)
        # MuJoCo's arrays as numpy views, taken once: its buffers stay where they are
        self._views = (self.data.qpos, self.data.qvel, self.data.qfrc_applied,
                       self.model.dof_frictionloss)
        self._twins = [(int(t), int(t_dof)) for t, t_dof in zip(self.twin, self.twin_dof,
                                                                   strict=True)]
        self.t = chain.clock.now()
        self._virtual = bool(getattr(chain.clock, "virtual", False))
        self.follows_clock = not self._virtual  # see sync
        self._profile = np.array([s._pos for s in self.servos])
        self._profile_v = np.zeros(len(self.servos))  # pulses/s, for the feedforward
        self._profile_t = self.t
        self._busy = False
        # per servo (keyed by the object: an ID write must not lose it): its index, where its
        # Moving Threshold and Goal Position are, its Present Input Voltage
        self._slots = {s: (k, s.spec.register("Moving Threshold").layout.unpack_from,
                           s.spec.register("Moving Threshold").address,
                           s.spec.register("Goal Position").layout.unpack_from,
                           s.spec.register("Goal Position").address,
                           s.spec.register("Torque Enable").address, round(v * 10),
                           s._present.layout.pack_into, s._present.start)
                       for k, (s, v) in enumerate(zip(self.servos, self.supply_v, strict=True))}
        self._now = chain.clock.now
        has_current = [s.spec.has_current_sensor for s in self.servos]
        self._has_current = np.array(has_current)
        # Present Current's unit in mA (1 where the model reports Present Load instead)
        self._current_unit_ma = np.array([(s.spec.current_unit_ma or 1.0) if c else 1.0
                                          for s, c in zip(self.servos, has_current, strict=True)])
        self._lists_version = -1
        self._lists: tuple = ()
        self._jammed: dict[int, tuple[list[int], list[int], list[float]]] = {}
        self._snapshots = [(s, register_snapshot(s.spec, self._REGISTERS)) for s in self.servos]
        shapes = {(snap.start, snap.layout.format, snap.order) for _, snap in self._snapshots}
        self._snapshot = None
        self._snapshot_span: slice | None = None  # the bytes _REGISTERS occupy, where shared
        if len(shapes) == 1:
            snap = self._snapshots[0][1]
            self._snapshot = (snap.start, snap.layout.unpack_from, list(snap.order))
            self._snapshot_span = slice(snap.start, snap.start + snap.layout.size)
        self._version = 0  # bumped by every physics step batch (for write_present's cache)
        self._written: list[tuple | None] = [None] * len(self.servos)
        self.monitor = PhysicsMonitor(self, TrunkModel(cfg))
        for s in self.servos:
            s.plant = self
        self._present()

    # ------------------------------------------------------------------ the plant interface
    def sync(self, now: float, force: bool = False) -> None:
        """Step the physics up to ``now``: always before a read (``force``), otherwise when it
        lags by ``LAG_S`` (every servo update calls this; re-entry is a no-op). Between two
        syncs each servo's profile is interpolated linearly, so batching costs no accuracy
        worth the Python time of a sync per packet."""
        if self._busy or now < self.t + self.dt:
            return
        if not force and (self._virtual or now < self.t + LAG_S):
            # In virtual time only packets (reads and writes, at deterministic times) move the
            # physics: the pty server's idle updates come at wall-clock moments, and a sync
            # there would change where the profiles are sampled, so no two runs would agree.
            return
        self._busy = True
        try:
            self._advance(now)
        finally:
            self._busy = False

    def write_present(self, servo) -> None:
        """The servo's Present* registers from the simulation (its profile gives Position and
        Velocity Trajectory, Moving Status's profile bits). Straight into memory: this runs
        after every write and before every read."""
        if servo._t >= self.t + self.dt:
            self.sync(servo._t, force=True)  # a read: the physics up to the servo's time
        k, threshold, threshold_at, goal_of, goal_at, torque_at, voltage, pack, start = \
            self._slots[servo]
        mem = servo.memory
        torque = mem[torque_at]
        # most calls follow a write that changed no input of these registers: skip them (a
        # new Goal Position shows in Moving Status's in-position bit from the next step on)
        key = (self._version, servo._pos, servo._vel, torque)
        if self._written[k] == key:
            return
        self._written[k] = key
        if self._lists_version != self._version:
            self._lists = (self._pos_ticks.astype(int).tolist(),
                           self._vel_units.astype(int).tolist(), self._loads(),
                           np.rint(self.duty * PWM_FULL).astype(int).tolist())
            self._lists_version = self._version
        positions, velocities, loads, pwms = self._lists
        moving = servo._moving()
        vel, pos = velocities[k], positions[k]
        if moving:  # profile ongoing, its type
            status = 0x02 | (servo._profile_type << 4)
        elif torque == 1 and abs(goal_of(mem, goal_at)[0] - pos) <= 1:
            status = 0x01  # in position
        else:
            status = 0
        pack(
            mem, start, int(self._now() * 1000) % 32768,
            1 if moving or abs(vel) > threshold(mem, threshold_at)[0] else 0, status, pwms[k],
            loads[k], vel, pos, round(servo._vel / PULSES_PER_S_PER_VELOCITY_UNIT),
            round(servo._pos), voltage, round(servo.temperature_c))

    def _loads(self) -> list[int]:
        """Present Current (its units) or Present Load (0.1 %) of every servo, now."""
        current = self.torque / self.kt * 1000.0 / self._current_unit_ma
        load = np.minimum(np.maximum(self.torque / self.stall, -1.0), 1.0) * 1000
        return np.rint(np.where(self._has_current, current, load)).astype(int).tolist()

    # ------------------------------------------------------------------ stepping
    def _advance(self, now: float) -> None:
        servos = self.servos
        for s in servos:
            if now > s._t:
                s.update(now)  # the profile generators to now (their sync calls return at once)
        target = np.array([s._pos for s in servos])  # pulses, at `now`
        # what decides which servos are driven, and how: recomputed only when it changes
        state = [(s.memory[11], s.torque_on, s.grip.jammed) for s in servos]  # 11: Op. Mode
        if state != self._state:
            self._state = state
            self._state_arrays = self._driven(state)
        on, cur, jammed, all_on, explicit, damping_key = self._state_arrays
        goal_units = [float(servos[k]._raw("Goal Current")) for k in cur]
        if not self._all_ever_on:
            self.ever_on |= on
            self._all_ever_on = bool(self.ever_on.all())
        raw = [s.memory[self._snapshot_span] for s in servos] if self._snapshot_span else None
        if raw is None or raw != self._registers_raw:  # registers written since: the constants
            self._registers_raw = raw
            regs = self._read_registers()
            homing = regs[:, 5]
            self._gains = (loop_gains(regs[:, 0], regs[:, 1], regs[:, 2], regs[:, 3], regs[:, 4]),
                           homing, regs[:, 6], regs[:, 7],
                           self.centre + homing)  # the horn's zero, with the Homing Offset
        gains, homing, ff1, ff2, base = self._gains
        limit = gains[3]
        span_v = max(now - self._profile_t, 1e-9)
        profile_v = (target - self._profile) / span_v  # the profile's mean velocity, pulses/s
        ff = feedforward_pwm(ff1, ff2, profile_v, (profile_v - self._profile_v) / span_v)
        self._profile_v = profile_v
        m, d, mj = self.model, self.data, self.mj
        steps = int((now - self.t) / self.dt + 1e-9)
        if steps > MAX_CATCHUP_STEPS:
            # real time after a long silence (a suspended process): the world pauses rather
            # than computing minutes of physics inside one reply
            log.warning("physics paused for %.1f s (the host was away)",
                        (steps - MAX_CATCHUP_STEPS) * self.dt)
            self.t += (steps - MAX_CATCHUP_STEPS) * self.dt
            steps = MAX_CATCHUP_STEPS
        start, span = self.t, max(now - self.t, 1e-12)
        previous = self._profile
        dt = self.dt
        # each step's goal on the line from the last sync's profile to this one's (k, S)
        fractions = np.array([min(1.0, ((k + 1) * dt) / span) for k in range(steps)])
        goals = previous + (target - previous) * fractions.reshape(-1, 1)
        if not all_on:
            self.integral[~on] = 0.0
        driven = None if all_on else on  # (for the position loop: None is all)
        current_mode = explicit if cur.size else None
        any_stuck = not self._all_ever_on
        stuck = ~self.ever_on if any_stuck else None  # never driven: on its stand
        pin_q, pin_dof, pin_val = self._jams(jammed)
        ms_per_step = dt * 1000.0
        # constant over the batch (bitwise the same as computing them at every step: on a
        # hinge gear is ±1, so dividing by it is exact)
        scale = self.scale
        drive, per_joint, fric_per_joint = self._drive, self._per_joint, self._fric_per_joint
        if damping_key != self._damping_key:  # which servos brake by back-EMF changed
            self._damping_key = damping_key
            self._emf = np.where(on, self.k_emf / self.gear, 0.0)  # per unit of joint speed
            damping = (self.viscous + np.where(on & ~explicit, self.k_emf, 0.0)) \
                * fric_per_joint / np.abs(self.gear)
            m.dof_damping[self.dof] = damping
            m.dof_damping[self.twin_dof] = damping[self.twin]
        emf = self._emf
        qadr, dof = self._qadr_index, self._dof_index
        monitor = self.monitor
        qpos, qvel, qfrc, frictionloss = self._views
        twins = self._twins
        # The same arithmetic as one numpy expression per quantity, with the work that is
        # idle in a batch left out (every servo on, nothing on its stand, nothing saturated):
        # each numpy call on ~40 values costs about what its arithmetic does. The servos in
        # current-based position mode (the gripper) are few: plain floats.
        all_ever_on = not any_stuck
        gripper = [(int(k), goal_units[j], float(self.amp_unit[k]), float(self.kt[k]),
                    float(self.k_emf[k]), float(self.gear[k]), float(drive[k]),
                    float(limit[k] / PWM_FULL), float(per_joint[k])) for j, k in enumerate(cur)]
        integral, last_error = self.integral, self.last_error
        coulomb, static, stribeck = self.coulomb, self.static, self.stribeck
        load_fric = self.load_fric
        for k in range(steps):
            w = qvel[dof]
            present = base + scale * qpos[qadr]
            error = goals[k] - present
            pwm, duty, sat = position_loop(error, last_error, integral, gains, ff, ms_per_step,
                                           driven, current_mode)
            last_error = error
            # the driven motor's own torque (back-EMF braking is the joint damping above,
            # integrated implicitly by MuJoCo)
            torque = drive * duty
            for c, goal_c, amp_unit, kt, k_emf, gear, drive_c, c_limit, _ in gripper:
                command = float(pwm[c])  # Goal Current units
                amps = min(max(command, -goal_c), goal_c) * amp_unit
                # held at Goal Current (closed on food): the integral does not wind up
                error_c = float(error[c])
                if abs(command) >= goal_c and _sign(command) == _sign(error_c):
                    integral[c] -= error_c * ms_per_step
                want = (kt * amps + k_emf * float(w[c]) / gear) / drive_c
                sat[c] = abs(want) >= c_limit
                duty_c = min(max(want, -c_limit), c_limit)
                duty[c] = duty_c
                torque[c] = drive_c * duty_c
            friction = (coulomb + static * np.exp(-(np.abs(w) / stribeck) ** 2)
                        + load_fric * np.abs(torque))
            if any_stuck:
                friction = np.where(stuck, _STAND_FRICTION_NM, friction)
            friction = friction * fric_per_joint
            # what the current sensor sees: drive minus back-EMF
            sensed = self.torque = torque - emf * w
            force = torque * per_joint
            for c, *_, per_joint_c in gripper:
                # the current loop's output is applied as a force, back-EMF and all
                force[c] = float(sensed[c]) * per_joint_c
            frictionloss[dof] = friction
            qfrc[dof] = force
            for t, t_dof in twins:
                frictionloss[t_dof] = friction[t]
                qfrc[t_dof] = force[t]
            mj.mj_step(m, d)
            if pin_q.size:  # a jammed gear train does not turn, whatever the motor gives
                qpos[pin_q] = pin_val
                qvel[pin_dof] = 0.0
            monitor.hold()
            self.saturated_s = np.where(sat, self.saturated_s + dt, 0.0)
            self.duty = duty
            monitor.on_step(start + (k + 1) * dt, error, np.abs(sensed), all_ever_on)
        self.last_error = last_error
        self.t = start + steps * self.dt
        self._profile = target
        self._profile_t = now
        if not all_on:
            for i in np.flatnonzero(~on):  # torque off: the profile follows the horn
                servos[i]._pos = float(base[i] + scale[i] * qpos[self.qadr[i]])
                servos[i]._vel = 0.0
        self._present(homing)
        self._version += 1
        self.monitor.on_sync(self.t, target, homing)
        for i in np.flatnonzero(self.saturated_s >= OVERLOAD_AFTER_S):
            s = servos[i]
            if not s.hardware_error_status & HardwareError.OVERLOAD:
                log.info("%s: output at its PWM limit for %.1f s: Overload", self.labels[i],
                         OVERLOAD_AFTER_S)
                self.monitor.note_overload(self.t, int(i))
                s.raise_hardware_error(HardwareError.OVERLOAD)
            self.saturated_s[i] = 0.0

    def _driven(self, state: list[tuple[int, bool, bool]]) -> tuple:
        """From each servo's (Operating Mode, torque on, jammed): which are driven (S,) bool,
        the indices in current-based position mode, which are jammed (S,) bool, whether all
        are driven, which apply their output as a force (S,) bool, and the damping's key."""
        modes = np.array([mode for mode, _, _ in state])
        on = np.array([t and mode in _POSITION_MODES for mode, t, _ in state])
        # current-based position (Operating Mode 5): the position loop's output is a current,
        # clipped at Goal Current, that the current loop drives within the PWM limit
        cur = np.flatnonzero(on & (modes == OperatingMode.CURRENT_BASED_POSITION))
        jammed = np.array([j for _, _, j in state])
        explicit = np.zeros(len(state), dtype=bool)
        explicit[cur] = True  # the current loop cancels back-EMF: applied as a force
        return on, cur, jammed, bool(on.all()), explicit, (on.tobytes(), explicit.tobytes())

    def _jams(self, jammed: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(qpos addresses, dof addresses, positions) of the joints of jammed servos: each
        held where it was when its servo jammed (fault ``jam``)."""
        if not self._jammed and not jammed.any():
            return _NO_PINS
        for k in np.flatnonzero(jammed):
            if int(k) not in self._jammed:
                adr = [int(self.qadr[k])] + [int(self.twin_qadr[i]) for i in
                                             np.flatnonzero(self.twin == k)]
                dof = [int(self.dof[k])] + [int(self.twin_dof[i]) for i in
                                            np.flatnonzero(self.twin == k)]
                self._jammed[int(k)] = (adr, dof, [float(self.data.qpos[a]) for a in adr])
        q, v, val = [], [], []
        for adr, dof, pos in self._jammed.values():
            q += adr
            v += dof
            val += pos
        return np.array(q, dtype=int), np.array(v, dtype=int), np.array(val)

    _REGISTERS = ("Position P Gain", "Position I Gain", "Position D Gain", "PWM Limit",
                  "Goal PWM", "Homing Offset", "Feedforward 1st Gain", "Feedforward 2nd Gain")

    def _read_registers(self) -> np.ndarray:
        """(S, 8): the `_REGISTERS` of every servo, straight from its memory (this runs on
        every sync: one struct call a servo)."""
        if self._snapshot is not None:  # every model keeps them at the same addresses
            start, unpack, order = self._snapshot
            return np.array([unpack(s.memory, start) for s in self.servos], dtype=float)[:, order]
        return np.array([snap.read(s.memory) for s, snap in self._snapshots], dtype=float)

    def _present(self, homing: np.ndarray | None = None) -> None:
        if homing is None:
            homing = self._read_registers()[:, 5]
        q = self.data.qpos[self.qadr]
        w = self.data.qvel[self.dof]
        self._pos_ticks = np.rint(self.centre + homing + self.scale * q)
        self._vel_units = np.rint(self.scale * w / PULSES_PER_S_PER_VELOCITY_UNIT)

    # ------------------------------------------------------------------ views
    def joint_angles(self) -> np.ndarray:
        """The simulated joint angles (N, 2) rad."""
        return self.data.qpos[self.qadr[:self.n_trunk]].reshape(-1, 2).copy()

    def finger_gap_m(self) -> float | None:
        """The gap between the gripper's pads now (None: no gripper)."""
        if not self.twin.size:
            return None
        return float(self.data.qpos[self.qadr[self.twin[0]]] + self.data.qpos[self.twin_qadr[0]])

    def report(self) -> dict[str, object]:
        return self.monitor.report()
