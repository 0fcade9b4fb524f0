# A buildable 8-joint prototype: explicit segment lengths and radii (16 servos).
# Segments are sized for the servo pairs they carry: XM430 pairs at the root, XL430
# beyond (one 12 V supply for the whole chain).
name: prototype-8

geometry:
  segments:
    - {length_m: 0.090, radius_m: 0.060}
    - {length_m: 0.085, radius_m: 0.055}
    - {length_m: 0.080, radius_m: 0.050}
    - {length_m: 0.075, radius_m: 0.045}
    - {length_m: 0.065, radius_m: 0.040}
    - {length_m: 0.060, radius_m: 0.035}
    - {length_m: 0.050, radius_m: 0.030}
    - {length_m: 0.045, radius_m: 0.025}
  tip_radius_m: 0.020

base:
  position_m: [0.0, 0.0, 0.0]
  tilt_deg: 25.0

mouth_m: [-0.05, 0.0, -0.20]

# The head and body around the mouth (spheres, world frame, m): skull, jaw, chest.
head:
  spheres:
    - {center_m: [-0.25, 0.0, 0.06], radius_m: 0.15}
    - {center_m: [-0.22, 0.0, -0.24], radius_m: 0.08}
    - {center_m: [-0.38, 0.0, -0.42], radius_m: 0.16}

planning:
  clearance_m: 0.010

joints:
  default_limits: {head_deg: [-70, 70], pitch_deg: [-50, 50]}

servo_defaults: {model: XL430-W250}
servos:
  - {joint: 0, role: head,  id: 1,  model: XM430-W350}
  - {joint: 0, role: pitch, id: 2,  model: XM430-W350}
  - {joint: 1, role: head,  id: 3,  model: XM430-W350}
  - {joint: 1, role: pitch, id: 4,  model: XM430-W350}
  - {joint: 2, role: head,  id: 5}
  - {joint: 2, role: pitch, id: 6}
  - {joint: 3, role: head,  id: 7}
  - {joint: 3, role: pitch, id: 8}
  - {joint: 4, role: head,  id: 9}
  - {joint: 4, role: pitch, id: 10}
  - {joint: 5, role: head,  id: 11}
  - {joint: 5, role: pitch, id: 12}
  - {joint: 6, role: head,  id: 13}
  - {joint: 6, role: pitch, id: 14}
  - {joint: 7, role: head,  id: 15}
  - {joint: 7, role: pitch, id: 16}

bus:
  baud: 1000000
  rate_hz: 100
  watchdog_ms: 200        # the servos stop by themselves if the host goes silent this long
