"""`trunkbot size [--config F] [--json] [--write OUT.yaml]`: the lightest servos that hold it.

Plans every feed of the feeding workspace (the built-in scenes and the feeding benchmark's grid
of food positions relative to the trunk's length; grid points no catalogue servo can hold are
left out and listed),
then chooses, from the tip to the root, the lightest servo for each joint and axis that holds
the worst gravity load with food at or below ``mass.max_load_fraction`` of its stall torque
(`trunkbot.behaviors.sizing`). ``--write`` writes the config with that servo map.
Exit codes: 0 sized, 2 bad input, 3 a joint no catalogue servo can hold.
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import yaml

from trunkbot.behaviors.fit import trunk_fit
from trunkbot.behaviors.foods import load_foods
from trunkbot.behaviors.sizing import Sizing, default_catalogue, size_servos
from trunkbot.behaviors.workspace import Placement, Workspace, default_placements, sample_workspace
from trunkbot.commands._output import emit_json
from trunkbot.config import default_config_path
from trunkbot.errors import UsageError
from trunkbot.files import builtin, check_output, load_yaml
from trunkbot.hardware.control_table import MODELS
from trunkbot.trunk import load


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--write", metavar="OUT.yaml", help="write the config with the chosen servos")
    p.add_argument("--models", metavar="A,B,...",
                   help="the catalogue to choose from (default: every X-series model known)")
    p.add_argument("--food", action="append", metavar="KIND",
                   help="size for this food only (repeatable; default: every food)")
    p.add_argument("--scenes-only", action="store_true",
                   help="only the built-in scenes, not the grid of placements (faster)")
    p.add_argument("--at", nargs=4, action="append", metavar=("KIND", "X", "Y", "Z"),
                   help="also size for KIND at (X, Y, Z) m, the food's centre on a table at "
                        "its bottom (repeatable, e.g. a placement the load check refused)")
    p.add_argument("--mixed-joints", action="store_true",
                   help="let one joint mix servos that need different supplies (a 5 V X330 "
                        "with a 12 V X430/X540); default: each joint on one supply")
    p.add_argument("--ignore-fit", action="store_true",
                   help="choose the lightest servos even where they do not fit their segment "
                        "(default: servos that fit first)")
    p.add_argument("--grid-only", action="store_true",
                   help="only the grid of placements (for a trunk too short for the scenes)")


def _catalogue(text: str | None) -> list[str]:
    if text is None:
        return default_catalogue()
    names = [m.strip() for m in text.split(",") if m.strip()]
    bad = [m for m in names if m not in MODELS]
    if not names or bad:
        raise UsageError(f"--models: unknown model {bad[0] if bad else text!r} (known: "
                         f"{', '.join(MODELS)})")
    return names


MAX_EXTRA_PLACEMENTS = 500


def _extra_placements(at: list[list[str]], foods: Any) -> list[Placement]:
    """The ``--at KIND X Y Z`` placements, checked: a known kind, finite metres."""
    if len(at) > MAX_EXTRA_PLACEMENTS:
        raise UsageError(f"--at is given {len(at)} times: at most {MAX_EXTRA_PLACEMENTS}")
    out = []
    for kind, *xyz in at:
        foods.food(kind)  # unknown kinds: exit 2
        try:
            pos = tuple(float(v) for v in xyz)
        except ValueError:
            raise UsageError(f"--at {kind} {' '.join(xyz)}: give X Y Z in metres, e.g. --at "
                             f"nut 0.33 -0.21 -0.37") from None
        if not all(math.isfinite(v) and abs(v) <= 10.0 for v in pos):
            raise UsageError(f"--at {kind} {' '.join(xyz)}: X Y Z must be finite metres "
                             f"within 10 m of the root")
        out.append(Placement(kind, position_m=(pos[0], pos[1], pos[2])))
    return out


def run(args: argparse.Namespace) -> int:
    if args.write is not None:
        check_output(args.write, "trunk configuration (--write)", (".yaml", ".yml"))
    catalogue = _catalogue(args.models)
    foods = load_foods()
    for kind in args.food or []:
        foods.food(kind)  # unknown kinds: exit 2
    trunk = load(args.config)
    if args.scenes_only and args.grid_only:
        raise UsageError("--scenes-only and --grid-only leave nothing to size against")
    placements = default_placements(foods, args.food, grid=not args.scenes_only,
                                    trunk_length_m=float(sum(trunk.config.lengths_m)))
    if args.grid_only:
        placements = [p for p in placements if p.scene is None]
    placements += _extra_placements(args.at or [], foods)
    ws = sample_workspace(trunk.model, placements, foods)
    sizing = size_servos(trunk.config, trunk.model, ws, catalogue,
                         one_supply_per_joint=not args.mixed_joints,
                         fit_segments=not args.ignore_fit)
    if args.write:
        _write(args, trunk.config, sizing)
    out = report(trunk.config, sizing, ws, catalogue)
    if args.json:
        out["written"] = args.write
        emit_json(out)
        return 0
    _print(out, args.write)
    return 0


def report(config: Any, sizing: Sizing, ws: Workspace, catalogue: list[str]) -> dict[str, Any]:
    """The JSON of `size`: per joint and axis, the whole trunk, the supplies."""
    by_slot = {(s.joint, s.role): s for s in config.servos}
    joints: list[dict[str, Any]] = []
    models = [(h.model, p.model) for h, p in zip(sizing.axes[::2], sizing.axes[1::2],
                                                 strict=True)]
    fits = trunk_fit(config, models)
    for a in sizing.axes:
        if a.role == "head":
            joints.append({"joint": a.joint,
                           "segment_mass_kg": round(float(sizing.segment_mass_kg[a.joint]), 4),
                           "fit": fits[a.joint].as_dict()})
        joints[-1][a.role] = {
            "id": by_slot[(a.joint, a.role)].id, "model": a.model,
            "mass_kg": round(a.mass_kg, 4), "worst_load_fraction": round(a.worst_load_fraction, 4),
            "torque_nm": round(a.torque_nm, 4),
            "stall_torque_nm": MODELS[a.model].stall_torque_nm,
            "pose": ws.describe_sample(a.sample)}
    counts: dict[str, int] = {}
    gripper = getattr(config, "gripper", None)
    for m in [a.model for a in sizing.axes] + ([gripper.model] if gripper else []):
        counts[m] = counts.get(m, 0) + 1
    parts = [{"model": m, "axes": c, "bodies": c // MODELS[m].axes,
              "mass_kg_each": MODELS[m].mass_kg, "emanual": MODELS[m].emanual}
             for m, c in sorted(counts.items())]
    supplies = [{"voltage_v": s.voltage_v, "models": list(s.models), "servos": s.servo_count,
                 "peak_current_a": round(s.peak_current_a, 3),
                 "stall_current_a": round(s.stall_current_a, 3)} for s in sizing.supplies]
    note = ("one supply feeds every servo" if len(supplies) == 1 else
            "these servos cannot share one supply: " + "; ".join(
                f"{', '.join(s['models'])} at {s['voltage_v']:g} V" for s in supplies))
    return {
        "ok": True, "config": config.name, "catalogue": catalogue,
        "max_load_fraction": sizing.max_load_fraction,
        "placements": {"planned": len(ws.placements) - len(ws.refused),
                       "refused": [p.describe() for p, _ in ws.refused],
                       "beyond_catalogue": [
                           {"placement": ws.placements[b.placement].describe(),
                            "joint": b.joint, "role": b.role,
                            "torque_nm": round(b.torque_nm, 3),
                            "fraction": round(b.fraction, 4)} for b in sizing.beyond]},
        "samples": ws.size, "joints": joints, "parts": parts,
        "servo_mass_kg": round(sum(a.mass_kg for a in sizing.axes), 4),
        "gripper": None if gripper is None else {"id": gripper.id, "model": gripper.model,
                                                 "mass_kg": gripper.mass_kg},
        "total_mass_kg": round(sizing.total_mass_kg, 4),
        "worst_load_fraction": round(max(a.worst_load_fraction for a in sizing.axes), 4),
        "supplies": supplies, "supply_note": note,
        "fit_note": fit_note(fits),
    }


def fit_note(fits: list[Any]) -> str:
    """One line: every pair fits its segment, or which joints are too short by how much."""
    short = [f for f in fits if not f.fits]
    if not short:
        return "every joint's servos fit its segment"
    return "servos longer than their segment: " + "; ".join(
        f"joint {f.joint} {f.bone_mm:.1f} mm, needs {f.needs_mm:.1f} ({f.arrangement})"
        for f in short) + " (docs/building.md)"


def _write(args: argparse.Namespace, config: Any, sizing: Sizing) -> None:
    src = Path(args.config) if args.config else default_config_path()
    if args.config and not src.exists():
        src = builtin("", args.config) or src  # a built-in config by name (prototype8)
    raw = load_yaml(src, "trunk configuration (YAML)")
    assert isinstance(raw, dict)
    by_slot = {(s.joint, s.role): s for s in config.servos}
    defaults = dict(raw.get("servo_defaults") or {})
    defaults.pop("model", None)
    servos = []
    for a in sizing.axes:
        s = by_slot[(a.joint, a.role)]
        entry: dict[str, Any] = {"joint": a.joint, "role": a.role, "id": s.id, "model": a.model}
        for key in ("direction", "offset_ticks", "min_ticks", "max_ticks"):
            if getattr(s, key) != defaults.get(key, {"direction": 1, "offset_ticks": 0,
                                                     "min_ticks": 0, "max_ticks": 4095}[key]):
                entry[key] = getattr(s, key)
        servos.append(entry)
    raw["servo_defaults"] = defaults
    raw["servos"] = servos
    head = (f"# {config.name}, servos chosen by `trunkbot size` (lightest that hold the feeding "
            f"workspace at <= {sizing.max_load_fraction:.0%} of stall torque)\n")
    Path(args.write).write_text(head + yaml.safe_dump(raw, sort_keys=False,
                                                      default_flow_style=None))


def _print(out: dict[str, Any], written: str | None) -> None:
    beyond = out["placements"]["beyond_catalogue"]
    print(f"{out['config']}: sized on {out['samples']} poses of "
          f"{out['placements']['planned'] - len(beyond)} planned feeds "
          f"({len(out['placements']['refused'])} not planned, {len(beyond)} beyond what any "
          f"catalogue servo holds)")
    for b in beyond:
        print(f"  not sized for: {b['placement']}: joint {b['joint']} {b['role']} would hold "
              f"{b['torque_nm']:.2f} N·m, {b['fraction']:.0%} of the strongest servo")
    print(f"{'joint':>5} {'axis':<6} {'model':<12} {'mass_kg':>8} {'load':>6}  pose")
    for j in out["joints"]:
        for role in ("head", "pitch"):
            a = j[role]
            print(f"{j['joint']:>5} {role:<6} {a['model']:<12} {a['mass_kg']:8.4f} "
                  f"{a['worst_load_fraction']:6.0%}  {a['pose']['placement']}, "
                  f"t={a['pose']['t_s']:.2f} s")
    print("parts: " + ", ".join(f"{p['bodies']} x {p['model']}" for p in out["parts"]))
    print(f"total mass {out['total_mass_kg']:.3f} kg (servos {out['servo_mass_kg']:.3f} kg)")
    for s in out["supplies"]:
        print(f"supply {s['voltage_v']:g} V for {', '.join(s['models'])}: {s['servos']} servos, "
              f"peak {s['peak_current_a']:.2f} A static, {s['stall_current_a']:.1f} A if all "
              f"stall")
    print(out["supply_note"])
    print(out["fit_note"])
    if written:
        print(f"config: {written}", file=sys.stdout)
