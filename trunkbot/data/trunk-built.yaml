# The default trunk (trunk.yaml) as a builder builds it. Joints 13, 18 and 19 of the thesis's
# proportions are 0.4, 1.2 and 2.7 mm shorter than the thinnest servos that hold them (an X430
# is 28.5 mm thick, an X330 20 mm): here those three bones are the servos' size, everything else
# is the thesis trunk (radii tapering 5:1, the other bones w_i / 2, 25 degrees). The servos are
# what `trunkbot size` chooses on this geometry's own plans: trunk.yaml's but for an XM540-W270
# at joint 4 head (the longer tip bones). docs/building.md says why.
name: thesis-trunk-built

geometry:                # the thesis radii; bones 13, 18 and 19 at their servos' size
  segments:               # length_m: P_i to P_(i+1); radius_m: the flesh at P_i
    - {length_m: 0.08000, radius_m: 0.16000}
    - {length_m: 0.07381, radius_m: 0.14763}
    - {length_m: 0.06811, radius_m: 0.13621}
    - {length_m: 0.06284, radius_m: 0.12568}
    - {length_m: 0.05798, radius_m: 0.11596}
    - {length_m: 0.05350, radius_m: 0.10700}
    - {length_m: 0.04936, radius_m: 0.09873}
    - {length_m: 0.04555, radius_m: 0.09109}
    - {length_m: 0.04202, radius_m: 0.08405}
    - {length_m: 0.03878, radius_m: 0.07755}
    - {length_m: 0.03578, radius_m: 0.07155}
    - {length_m: 0.03301, radius_m: 0.06602}
    - {length_m: 0.03046, radius_m: 0.06092}
    - {length_m: 0.02850, radius_m: 0.05621}   # 28.1 mm in the thesis: two XL430-W250 need 28.5
    - {length_m: 0.02593, radius_m: 0.05186}
    - {length_m: 0.02393, radius_m: 0.04785}
    - {length_m: 0.02208, radius_m: 0.04415}
    - {length_m: 0.02037, radius_m: 0.04074}
    - {length_m: 0.02000, radius_m: 0.03759}   # 18.8 mm: two XL330-M288 need 20
    - {length_m: 0.02000, radius_m: 0.03468}   # 17.3 mm
  tip_radius_m: 0.03200

base:
  position_m: [0.0, 0.0, 0.0]   # P0, at the height of the eyes
  tilt_deg: 25.0                # straight trunk: 25 degrees from straight down, toward +x

# Where the food must end up: below and behind the trunk's root.
mouth_m: [-0.06, 0.0, -0.26]

# The elephant's head and body around the mouth, as spheres the trunk's flesh keeps clear of
# (world frame, m): the skull above and behind the root, the jaw behind and below the mouth,
# the chest further down. Clear of the resting trunk and of the mouth itself.
head:
  spheres:
    - {center_m: [-0.45, 0.0, 0.10], radius_m: 0.25}    # skull
    - {center_m: [-0.30, 0.0, -0.32], radius_m: 0.12}   # lower jaw
    - {center_m: [-0.55, 0.0, -0.55], radius_m: 0.25}   # chest

# The motion planner (docs/planning.md).
planning:
  clearance_m: 0.010       # the flesh keeps this far from the table, items, head and itself

joints:
  count: 20
  default_limits: {head_deg: [-60, 60], pitch_deg: [-60, 60]}
  limits: []               # per-joint overrides, e.g. {joint: 0, head_deg: [-30, 45]}

