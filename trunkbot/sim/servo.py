"""One emulated Dynamixel X-series servo: control-table memory, access rules, motion, faults.

What the e-manual says and this model does (where it is not obvious):

- Writes are checked, all-or-nothing, in this order: address inside the table and on
  defined registers (else Access Error 0x07), whole registers only (a 2-byte write to a
  4-byte item is a Data Length Error 0x05), read-only items (Access Error), EEPROM items
  (the EEPROM area) while Torque Enable is 1 (Access Error: the "EEPROM lock"), a goal while the
  Bus Watchdog has expired (Data Range Error, the e-manual's "Range Error"), the fixed range
  of the item (Data Range Error 0x04) and, for goals, the limits in other registers such as
  Min/Max Position Limit or Velocity Limit (Data Limit Error 0x06).
- Torque Enable 0 -> 1 copies Present Position into Goal Position, so the horn does not jump.
- Velocity-based profile (Drive Mode bit 2 = 0): the trajectory accelerates at Profile
  Acceleration (214.577 rpm^2 units; 0 = infinite) up to Profile Velocity (0.229 rpm units;
  0 = "infinite", modelled here as Velocity Limit, as the brief asks) and decelerates to stop
  on the goal: a trapezoid, or a triangle when the move is too short to reach the velocity.
  A new goal mid-move re-plans from the present position and velocity.
  Time-based profile (bit 2 = 1): Profile Velocity is the total time and Profile Acceleration
  the acceleration time in ms (at most half the total), planned when the goal changes.
- Moving (122) is 1 while the profile runs; Moving Status (123) bit 0 in-position,
  bit 1 profile ongoing, bits 4-5 the profile type (11 trapezoid, 10 triangle, 01 rectangle,
  00 step).
- The present position follows the trajectory exactly (an ideal position loop); the Present
  Current/Load/PWM are plausible figures from acceleration, speed and an external torque.
- Torque off: the motor is free; :meth:`EmulatedServo.push_to` moves the horn from outside
  (teaching by hand). With torque on a push is a disturbance the servo corrects.
- Bus Watchdog (98), 1..127 x 20 ms: armed while torque is on; if no instruction packet for
  this servo arrives in time it stops at once (profile treated as 0), writes -1 into the
  register and refuses goal writes until 0 is written.
- Hardware errors latch in Hardware Error Status (70) and set the alert bit (0x80) of every
  status packet; errors whose bit is set in Shutdown (63) turn torque off, and Torque Enable
  cannot be set again (Result Fail) until REBOOT, which clears them and leaves torque off.
- REBOOT restores the RAM area's defaults; FACTORY RESET restores EEPROM too (0xFF: all,
  0x01: all but ID, 0x02: all but ID and Baud Rate) and then reboots.
- An external torque above stall torque (``servo.external_torque_nm``, set by a test or a
  scene) held for ``OVERLOAD_AFTER_S`` latches Overload. Homing Offset (20) shifts Present
  Position (present = actual + offset).
- Indirect Data n reads and writes the byte at Indirect Address n (writes without the range
  checks). Drive Mode's reverse bit, current and PWM control are not modelled: in current
  and PWM modes the horn holds still.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

from trunkbot.hardware.control_table import (
    ACCELERATION_UNIT_RPM2,
    BUS_WATCHDOG_UNIT_S,
    RETURN_DELAY_UNIT_S,
    TICKS_PER_TURN,
    VELOCITY_UNIT_RPM,
    HardwareError,
    ModelSpec,
    OperatingMode,
    Register,
    baud_to_value,
    value_to_baud,
)
from trunkbot.sim.clock import Clock, VirtualClock
from trunkbot.sim.motion_profile import advance_to_position, advance_velocity, time_based_limits
from trunkbot.sim.plant import Plant
from trunkbot.sim.present import present_block, register_snapshot
from trunkbot.sim.protocol import ErrorCode
from trunkbot.sim.write_rules import check_value, registers_covering, write_plan

# pulses/s for one unit of velocity, pulses/s^2 for one unit of profile acceleration
PULSES_PER_S_PER_VELOCITY_UNIT = VELOCITY_UNIT_RPM * TICKS_PER_TURN / 60.0
PULSES_PER_S2_PER_ACCEL_UNIT = ACCELERATION_UNIT_RPM2 * TICKS_PER_TURN / 3600.0

_POSITION_MODES = (OperatingMode.POSITION, OperatingMode.EXTENDED_POSITION,
                   OperatingMode.CURRENT_BASED_POSITION)
_IN_POSITION_WINDOW = 1.0  # pulses
# How long a load above stall torque is borne before Overload latches (the e-manual gives no
# figure; a second is the order of magnitude users report).
OVERLOAD_AFTER_S = 1.0

GoalHook = Callable[["EmulatedServo", float, int, bool], None]



@dataclass(frozen=True)
class _Addresses:
    """The 1-byte registers the firmware logic reads on every packet, by address (looked up
    once per model in the control table, the addresses' one source)."""

    id: int
    baud_rate: int
    return_delay: int
    drive_mode: int
    operating_mode: int
    torque_enable: int
    status_return_level: int
    hardware_error: int
    shadow_id: int

    @classmethod
    def of(cls, spec: ModelSpec) -> _Addresses:
        names = {"id": "ID", "baud_rate": "Baud Rate", "return_delay": "Return Delay Time",
                 "drive_mode": "Drive Mode", "operating_mode": "Operating Mode",
                 "torque_enable": "Torque Enable", "status_return_level": "Status Return Level",
                 "hardware_error": "Hardware Error Status", "shadow_id": "Secondary(Shadow) ID"}
        regs = {field: spec.register(name) for field, name in names.items()}
        assert all(r.size == 1 for r in regs.values())  # read as one byte below
        return cls(**{field: r.address for field, r in regs.items()})


class EmulatedServo:
    """A servo of model ``spec``; time comes from ``clock`` (virtual or real)."""

    def __init__(self, spec: ModelSpec, servo_id: int = 1, *, clock: Clock | None = None,
                 baud: int = 57_600, firmware: int | None = None,
                 position: int = 2048, temperature_c: float = 32.0) -> None:
        self.spec = spec
        self.clock: Clock = clock if clock is not None else VirtualClock()
        self.firmware = spec.firmware_default if firmware is None else firmware
        self.memory = bytearray(spec.table_size)
        self._at = _Addresses.of(spec)
        # name -> (the register's struct reader, its address): `_raw` runs tens of thousands
        # of times a second, and looking the Register up and slicing its bytes cost most of it
        self._readers = {r.name: (r.layout.unpack_from, r.address) for r in spec.registers}
        self._present = present_block(spec)
        self._covering: dict[tuple[int, int], tuple[list[Register], int]] = {}
        self._write_plans: dict[tuple[int, int], tuple[int | None, bool, bool, bool]] = {}
        self.plugged = True
        self.external_torque_nm = 0.0  # a load a test or a scene applies (gravity, a hand)
        self.temperature_c = temperature_c
        self.on_goal: GoalHook | None = None  # called for every Goal Position received
        # None: the ideal position loop below; or what turns the profile into motion (physics)
        self.plant: Plant | None = None
        self.registered: tuple[int, bytes] | None = None  # REG_WRITE waiting for ACTION
        self._pos = float(position)
        self._vel = 0.0  # pulses/s
        self._acc = 0.0  # pulses/s^2 of the last motion phase (for the current estimate)
        self._t = self.clock.now()
        self._last_instruction_t = self._t
        self._planned_goal: int | None = None
        self._time_based: tuple[float, float] | None = None  # (v, a) planned for a goal
        self._profile_type = 0
        self._present_stale = True  # Present* items are rewritten lazily, before a read
        self._overloaded_s = 0.0
        # Indirect Data n address -> address of its Indirect Address n
        self._indirect: dict[int, int] = {}
        for reg in spec.registers:
            if reg.name.startswith("Indirect Data "):
                n = reg.name.removeprefix("Indirect Data ")
                self._indirect[reg.address] = spec.register(f"Indirect Address {n}").address
        self._indirect_lo = min(self._indirect, default=0)  # first/last Indirect Data byte
        self._indirect_hi = max(self._indirect, default=0)
        self._goal_position = spec.register("Goal Position")
        self._homing_offset = spec.register("Homing Offset")
        # what the profile generator reads at every step, in one struct call
        self._profile_registers = register_snapshot(
            spec, ("Profile Velocity", "Profile Acceleration", "Goal Position"))
        snap = self._profile_registers  # read at every motion update: the struct call itself
        self._profile_read = (snap.layout.unpack_from, snap.start, snap.order)
        self._bus_watchdog = self._readers["Bus Watchdog"]
        self._velocity_limit = self._readers["Velocity Limit"]
        self._factory_reset_eeprom(keep_id=False, keep_baud=False)
        baud_value = baud_to_value(baud)
        if baud_value > (spec.register("Baud Rate").max or 0):
            raise ValueError(f"{spec.name} cannot run at {baud} bps")
        if not 0 <= servo_id <= 252:
            raise ValueError(f"servo id {servo_id} is outside 0..252")
        self.set("ID", servo_id)
        self.set("Baud Rate", baud_value)
        self._reset_ram()

    # ------------------------------------------------------------------ raw memory
    def get(self, name: str) -> int:
        """Value of register ``name`` as of the last motion update (no new update)."""
        if self._present_stale:
            self._refresh_present()
        return self._raw(name)

    def _raw(self, name: str) -> int:
        try:
            read, address = self._readers[name]
        except KeyError:
            self.spec.register(name)  # the KeyError that names the model
            raise
        return read(self.memory, address)[0]

    def set(self, name: str, value: int) -> None:
        """Store ``value`` in register ``name`` without any check (the firmware's own writes)."""
        reg = self.spec.register(name)
        self.memory[reg.address:reg.end] = reg.encode(value)

    def value(self, name: str) -> int:
        """Value of register ``name`` as a READ would return it now (motion updated)."""
        self.update()
        return self.get(name)

    @property
    def id(self) -> int:
        return self.memory[self._at.id]

    @property
    def baud(self) -> int:
        return value_to_baud(self.memory[self._at.baud_rate])

    @property
    def return_delay_s(self) -> float:
        return self.memory[self._at.return_delay] * RETURN_DELAY_UNIT_S

    @property
    def status_return_level(self) -> int:
        return self.memory[self._at.status_return_level]

    @property
    def torque_on(self) -> bool:
        return self.memory[self._at.torque_enable] == 1

    @property
    def hardware_error_status(self) -> int:
        return self.memory[self._at.hardware_error]

    @property
    def position(self) -> float:
        """The horn's position in pulses (float, updated to now)."""
        self.update()
        return self._pos

    @property
    def velocity(self) -> float:
        """Velocity in pulses/s (updated to now)."""
        self.update()
        return self._vel

    # ------------------------------------------------------------------ defaults
    def _factory_reset_eeprom(self, keep_id: bool, keep_baud: bool) -> None:
        kept = {self._at.id: self.memory[self._at.id],
                self._at.baud_rate: self.memory[self._at.baud_rate]}
        for reg in self.spec.registers:
            if reg.area == "EEPROM" and reg.default is not None:
                self.memory[reg.address: reg.end] = reg.encode(reg.default)
        self.set("Model Number", self.spec.model_number)
        self.set("Firmware Version", self.firmware)
        if keep_id:
            self.memory[self._at.id] = kept[self._at.id]
        if keep_baud:
            self.memory[self._at.baud_rate] = kept[self._at.baud_rate]

    def _reset_ram(self) -> None:
        """Power-on state of the RAM area (also what REBOOT leaves)."""
        for reg in self.spec.registers:
            if reg.area == "RAM" and reg.default is not None:
                self.memory[reg.address: reg.end] = reg.encode(reg.default)
        self.set("Goal PWM", self._raw("PWM Limit"))
        if self.spec.has("Goal Current"):
            self.set("Goal Current", self._raw("Current Limit"))
        self.set("Goal Velocity", 0)
        self.set("Goal Position", round(self._pos))
        self._vel = 0.0
        self._acc = 0.0
        self._planned_goal = None
        self.registered = None
        self._last_instruction_t = self.clock.now()
        self._refresh_present()

    # ------------------------------------------------------------------ instructions
    def note_instruction(self) -> None:
        """An instruction packet for this servo arrived: feeds the Bus Watchdog."""
        if self.clock.now() > self._t:
            self.update()
        self._last_instruction_t = self.clock.now()

    def read(self, address: int, length: int) -> tuple[int, bytes]:
        """(error, data) of a READ; data is empty on error."""
        if length < 1 or address < 0 or address + length > self.spec.table_size:
            return ErrorCode.ACCESS, b""
        if self.clock.now() > self._t:
            self.update()
        if self._present_stale:
            self._refresh_present()
        if not self._indirect or address + length <= self._indirect_lo:
            return ErrorCode.NONE, bytes(self.memory[address: address + length])
        data = bytearray(self.memory[address: address + length])
        if self._indirect and address + length > self._indirect_lo:
            for i in range(length):
                target = self._indirect_target(address + i)
                if target is not None:
                    data[i] = self.memory[target] if target < self.spec.table_size else 0
        return ErrorCode.NONE, bytes(data)

    def check_write(self, address: int, data: bytes) -> int:
        """Error code a WRITE of ``data`` at ``address`` would get (0 if it would succeed)."""
        regs, error = self._registers_covering(address, len(data))
        if error:
            return error
        if len(regs) == 1:  # most writes: one register (a goal)
            reg = regs[0]
            value = reg.layout.unpack_from(data, reg.address - address)[0]
            return self._check_one(reg, value, {reg.name: value})
        values = {reg.name: reg.layout.unpack_from(data, reg.address - address)[0]
                  for reg in regs}
        for reg in regs:
            error = self._check_one(reg, values[reg.name], values)
            if error:
                return error
        return ErrorCode.NONE

    def write(self, address: int, data: bytes) -> int:
        """Apply a WRITE; returns the error code (nothing is written on error)."""
        if self.clock.now() > self._t:
            self.update()
        error = self.check_write(address, data)
        end = address + len(data)
        plan = self._write_plans.get((address, end))
        if plan is None:
            plan = self._write_plans[(address, end)] = write_plan(self, address, end)
        goal_at, homing, indirect, plain = plan
        if goal_at is not None:
            ticks = self._goal_position.layout.unpack_from(data, goal_at)[0]
            if self.on_goal is not None:
                self.on_goal(self, self.clock.now(), ticks, error == ErrorCode.NONE)
        if error:
            return error
        mem = self.memory
        if plain:  # a goal, a gain...: of `_after_write` only the Present* and plant part
            mem[address:end] = data
            self._present_stale = True
            if self.plant is not None:
                self.plant.sync(self._t, force=True)
            return ErrorCode.NONE
        before_torque = mem[self._at.torque_enable] == 1
        before_mode = mem[self._at.operating_mode]
        before_offset = self._raw("Homing Offset") if homing else None
        mem[address:end] = data
        if indirect:
            # the write reaches an Indirect Data byte
            for i, b in enumerate(data):
                target = self._indirect_target(address + i)
                if target is not None and target < self.spec.table_size:
                    mem[target] = b
        self._after_write(before_torque, before_mode, before_offset)
        return ErrorCode.NONE

    def reg_write(self, address: int, data: bytes) -> int:
        """REG_WRITE: check now, store, apply on ACTION (Registered Instruction = 1)."""
        error = self.check_write(address, data)
        if error:
            return error
        self.registered = (address, bytes(data))
        self.set("Registered Instruction", 1)
        return ErrorCode.NONE

    def action(self) -> int:
        """ACTION: apply the registered write; Instruction Error if there is none."""
        if self.registered is None:
            return ErrorCode.INSTRUCTION
        address, data = self.registered
        self.registered = None
        self.set("Registered Instruction", 0)
        return self.write(address, data)

    def reboot(self) -> None:
        """REBOOT: EEPROM kept, RAM to power-on values, hardware errors cleared, torque off."""
        self.update()
        self._reset_ram()

    def factory_reset(self, option: int) -> int:
        """FACTORY RESET with option 0xFF (all), 0x01 (all but ID), 0x02 (all but ID, baud)."""
        if option not in (0xFF, 0x01, 0x02):
            return ErrorCode.DATA_RANGE
        self.update()
        self._factory_reset_eeprom(keep_id=option in (0x01, 0x02), keep_baud=option == 0x02)
        self._reset_ram()
        return ErrorCode.NONE

    def clear_multi_turn(self) -> int:
        """CLEAR (option 0x01): Present Position back into one turn; only while stopped."""
        self.update()
        if self._moving():
            return ErrorCode.RESULT_FAIL
        self._pos = float(round(self._pos) % TICKS_PER_TURN)
        self.set("Goal Position", round(self._pos))
        self._planned_goal = None
        self._refresh_present()
        return ErrorCode.NONE

    # ------------------------------------------------------------------ from outside
    def push_to(self, ticks: float) -> None:
        """Move the horn from outside (a hand, a test) to ``ticks`` of its own position:
        Present Position then reads ``ticks`` + Homing Offset. With torque on the servo
        fights back."""
        self.update()
        self._pos = float(ticks) + self._raw("Homing Offset")
        self._vel = 0.0
        self._refresh_present()

    def raise_hardware_error(self, bits: int) -> None:
        """Latch hardware error ``bits``; shut down (torque off) as Shutdown (63) selects."""
        self.update()
        self.set("Hardware Error Status", self.hardware_error_status | (bits & 0xFF))
        if bits & self._raw("Shutdown"):
            self._torque_off()
        self._refresh_present()

    # ------------------------------------------------------------------ checks
    def _registers_covering(self, address: int, length: int) -> tuple[list[Register], int]:
        key = (address, length)  # a function of the model's table only: looked up once
        found = self._covering.get(key)
        if found is None:
            found = self._covering[key] = registers_covering(self.spec, address, length)
        return found

    def _check_one(self, reg: Register, value: int, new: dict[str, int]) -> int:
        return check_value(self, reg, value, new)

    def _indirect_target(self, address: int) -> int | None:
        pointer = self._indirect.get(address)
        if pointer is None:
            return None
        return self.memory[pointer] | (self.memory[pointer + 1] << 8)

    # ------------------------------------------------------------------ side effects
    def _after_write(self, before_torque: bool, before_mode: int, before_offset: int | None
                     ) -> None:
        offset = self._raw("Homing Offset") if before_offset is not None else None
        if offset is not None and offset != before_offset:  # (None: not written)
            # Present Position = actual position + Homing Offset: the horn stays put, the
            # number that describes it moves
            self._pos += offset - before_offset
            self.set("Goal Position", round(self._pos))
        torque_on = self.memory[self._at.torque_enable] == 1
        if torque_on and not before_torque:
            # hold where the horn is: Goal Position <- Present Position
            self.set("Goal Position", round(self._pos))
            self._planned_goal = None
            self._vel = 0.0
            self._last_instruction_t = self.clock.now()
        elif not torque_on and before_torque:
            self._torque_off()
        if self.memory[self._at.operating_mode] != before_mode:
            self.set("Goal Position", round(self._pos))
            self._planned_goal = None
        # the Present* items are rewritten before the next read; a plant still moves up to now
        self._present_stale = True
        if self.plant is not None:
            self.plant.sync(self._t, force=True)

    def _torque_off(self) -> None:
        self.memory[self._at.torque_enable] = 0
        self._vel = 0.0
        self._acc = 0.0
        self._planned_goal = None

    # ------------------------------------------------------------------ motion
    def update(self, now: float | None = None) -> None:
        """Integrate the motion model and the watchdog up to ``now`` (the clock's time)."""
        now = self.clock.now() if now is None else now
        if now <= self._t:
            return
        mem = self.memory
        if mem[self._at.torque_enable] == 1:  # `_watchdog_deadline`, inline: every packet
            read, address = self._bus_watchdog
            wd = read(mem, address)[0]
            deadline = self._last_instruction_t + wd * BUS_WATCHDOG_UNIT_S
            if wd >= 1 and deadline <= now:
                if deadline > self._t:
                    self._integrate(deadline - self._t)
                    self._t = deadline
                self._watchdog_expire()
        self._integrate(now - self._t)
        if self.external_torque_nm:
            self._check_overload(now - self._t)
        else:
            self._overloaded_s = 0.0
        self._t = now
        self._present_stale = True
        if self.plant is not None and self.plant.follows_clock:
            self.plant.sync(now)

    def _check_overload(self, dt: float) -> None:
        """An external torque above stall torque for OVERLOAD_AFTER_S latches Overload."""
        if (self.external_torque_nm and self.memory[self._at.torque_enable] == 1
                and abs(self.external_torque_nm) > self.spec.stall_torque_nm):
            self._overloaded_s += dt
            if self._overloaded_s >= OVERLOAD_AFTER_S:
                self.memory[self._at.hardware_error] |= HardwareError.OVERLOAD
                if self._raw("Shutdown") & HardwareError.OVERLOAD:
                    self._torque_off()
        else:
            self._overloaded_s = 0.0

    def _watchdog_deadline(self) -> float | None:
        if self.memory[self._at.torque_enable] != 1:
            return None
        wd = self._raw("Bus Watchdog")
        if wd < 1:
            return None
        return self._last_instruction_t + wd * BUS_WATCHDOG_UNIT_S

    def _watchdog_expire(self) -> None:
        # e-manual: the servo stops (Profile Velocity/Acceleration applied as 0), Bus
        # Watchdog becomes -1 and goals become read-only until 0 is written.
        self.set("Bus Watchdog", -1)
        self._vel = 0.0
        self._acc = 0.0
        self.set("Goal Position", round(self._pos))
        self.set("Goal Velocity", 0)
        self._planned_goal = None

    def _profile_limits(self, target: int, profile_v: int, profile_a: int
                        ) -> tuple[float, float]:
        """(max velocity pulses/s, acceleration pulses/s^2 or inf) for the move to ``target``
        with Profile Velocity ``profile_v`` and Profile Acceleration ``profile_a``."""
        vel_limit = self._raw("Velocity Limit") * PULSES_PER_S_PER_VELOCITY_UNIT
        if self.memory[self._at.drive_mode] & 0x04:  # time-based profile
            if target != self._planned_goal or self._time_based is None:
                self._time_based = time_based_limits(abs(target - self._pos), profile_v,
                                                     profile_a, vel_limit)
            return self._time_based
        vmax = vel_limit if profile_v == 0 else min(
            profile_v * PULSES_PER_S_PER_VELOCITY_UNIT, vel_limit)
        accel = math.inf if profile_a == 0 else profile_a * PULSES_PER_S2_PER_ACCEL_UNIT
        return vmax, accel

    def _integrate(self, dt: float) -> None:
        if dt <= 0:
            return
        mode = self.memory[self._at.operating_mode]
        if self.memory[self._at.torque_enable] != 1:
            self._vel = 0.0
            self._acc = 0.0
            return
        if mode in _POSITION_MODES:
            mem = self.memory
            unpack, start, (v_at, a_at, goal_at) = self._profile_read
            values = unpack(mem, start)
            profile_v, profile_a, target = values[v_at], values[a_at], values[goal_at]
            if mem[self._at.drive_mode] & 0x04:  # time-based profile
                vmax, accel = self._profile_limits(target, profile_v, profile_a)
            else:  # `_profile_limits`, inline: this runs for every servo at every packet
                read, address = self._velocity_limit
                vel_limit = read(mem, address)[0] * PULSES_PER_S_PER_VELOCITY_UNIT
                vmax = vel_limit if profile_v == 0 else min(
                    profile_v * PULSES_PER_S_PER_VELOCITY_UNIT, vel_limit)
                accel = math.inf if profile_a == 0 else profile_a * PULSES_PER_S2_PER_ACCEL_UNIT
            if target != self._planned_goal:
                self._profile_type = self._classify_profile(target, vmax, accel, profile_v)
                self._planned_goal = target
            self._pos, self._vel, self._acc = advance_to_position(
                self._pos, self._vel, float(target), vmax, accel, dt)
        elif mode == OperatingMode.VELOCITY:
            goal_v = self._raw("Goal Velocity") * PULSES_PER_S_PER_VELOCITY_UNIT
            profile_a = self._raw("Profile Acceleration")
            accel = math.inf if profile_a == 0 else profile_a * PULSES_PER_S2_PER_ACCEL_UNIT
            self._pos, self._vel, self._acc = advance_velocity(
                self._pos, self._vel, goal_v, accel, dt)
        else:  # current / PWM control are not modelled: the horn holds still
            self._vel = 0.0
            self._acc = 0.0

    def _classify_profile(self, target: int, vmax: float, accel: float, profile_v: int
                          ) -> int:
        if math.isinf(accel):
            return 0b01 if profile_v else 0b00  # rectangle / step
        distance = abs(target - self._pos)
        reaches_vmax = vmax * vmax / accel <= distance
        return 0b11 if reaches_vmax else 0b10  # trapezoid / triangle

    def _moving(self) -> bool:
        mem, at = self.memory, self._at
        if mem[at.torque_enable] != 1:
            return False
        if mem[at.operating_mode] in _POSITION_MODES:
            goal = self._goal_position.layout.unpack_from(mem, self._goal_position.address)[0]
            return abs(goal - self._pos) > 1e-6 or abs(self._vel) > 1e-6
        return abs(self._vel) > 1e-6

    # ------------------------------------------------------------------ present values
    def _refresh_present(self) -> None:
        """Write the RAM items the firmware keeps current (positions, velocity, load...)."""
        self._present_stale = False
        if self.plant is not None:
            self.plant.write_present(self)
            return
        pos = round(self._pos)
        vel_units = round(self._vel / PULSES_PER_S_PER_VELOCITY_UNIT)
        moving = self._moving()
        threshold = self._raw("Moving Threshold")
        status = 0
        settled = (self.torque_on and not moving
                   and self.memory[self._at.operating_mode] in _POSITION_MODES)
        if settled and abs(self._raw("Goal Position") - self._pos) <= _IN_POSITION_WINDOW:
            status |= 0x01
        if moving:
            status |= 0x02 | (self._profile_type << 4)
        load = self._load_fraction()
        pwm = 0.0
        if self.torque_on:
            no_load = self.spec.no_load_speed_rpm * TICKS_PER_TURN / 60.0
            pwm = max(-1.0, min(1.0, self._vel / no_load + load))
        if self.spec.has_current_sensor:
            unit = self.spec.current_unit_ma or 1.0
            load_value = round(load * self.spec.stall_current_a * 1000 / unit)
        else:
            load_value = round(max(-1.0, min(1.0, load)) * 1000)
        self._present.pack_into(
            self.memory, int(self.clock.now() * 1000) % 32768,
            1 if moving or abs(vel_units) > threshold else 0, status, round(pwm * 885),
            load_value, vel_units, pos, vel_units, pos, round(self.spec.rated_voltage_v * 10),
            round(self.temperature_c))

    def _load_fraction(self) -> float:
        """Fraction of stall torque the motor is giving: holding, accelerating, a load."""
        if not self.torque_on:
            return 0.0
        stall = self.spec.stall_torque_nm
        accel_part = 0.0
        if self._acc:
            # full profile acceleration of a loaded trunk segment: ~30 % of stall torque
            accel_part = math.copysign(min(0.3, abs(self._acc) / 20000.0 * 0.3), self._acc)
        friction = math.copysign(0.05, self._vel) if abs(self._vel) > 1e-6 else 0.0
        external = self.external_torque_nm / stall if stall else 0.0
        return max(-1.5, min(1.5, 0.01 + accel_part + friction + external))
