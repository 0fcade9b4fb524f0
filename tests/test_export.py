"""`trunkbot export`: the MJCF loads in MuJoCo, the URDF in yourdfpy, and both agree with
trunk.fk (the reference the whole project uses) at random poses, on two trunks."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

import trunkbot
from trunkbot.behaviors.foods import data_path

mujoco = pytest.importorskip("mujoco")
yourdfpy = pytest.importorskip("yourdfpy")

CONFIGS = [None, str(data_path("prototype8.yaml"))]
TOL_M = 1e-4  # the 0.1 mm


def _export(tmp_path: Path, fmt: str, config: str | None, scene: str | None = None) -> Path:
    out = tmp_path / ("trunk.xml" if fmt == "mjcf" else "trunk.urdf")
    cmd = [sys.executable, "-m", "trunkbot", "export", "--format", fmt, "--out", str(out),
           "--json"]
    if config:
        cmd += ["--config", config]
    if scene:
        cmd += ["--scene", scene]
    res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stderr
    assert json.loads(res.stdout)["ok"]
    return out


def _poses(trunk, n=20, seed=0):
    rng = np.random.default_rng(seed)
    return [rng.uniform(trunk.model.lower(), trunk.model.upper()) for _ in range(n)]


@pytest.mark.parametrize("config", CONFIGS)
def test_mjcf_fk_matches_trunk(tmp_path, config):
    trunk = trunkbot.load(config)
    m = mujoco.MjModel.from_xml_path(str(_export(tmp_path, "mjcf", config)))
    d = mujoco.MjData(m)
    # two hinges a joint, and the tip gripper's two pad slides when the trunk has one
    assert m.njnt == 2 * trunk.n_joints + 2 * (trunk.config.gripper is not None)
    for q in _poses(trunk):
        for i in range(trunk.n_joints):
            for r, role in enumerate(("head", "pitch")):
                d.qpos[m.jnt_qposadr[m.joint(f"j{i}_{role}").id]] = q[i, r]
        mujoco.mj_kinematics(m, d)
        pts = trunk.fk(q)
        assert np.linalg.norm(d.site("tip").xpos - pts[-1]) < TOL_M
        for i in range(trunk.n_joints):  # each head joint's anchor at P_i
            assert np.linalg.norm(d.xanchor[m.joint(f"j{i}_head").id] - pts[i]) < TOL_M


@pytest.mark.parametrize("config", CONFIGS)
def test_urdf_fk_matches_trunk(tmp_path, config):
    trunk = trunkbot.load(config)
    robot = yourdfpy.URDF.load(str(_export(tmp_path, "urdf", config)), load_meshes=False)
    for q in _poses(trunk, seed=1):
        robot.update_cfg({f"j{i}_{role}": q[i, r] for i in range(trunk.n_joints)
                          for r, role in enumerate(("head", "pitch"))})
        pts = trunk.fk(q)
        tip = robot.get_transform("tip", "world")[:3, 3]
        assert np.linalg.norm(tip - pts[-1]) < TOL_M
        for i in range(trunk.n_joints):  # jI_head's child link frame at P_i
            anchor = robot.get_transform(f"seg{i}_head", "world")[:3, 3]
            assert np.linalg.norm(anchor - pts[i]) < TOL_M


def test_mjcf_scene_masses_and_free_foods(tmp_path):
    """The exported trunk weighs what the load check's mass model says; the foods are free
    bodies that fall onto the table and stay there."""
    from trunkbot.behaviors.load import segment_masses

    trunk = trunkbot.load()
    m = mujoco.MjModel.from_xml_path(str(_export(tmp_path, "mjcf", None, "table")))
    segs = [m.body(f"seg{i}").id for i in range(trunk.n_joints)]
    assert np.allclose(m.body_mass[segs], segment_masses(trunk.config))
    apple = m.body("food3_apple")
    assert m.body_mass[apple.id] == pytest.approx(0.18)
    d = mujoco.MjData(m)
    mujoco.mj_forward(m, d)
    start = d.xpos[apple.id].copy()
    # hold the trunk still (it is not driven here), let the foods settle for half a second
    for _ in range(250):
        d.qvel[: 2 * trunk.n_joints] = 0
        mujoco.mj_step(m, d)
    assert np.linalg.norm(d.xpos[apple.id] - start) < 0.003


@pytest.mark.parametrize("args, names", [
    (["export", "--format", "mjcf", "--out", "trunk.png"], "--out"),
    (["export", "--format", "urdf", "--out", "t.urdf", "--scene", "nosuchscene"], "nosuchscene"),
    (["feed", "apple", "--scene", "table", "--port", "/dev/null", "--physics"], "--physics"),
])
def test_bad_input_is_one_line_exit_2(tmp_path, args, names):
    res = subprocess.run([sys.executable, "-m", "trunkbot", *args], capture_output=True,
                         text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and names in lines[0] and "Traceback" not in res.stderr
