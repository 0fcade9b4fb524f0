"""`trunkbot plan FOOD (--at X Y Z | --scene FILE)`: plan a whole feed without moving anything.

Rest → food → mouth → rest (THESIS.md §6), timed within the servos' limits; ``--out`` writes
the motion file that ``trunkbot replay`` plays, ``--render`` draws the key poses.
Exit codes: 0 planned, 2 bad input (unknown food, food below the table, bad numbers),
3 cannot be planned (out of reach, IK failed, clearance, servo load).
"""

from __future__ import annotations

import argparse
import shlex
import sys

import numpy as np

from trunkbot import ik
from trunkbot.behaviors.feeding import (
    LOAD_CHECKS,
    MOUTH_MODES,
    PLANNERS,
    FeedOptions,
    FeedPlan,
    plan_feed,
)
from trunkbot.behaviors.foods import GRASPS, load_foods, load_scene
from trunkbot.behaviors.gripper_plan import add_gripper, gripper_events
from trunkbot.behaviors.meal import Meal, plan_meal
from trunkbot.commands._args import parse_metres
from trunkbot.commands._output import emit_json
from trunkbot.errors import PlanError, UsageError
from trunkbot.files import check_output
from trunkbot.motion import quat, timing
from trunkbot.motion.motion_file import MotionMeta, write_motion
from trunkbot.trunk import Trunk, load


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plan_arguments(p)
    p.add_argument("--out", metavar="FILE.csv", help="write the motion file")
    p.add_argument("--render", metavar="FILE.png|.html",
                   help="draw the key poses (PNG grid) or the plan moving in 3-D (HTML)")


def add_plan_arguments(p: argparse.ArgumentParser, moves: bool = False) -> None:
    """What to eat, where, and how: shared by `plan` and `feed` (``moves``: it has --dry-run)."""
    p.add_argument("food", metavar="FOOD", help="what to eat: a kind from foods.yaml "
                                                "(nut, banana, carrot, apple, cabbage), or "
                                                "'all' with --scene: every item in turn")
    where = p.add_mutually_exclusive_group(required=True)
    where.add_argument("--at", nargs=3, metavar=("X", "Y", "Z"),
                       help="the food's centre in metres (it rests on a table at its bottom)")
    where.add_argument("--scene", metavar="FILE",
                       help="a scene YAML (or a built-in scene's name, e.g. table)")
    p.add_argument("--grasp", choices=GRASPS, help="override the food's grasp")
    p.add_argument("--mouth", choices=MOUTH_MODES, default="keyframes",
                   help="to the mouth by keyframes (the thesis) or by IK (default keyframes)")
    p.add_argument("--scaling", choices=(*timing.SCALINGS, "toppra"), default=None,
                   help="time scaling of each scene (default: toppra, the fastest within the "
                        f"servos' limits; {timing.DEFAULT_SCALING} with --planner keyframes)")
    p.add_argument("--blend", choices=tuple(quat.BLENDS), default="nlerp",
                   help="quaternion blend between key poses (default nlerp)")
    p.add_argument("--method", choices=ik.METHODS, default=ik.DEFAULT_METHOD,
                   help=f"IK solver (default {ik.DEFAULT_METHOD})")
    p.add_argument("--planner", choices=PLANNERS, default="optimise",
                   help="optimise (default: every phase planned in the scene, docs/planning.md) "
                        "or keyframes (the thesis baseline: fixed keyframes, local repairs)")
    p.add_argument("--load-check", choices=LOAD_CHECKS, default=None,
                   help="servo load above mass.max_load_fraction: refuse, warn or off "
                        + ("(default: refuse; a --dry-run only warns)" if moves else
                           "(default: refuse)"))


def default_load_check(args: argparse.Namespace) -> str:
    """Refuse what the servos would not hold — except in a dry run, which only warns.

    A dry run moves nothing real and is where a builder finds out what a trunk can do; a plan
    (it may be replayed on hardware) and a run on a port refuse.
    """
    return "warn" if getattr(args, "dry_run", False) else "refuse"


def feed_options(args: argparse.Namespace) -> FeedOptions:
    return FeedOptions(grasp=args.grasp, mouth=args.mouth, scaling=args.scaling,
                       blend=args.blend, method=args.method,
                       load_check=args.load_check or default_load_check(args),
                       planner=args.planner)


def make_meal(args: argparse.Namespace) -> tuple[Trunk, Meal]:
    """`FOOD all --scene FILE`: every item of the scene in turn (`trunkbot.behaviors.meal`);
    the items that cannot be fed are named on stderr, each with its reason."""
    if args.scene is None:
        raise UsageError(f"'{args.command} all' eats every item of a scene: give --scene FILE "
                         f"(e.g. --scene table), not --at")
    foods = load_foods()
    scene = load_scene(args.scene)
    trunk = load(args.config)
    meal = plan_meal(trunk.model, scene, feed_options(args), foods=foods)
    for c in meal.courses:
        if c.plan is None:
            print(f"trunkbot {args.command}: warning: items[{c.index}] ({c.kind}) is not "
                  f"eaten: {c.error}", file=sys.stderr)
        else:
            for w in c.plan.warnings:
                print(f"trunkbot {args.command}: warning: items[{c.index}] ({c.kind}): {w}",
                      file=sys.stderr)
    if meal.trajectory is None:
        raise PlanError(f"{scene.source}: none of its {len(scene.items)} items can be fed "
                        f"(see the warnings above)", reason="none_planned")
    return trunk, meal