# Joint i: head servo id 2i+1, pitch servo id 2i+2. The servos are what `trunkbot size` chose
# on this config's own plans: the lightest model per joint and axis that holds the feeding
# workspace (the shipped scenes and the feeding benchmark's grid, less the grid points no
# X-series servo holds; food and gripper included) at <= 80 % of its stall torque, both servos
# of a joint on one supply, bodies that fit their segment first. X540/X430 (joints 0-13) run at
# 12 V, X330 (joints 14-19 and the gripper) at 5 V: two supplies (docs/building.md).
# Each entry may also set direction (1/-1), offset_ticks, min_ticks, max_ticks (0..4095).
servo_defaults: {direction: 1, offset_ticks: 0, min_ticks: 0, max_ticks: 4095}
servos:
  - {joint:  0, role: head,  id:  1, model: XM540-W270}
  - {joint:  0, role: pitch, id:  2, model: XM540-W150}
  - {joint:  1, role: head,  id:  3, model: XM540-W270}
  - {joint:  1, role: pitch, id:  4, model: XM540-W150}
  - {joint:  2, role: head,  id:  5, model: XM540-W270}
  - {joint:  2, role: pitch, id:  6, model: XM540-W150}
  - {joint:  3, role: head,  id:  7, model: XM540-W270}
  - {joint:  3, role: pitch, id:  8, model: XM430-W350}
  - {joint:  4, role: head,  id:  9, model: XM540-W270}
  - {joint:  4, role: pitch, id: 10, model: XM430-W350}
  - {joint:  5, role: head,  id: 11, model: XM430-W350}
  - {joint:  5, role: pitch, id: 12, model: XM430-W350}
  - {joint:  6, role: head,  id: 13, model: XM430-W350}
  - {joint:  6, role: pitch, id: 14, model: XM430-W350}
  - {joint:  7, role: head,  id: 15, model: XM430-W350}
  - {joint:  7, role: pitch, id: 16, model: XM430-W350}
  - {joint:  8, role: head,  id: 17, model: XM430-W350}
  - {joint:  8, role: pitch, id: 18, model: XL430-W250}
  - {joint:  9, role: head,  id: 19, model: XM430-W350}
  - {joint:  9, role: pitch, id: 20, model: XL430-W250}
  - {joint: 10, role: head,  id: 21, model: XM430-W350}
  - {joint: 10, role: pitch, id: 22, model: XL430-W250}
  - {joint: 11, role: head,  id: 23, model: XM430-W350}
  - {joint: 11, role: pitch, id: 24, model: XL430-W250}
  - {joint: 12, role: head,  id: 25, model: XL430-W250}
  - {joint: 12, role: pitch, id: 26, model: XL430-W250}
  - {joint: 13, role: head,  id: 27, model: XL430-W250}
  - {joint: 13, role: pitch, id: 28, model: XL430-W250}
  - {joint: 14, role: head,  id: 29, model: XC330-M288}
  - {joint: 14, role: pitch, id: 30, model: XL330-M288}
  - {joint: 15, role: head,  id: 31, model: XC330-M288}
  - {joint: 15, role: pitch, id: 32, model: XL330-M288}
  - {joint: 16, role: head,  id: 33, model: XL330-M288}
  - {joint: 16, role: pitch, id: 34, model: XL330-M288}
  - {joint: 17, role: head,  id: 35, model: XL330-M288}
  - {joint: 17, role: pitch, id: 36, model: XL330-M288}
  - {joint: 18, role: head,  id: 37, model: XL330-M288}
  - {joint: 18, role: pitch, id: 38, model: XC330-M288}
  - {joint: 19, role: head,  id: 39, model: XL330-M288}
  - {joint: 19, role: pitch, id: 40, model: XC330-M288}

# Position-loop gains by servo model (RAM registers, e-manual units), written at every
# bring-up; a servo entry may set its own `gains`. The factory gains (P 400-1100, I 0) hold
# gravity only by lagging 5-13 degrees; P a little above the factory value, I for the
# gravity load and Feedforward 1st Gain for the back-EMF of a moving joint keep every servo
# of this trunk within about 3.5 degrees under gravity (docs/physics.md has the figures).
gains:
  XM540-W270:  {position_p: 1560, position_i: 1500, feedforward_1st: 1550}
  XM540-W150:  {position_p: 1560, position_i: 1500, feedforward_1st: 880}
  XM430-W350:  {position_p: 1560, position_i: 1500, feedforward_1st: 1010}
  XL430-W250:  {position_p: 1300, position_i: 1500, feedforward_1st: 820}
  2XC430-W250: {position_p: 1300, position_i: 1500, feedforward_1st: 730}
  XC330-M288:  {position_p: 1430, position_i: 1500, feedforward_1st: 570}
  XL330-M288:  {position_p: 1170, position_i: 1500, feedforward_1st: 450}

# Planned joint speeds: 30 % of each servo's no-load speed. A servo turning at a fraction f of
# its no-load speed has only (1 - f) of its stall torque left, and the root servos hold up to
# 60 % of theirs: at the default 50 % they could not keep up with the plan.
motion_limits:
  velocity_fraction: 0.3

# The pinch's end effector: an XL330-M288 at the tip in current-based position mode. It closes
# until Goal Current (the grip force) or until fully closed (nothing between the fingers).
gripper:
  id: 41
  model: XL330-M288
  open_deg: 60             # fingers opening_m apart
  closed_deg: -30          # fingers touching
  goal_current_ma: 300     # about 0.1 N·m at the horn: holds a nut or a banana, crushes neither
  opening_m: 0.06
  mass_kg: 0.03            # the servo (18 g, e-manual) and its fingers

bus:
  port: null               # e.g. /dev/ttyUSB0; --port on the command line wins
  baud: 1000000
  protocol: 2.0
  return_delay_us: 0
  rate_hz: 100
  watchdog_ms: 200        # the servos stop by themselves if the host goes silent this long
