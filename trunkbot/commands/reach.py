"""`trunkbot reach X Y Z`: inverse kinematics only — the angles that put the tip at a point."""

from __future__ import annotations

import argparse
import sys

import numpy as np

from trunkbot import ik
from trunkbot.commands._args import parse_metres
from trunkbot.commands._output import emit_json
from trunkbot.errors import ExitCode, UsageError
from trunkbot.files import check_output
from trunkbot.trunk import load


def add_arguments(p: argparse.ArgumentParser) -> None:
    for axis in "XYZ":
        p.add_argument(axis, help=f"target {axis.lower()} in metres (world frame)")
    p.add_argument("--method", choices=ik.METHODS, default=ik.DEFAULT_METHOD,
                   help=f"IK solver (default {ik.DEFAULT_METHOD})")
    p.add_argument("--tol", type=str, default="0.001", help="tolerance in metres (default 0.001)")
    p.add_argument("--render", metavar="FILE.png|.html",
                   help="save a picture (PNG) or a 3-D page (HTML) of the reached pose")


def run(args: argparse.Namespace) -> int:
    target = np.array([parse_metres(getattr(args, a), a) for a in "XYZ"])
    tol = parse_metres(args.tol, "--tol")
    if tol <= 0:
        raise UsageError(f"--tol: must be > 0 metres, got {args.tol}")
    if args.render is not None:
        check_output(args.render, "picture (--render)", (".png", ".html"))
    trunk = load(args.config)
    res = trunk.reach(target, method=args.method, tol=tol)
    points = trunk.fk(res.angles)
    if args.render:
        from trunkbot.viz.output import render_show
        from trunkbot.viz.show import from_pose

        verdict = "reached" if res.converged else "not reached"
        render_show(from_pose(trunk.model, res.angles, target=target,
                              title=f"trunkbot reach {target.tolist()} — {args.method}: "
                                    f"{verdict}, error {res.error_m * 1000:.2f} mm"),
                    args.render)
    if args.json:
        emit_json({
            "converged": res.converged,
            "error_m": res.error_m,
            "iterations": res.iterations,
            "method": res.method,
            "reason": res.reason or None,
            "target_m": target.tolist(),
            "bending_energy_rad2": res.bending_energy,
            "angles_deg": np.degrees(res.angles).round(4).tolist(),
            "at_limit": res.at_limit.tolist(),
            "points_m": points.round(6).tolist(),
            "render": args.render,
        })
    else:
        state = "converged" if res.converged else f"NOT converged ({res.reason})"
        print(f"{res.method}: {state}; error {res.error_m * 1000:.3f} mm "
              f"after {res.iterations} iterations")
        print("joint  head_deg  pitch_deg")
        for j, (h, p) in enumerate(np.degrees(res.angles)):
            print(f"{j:5d}  {h:8.2f}  {p:9.2f}")
        if args.render:
            print(f"picture: {args.render}")
    if not res.converged:
        print(f"trunkbot reach: target not reached: {res.reason}", file=sys.stderr)
        return ExitCode.CANNOT_PLAN
    return 0
