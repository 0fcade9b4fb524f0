"""Can this trunk wrap at all? A plain refusal before a wrap that cannot work.

A wrap holds food with the trunk's end, from the first wrap point (`grasp.wrap_points`) to the
tip, closed around it. That end needs joints to bend around the food: the thesis trunk's has 6
(P14..P19 of 20); prototype8's has 2 (P6, P7 of 8). The planner can put those two points
beside a food within the kinematic hold rule, but two joints cannot close around it (in
physics even the thesis trunk's six reach only about 90° around the apple, docs/physics.md).
`check_wrap` refuses, in one line, a wrap with fewer than ``MIN_WRAP_JOINTS`` joints in that
end, and says what would do.
"""

from __future__ import annotations

from trunkbot.behaviors.foods import Food
from trunkbot.behaviors.grasp import wrap_points
from trunkbot.errors import PlanError
from trunkbot.model import TrunkModel

MIN_WRAP_JOINTS = 4


def check_wrap(model: TrunkModel, food: Food) -> None:
    """PlanError (reason ``too_short_to_wrap``) when this trunk's end cannot wrap ``food``."""
    n = model.n
    k = wrap_points(n)[0]
    joints = n - k
    if joints >= MIN_WRAP_JOINTS:
        return
    need_n = next(m for m in range(n + 1, 200) if m - wrap_points(m)[0] >= MIN_WRAP_JOINTS)
    raise PlanError(
        f"this trunk ({model.config.name}) is too short to wrap the {food.kind}: its wrapping "
        f"end (P{k}..P{n}) has {joints} joint{'s' * (joints != 1)} and a wrap needs at least "
        f"{MIN_WRAP_JOINTS}; use --grasp pinch, or a trunk of at least {need_n} joints (the "
        f"20-joint thesis trunk wraps it)", reason="too_short_to_wrap")
