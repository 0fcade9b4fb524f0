"""Do a joint's servos fit its segment? Checked against the e-manual's body sizes (W x H x D:
XL330/XC330 20 x 34 x 26 mm, X430 28.5 x 46.5 x 34 mm, XM540 33.5 x 58.5 x 44 mm, the
dual-axis 2XL430/2XC430 36 x 46.5 x 36 mm), worked out by hand here."""

from __future__ import annotations

import pytest

from trunkbot.behaviors.fit import BEHIND, DUAL, SIDE_BY_SIDE, TOO_WIDE, joint_fit, trunk_fit
from trunkbot.config import load_config
from trunkbot.hardware.control_table import MODELS
from trunkbot.hardware.dimensions import DIMENSIONS_MM


def test_every_catalogue_model_has_body_dimensions() -> None:
    assert set(DIMENSIONS_MM) == {m for m, s in MODELS.items() if s.family.startswith("X")}


def test_side_by_side_needs_the_thicker_body() -> None:
    f = joint_fit(0, 0.030, 0.120, "XM430-W350", "XL330-M288")
    assert (f.arrangement, f.needs_mm, f.fits) == (SIDE_BY_SIDE, 28.5, True)
    # 34 + 26 = 60 mm across does not fit a 50 mm flesh: one behind the other, 48.5 mm along
    f = joint_fit(0, 0.030, 0.050, "XM430-W350", "XL330-M288")
    assert (f.arrangement, f.needs_mm, f.short_mm) == (BEHIND, 48.5, pytest.approx(18.5))
    f = joint_fit(0, 0.100, 0.030, "XM430-W350", "XL330-M288")
    assert f.arrangement == TOO_WIDE and not f.fits


def test_a_dual_axis_body_is_36_mm_along() -> None:
    f = joint_fit(11, 0.033, 0.120, "2XC430-W250", "2XC430-W250")
    assert (f.arrangement, f.needs_mm, f.short_mm, f.fits) == (DUAL, 36.0, pytest.approx(3.0),
                                                               False)


def test_the_default_trunk_fits_but_for_three_bones() -> None:
    """Bone i of the thesis trunk is w_i / 2 = 0.08 m x 0.2^(i/20): joint 13's 28.1 mm is
    0.4 mm short of an X430's 28.5, joints 18-19's 18.8 and 17.3 mm are short of an X330's
    20; every other joint fits (docs/building.md says how those three are built)."""
    fits = trunk_fit(load_config())
    short = {f.joint: round(f.short_mm, 1) for f in fits if not f.fits}
    bone = {i: 80.0 * 0.2 ** (i / 20) for i in (13, 18, 19)}
    assert short == {13: round(28.5 - bone[13], 1), 18: round(20.0 - bone[18], 1),
                     19: round(20.0 - bone[19], 1)}
    assert all(f.arrangement == SIDE_BY_SIDE for f in fits)


def test_the_built_trunk_is_the_thesis_trunk_with_three_bones_at_their_servos_size() -> None:
    import numpy as np

    thesis, built = load_config(), load_config("trunk-built")
    stretched = {13: 28.5, 18: 20.0, 19: 20.0}
    for i in range(thesis.n_joints):
        want = stretched.get(i, 80.0 * 0.2 ** (i / 20))
        assert built.lengths_m[i] * 1000 == pytest.approx(want, abs=0.01), i
    assert np.allclose(built.radii_m, thesis.radii_m, atol=1e-5)
    assert built.base_tilt_rad == thesis.base_tilt_rad and built.gripper == thesis.gripper
    assert all(f.fits for f in trunk_fit(built))
