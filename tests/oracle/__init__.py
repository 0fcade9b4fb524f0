"""An independent measuring stick for the feeding planner (issue #9).

Nothing here imports trunkbot's IK, its planner or its collision code: the forward kinematics
are re-derived from the trunk's config (docs/DESIGN.md), the clearances are computed on tapered
capsules, the grasp poses come from scipy's least_squares. Only `spec.spec_from_config` reads
trunkbot (the validated config and the servo limits it implies), and the tests cross-check the
kinematics against `trunkbot.model.TrunkModel`.

- `spec`: the numbers of one trunk (`TrunkSpec`), picklable, for worker processes.
- `kinematics`: FK for batches of poses.
- `collision`: the flesh as tapered capsules; clearances to a table, spheres and itself.
- `grasp_pose`: "does a valid pinch/wrap pose exist here?" (multi-seed least squares).
- `motion`: a timed plan checked at the control rate (limits, clearances, reversals).
"""
