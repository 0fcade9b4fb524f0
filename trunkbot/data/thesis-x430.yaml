# An example of a trunk that CANNOT hold itself: the thesis trunk built from 40 X430 servos
# (XM430-W350 at joints 0-7, XL430-W250 beyond). Its static load is 150-250 % of stall torque
# (the root's XM430-W350 would hold ~7-9 N·m of its 4.1; joint 8's XL430 2.8 of 1.4), so every
# plan with the default load check is refused. `trunkbot size --config` on this file chooses
# servos that hold it (the shipped trunk.yaml); see docs/building.md.
#
# 20 actuated joints at P0..P19, 21 points P0..P20 (P20 is the tip). The radius tapers 5:1 from
# root to tip, w_i = w0 (1/5)^(i/20), and each bone is half its radius long, l_i = w_i / 2.
# w0 = 0.16 m gives a 0.83 m trunk whose root segment (80 mm) holds a pair of XM430 servos;
# the thesis gives no absolute size. Angles in this file are degrees, lengths metres.
name: thesis-x430

geometry:
  root_radius_m: 0.16      # w0: the flesh sphere at P0 (and the scale of everything else)
  taper: 5.0               # root : tip radius
  length_per_radius: 0.5   # l_i = w_i / 2

base:
  position_m: [0.0, 0.0, 0.0]   # P0, at the height of the eyes
  tilt_deg: 25.0                # straight trunk: 25 degrees from straight down, toward +x

# Where the food must end up: below and behind the trunk's root.
mouth_m: [-0.06, 0.0, -0.26]

joints:
  count: 20
  default_limits: {head_deg: [-60, 60], pitch_deg: [-60, 60]}
  limits: []               # per-joint overrides, e.g. {joint: 0, head_deg: [-30, 45]}

# Joint i: head servo id 2i+1, pitch servo id 2i+2. Heavier servos at the root.
# Each entry may also set direction (1/-1), offset_ticks, min_ticks, max_ticks (0..4095).
servo_defaults: {direction: 1, offset_ticks: 0, min_ticks: 0, max_ticks: 4095}
servos:
  - {joint:  0, role: head,  id:  1, model: XM430-W350}
  - {joint:  0, role: pitch, id:  2, model: XM430-W350}
  - {joint:  1, role: head,  id:  3, model: XM430-W350}
  - {joint:  1, role: pitch, id:  4, model: XM430-W350}
  - {joint:  2, role: head,  id:  5, model: XM430-W350}
  - {joint:  2, role: pitch, id:  6, model: XM430-W350}
  - {joint:  3, role: head,  id:  7, model: XM430-W350}
  - {joint:  3, role: pitch, id:  8, model: XM430-W350}
  - {joint:  4, role: head,  id:  9, model: XM430-W350}
  - {joint:  4, role: pitch, id: 10, model: XM430-W350}
  - {joint:  5, role: head,  id: 11, model: XM430-W350}
  - {joint:  5, role: pitch, id: 12, model: XM430-W350}
  - {joint:  6, role: head,  id: 13, model: XM430-W350}
  - {joint:  6, role: pitch, id: 14, model: XM430-W350}
  - {joint:  7, role: head,  id: 15, model: XM430-W350}
  - {joint:  7, role: pitch, id: 16, model: XM430-W350}
  - {joint:  8, role: head,  id: 17, model: XL430-W250}
  - {joint:  8, role: pitch, id: 18, model: XL430-W250}
  - {joint:  9, role: head,  id: 19, model: XL430-W250}
  - {joint:  9, role: pitch, id: 20, model: XL430-W250}
  - {joint: 10, role: head,  id: 21, model: XL430-W250}
  - {joint: 10, role: pitch, id: 22, model: XL430-W250}
  - {joint: 11, role: head,  id: 23, model: XL430-W250}
  - {joint: 11, role: pitch, id: 24, model: XL430-W250}
  - {joint: 12, role: head,  id: 25, model: XL430-W250}
  - {joint: 12, role: pitch, id: 26, model: XL430-W250}
  - {joint: 13, role: head,  id: 27, model: XL430-W250}
  - {joint: 13, role: pitch, id: 28, model: XL430-W250}
  - {joint: 14, role: head,  id: 29, model: XL430-W250}
  - {joint: 14, role: pitch, id: 30, model: XL430-W250}
  - {joint: 15, role: head,  id: 31, model: XL430-W250}
  - {joint: 15, role: pitch, id: 32, model: XL430-W250}
  - {joint: 16, role: head,  id: 33, model: XL430-W250}
  - {joint: 16, role: pitch, id: 34, model: XL430-W250}
  - {joint: 17, role: head,  id: 35, model: XL430-W250}
  - {joint: 17, role: pitch, id: 36, model: XL430-W250}
  - {joint: 18, role: head,  id: 37, model: XL430-W250}
  - {joint: 18, role: pitch, id: 38, model: XL430-W250}
  - {joint: 19, role: head,  id: 39, model: XL430-W250}
  - {joint: 19, role: pitch, id: 40, model: XL430-W250}

bus:
  port: null               # e.g. /dev/ttyUSB0; --port on the command line wins
  baud: 1000000
  protocol: 2.0
  return_delay_us: 0
  rate_hz: 100
  watchdog_ms: 200        # the servos stop by themselves if the host goes silent this long
