"""The physics emulator's firmware model, one numpy expression for every servo at once, against
the X-series rules written out per servo from the e-manual ("Position Control Mode": the
position loop's block diagram, "Position PID Gain", "Feedforward 1st/2nd Gains", "PWM
Limit", "Goal PWM"): replacing one by the other changes nothing.

The expected values are the e-manual's formulas evaluated servo by servo in plain Python
floats, on register values drawn over their whole ranges, never the code's own output.
"""

from __future__ import annotations

import random

import numpy as np
import pytest

from trunkbot.sim.motor import PWM_FULL, feedforward_pwm, loop_gains, position_loop

S = 41  # the shipped trunk's servos and its gripper
MS = 4.0  # one physics step (4 ms), in the loop's milliseconds


def sign(x: float) -> int:
    return (x > 0) - (x < 0)


def e_manual_servo(e: float, e_prev: float, sum_e: float, p: int, i: int, d: int,
                   pwm_limit: int, goal_pwm: int, ff1: int, ff2: int, v_ms: float, a_ms2: float,
                   driven: bool, current_mode: bool) -> tuple[float, float, float, bool]:
    """One servo, one sample: (PWM, duty, Σe after it, saturated), from the e-manual.

    KPP = P/128, KPI = I/65536, KDP = D/16, KFF1st = FF1/4, KFF2nd = FF2/4, with time in
    milliseconds (Δe, the profile's velocity v and acceleration a per ms). The output is
    limited by PWM Limit and by Goal PWM; 885 is 100 % duty. Anti-windup: while the output
    is at its limit, the integrator does not grow in the direction that holds it there (a
    current-mode servo's output is a current command, clipped by its own current loop)."""
    sum_e += e * MS
    pwm = (p / 128 * e + i / 65536 * sum_e + d / 16 * (e - e_prev) / MS
           + ff1 / 4 * v_ms + ff2 / 4 * a_ms2)
    limit = min(pwm_limit, abs(goal_pwm))
    saturated = driven and abs(pwm) >= limit
    if saturated and not current_mode and sign(e) == sign(pwm):
        sum_e -= e * MS
    duty = max(-limit, min(limit, pwm)) / 885 if driven else 0.0
    return pwm, duty, sum_e, saturated


@pytest.mark.parametrize("seed", range(20))
def test_the_vectorised_position_loop_is_the_e_manual_servo_by_servo(seed):
    rng = random.Random(seed)
    p = [rng.randint(0, 16383) for _ in range(S)]  # Position P Gain 0..16383
    i = [rng.choice([0, rng.randint(0, 16383)]) for _ in range(S)]
    d = [rng.choice([0, rng.randint(0, 16383)]) for _ in range(S)]
    pwm_limit = [rng.randint(0, 885) for _ in range(S)]
    goal_pwm = [rng.randint(-lim, lim) for lim in pwm_limit]
    ff1 = [rng.randint(0, 16383) for _ in range(S)]
    ff2 = [rng.randint(0, 16383) for _ in range(S)]
    v = [rng.uniform(-3000, 3000) for _ in range(S)]  # the profile's velocity, pulses/s
    a = [rng.uniform(-1e5, 1e5) for _ in range(S)]  # its acceleration, pulses/s²
    e = [rng.choice([0.0, rng.uniform(-400, 400)]) for _ in range(S)]
    e_prev = [x + rng.uniform(-20, 20) for x in e]
    sum_e = [rng.uniform(-2e5, 2e5) for _ in range(S)]
    driven = [rng.random() < 0.85 for _ in range(S)]
    current = [rng.random() < 0.1 for _ in range(S)]
    for k in range(3):  # PWM exactly at the limit: at its limit, so saturated
        p[k], i[k], d[k], ff1[k], ff2[k], driven[k], current[k] = 128, 0, 0, 0, 0, True, False
        e[k] = e_prev[k] = float(min(pwm_limit[k], abs(goal_pwm[k])) * (-1) ** k)

    arr = np.array
    gains = loop_gains(arr(p, float), arr(i, float), arr(d, float), arr(pwm_limit, float),
                       arr(goal_pwm, float))
    ff = feedforward_pwm(arr(ff1, float), arr(ff2, float), arr(v), arr(a))
    integral = arr(sum_e)
    pwm, duty, sat = position_loop(arr(e), arr(e_prev), integral, gains, ff, MS,
                                   on=arr(driven), current_mode=arr(current))

    for k in range(S):
        want_pwm, want_duty, want_sum, want_sat = e_manual_servo(
            e[k], e_prev[k], sum_e[k], p[k], i[k], d[k], pwm_limit[k], goal_pwm[k], ff1[k],
            ff2[k], v[k] / 1e3, a[k] / 1e6, driven[k], current[k])
        assert pwm[k] == pytest.approx(want_pwm, rel=1e-12, abs=1e-9), k
        assert duty[k] == pytest.approx(want_duty, rel=1e-12, abs=1e-12), k
        assert integral[k] == pytest.approx(want_sum, rel=1e-12, abs=1e-9), k
        assert bool(sat[k]) == want_sat, k
    assert np.all(np.abs(duty) <= 1.0)  # never beyond 100 % of the supply
    assert PWM_FULL == 885


def test_all_driven_is_the_same_as_every_servo_marked_driven():
    rng = np.random.default_rng(3)
    regs = [rng.integers(0, 2000, S).astype(float) for _ in range(3)]
    limit = rng.integers(100, 885, S).astype(float)
    gains = loop_gains(*regs, limit, limit)
    e, e_prev = rng.uniform(-300, 300, S), rng.uniform(-300, 300, S)
    i1, i2 = np.full(S, 5e4), np.full(S, 5e4)
    ff = rng.uniform(-100, 100, S)
    a = position_loop(e, e_prev, i1, gains, ff, MS)
    b = position_loop(e, e_prev, i2, gains, ff, MS, on=np.ones(S, bool),
                      current_mode=np.zeros(S, bool))
    for x, y in zip(a, b, strict=True):
        assert np.array_equal(x, y)
    assert np.array_equal(i1, i2)
