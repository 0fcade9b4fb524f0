"""Do a joint's servos fit its segment? Bone length against the servo bodies' e-manual sizes.

Along the trunk a body takes at least its thinnest side (W); across, the flesh is 2 w wide (the
smaller radius of the segment's two ends). A joint's pair is mounted one of three ways, and the
one that needs the shortest bone while fitting across is reported:

- a dual-axis body (2XL430/2XC430): W along, D across;
- side by side across the flesh: the thicker W along, D_head + D_pitch across;
- one behind the other: W_head + W_pitch along, the larger D across.

A pair that fits no way across is reported with arrangement "too wide".
"""

from __future__ import annotations

from dataclasses import dataclass

from trunkbot.hardware.dimensions import dimensions_mm

DUAL = "dual-axis body"
SIDE_BY_SIDE = "side by side"
BEHIND = "one behind the other"
TOO_WIDE = "too wide"


@dataclass(frozen=True)
class JointFit:
    joint: int
    bone_mm: float  # the segment's length, P_i to P_(i+1)
    flesh_mm: float  # the flesh's width across, 2 w at the segment's thinner end
    arrangement: str
    needs_mm: float  # the bone length the arrangement needs

    @property
    def short_mm(self) -> float:
        """How much longer the bone must be (0 when the pair fits)."""
        return max(0.0, self.needs_mm - self.bone_mm)

    @property
    def fits(self) -> bool:
        return self.arrangement != TOO_WIDE and self.short_mm == 0.0

    def as_dict(self) -> dict[str, object]:
        return {"bone_mm": round(self.bone_mm, 1), "flesh_mm": round(self.flesh_mm, 1),
                "arrangement": self.arrangement, "needs_mm": round(self.needs_mm, 1),
                "fits": self.fits, "short_mm": round(self.short_mm, 1)}


def joint_fit(joint: int, bone_m: float, flesh_m: float, head: str, pitch: str) -> JointFit:
    """How joint ``joint``'s servos (models ``head``, ``pitch``) fit its segment."""
    bone, flesh = bone_m * 1000.0, flesh_m * 1000.0
    wh, _, dh = dimensions_mm(head)
    if head == pitch and head.startswith("2X"):
        return JointFit(joint, bone, flesh, DUAL if dh <= flesh else TOO_WIDE, wh)
    wp, _, dp = dimensions_mm(pitch)
    ways = [(max(wh, wp), dh + dp, SIDE_BY_SIDE), (wh + wp, max(dh, dp), BEHIND)]
    fitting = [(along, name) for along, across, name in ways if across <= flesh]
    if not fitting:
        return JointFit(joint, bone, flesh, TOO_WIDE, min(a for a, _, _ in ways))
    along, name = min(fitting)
    return JointFit(joint, bone, flesh, name, along)


def trunk_fit(config, models: list[tuple[str, str]] | None = None) -> list[JointFit]:
    """Every joint of ``config`` (a `TrunkConfig`) with its (head, pitch) models (default: the
    config's own servo map)."""
    if models is None:
        by_joint: dict[int, dict[str, str]] = {}
        for s in config.servos:
            by_joint.setdefault(s.joint, {})[s.role] = s.model
        models = [(by_joint[j]["head"], by_joint[j]["pitch"]) for j in range(config.n_joints)]
    radii = config.radii_m
    return [joint_fit(j, float(config.lengths_m[j]), 2 * float(min(radii[j], radii[j + 1])),
                      h, p) for j, (h, p) in enumerate(models)]
