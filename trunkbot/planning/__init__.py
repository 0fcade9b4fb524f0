"""The feeding motion planner (docs/planning.md).

- `kinematics`: forward kinematics and gradient back-propagation for many poses at once.
- `collision`: the trunk's flesh (spheres at P_i, radius w_i) against the table, the scene's
  items, the head and itself: signed distances and their gradients.
- `optimise`: trajectory optimisation of a path between fixed poses, and of single poses
  under goal constraints (scipy.optimize).
- `sampling`: an OMPL sampling planner for the cases the optimiser cannot untangle.
- `timing`: time-optimal parameterisation within each servo's limits (toppra).
- `phases`: the feed, phase by phase: rest -> above the food -> grasp -> lift -> mouth -> rest.
"""
