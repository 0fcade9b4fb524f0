"""`trunkbot feed FOOD …`: plan a feed and run it on the servos — or on the emulated chain.

Plan (as `trunkbot plan`), then the controller plays it: ease in from the present pose, the
three scenes, hold. The kinematic simulator follows what the servos did: the food is grasped,
carried and brought to the mouth (or not), and ``--render`` shows that, not the plan.
``feed all --scene FILE`` eats every item of the scene in turn (`trunkbot.behaviors.meal`).
Exit codes: 0 eaten, 2 bad input, 3 cannot be planned, 4 bus error, 5 stopped by a fault,
6 the motion ran but the food was not grasped or not brought to the mouth, 130 Ctrl-C
(decelerated, holding).
"""

from __future__ import annotations

import argparse
import dataclasses
import sys

import numpy as np

from trunkbot.behaviors.feeding import holding_frame
from trunkbot.behaviors.grasp import contact_points
from trunkbot.commands._motion_args import (
    add_target_arguments,
    check_motion_outputs,
    execution_summary,
    exit_code,
    print_outputs,
    progress_printer,
    stopped_text,
    target_from,
)
from trunkbot.commands._output import emit_json
from trunkbot.commands.plan import add_plan_arguments, make_meal, make_plan, plan_json
from trunkbot.config import load_config
from trunkbot.errors import ExitCode, UsageError
from trunkbot.execute import fault_plan, run_trajectory
from trunkbot.sim.chain import Chain
from trunkbot.sim.gripper import FoodAtTip
from trunkbot.sim.world import SceneSpec, simulate


def add_arguments(p: argparse.ArgumentParser) -> None:
    add_plan_arguments(p, moves=True)
    add_target_arguments(p)
    p.add_argument("--record", metavar="FILE.csv", help="record what the servos did")


def run(args: argparse.Namespace) -> int:
    target = target_from(args)
    check_motion_outputs(args)
    cfg = load_config(args.config)
    fault_plan(target.faults, cfg.bus_ids)  # a bad --fault is refused first
    if args.food == "all":
        return _run_meal(args, target)
    trunk, plan = make_plan(args)
    if target.dry_run and not plan.load_ok and args.load_check is None:
        print("trunkbot feed: note: on a --port this motion would be refused (the servo load "
              "above); a dry run only warns", file=sys.stderr)
    # A dry run starts with the trunk at rest (the straight trunk would stand in the table).
    on_chain = None
    if trunk.config.gripper is not None and not target.physics:
        # (with physics the gripper's pads close on the food by contact: no rule places it)
        def on_chain(chain: Chain) -> None:  # the food between the fingers if the tip is at it
            FoodAtTip(chain, trunk.model, trunk.config.gripper, plan.food_start_m,
                      plan.food.radius_m)
    ex = run_trajectory(trunk.config, plan.trajectory, target, record=args.record,
                        source=f"feed {plan.food.kind}", on_progress=progress_printer(args),
                        dry_run_start=plan.trajectory.angles[0], on_chain=on_chain,
                        check_grip=True,
                        physics_scene=physics_scene(args, plan) if target.physics else None)
    scene = _scene_of(trunk.model, plan)
    played = ex.executed()
    world = simulate(trunk.model, played.times, played.angles, scene, ex.gripper_track)
    drawn = world
    if ex.physics_world is not None:  # draw the food where the physics put it
        track = ex.physics_world.monitor.food_track(played.times)
        if track is not None:
            drawn = dataclasses.replace(world, food_path=track)
    if args.render or args.plot:
        from trunkbot.viz.output import draw_run

        draw_run(trunk.model, ex, plan.trajectory, render=args.render, plot=args.plot,
                 title=f"feed {plan.food.kind}: {plan.grasp} from the {plan.side} — "
                       f"{target.describe()}", scene=scene, world=drawn,
                 food_label=plan.food.kind)
    executed = {**execution_summary(ex, target.dry_run), **world.as_dict()}
    ok = ex.report.completed and world.grasped and world.reached_mouth
    food = (ex.physics or {}).get("food")
    if food is not None:
        # With physics the food's fate is what the contacts did; the kinematic rule's verdict
        # stays in the JSON under "kinematic" for comparison.
        executed["kinematic"] = world.as_dict()
        executed["grasped"] = food["fate"] in ("held", "dropped")
        executed["reached_mouth"] = bool(food["eaten"])
        ok = ex.report.completed and food["eaten"]
    if args.json:
        out = plan_json(trunk, plan)
        out.update({"target": target.describe(), "executed": executed, "render": args.render,
                    "plot": args.plot, "record": args.record, "ok": ok})
        emit_json(out)
    else:
        state = ("completed" if ex.report.completed
                 else f"STOPPED: {stopped_text(ex, target.dry_run)}")
        print(f"feed {plan.food.kind} ({plan.grasp} from the {plan.side}, {target.describe()}): "
              f"{state}")
        if food is not None:
            phys = ex.physics or {}
            worst = phys["worst_tracking"]
            print(f"  physics ({phys['engine']} {phys['version']}): food {food['fate']}, eaten: "
                  f"{food['eaten']}; worst tracking {worst['worst_tracking_deg']:.1f} deg "
                  f"({worst['servo']}, t={worst['worst_tracking_t_s']:.2f} s); tip sag up to "
                  f"{_mm(phys['tip_sag_max_m'])}")
        else:
            print(f"  grasped: {world.grasped}   reached the mouth: {world.reached_mouth}   "
                  f"closest to the mouth: food {_mm(world.food_to_mouth_min_m)}, tip "
                  f"{_mm(world.tip_to_mouth_min_m)}")
        loop = ex.report.loop
        print(f"  loop {loop.rate_hz:.1f} Hz, {loop.missed} missed deadlines, max cycle "
              f"{loop.max_cycle_ms:.1f} ms; {ex.bus_stats.get('retries', 0)} retries; "
              f"{ex.bus_stats.get('reboots', 0)} servo reboots; "
              f"{ex.report.safety.position_clamps} goals clamped at the limits")
        for problem in (world.table_contact, world.through_food):
            if problem:
                print(f"  warning: {problem}")
        print_outputs(args)
    if not ex.report.completed:
        print(f"trunkbot feed: stopped: {stopped_text(ex, target.dry_run)}", file=sys.stderr)
        return exit_code(ex)
    if not ok and food is not None:
        when = "" if food["t_s"] is None else f" at t={food['t_s']:.2f} s"
        gap = food["trunk_gap_min_m"]
        to_mouth = food["to_mouth_min_m"]
        print(f"trunkbot feed: physics: the {plan.food.kind} was {food['fate']}{when}, not eaten "
              f"(closest: trunk to food {_mm(gap if gap is not None else float('inf'))}, food to "
              f"mouth {_mm(to_mouth if to_mouth is not None else float('inf'))}; tip sag up to "
              f"{_mm((ex.physics or {})['tip_sag_max_m'])}); see docs/physics.md",
              file=sys.stderr)
        return ExitCode.NOT_EATEN
    if not ok:
        missed = "grasped the food" if not world.grasped else "brought it to the mouth"
        print(f"trunkbot feed: the motion ran, but the trunk never {missed} (closest: tip to "
              f"food {_mm(world.tip_to_food_min_m)}, food to mouth "
              f"{_mm(world.food_to_mouth_min_m)}); try another position or --mouth ik",
              file=sys.stderr)
        return ExitCode.NOT_EATEN
    return 0


