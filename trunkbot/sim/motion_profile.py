"""The emulated servo's motion profiles, as the e-manual describes them: pure functions.

Positions in pulses, velocities in pulses/s, accelerations in pulses/s^2 (``inf``: no
acceleration limit). ``EmulatedServo`` keeps the state and calls these once per update.
"""

from __future__ import annotations

import math


def time_based_limits(distance: float, total_ms: int, accel_ms: int, vel_limit: float
                      ) -> tuple[float, float]:
    """(velocity pulses/s, acceleration pulses/s^2 or inf) of a time-based profile (Drive Mode
    bit 2): the move of ``distance`` pulses takes Profile Velocity ms, ramps Profile
    Acceleration ms."""
    if total_ms == 0:
        return vel_limit, math.inf
    t_total = total_ms / 1000.0
    t_acc = min(accel_ms, total_ms // 2) / 1000.0
    if distance == 0:
        return vel_limit, math.inf
    v = distance / (t_total - t_acc)
    a = math.inf if t_acc == 0 else v / t_acc
    return min(v, vel_limit), a


def advance_velocity(pos: float, vel: float, goal_v: float, accel: float, dt: float
                     ) -> tuple[float, float, float]:
    """Velocity control for ``dt`` s: ramp to ``goal_v`` at ``accel`` -> (pos, vel, acc)."""
    dv = goal_v - vel
    if math.isinf(accel) or abs(dv) <= accel * dt:
        t_ramp = 0.0 if math.isinf(accel) else abs(dv) / accel
        a = 0.0 if t_ramp == 0 else math.copysign(accel, dv)
        pos += vel * t_ramp + 0.5 * a * t_ramp * t_ramp
        vel = goal_v
        pos += goal_v * (dt - t_ramp)
        acc = a if t_ramp >= dt else 0.0
    else:
        a = math.copysign(accel, dv)
        pos += vel * dt + 0.5 * a * dt * dt
        vel += a * dt
        acc = a
    return pos, vel, acc


def advance_to_position(pos: float, vel: float, target: float, vmax: float, accel: float,
                        dt: float) -> tuple[float, float, float]:
    """Time-optimal motion to ``target`` under ``vmax``/``accel`` for ``dt`` s, closed form per
    phase -> (pos, vel, acc)."""
    p, v, t = pos, vel, dt
    last_a = 0.0
    for _ in range(32):
        if t <= 0:
            break
        d = target - p
        if abs(d) < 1e-9 and abs(v) < 1e-9:
            p, v, last_a = target, 0.0, 0.0  # at rest on the goal
            break
        s = math.copysign(1.0, d) if d != 0 else -math.copysign(1.0, v)
        x, u = abs(d), v * s  # distance left, velocity toward the target
        if math.isinf(accel):
            if vmax <= 0:
                v = 0.0
                break
            t_go = x / vmax
            if t_go <= t:
                p, v = target, 0.0
                t -= t_go
                break
            p += s * vmax * t
            v = s * vmax
            break
        if u < 0:  # moving away: brake, then come back
            phase, a = -u / accel, s * accel
        elif u > vmax * (1 + 1e-9):  # faster than allowed (profile lowered): brake to it
            phase, a = (u - vmax) / accel, -s * accel
        elif u * u / (2 * accel) >= x * (1 - 1e-9):  # braking point reached
            if x <= 1e-9:
                p, v = target, 0.0
                continue
            need = u * u / (2 * x)  # the deceleration that stops exactly on the goal
            phase = 2 * x / u
            if phase <= t:
                p, v = target, 0.0
                last_a = -s * need
                t -= phase
                continue
            a = -s * need
            phase = t
        elif u < vmax * (1 - 1e-9):  # accelerate, up to vmax or to the triangle's peak
            peak = math.sqrt(accel * x + u * u / 2)
            phase, a = (min(peak, vmax) - u) / accel, s * accel
        else:  # cruise at vmax until the braking point
            phase, a = (x - u * u / (2 * accel)) / vmax, 0.0
        step = min(t, max(phase, 0.0))
        p += v * step + 0.5 * a * step * step
        v += a * step
        last_a = a
        t -= step
        if step == 0.0 and phase <= 0:
            # numerical corner: snap the velocity onto the phase boundary and go on
            v = s * min(max(u, 0.0), vmax)
    return p, v, last_a
