"""Health and the hardware-error policy: what each servo reports, and what a latched error does.

``HealthBus`` adds to ``SetupBus`` the health reads of the control loop and the policy of
``bus.on_hardware_error``: ``stop`` (raise ServoFault naming the servo) or ``reboot`` (reboot
the servo, resync it with the chain, warn).
"""

from __future__ import annotations

import time

import numpy as np

from trunkbot.errors import BusError
from trunkbot.hardware import control_table as ct
from trunkbot.hardware.faults import (
    ALERT_BIT,
    ServoFault,
    decode_hardware_error,
    hardware_error_advice,
)
from trunkbot.hardware.readings import HealthReading
from trunkbot.hardware.setup import SetupBus
from trunkbot.hardware.transport import NoReply

REBOOT_WAIT_S = 2.0  # how long a rebooted servo may take to answer again


class HealthBus(SetupBus):
    """A ``SetupBus`` that reads its servos' health and applies the hardware-error policy."""

    def read_health(self, handle: bool = True, diagnose: bool = True) -> list[HealthReading]:
        """Hardware Error Status, temperature, input voltage and current/load of every servo.

        With ``handle`` the hardware-error policy runs: ``stop`` raises ServoFault naming the
        servo and the error; ``reboot`` reboots the servo and resyncs it (goal := present,
        torque back on if it was), at most ``max_reboots`` times per servo. A resynced servo's
        reading has ``rebooted=True``: its present position may have moved while it was
        limp, so the caller should take the next goals from there.
        """
        errors = self._read_group(self._g_error, "Hardware Error Status", diagnose)
        load = self._read_group(self._g_load, "Present Current/Load", diagnose)
        volt_temp = self._read_group(self._g_volt_temp, "Present Input Voltage/Temperature",
                                     diagnose)
        self._health_cache = {"load": load, "volt_temp": volt_temp}
        readings = self._health_readings(errors, load, volt_temp)
        if handle:
            readings = self._apply_fault_policy(readings)
        return readings

    # Hardware Error Status every other step; current/load and voltage/temperature in turn.
    _HEALTH_STEPS = ("error", "load", "error", "volt_temp")

    def read_health_step(self, handle: bool = True, diagnose: bool = True
                         ) -> list[HealthReading] | None:
        """One slice of `read_health` for the control loop: one group read per call.

        A whole `read_health` of 40 servos costs about as much wire time as a control cycle
        (three group reads), so a loop that did it in one cycle would miss that deadline.
        Here each call reads one register group: Hardware Error Status every other call (the
        fault policy runs on it), the others in turn. Returns the readings, with the latest
        values of the other registers, after each error read; None otherwise.
        """
        step = self._HEALTH_STEPS[self._health_step % len(self._HEALTH_STEPS)]
        self._health_step += 1
        cache = self._health_cache
        if cache is None:
            self.read_health(handle, diagnose)  # the first call fills every register once
            return None
        if step == "load":
            cache["load"] = self._read_group(self._g_load, "Present Current/Load", diagnose)
            return None
        if step == "volt_temp":
            cache["volt_temp"] = self._read_group(self._g_volt_temp,
                                                  "Present Input Voltage/Temperature", diagnose)
            return None
        errors = self._read_group(self._g_error, "Hardware Error Status", diagnose)
        readings = self._health_readings(errors, cache["load"], cache["volt_temp"])
        if handle:
            readings = self._apply_fault_policy(readings)
        return readings

    def _health_readings(self, errors: np.ndarray, load: np.ndarray, volt_temp: np.ndarray
                         ) -> list[HealthReading]:
        readings = []
        for k, spec in enumerate(self.servos):
            model = self._specs[spec.id]
            bits = int(errors[k]) & 0xFF
            row = bytes(volt_temp[k])
            voltage = int.from_bytes(row[0:2], "little") * ct.VOLTAGE_UNIT_V
            temperature = float(row[2])
            raw_load = int(load[k])
            current = load_pct = None
            if model.current_unit_ma is not None:
                current = raw_load * model.current_unit_ma / 1000.0
            else:
                load_pct = raw_load * 0.1  # Present Load: 0.1 % of maximum torque
            readings.append(HealthReading(
                id=spec.id, joint=spec.joint, role=spec.role, hardware_error=bits,
                errors=tuple(decode_hardware_error(bits)), temperature_c=temperature,
                voltage_v=round(voltage, 3), current_a=current, load_pct=load_pct))
        return readings

    def _fault_message(self, r: HealthReading, tail: str) -> str:
        torque = "its torque is off" if r.hardware_error & self._shutdown_bits(r.id) else \
            "it still holds"
        return (f"{self.label(r.id)}: {', '.join(r.errors)} latched, {torque}; "
                f"{hardware_error_advice(r.hardware_error)}; {tail}")

    def _shutdown_bits(self, sid: int) -> int:
        try:
            return self.read_register(sid, "Shutdown", tries=1)
        except BusError:
            return 0

    def _apply_fault_policy(self, readings: list[HealthReading]) -> list[HealthReading]:
        faulted = [r for r in readings if not r.ok]
        if not faulted:
            return readings
        if self.on_hardware_error == "stop":
            r = faulted[0]
            others = f" (also: {', '.join(self.label(f.id) for f in faulted[1:])})" \
                if len(faulted) > 1 else ""
            raise ServoFault(self._fault_message(
                r, f"then power-cycle it (or set bus.on_hardware_error: reboot){others}"),
                r.id, self.label(r.id), r.hardware_error,
                next_command=self.next_command(flags="--reboot", lead="or clear it with"))
        out = {r.id: r for r in readings}
        for r in faulted:
            count = self._reboot_count.get(r.id, 0)
            if count >= self.max_reboots:
                raise ServoFault(self._fault_message(
                    r, f"it came back {count} times after a reboot; remove the cause, then "
                       f"power-cycle it"), r.id, self.label(r.id), r.hardware_error)
            self.reboot(r.id)
            # a recovered fault is still news: an overheating or shocked servo wants a look
            self.warnings.append(
                f"{self.label(r.id)}: {', '.join(r.errors)} latched; rebooted and resynced it "
                f"(reboot {count + 1} of at most {self.max_reboots}, bus.on_hardware_error: "
                f"reboot); {hardware_error_advice(r.hardware_error)}")
            out[r.id] = HealthReading(**{**r.__dict__, "rebooted": True})
        return [out[r.id] for r in readings]

    def resync_limp(self) -> list[int]:
        """After a loss, servos that came back without torque (unplugged and replugged: a
        power cycle) are configured again and hold where they are (goal := present, then
        torque on). Returns their ids; [] when the chain is not meant to hold torque."""
        if not self._torque_enabled:
            return []
        states = self._read_group(self._g_torque, "Torque Enable", diagnose=False)
        limp = [sid for sid, on in zip(self._id_list, states, strict=True) if on != 1]
        for sid in limp:
            k = self._id_list.index(sid)
            self._configure_ram(sid, self.configured_values(k))
            present = self.read_register(sid, "Present Position")
            lo, hi = (int(v) for v in self.limits_ticks[k])
            if not lo <= present <= hi:  # holding there is impossible, going back a jump
                raise ServoFault(f"{self.label(sid)}: came back at {present}, outside its "
                                 f"limits {lo}..{hi}; its torque stays off", sid,
                                 self.label(sid))
            self.write_register(sid, "Goal Position", present)
            self.write_register(sid, "Torque Enable", 1)
            self.warnings.append(f"{self.label(sid)}: came back without torque (unplugged?); "
                                 f"it holds again where it was")
        return limp

    def reboot(self, sid: int) -> None:
        """Reboot one servo (clears its hardware error) and resync it with the chain:
        RAM settings again and, if torque was on, goal := present before torque on."""
        k = self._id_list.index(sid)
        what = "REBOOT"
        try:
            _, error = self.link.transact(what, lambda: self.link.reboot(sid))
        except NoReply as exc:
            raise self._silent(sid, what, exc.result) from None
        # the reply's alert bit is the error being cleared: only the error number counts
        self._check_status(sid, error & ~ALERT_BIT, what)
        self._reboot_count[sid] = self._reboot_count.get(sid, 0) + 1
        self.stats.reboots += 1
        deadline = time.monotonic() + REBOOT_WAIT_S
        while self.ping(sid, tries=1) is None:
            if time.monotonic() > deadline:
                raise ServoFault(f"{self.label(sid)}: does not answer after REBOOT; "
                                 f"power-cycle it", sid, self.label(sid))
            time.sleep(0.01)
        self.alerts.discard(sid)
        self._configure_ram(sid, self.configured_values(k))
        if self._torque_enabled:
            present = self.read_register(sid, "Present Position")
            lo, hi = (int(v) for v in self.limits_ticks[k])
            if not lo <= present <= hi:  # holding there is impossible, going back a jump
                raise ServoFault(f"{self.label(sid)}: rebooted, but it sits at {present}, "
                                 f"outside its limits {lo}..{hi}; its torque stays off",
                                 sid, self.label(sid))
            self.write_register(sid, "Goal Position", present)
            self.write_register(sid, "Torque Enable", 1)

