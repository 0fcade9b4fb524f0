"""`trunkbot export --format mjcf|urdf --out FILE [--scene S]`: the trunk for other tools.

MJCF loads in MuJoCo, URDF in ROS/RViz/yourdfpy (no meshes: spheres of the flesh radii). Joint
names follow the motion file (``j0_head``, ``j0_pitch``, ...); ``tip`` is a site (MJCF) or a link
(URDF) at P_N; the world frame is trunkbot's. See docs/physics.md.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from trunkbot.behaviors.foods import load_foods, load_scene
from trunkbot.commands._output import emit_json
from trunkbot.config import load_config
from trunkbot.export import to_mjcf, to_urdf, trunk_bodies
from trunkbot.export.scene import bodies_of_scene
from trunkbot.files import check_output

SUFFIXES = {"mjcf": (".xml", ".mjcf"), "urdf": (".urdf", ".xml")}


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--format", choices=sorted(SUFFIXES), required=True,
                   help="mjcf (MuJoCo) or urdf (ROS, RViz, yourdfpy)")
    p.add_argument("--out", metavar="FILE", required=True, help="where to write the model")
    p.add_argument("--scene", metavar="S",
                   help="add a scene's table and foods (free bodies with mass and friction)")


def run(args: argparse.Namespace) -> int:
    check_output(args.out, f"{args.format.upper()} model (--out)", SUFFIXES[args.format])
    cfg = load_config(args.config)
    scene = None
    if args.scene is not None:
        foods = load_foods()
        scene = bodies_of_scene(load_scene(args.scene, foods), foods)
    trunk = trunk_bodies(cfg)
    text = to_mjcf(trunk, scene) if args.format == "mjcf" else to_urdf(trunk, scene)
    Path(args.out).write_text(text)
    if args.json:
        emit_json({"ok": True, "format": args.format, "out": args.out, "joints": 2 * trunk.n,
                   "foods": [f.name for f in scene.foods] if scene else []})
    else:
        print(f"{args.format.upper()} of {cfg.name} ({2 * trunk.n} joints"
              f"{f', {len(scene.foods)} foods' if scene else ''}): {args.out}")
    return 0
