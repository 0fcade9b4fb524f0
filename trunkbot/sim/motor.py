"""The X-series actuator as a voltage-controlled DC motor behind a gearbox (BAM's model).

Duclusaud et al. 2024, "Better Actuator Models" (arXiv 2410.08650), model a Dynamixel as:

- the firmware's position loop: error (pulses) × gain -> PWM, clipped at the PWM limit;
  X-series gains are ``KPP = P/128``, ``KPI = I/65536``, ``KDP = D/16`` (e-manual, "Position
  Control Mode"), PWM in units of 0.113 % (885 = 100 % duty). BAM's fitted ``error_gain`` for the
  XC330 (0.005755 duty per rad per unit of P) is exactly 4096/2π / 128 / 885;
- the feedforward terms: ``KFF1st = FF1/4`` times the profile's velocity and ``KFF2nd = FF2/4``
  times its acceleration, added to the PWM (e-manual, "Feedforward 1st/2nd Gains"; the
  e-manual's constants include the sampling time: here, as for the D term, derivatives are per
  millisecond, pulses/ms and pulses/ms², so FF1 ≈ 885·4/(no-load speed in pulses/ms) cancels
  the back-EMF a move at that speed meets);
- the motor: ``τ = (kt/R)·V·duty − (kt²/R)·ω`` at the output shaft (gear ratio folded in);
- friction beyond Coulomb–viscous: a Stribeck static part and a part that grows with the load
  the gearbox transmits (BAM's "M6" family), plus the rotor's reflected inertia (armature).

kt/R and kt²/R come from the shared servo data (`trunkbot.hardware.control_table`): stall torque
at the rated voltage and no-load speed, i.e. the straight torque-speed line of the datasheet.
The friction and armature figures are estimates of the order BAM and MuJoCo Menagerie's
``dynamixel_2r`` fit for MX/X servos (armature 0.001–0.005 kg·m², Coulomb ~0.1 N·m on an
MX-106); no trunkbot servo has been identified on a test bench yet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from trunkbot.hardware.control_table import TICKS_PER_TURN, model

PWM_FULL = 885  # PWM register units for 100 % duty
_any = np.logical_or.reduce  # ndarray.any without its Python wrapper (runs at every step)
PULSES_PER_RAD = TICKS_PER_TURN / (2.0 * math.pi)


def feedforward_pwm(ff1: np.ndarray, ff2: np.ndarray, velocity_pulses_s: np.ndarray,
                    accel_pulses_s2: np.ndarray) -> np.ndarray:
    """The feedforward part of the firmware's PWM (register units): Feedforward 1st Gain on
    the profile's velocity, 2nd on its acceleration, with time in ms (as the D term)."""
    return ff1 / 4.0 * velocity_pulses_s / 1e3 + ff2 / 4.0 * accel_pulses_s2 / 1e6


@dataclass(frozen=True)
class MotorParams:
    """One model's actuator figures at the output shaft (SI)."""

    name: str
    stall_torque_nm: float  # at rated_voltage_v
    stall_current_a: float
    rated_voltage_v: float
    no_load_speed_rad_s: float
    armature_kgm2: float  # reflected rotor inertia
    coulomb_nm: float  # kinetic friction
    static_nm: float  # extra friction at rest (Stribeck), decays above stribeck_rad_s
    stribeck_rad_s: float
    load_friction: float  # friction grows by this fraction of the transmitted torque
    viscous_nms: float  # gear viscous friction (back-EMF braking comes on top)

    @property
    def torque_per_volt(self) -> float:
        """kt/R, N·m per volt applied."""
        return self.stall_torque_nm / self.rated_voltage_v

    @property
    def emf_damping_nms(self) -> float:
        """kt²/R, N·m per rad/s: the back-EMF braking of a driven motor."""
        return self.stall_torque_nm / self.no_load_speed_rad_s

    @property
    def torque_constant_nm_a(self) -> float:
        return self.stall_torque_nm / self.stall_current_a

    def friction_nm(self, speed_rad_s: float, motor_torque_nm: float) -> float:
        """The friction torque's magnitude at this speed and transmitted torque."""
        stribeck = self.static_nm * math.exp(-(speed_rad_s / self.stribeck_rad_s) ** 2)
        return self.coulomb_nm + stribeck + self.load_friction * abs(motor_torque_nm)


