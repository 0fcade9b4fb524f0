"""The tip gripper's finger pads as solids: the one dimension rule the exports and the planner
share (docs/building.md "The tip gripper").

The pads sit in the last segment's frame R_(N-1) with the origin at the tip P_N (+z along the
segment, beyond the tip; the slides along y). Each pad is a box ``2 depth`` wide along x,
``thickness`` along y and ``length`` along z, from P_N out to ``length`` beyond it. The
linkage keeps them symmetric: their inner faces are ``gap / 2`` from the axis on either side,
the gap running from 0 (closed, the pads touching) to ``opening_m`` (open). Whatever the
opening, the pads stay inside one box (`PadGeometry.envelope_half_m` about
`PadGeometry.envelope_centre_m`): the convex hull of the two pads fully open.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

PAD_LENGTH_PER_TIP_RADIUS = 1.5  # the pads reach past the centre of a food the tip rests on
PAD_THICKNESS_M = 0.004


@dataclass(frozen=True)
class PadGeometry:
    """The pads of one gripper (m)."""

    length_m: float  # how far they reach beyond P_N along the last segment
    depth_m: float  # half their width along x
    thickness_m: float  # along y
    opening_m: float  # the gap between them fully open

    @property
    def envelope_half_m(self) -> np.ndarray:
        """(3,) half sizes of the box the pads stay inside at every opening."""
        return np.array([self.depth_m, self.opening_m / 2 + self.thickness_m,
                         self.length_m / 2])

    @property
    def envelope_centre_m(self) -> np.ndarray:
        """(3,) that box's centre in the last segment's frame, from P_N."""
        return np.array([0.0, 0.0, self.length_m / 2])

    def envelope_corners_m(self) -> np.ndarray:
        """(8, 3) that box's corners in the last segment's frame, from P_N."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        return self.envelope_centre_m + signs * self.envelope_half_m


def pad_geometry(tip_radius_m: float, opening_m: float) -> PadGeometry:
    """The pads of a gripper at a tip of flesh radius ``tip_radius_m`` that opens ``opening_m``:
    as wide (x) as the tip, reaching ``PAD_LENGTH_PER_TIP_RADIUS`` tip radii beyond P_N (past
    the centre of a food the tip's sphere rests on, short of the table under it)."""
    return PadGeometry(length_m=PAD_LENGTH_PER_TIP_RADIUS * tip_radius_m, depth_m=tip_radius_m,
                       thickness_m=PAD_THICKNESS_M, opening_m=float(opening_m))


def pads_of(config: object) -> PadGeometry | None:
    """The pads of a trunk config's gripper (None: no gripper)."""
    g = getattr(config, "gripper", None)
    if g is None:
        return None
    return pad_geometry(float(config.radii_m[-1]), float(g.opening_m))  # type: ignore[attr-defined]