def _scene_of(model, plan) -> SceneSpec:
    return SceneSpec(food_position=plan.food_start_m, food_radius_m=plan.food.radius_m,
                     food_length_m=plan.food.length_m, mouth=plan.mouth_m, table=plan.table,
                     grasp=plan.grasp,
                     grasp_points=tuple(int(k) for k in contact_points(model, plan.grasp)),
                     carry_point=holding_frame(model, plan.grasp))


def _run_meal(args: argparse.Namespace, target) -> int:
    """`feed all --scene FILE`: the planned feeds as one motion; the simulator follows each
    feed's part of what the servos did (its own food, grasped and brought to the mouth)."""
    if args.render or getattr(target, "physics", False):
        raise UsageError("--render and --physics follow one feed: feed the items one by one "
                         "(trunkbot feed KIND --scene FILE)")
    trunk, meal = make_meal(args)
    ex = run_trajectory(trunk.config, meal.trajectory, target, record=args.record,
                        source="feed all", on_progress=progress_printer(args),
                        dry_run_start=meal.trajectory.angles[0])
    played = ex.executed()
    results = []
    for c in meal.planned:
        end = c.start_s + c.plan.duration_s
        sel = (played.times >= c.start_s - 1e-9) & (played.times <= end + 1e-9)
        world = simulate(trunk.model, played.times[sel], played.angles[sel],
                         _scene_of(trunk.model, c.plan)) if sel.sum() > 1 else None
        results.append((c, world))
    eaten = [c for c, w in results if w is not None and w.grasped and w.reached_mouth]
    ok = ex.report.completed and len(eaten) == len(meal.courses)
    if args.json:
        out = meal.to_json()
        for item, (c, w) in zip([i for i in out["items"] if i["ok"]], results, strict=True):
            item["executed"] = w.as_dict() if w is not None else None
            item["eaten"] = c in eaten
        out.update({"target": target.describe(), "ok": ok, "eaten": len(eaten),
                    "executed": execution_summary(ex, target.dry_run), "record": args.record})
        emit_json(out)
    else:
        state = ("completed" if ex.report.completed
                 else f"STOPPED: {stopped_text(ex, target.dry_run)}")
        print(f"feed all ({target.describe()}): {state}; {len(eaten)} of "
              f"{len(meal.courses)} items eaten")
        for c in meal.courses:
            w = next((w for cc, w in results if cc is c), None)
            what = (f"NOT PLANNED ({c.reason})" if c.plan is None else
                    "eaten" if c in eaten else
                    "not grasped" if w is None or not w.grasped else "not brought to the mouth")
            print(f"  items[{c.index}] {c.kind:<8} {what}")
        print_outputs(args)
    if not ex.report.completed:
        print(f"trunkbot feed: stopped: {stopped_text(ex, target.dry_run)}", file=sys.stderr)
        return exit_code(ex)
    if len(eaten) < len(meal.planned):
        return ExitCode.NOT_EATEN
    return 0


def physics_scene(args: argparse.Namespace, plan):
    """The table and the planned food (its scene item's mass_kg if it gives one) for physics."""
    from trunkbot.behaviors.foods import load_scene
    from trunkbot.export.bodies import scene_bodies
    from trunkbot.sim.physics import PhysicsScene

    mass = plan.food.mass_kg
    if args.scene is not None:
        for item in load_scene(args.scene).items:
            if item.kind == plan.food.kind and np.allclose(item.position_m, plan.food_start_m):
                mass = item.mass_kg if item.mass_kg is not None else mass
    bodies = scene_bodies(plan.table.top_z_m, plan.table.edge_x_m,
                          [(plan.food.kind, plan.food_start_m, plan.food.radius_m, mass)])
    return PhysicsScene(bodies=bodies, food=0, mouth=np.asarray(plan.mouth_m, dtype=float))


def _mm(metres: float) -> str:
    return f"{metres * 1000:.0f} mm" if metres != float("inf") else "never"