# (armature, coulomb, static, load friction, viscous) as fractions/figures per gearbox size;
# the X430s have a 258:1 (XL430) or 353:1 (XM430-W350) metal/plastic train, the X330s 288:1.
_FRICTION = {
    "XM430-W350": (0.0040, 0.030, 0.020, 0.08, 0.010),
    "XM430-W210": (0.0025, 0.025, 0.015, 0.08, 0.008),
    "XL430-W250": (0.0020, 0.020, 0.015, 0.10, 0.008),
    "XL330-M288": (0.0006, 0.008, 0.006, 0.10, 0.003),
    "XC330-M288": (0.0008, 0.010, 0.008, 0.10, 0.004),
}
_DEFAULT_FRICTION = (0.0020, 0.020, 0.015, 0.10, 0.008)


def motor_params(model_name: str) -> MotorParams:
    """The actuator figures of ``model_name`` (KeyError for a model the control table lacks)."""
    spec = model(model_name)
    arm, coulomb, static, load, viscous = _FRICTION.get(model_name, _DEFAULT_FRICTION)
    return MotorParams(
        name=model_name, stall_torque_nm=spec.stall_torque_nm,
        stall_current_a=spec.stall_current_a, rated_voltage_v=spec.rated_voltage_v,
        no_load_speed_rad_s=spec.no_load_speed_rpm * 2.0 * math.pi / 60.0,
        armature_kgm2=arm, coulomb_nm=coulomb, static_nm=static, stribeck_rad_s=0.05,
        load_friction=load, viscous_nms=viscous)


def loop_gains(p_gain: np.ndarray, i_gain: np.ndarray, d_gain: np.ndarray,
               pwm_limit: np.ndarray, goal_pwm: np.ndarray) -> tuple[np.ndarray, ...]:
    """The position loop's constants for S servos from their registers ((S,) each): KPP, KPI,
    KDP (the e-manual's P/128, I/65536, D/16), and the output limit min(PWM Limit,
    |Goal PWM|) with its negative."""
    limit = np.minimum(pwm_limit, np.abs(goal_pwm))
    return p_gain / 128.0, i_gain / 65536.0, d_gain / 16.0, limit, -limit


def position_loop(error: np.ndarray, last_error: np.ndarray, integral: np.ndarray,
                  gains: tuple[np.ndarray, ...], ff: np.ndarray, ms_per_sample: float,
                  on: np.ndarray | None = None, current_mode: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One sample of the X-series position loop for S servos at once (the e-manual's block
    diagram, "Position Control Mode"; every argument (S,) unless said): ``error`` = profile −
    present and ``last_error`` in pulses, ``integral`` Σe in pulse·ms (updated in place),
    ``gains`` from `loop_gains`, ``ff`` the feedforward PWM (`feedforward_pwm`), ``on`` the
    servos driven (None: all), ``current_mode`` the servos whose output is a current command
    (their windup is the current loop's; None: none).

    PWM = KPP·e + KPI·Σe + KDP·Δe + ff; saturated where |PWM| ≥ the limit; anti-windup (the
    diagram's Ka): a saturated output does not integrate further in the direction that
    saturates it; duty = PWM clipped at ±limit / 885 (0 where not driven).
    Returns (PWM, duty, saturated). One numpy call per quantity: this runs at every step."""
    kpp, kpi, kdp, limit, lower = gains
    integral += error * ms_per_sample
    pwm = kpp * error + kpi * integral + kdp * (error - last_error) / ms_per_sample + ff
    sat = np.abs(pwm) >= limit
    if on is not None:
        sat &= on
    if _any(sat):
        wind = sat & (np.sign(error) == np.sign(pwm))
        if current_mode is not None:
            wind &= ~current_mode
        integral[wind] -= error[wind] * ms_per_sample
    duty = np.minimum(np.maximum(pwm, lower), limit) / PWM_FULL
    if on is not None:
        duty = np.where(on, duty, 0.0)
    return pwm, duty, sat
