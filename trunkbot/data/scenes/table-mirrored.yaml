# The table scene mirrored: every food on the other side of the midline (the side rule
# of THESIS.md §2 then mirrors every grasp).
name: table-mirrored
table: {top_z_m: -0.64, edge_x_m: 0.14}
items:
  - {kind: nut,     position_m: [0.38, -0.10, -0.628]}
  - {kind: banana,  position_m: [0.34,  0.10, -0.622]}
  - {kind: carrot,  position_m: [0.44,  0.02, -0.625]}
  - {kind: apple,   position_m: [0.20, -0.16, -0.600]}
  - {kind: cabbage, position_m: [0.20,  0.18, -0.580]}
