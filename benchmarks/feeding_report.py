"""benchmarks/results/feeding.md from the rows of benchmarks/feeding.py (one module, one idea:
the figures and their tables)."""

from __future__ import annotations

import datetime as dt
from collections import Counter

import numpy as np

CLEARANCE_KINDS = ("table", "items", "head", "self", "food", "pads", "pads_on_food")


def key_of(p: dict) -> str:
    """A placement's key in the cached and saved rows: trunk|food|x,y,z."""
    return f"{p['trunk']}|{p['food']}|{','.join(f'{v:.6f}' for v in p['pos'])}"


def _pct(a: int, b: int) -> str:
    return f"{a}/{b} ({100.0 * a / b:.0f} %)" if b else "0/0"


def _q(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else float("nan")


# The grasps the trunk's own rule refuses wherever the food is: a wrap on a trunk whose
# wrapping end has fewer than 4 joints (`trunkbot.behaviors.wrap_reach`, reason
# ``too_short_to_wrap``; prototype8 has 8 joints in all). Stated here, not asked of trunkbot,
# so that a change to the rule shows in the coverage instead of moving the denominator with
# it; tests/test_wrap_reach.py checks that the rule refuses exactly these.
TOO_SHORT_TO_WRAP = frozenset({("prototype8", "apple"), ("prototype8", "cabbage")})


def too_short(trunk: str, food: str) -> bool:
    """Does the trunk's own rule refuse this food's grasp wherever it is?"""
    return (trunk, food) in TOO_SHORT_TO_WRAP


def _joined(todo: list[dict], oracle: dict, run: dict) -> list[dict]:
    out = []
    for p in todo:
        k = key_of(p)
        row = run["rows"].get(k)
        if row is None:
            continue
        o = oracle.get(k, {})
        pose = bool(o.get("exists", False))
        inside = "into the" in o.get("rest", "")  # the resting trunk in the table/items/head
        near = bool(o.get("rest", "")) and not inside  # within the clearance, not touching
        start = not inside  # a feed can start there (moving clear first when ``near``)
        rule = too_short(p["trunk"], p["food"])
        # "exists": feasible — a grasp pose, a resting trunk not in anything, and a grasp the
        # trunk's own rule allows
        out.append({**p, **row, "pose": pose, "start": start, "inside": inside, "near": near,
                    "rule": rule, "exists": pose and start and not rule})
    return out


def _goal_reversal_rows(planned: list[dict]) -> list[str]:
    """The back-and-forth measure (tests/oracle/motion.goal_reversals), when the rows have it."""
    rows = [r for r in planned if "rev_moving" in r]
    if not rows:
        return []
    moving = [r["rev_moving"] for r in rows]
    small = [r.get("rev_small", 0) for r in rows]
    stops = [r["rev_at_stops"] for r in rows]
    return [f"| back-and-forth near goals (last 20 % of each scene, a servo's velocity changes "
            f"sign with > 2 °/s and > 1° of travel on both sides without coming to rest "
            f"between): plans with any; max per plan | "
            f"{_pct(sum(m > 0 for m in moving), len(rows))}; {max(moving)} |",
            f"| the same under 1° of travel: plans with any; largest travel (°) | "
            f"{_pct(sum(m > 0 for m in small), len(rows))}; "
            f"{max(r.get('rev_moving_deg', 0.0) for r in rows):.2f} |",
            f"| direction changes at planned stops in those windows (a key pose, everything "
            f"at rest, the next stretch turns a servo back): median; max per plan | "
            f"{np.median(stops):.0f}; {max(stops)} |"]


def summary(rows: list[dict]) -> dict:
    ex = [r for r in rows if r["exists"]]
    planned = [r for r in rows if r["reason"] == "planned"]
    checked_ok = [r for r in planned if not r.get("faults")]
    # CPU time (the machine is shared; rows without it, from older runs: wall time)
    t_all = [r.get("cpu_s", r["seconds"]) for r in rows]
    t_plan = [r.get("cpu_s", r["seconds"]) for r in planned]
    stab = [r["stability_deg"] for r in planned if "stability_deg" in r]
    pose = [r for r in rows if r["pose"]]
    return {
        "n": len(rows), "exists": len(ex), "pose": len(pose),
        "inside": sum(r["pose"] and r["inside"] for r in rows),
        "near": sum(r["pose"] and r["near"] for r in rows),
        "near_planned": sum(r["pose"] and r["near"] and r["reason"] == "planned"
                            for r in rows),
        "rule": sum(r["pose"] and r["start"] and r["rule"] for r in rows),
        "planned_where_exists": sum(r["reason"] == "planned" for r in ex),
        "planned_where_pose": sum(r["reason"] == "planned" for r in pose),
        "planned": len(planned), "clean": len(checked_ok),
        "t_med": _q(t_all, 50), "t_p95": _q(t_all, 95),
        "tp_med": _q(t_plan, 50), "tp_p95": _q(t_plan, 95),
        "stab_med": _q(stab, 50), "stab_p95": _q(stab, 95),
        "stab_max": max(stab) if stab else float("nan"), "stab_n": len(stab),
    }


def report(todo: list[dict], oracle: dict, runs: list[dict], quick: bool, machine: str
           ) -> str:
    now = f"{dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC"
    cmd = "benchmarks/feeding.py" + (" --quick" if quick else "")
    lines = [
        "# Feeding benchmark: coverage, refusals, collisions, motion quality, planning time",
        "",
        f"Report written {now} by `.venv/bin/python {cmd}` (see its docstring for the "
        "placements and the measures). Machine: " + machine + ".",
        "",
        "The grasp-pose solver and the collision checker are tests/oracle/ (independent of "
        "trunkbot's IK and planner; flesh = tapered capsules). *Feasible* = the solver finds "
        "a grasp pose, the resting trunk (where every feed starts and ends) is not in the "
        "table, an item or the head (tests/oracle/start.py: *inside*, an impossible scene), "
        "and the trunk's own rule allows the grasp (prototype8 may not wrap: "
        "`too_short_to_wrap`). *Near*: the resting trunk within the clearance, not touching: "
        "the feed moves clear first and settles back last, never closer (docs/planning.md). "
        "*Coverage* = plans / feasible placements (target >= 95 %), also over all placements "
        "with a grasp pose. *Clean* = no fault by the checker at any 100 Hz control cycle: "
        "no flesh closer than `planning.clearance_m` (10 mm) to the table, other items, the "
        "head, itself or (before the grasp, except the grasping flesh) the food, nor the "
        "gripper's pads (where the config has one) to any of those but the food, except a "
        "pinch's while its tip is on the food (`pads_on_food`: only no contact with the "
        "table) — at a "
        "relaxed start or end no closer than at rest — and within joint, velocity and "
        "acceleration limits. *Time*: CPU seconds per whole feed (`time.process_time`, one "
        "BLAS thread), refusals included.",
        "",
    ]
    trunks = list(dict.fromkeys(p["trunk"] for p in todo))
    # -- headline --------------------------------------------------------------------------
    lines += ["## Summary", "",
              "| planner | trunk | placements | grasp pose exists | of those, rest inside | "
              "a wrap the trunk is too short for | feasible | of those, rest near (planned) | "
              "coverage (of feasible) | coverage (of grasp pose exists) | clean plans | "
              "CPU per feed median / p95 (s) | planned feeds median / p95 (s) | "
              "stability median / p95 / max (°) |",
              "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in runs:
        for trunk in trunks:
            rows = [r for r in _joined(todo, oracle, run) if r["trunk"] == trunk]
            if not rows:
                continue
            s = summary(rows)
            lines.append(
                f"| {run['label']} | {trunk} | {s['n']} | {s['pose']} | {s['inside']} | "
                f"{s['rule']} | {s['exists']} | {s['near']} ({s['near_planned']}) | "
                f"{_pct(s['planned_where_exists'], s['exists'])} | "
                f"{_pct(s['planned_where_pose'], s['pose'])} | "
                f"{_pct(s['clean'], s['planned'])} | {s['t_med']:.2f} / {s['t_p95']:.2f} | "
                f"{s['tp_med']:.2f} / {s['tp_p95']:.2f} | {s['stab_med']:.1f} / "
                f"{s['stab_p95']:.1f} / {s['stab_max']:.1f} (n={s['stab_n']}) |")
    if len(runs) >= 2:
        lines += ["", _ratios(todo, oracle, runs)]
    for run in runs:
        lines += _run_section(todo, oracle, run, trunks)
    lines += _oracle_section(todo, oracle, trunks)
    return "\n".join(lines) + "\n"


def _ratios(todo: list[dict], oracle: dict, runs: list[dict]) -> str:
    base, new = runs[-1], runs[0]
    a = summary(_joined(todo, oracle, base))
    b = summary(_joined(todo, oracle, new))
    return (f"Ratios, {new['label']} / {base['label']} over both trunks: median time per feed "
            f"{b['t_med'] / a['t_med']:.2f}×, p95 {b['t_p95'] / a['t_p95']:.2f}×; coverage "
            f"{b['planned_where_exists']} vs {a['planned_where_exists']} of {a['exists']} feasible "
            f"placements.")


def _run_section(todo: list[dict], oracle: dict, run: dict, trunks: list[str]) -> list[str]:
    cpu = f", {run['cpu_s']:.0f} s CPU" if "cpu_s" in run else ""
    lines = ["", f"## Planner `{run['label']}` ({run['commit']}), run {run['when']}, "
             f"{run['wall_s']:.0f} s wall{cpu}", "", f"Machine at that run: {run['machine']}."]
    if run.get("every", 1) > 1:
        lines += ["", f"This run planned a seeded 1/{run['every']} of the placements only "
                  f"(`--every {run['every']}`, and the path-stability ones): "
                  f"{len(run['rows'])} placements."]
    for trunk in trunks:
        rows = [r for r in _joined(todo, oracle, run) if r["trunk"] == trunk]
        if not rows:
            continue
        lines += ["", f"### {run['label']} on {trunk}", "",
                  "| food / set | placements | grasp pose exists | feasible | planned | "
                  "coverage (of feasible) | planned, no pose found by the solver |",
                  "|---|---|---|---|---|---|---|"]
        groups = [(f"{f} grid", [r for r in rows if r["food"] == f and r["set"] == "grid"])
                  for f in dict.fromkeys(r["food"] for r in rows)]
        groups += [("random", [r for r in rows if r["set"] == "random"]), ("all", rows)]
        for name, g in groups:
            if not g:
                continue
            ex = [r for r in g if r["exists"]]
            pl = [r for r in g if r["reason"] == "planned"]
            lines.append(f"| {name} | {len(g)} | {sum(r['pose'] for r in g)} | {len(ex)} | "
                         f"{len(pl)} | "
                         f"{_pct(sum(r['reason'] == 'planned' for r in ex), len(ex))} | "
                         f"{sum(not r['pose'] for r in pl)} |")
        from trunkbot.behaviors.foods import load_foods
        grasp_of = {k: f.grasp for k, f in load_foods().foods.items()}
        by_grasp = []
        for grasp in ("pinch", "wrap"):
            ex = [r for r in rows if r["exists"] and grasp_of.get(r["food"]) == grasp]
            if ex:
                n = sum(r["reason"] == "planned" for r in ex)
                by_grasp.append(f"{grasp} {_pct(n, len(ex))}")
        if by_grasp:
            lines += ["", "Coverage (of feasible) by the food's grasp: " + ", ".join(by_grasp)
                      + "."]
        reasons = Counter(r["reason"] for r in rows if r["reason"] != "planned")
        lines += ["", "Refusals by reason (all placements): " +
                  (", ".join(f"`{k}` {v}" for k, v in reasons.most_common()) or "none") + "."]
        lines += _confusion(rows)
        examples = {}
        for r in rows:
            if r["reason"] != "planned" and r["reason"] not in examples:
                examples[r["reason"]] = f"{r['food']} at {r['pos']}: {r['message']}"
        if examples:
            lines += ["", "One message per reason:", ""]
            lines += [f"- `{k}`: {v}" for k, v in examples.items()]
        lines += _quality(rows)
    return lines


def _confusion(rows: list[dict]) -> list[str]:
    def outcome(r: dict) -> str:
        if r["reason"] == "planned":
            return "planned"
        if r["reason"] in ("out_of_reach", "rest_blocked", "too_short_to_wrap"):
            return f"refused: {r['reason']}"
        return "refused: other"

    def truth(r: dict) -> str:
        return ("feasible" if r["exists"] else "blocked" if r["pose"] and not r["start"]
                else "rule" if r["pose"] else "none")  # blocked: the resting trunk inside

    c = Counter((outcome(r), truth(r)) for r in rows)
    lines = ["", "Agreement of the planner with the independent solver and start check:", "",
             "| planner \\ oracle | grasp pose, feasible | grasp pose, rest inside | grasp "
             "pose, the trunk's rule refuses the grasp | no grasp pose found |",
             "|---|---|---|---|---|"]
    for o in ("planned", "refused: out_of_reach", "refused: rest_blocked",
              "refused: too_short_to_wrap", "refused: other"):
        lines.append(f"| {o} | {c[(o, 'feasible')]} | {c[(o, 'blocked')]} | "
                     f"{c[(o, 'rule')]} | {c[(o, 'none')]} |")
    oor = [r for r in rows if r["reason"] == "out_of_reach"]
    agree = sum(not r["pose"] for r in oor)
    blocked = [r for r in rows if not r["start"]]
    lines += ["", f"`out_of_reach` refusals the solver agrees with: {_pct(agree, len(oor))}; "
              f"placements without a grasp pose that the planner calls `out_of_reach`: "
              f"{_pct(agree, sum(not r['pose'] for r in rows))}; placements whose resting "
              f"trunk is inside something that the planner refuses as `rest_blocked`: "
              f"{_pct(sum(r['reason'] == 'rest_blocked' for r in blocked), len(blocked))}."]
    return lines


def _quality(rows: list[dict]) -> list[str]:
    planned = [r for r in rows if r["reason"] == "planned"]
    if not planned:
        return ["", "No plans, so no motion-quality figures."]
    kinds = Counter()
    for r in planned:
        for f in r["faults"]:
            kinds[f.split(" ")[0]] += 1
    lines = ["", f"Motion quality over the {len(planned)} plans:", "",
             "| measure | value |", "|---|---|",
             "| plans with a checker fault | "
             f"{_pct(sum(bool(r['faults']) for r in planned), len(planned))} |",
             "| faults by kind (plans) | " +
             (", ".join(f"{k} {v}" for k, v in kinds.most_common()) or "none") + " |"]
    for kind in CLEARANCE_KINDS:
        vals = [r["clearance"][kind] for r in planned if kind in r["clearance"]]
        if not vals:
            continue
        k = int(np.argmin(vals))
        worst = [r for r in planned if kind in r["clearance"]][k]
        lines.append(f"| min clearance to {kind} (mm): worst plan / median plan | "
                     f"{min(vals) * 1000:.1f} ({worst['food']} at {worst['pos']}, "
                     f"{worst['where'][kind]}) / {np.median(vals) * 1000:.1f} |")
    near = [r for r in planned if r.get("relaxed_s", 0.0) > 0.0]
    if near:
        lines.append(f"| plans with a relaxed start and end (the resting trunk within the "
                     f"clearance): count; the rest pose's clearance min / max (mm); how long "
                     f"they last, max (s) | {len(near)}; "
                     f"{min(r['rest_gap_m'] for r in near) * 1000:.1f} / "
                     f"{max(r['rest_gap_m'] for r in near) * 1000:.1f}; "
                     f"{max(r['relaxed_s'] for r in near):.2f} |")
    press = [r["press"] for r in planned if np.isfinite(r["press"])]
    if press:
        lines.append(f"| grasping flesh into the food before the grasp (mm, worst) | "
                     f"{-min(press) * 1000:.1f} |")
    lines += [
        f"| max velocity / limit (worst plan) | {max(r['vel'] for r in planned):.2f} |",
        f"| max acceleration / limit (worst plan) | {max(r['acc'] for r in planned):.2f} |",
        f"| max step per control cycle (°), worst plan; as a fraction of the slowest servo's "
        f"limit | {max(r['step_deg'] for r in planned):.2f}; "
        f"{max(r['step_fraction'] for r in planned):.2f} |",
        f"| velocity reversals near goals (last 20 % of each scene): plans with any; median; "
        f"max per plan | {_pct(sum(r['reversals'] > 0 for r in planned), len(planned))}; "
        f"{np.median([r['reversals'] for r in planned]):.0f}; "
        f"{max(r['reversals'] for r in planned)} |",
        *_goal_reversal_rows(planned),
        f"| feed duration (s): median / max | "
        f"{np.median([r['duration_s'] for r in planned]):.1f} / "
        f"{max(r['duration_s'] for r in planned):.1f} |",
    ]
    stab = [r["stability_deg"] for r in planned if "stability_deg" in r]
    refused = Counter(r["stability_refused"] for r in planned if "stability_refused" in r)
    if stab or refused:
        lines.append(f"| path stability, food moved 5 mm: max joint-space distance (°) "
                     f"median / p95 / max (n) | {_q(stab, 50):.1f} / {_q(stab, 95):.1f} / "
                     f"{max(stab) if stab else float('nan'):.1f} ({len(stab)}); the moved food "
                     f"refused: {sum(refused.values())} "
                     f"{dict(refused) if refused else ''} |")
    return lines


def _oracle_section(todo: list[dict], oracle: dict, trunks: list[str]) -> list[str]:
    lines = ["", "## The grasp-pose solver", "",
             "| trunk | placements | pose found | seconds per placement median / max | "
             "why not (the best try's failed test) |", "|---|---|---|---|---|"]
    for trunk in trunks:
        rs = [oracle[key_of(p)] for p in todo if p["trunk"] == trunk and key_of(p) in oracle]
        why = Counter(r["why"].split(" ")[0] + " " + r["why"].split(" ")[1]
                      for r in rs if not r["exists"] and " " in r["why"])
        secs = [r["seconds"] for r in rs]
        lines.append(f"| {trunk} | {len(rs)} | {sum(r['exists'] for r in rs)} | "
                     f"{_q(secs, 50):.2f} / {max(secs) if secs else 0:.2f} | "
                     f"{', '.join(f'{k} {v}' for k, v in why.most_common(6))} |")
    return lines
