"""Bringing a chain up: verify it, write the config's settings, turn torque on without a jump.

``SetupBus`` adds to ``CommissioningBus`` the bring-up every motion command runs::

    bus.verify_chain()        # every configured id answers with its model; Fast Sync Read?
    bus.configure()           # return delay, mode, limits (torque off only if needed), profile
    present = bus.torque_on_safely()   # goal := present, then torque on: nothing jumps
"""

from __future__ import annotations

import contextlib

import numpy as np

from trunkbot.errors import BusError
from trunkbot.hardware import control_table as ct
from trunkbot.hardware.commissioning import CommissioningBus
from trunkbot.hardware.faults import decode_hardware_error, hardware_error_advice
from trunkbot.hardware.readings import ChainReport
from trunkbot.schema.trunk import GAIN_REGISTERS

# What configure() keeps in the EEPROM; the rest it sets in RAM at every start.
EEPROM_SETTINGS = ("Return Delay Time", "Drive Mode", "Homing Offset", "Operating Mode",
                   "Min Position Limit", "Max Position Limit")
POSITION_CONTROL = int(ct.OperatingMode.POSITION)


class SetupBus(CommissioningBus):
    """A ``CommissioningBus`` that can configure its chain and hold it safely."""

    def verify_chain(self) -> ChainReport:
        """Every configured id answers with its configured model, or one BusError listing
        every missing or wrong servo. Decides Fast Sync Read from the firmware versions."""
        report = self.survey()
        if not report.found:
            raise BusError(
                f"no servo answered on {self.port_name} at {self.baud} baud; check power and "
                f"wiring", next_command=self.next_command("scan", "--all-bauds",
                                                          "or find the servos with"))
        if not report.ok:
            raise BusError(f"{self.port_name}: the chain differs from the config: "
                           f"{'; '.join(report.problems)}; fix the wiring or ids",
                           next_command=self.next_command(lead="and see all with"))
        self.fast_sync_read = report.fast_sync_read
        if not report.fast_sync_read:
            old = sorted(f"{self.label(i)} v{s.firmware}" for i, s in report.found.items()
                         if not self._specs[i].supports_fast_read(s.firmware or 0))
            self.warnings.append(f"firmware without Fast Sync Read ({', '.join(old[:3])}"
                                 f"{' ...' if len(old) > 3 else ''}): using Sync Read; update "
                                 f"the firmware with Dynamixel Wizard for a faster loop")
        budget = self.budget()
        self.stats.bytes_per_cycle = budget.bytes_per_cycle
        too_fast = budget.warning(self.rate_hz) if self.rate_hz else None
        if too_fast:
            self.warnings.append(too_fast)
        return report

    def configured_values(self, k: int) -> dict[str, int]:
        """The registers configure() sets on servo ``k`` (position in ``servos``)."""
        lo, hi = (int(v) for v in self.limits_ticks[k])
        return {
            "Return Delay Time": self.return_delay_us // 2,
            "Operating Mode": POSITION_CONTROL,
            # Direction and offset live in the config: the servo must not reverse or shift
            # its own positions (Drive Mode bit 0, Homing Offset); bit 2 = 0 keeps the
            # velocity-based profile that profile_velocity/acceleration are given in.
            "Drive Mode": 0,
            "Homing Offset": 0,
            "Min Position Limit": lo,
            "Max Position Limit": hi,
            "Profile Acceleration": self.profile_acceleration,
            "Profile Velocity": self.profile_velocity,
            "Bus Watchdog": self.watchdog_ms // 20,
            # the config's position-loop gains (RAM): the firmware's own where it sets none
            **dict(self.servos[k].gains),
        }

    def gain_differences(self, ids: set[int] | None = None) -> list[tuple[int, str, int, int]]:
        """(id, register, value, configured) for every configured gain the servo (of ``ids``,
        default all) does not hold: RAM, so a servo powered up since the last bring-up has
        its factory gains."""
        out = []
        for spec in self.servos:
            if ids is not None and spec.id not in ids:
                continue
            for name, want in spec.gains:
                have = self.read_register(spec.id, name)
                if have != want:
                    out.append((spec.id, name, have, want))
        return out

    def torque_off(self) -> None:
        """Torque off on every servo (each write acknowledged)."""
        for sid in self._id_list:
            self.write_register(sid, "Torque Enable", 0)
        self._torque_enabled = False

    def _latched_error(self, sid: int) -> str:
        """"servo 9 (joint 4 head): Overload Error latched; <advice>; then power-cycle it":
        what a person needs when a latched error refuses torque (the error carries how to
        clear it with ``check --reboot``)."""
        clear = "then power-cycle it"
        try:
            bits = self.read_register(sid, "Hardware Error Status", tries=1)
        except BusError:
            return f"{self.label(sid)}: a hardware error is latched; {clear}"
        names = ", ".join(decode_hardware_error(bits)) or "a hardware error"
        return f"{self.label(sid)}: {names} latched; {hardware_error_advice(bits)}; {clear}"

    def use_config_frame(self) -> list[str]:
        """Torque off, then Drive Mode and Homing Offset 0 wherever they are not: Present
        Position is then the horn's own position, the frame the config's offsets and
        directions are in (what configure() also sets). Before calibrate and record read
        positions: a Homing Offset left by Dynamixel Wizard would otherwise end up in the
        calibration or the recording. Returns a note per servo that was changed."""
        self.torque_off()
        notes = []
        for sid in self._id_list:
            was = {name: self.read_register(sid, name) for name in ("Drive Mode",
                                                                    "Homing Offset")}
            changed = {name: v for name, v in was.items() if v != 0}
            for name in changed:
                self.write_register(sid, name, 0)
            if changed:
                what = " and ".join(f"{name} {v}" for name, v in changed.items())
                notes.append(f"{self.label(sid)}: had {what}, now 0 (trunkbot keeps each "
                             f"servo's offset and direction in the config)")
        return notes

    def configure(self, release_torque: bool = False) -> int:
        """Write what the config says; returns how many EEPROM writes it did.

        EEPROM (only where the value differs): Return Delay Time, Drive Mode and Homing
        Offset (0), Operating Mode (position control), Min/Max Position Limit.
        RAM: Profile Acceleration/Velocity, Bus Watchdog, and the config's position-loop
        gains (Position P/I/D Gain, Feedforward 1st/2nd Gain; docs/configuration.md).

        The EEPROM is locked while torque is on, but a chain whose servos hold torque is
        holding a pose (a trunk left holding by the last run): it is never let go unless
        ``release_torque``. Where every EEPROM value already matches, nothing needs torque
        off and the chain keeps holding; where one differs, BusError names it and torque
        stays on.
        """
        holding = [sid for sid, on in zip(self._id_list, self._torque_states(), strict=True)
                   if on]
        pending = self._eeprom_differences() if holding else []
        if holding and pending and not release_torque:
            sid, name, have, want = pending[0]
            more = f" (and {len(pending) - 1} more)" if len(pending) > 1 else ""
            raise BusError(f"{self.label(sid)}: holds the trunk (torque on) and its {name} is "
                           f"{have}, the config says {want}{more}: writing it needs torque "
                           f"off, which would drop the trunk; support the trunk, then run "
                           f"again with --release-torque")
        if pending or not holding:
            self.torque_off()  # no-one holds, or we were asked to let go
        eeprom_writes = 0
        for k, sid in enumerate(self._id_list):
            values = self.configured_values(k)
            for name in ("Return Delay Time", "Drive Mode", "Homing Offset", "Operating Mode"):
                eeprom_writes += self._ensure_register(sid, name, values[name])
            eeprom_writes += self._set_position_limits(sid, values["Min Position Limit"],
                                                       values["Max Position Limit"])
            self._configure_ram(sid, values)
        return eeprom_writes

    def _torque_states(self) -> list[int]:
        """Torque Enable of every servo (servo order), one group read."""
        return [int(v) for v in self._read_group(self._g_torque, "Torque Enable")]

    def _eeprom_differences(self) -> list[tuple[int, str, int, int]]:
        """(id, register, value, configured) for every EEPROM setting that differs."""
        out = []
        for k, sid in enumerate(self._id_list):
            values = self.configured_values(k)
            for name in EEPROM_SETTINGS:
                have = self.read_register(sid, name)
                if have != values[name]:
                    out.append((sid, name, have, values[name]))
        return out

    def _set_position_limits(self, sid: int, lo: int, hi: int) -> int:
        cur_lo = self.read_register(sid, "Min Position Limit")
        cur_hi = self.read_register(sid, "Max Position Limit")
        order = [("Min Position Limit", lo, cur_lo), ("Max Position Limit", hi, cur_hi)]
        if lo > cur_hi:  # raise the max first, so min <= max holds after every write
            order.reverse()
        writes = 0
        for name, want, have in order:
            if want != have:
                self.write_register(sid, name, want)
                writes += 1
        return writes

    def _configure_ram(self, sid: int, values: dict[str, int]) -> None:
        self.write_register(sid, "Profile Acceleration", values["Profile Acceleration"])
        self.write_register(sid, "Profile Velocity", values["Profile Velocity"])
        # 0 first: it clears an expired watchdog (-1), which otherwise refuses every goal.
        self.write_register(sid, "Bus Watchdog", 0)
        if values["Bus Watchdog"]:
            self.write_register(sid, "Bus Watchdog", values["Bus Watchdog"])
        # RAM, writable with torque on: a holding chain takes its new gains without a jump
        for name in GAIN_REGISTERS.values():
            if name in values:
                self.write_register(sid, name, values[name])

    def torque_on_safely(self) -> np.ndarray:
        """Make each present position the goal, then enable torque: nothing jumps.

        Refuses (BusError naming the servos) when a servo sits outside its position limits,
        since holding there is impossible and going to the limit would be a jump.
        Returns the present positions ``(2N,)`` that became the goals.
        """
        present = self.read_present()
        lo, hi = self.limits_ticks[:, 0], self.limits_ticks[:, 1]
        outside = np.flatnonzero((present < lo) | (present > hi))
        if outside.size:
            where = ", ".join(f"{self.label(self._id_list[k])} at {present[k]} "
                              f"(limits {lo[k]}..{hi[k]})" for k in outside[:4])
            raise BusError(f"cannot hold the trunk where it is: {where}; move it by hand "
                           f"into range (torque is off) and try again")
        self.write_goals(present)
        goals = self._read_group(self._g_goal, "Goal Position")
        if not np.array_equal(goals, present):
            k = int(np.flatnonzero(goals != present)[0])
            raise BusError(f"{self.label(self._id_list[k])}: Goal Position reads {goals[k]} "
                           f"after writing {present[k]}; torque stays off",
                           next_command=self.next_command(lead="check the chain with"))
        # Every servo at once, in one Sync Write: the trunk is never held in part, and every
        # Bus Watchdog starts together (one write per servo took 40 replies' time, long
        # enough at a 16 ms latency timer for the first servos' watchdogs to expire).
        try:
            self._sync_write_byte("Torque Enable", 1)
            enabled = self._read_group(self._g_torque, "Torque Enable")
        except BaseException:  # Ctrl-C included: all or nothing
            with contextlib.suppress(BusError):
                self._sync_write_byte("Torque Enable", 0)
            raise
        refused = [sid for sid, on in zip(self._id_list, enabled, strict=True) if on != 1]
        if refused:
            # all or nothing: a trunk held by some servos and limp in others is worse
            self._sync_write_byte("Torque Enable", 0)
            more = f" (also: {', '.join(self.label(i) for i in refused[1:4])})" \
                if len(refused) > 1 else ""
            raise BusError(f"{self.label(refused[0])}: torque on was refused; torque is off "
                           f"again on every servo ({self._latched_error(refused[0])}){more}",
                           next_command=self.next_command(flags="--reboot",
                                                          lead="or clear it with"))
        self._torque_enabled = True
        return present