def run_meal(args: argparse.Namespace) -> int:
    trunk, meal = make_meal(args)
    if args.render:
        raise UsageError("--render draws one feed: plan the items one by one to draw them")
    if args.out:
        meta = MotionMeta.for_trunk(
            trunk.config, source="trunkbot plan " + shlex.join(sys.argv[2:] or ["all"]),
            rate_hz=trunk.config.bus.rate_hz, food="all")
        write_motion(args.out, meta, meal.trajectory)
    if args.json:
        out = meal.to_json()
        out.update({"out": args.out})
        emit_json(out)
        return 0
    print(f"{len(meal.planned)} of {len(meal.courses)} items planned; "
          f"{meal.trajectory.duration_s:.2f} s in all")
    for c in meal.courses:
        state = (f"{c.plan.grasp} from the {c.plan.side}, {c.start_s:6.2f} s + "
                 f"{c.plan.duration_s:.2f} s" if c.plan else f"NOT EATEN ({c.reason})")
        print(f"  items[{c.index}] {c.kind:<8} {state}")
    if args.out:
        print(f"motion file: {args.out}")
    return 0


def make_plan(args: argparse.Namespace) -> tuple[Trunk, FeedPlan]:
    """The trunk and its feed plan from the `add_plan_arguments` flags (refusals raise)."""
    foods = load_foods()
    foods.food(args.food)  # unknown kinds are refused first (exit 2)
    position = scene = None
    if args.at is not None:
        position = np.array([parse_metres(v, f"--at {a}") for v, a in zip(args.at, "XYZ",
                                                                       strict=True)])
    else:
        scene = load_scene(args.scene)
    trunk = load(args.config)
    plan = plan_feed(trunk.model, args.food, position, scene, feed_options(args), foods=foods)
    if trunk.config.gripper is not None:
        plan = add_gripper(plan, trunk.config.gripper, trunk.config.bus.rate_hz)
    for w in plan.warnings:
        print(f"trunkbot {args.command}: warning: {w}", file=sys.stderr)
    return trunk, plan


def plan_json(trunk: Trunk, plan: FeedPlan) -> dict:
    """The plan's JSON, with the gripper's ``[{t_s, action}]`` when the trunk has one."""
    out = plan.to_json()
    if trunk.config.gripper is not None:
        out["gripper"] = [e.as_dict() for e in gripper_events(plan)]
    return out


def run(args: argparse.Namespace) -> int:
    if args.render is not None:
        check_output(args.render, "picture (--render)", (".png", ".html"))
    if args.out is not None:
        check_output(args.out, "motion file (--out)", (".csv",))
    if args.food == "all":
        return run_meal(args)
    trunk, plan = make_plan(args)
    if args.out:
        meta = MotionMeta.for_trunk(
            trunk.config, source="trunkbot plan " + shlex.join(sys.argv[2:] or [args.food]),
            rate_hz=trunk.config.bus.rate_hz, food=plan.food.kind, grasp=plan.grasp,
            side=plan.side, mouth=plan.mouth_mode, scaling=plan.scaling)
        write_motion(args.out, meta, plan.trajectory)
    if args.render:
        from trunkbot.viz.plan import render_plan

        render_plan(trunk.model, plan, args.render)
    if args.json:
        out = plan_json(trunk, plan)
        out.update({"out": args.out, "render": args.render})
        emit_json(out)
        return 0
    print(f"{plan.food.kind}: {plan.grasp} from the {plan.side}, to the mouth by "
          f"{plan.mouth_mode}; {plan.duration_s:.2f} s, {plan.trajectory.times.size} samples")
    print(f"{'phase':<12} {'start_s':>8} {'duration_s':>10}  converged")
    for s in plan.scenes:
        print(f"{s.name:<12} {s.start_s:8.2f} {s.duration_s:10.2f}  {s.converged}")
    print(f"grasp error {plan.grasp_error_m * 1000:.2f} mm, mouth error "
          f"{plan.mouth_error_m * 1000:.1f} mm, max joint speed {plan.max_joint_speed_dps:.1f} "
          f"deg/s, min clearance {plan.min_clearance_m * 1000:.1f} mm")
    print(f"worst servo load: {plan.load.describe()}")
    if args.out:
        print(f"motion file: {args.out}")
    if args.render:
        print(f"picture: {args.render}")
    return 0
