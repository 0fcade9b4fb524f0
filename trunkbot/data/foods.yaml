# Foods the trunk knows (THESIS.md §2). Metres and kilograms.
#   radius_m:  the food as a sphere of this radius (long foods: their thickness) — used for the
#              grasp goals and the clearance check
#   length_m:  long foods only: drawn as a rod of this length along x (not used for clearance)
#   mass_kg:   for the static load check while it is held
#   grasp:     pinch (from above, with the finger) or wrap (from the side)
#   sequence:  the keyframe sequence after the grasp (keyframes/thesis.yaml)
defaults:
  approach_m: 0.10   # pinch: the tip first goes this far above the grasp point
  lift_m: 0.08       # after the grasp the food is raised this much (IK) before the keyframes
  wrap_gap_m: 0.005  # wrap: gap left between the trunk's flesh and the food at the goals
  squeeze_m: 0.010   # wrap: then the wrap closes until its points aim this far inside the food

foods:
  nut:     {radius_m: 0.012, mass_kg: 0.005, grasp: pinch, sequence: pinch_small}
  banana:  {radius_m: 0.018, length_m: 0.18, mass_kg: 0.12, grasp: pinch, sequence: pinch_long}
  carrot:  {radius_m: 0.015, length_m: 0.16, mass_kg: 0.07, grasp: pinch, sequence: pinch_long}
  apple:   {radius_m: 0.040, mass_kg: 0.18, grasp: wrap, sequence: wrap}
  cabbage: {radius_m: 0.060, mass_kg: 0.40, grasp: wrap, sequence: wrap}
