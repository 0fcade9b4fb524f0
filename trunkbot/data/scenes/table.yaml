# A table in front of the elephant with one of each food, on both sides of the midline.
# The table fills x >= edge_x_m below top_z_m; items are food centres (m), resting on the top.
# `trunkbot plan KIND --scene table` plans the first item of that kind; the other items stay
# on the table and are obstacles for it (kept clear by planning.clearance_m). The items are
# spaced so that the thesis trunk's fat tip can pinch each one, and its wrap close around the
# apple and the cabbage, without touching a neighbour.
name: table
table: {top_z_m: -0.64, edge_x_m: 0.14}
items:
  - {kind: nut,     position_m: [0.38,  0.10, -0.628]}
  - {kind: banana,  position_m: [0.34, -0.10, -0.622]}
  - {kind: carrot,  position_m: [0.44, -0.02, -0.625]}
  - {kind: apple,   position_m: [0.20,  0.16, -0.600]}
  - {kind: cabbage, position_m: [0.20, -0.18, -0.580]}
