"""Does the default trunk plan and feed, with the default load check, everywhere it should?

    nice .venv/bin/python benchmarks/feed_port.py                 # scenes + 1/8 of the benchmark
    nice .venv/bin/python benchmarks/feed_port.py --every 1       # every in-reach placement
    nice .venv/bin/python benchmarks/feed_port.py --via dry-run   # virtual time, no pty
    nice .venv/bin/python benchmarks/feed_port.py --limit 3       # a smoke run
    nice .venv/bin/python benchmarks/feed_port.py --scenes-only --patient-bus   # pty, loaded

For every item of every built-in scene, and for the feeding benchmark's placements
(`benchmarks/feeding.py`'s generator, the default trunk's) that are within reach of this
trunk, it runs, as a user would the two steps below. Within reach: the independent oracle
(tests/oracle/) finds a grasp pose there (its cache benchmarks/results/feeding-grasp-poses.json)
AND one that the trunk's servos hold with the food, at or below ``mass.max_load_fraction`` of
stall torque (tests/oracle/load.py: a static load from the servo data's masses, its own
kinematics and its own search; cached in benchmarks/results/feeding-holdable-poses.json).
A placement with a grasp pose but none that the servos hold is out of reach of this trunk
(counted apart, not planned):

1. ``trunkbot plan FOOD (--scene S | --at X Y Z) --load-check refuse --json`` (with
   ``--feed-only`` this step is left out: feed's own plan, the same call, says the same);
2. if that plans: ``trunkbot feed ... --port PTY --json`` against ``trunkbot virtual-bus
   --grip-width W`` (the emulated chain on a pseudo-terminal, an object of the food's width
   between the gripper's fingers at every close; a new emulator per feed, the trunk at power-up),
   or with ``--via dry-run`` ``trunkbot feed ... --dry-run`` (the same SDK code, the emulator
   in virtual time).

and tallies pass/fail by reason: a load-check refusal (``unsafe_load``) is this trunk's sizing;
every other planner refusal (``out_of_reach``, ``no_path``, ...) is planner coverage (issue 9)
and is tallied apart; a feed that plans but does not eat is listed with its exit code and why.
``--config F`` runs every command with that config; ``--patient-bus`` with the config's copy
that has 10 bus retries, a 2 s Bus Watchdog and a 3 s communication timeout (for a loaded
machine, where the emulator's pty thread can be starved past the SDK's reply timeout).
Writes benchmarks/results/feed-port.md and feed-port.json.
"""

from __future__ import annotations

import argparse
import datetime as dt
import json
import os
import signal
import subprocess
import sys
import time
from collections import Counter
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(ROOT / "tests"))  # the independent oracle

import feeding  # noqa: E402  (the benchmark's placement generator)
from feeding_report import key_of  # noqa: E402
from machine import describe  # noqa: E402

from trunkbot.behaviors.foods import builtin_scenes, load_foods, load_scene  # noqa: E402

RESULTS = HERE / "results"
CLI = [sys.executable, "-m", "trunkbot"]
COVERAGE = "coverage (issue 9)"


def benchmark_placements(every: int) -> tuple[list[dict], int, int]:
    """(in-reach placements of the default trunk, how many the benchmark has, how many the
    seeded 1/``every`` sample kept), chosen exactly as ``feeding.py --every K`` chooses."""
    todo = [p for t in feeding.TRUNKS
            for p in feeding.placements(t, feeding._spec(t).length, quick=False)]
    if every > 1:
        pick = np.random.default_rng(feeding.RANDOM_SEED).permutation(len(todo))
        chosen = set(pick[: len(todo) // every].tolist())
        todo = [p for k, p in enumerate(todo) if k in chosen or p["stable"]]
    todo = [p for p in todo if p["trunk"] == "thesis"]
    cache = json.loads(feeding.CACHE.read_text())
    if cache.get("oracle") != feeding.oracle_version():
        raise SystemExit(f"{feeding.CACHE}: made by another oracle version; run "
                         f"benchmarks/feeding.py first to refresh it")
    rows = cache["rows"]
    unknown = [p for p in todo if key_of(p) not in rows]
    if unknown:
        raise SystemExit(f"{len(unknown)} placements are not in {feeding.CACHE} (e.g. "
                         f"{key_of(unknown[0])}); run benchmarks/feeding.py --every {every}")
    reach = [p for p in todo if rows[key_of(p)]["exists"]]
    return reach, len(todo), len(reach)


HOLD_CACHE = RESULTS / "feeding-holdable-poses.json"


def hold_version(config: str | None) -> str:
    """The oracle files and the trunk's masses that the holdable answers depend on."""
    import hashlib

    from oracle.load import mass_spec

    import trunkbot

    h = hashlib.sha256()
    for name in ("spec.py", "kinematics.py", "collision.py", "grasp_pose.py", "load.py"):
        h.update((ROOT / "tests" / "oracle" / name).read_bytes())
    ms = mass_spec(trunkbot.load(config).model.config)
    for a in (ms.segment_kg, ms.stall_nm, np.array([ms.tip_kg, ms.limit])):
        h.update(np.round(a, 9).tobytes())
    return h.hexdigest()[:12]


def holdable_rows(todo: list[dict], config: str | None) -> dict[str, dict]:
    """Per placement (key_of): does the oracle find a grasp pose the servos hold?"""
    from oracle.load import holdable, mass_spec
    from oracle.spec import load_spec

    import trunkbot

    version = hold_version(config)
    cache: dict = {}
    if HOLD_CACHE.exists():
        raw = json.loads(HOLD_CACHE.read_text())
        if raw.get("version") == version:
            cache = raw["rows"]
    missing = [p for p in todo if key_of(p) not in cache]
    if missing:
        spec = load_spec(config)
        mass = mass_spec(trunkbot.load(config).model.config)
        foods = load_foods()
        print(f"holdable grasp poses: {len(missing)} placements ...", file=sys.stderr)
        for p in missing:
            food = foods.food(p["food"])
            r = holdable(spec, mass, feeding._scene(np.array(p["pos"]), food.radius_m),
                         food.grasp, food.mass_kg)
            cache[key_of(p)] = {"exists": r.exists, "holdable": r.holdable,
                                "fraction": r.fraction, "held_fraction": r.held_fraction,
                                "worst": r.worst, "torque_nm": r.torque_nm}
        HOLD_CACHE.write_text(json.dumps({"version": version, "rows": cache}, indent=0))
    return cache


def scene_placements() -> list[dict]:
    out = []
    for path in builtin_scenes():
        for kind in dict.fromkeys(it.kind for it in load_scene(path).items):
            out.append({"food": kind, "scene": path.stem, "set": "scene"})
    return out


def where(p: dict) -> list[str]:
    return ["--scene", p["scene"]] if "scene" in p else ["--at", *(f"{v:.6f}" for v in p["pos"])]


def describe_placement(p: dict) -> str:
    at = p["scene"] if "scene" in p else "(" + ", ".join(f"{v:.3f}" for v in p["pos"]) + ")"
    return f"{p['food']} {at}"


def run_json(argv: list[str], timeout: float) -> tuple[int, dict, str]:
    r = subprocess.run(CLI + argv, capture_output=True, text=True, timeout=timeout, cwd=ROOT)
    try:
        out = json.loads(r.stdout) if r.stdout.strip() else {}
    except json.JSONDecodeError:
        out = {}
    return r.returncode, out, r.stderr.strip().splitlines()[-1] if r.stderr.strip() else ""


def virtual_bus(width_m: float | None, config: list[str]) -> tuple[subprocess.Popen, str]:
    argv = CLI + ["virtual-bus", *config] + ([] if width_m is None else
                                             ["--grip-width", f"{width_m}"])
    proc = subprocess.Popen(argv, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            cwd=ROOT)
    assert proc.stdout is not None
    port = proc.stdout.readline().strip()
    if not port:
        proc.kill()
        raise SystemExit("trunkbot virtual-bus printed no port")
    return proc, port


def stop(proc: subprocess.Popen) -> None:
    proc.send_signal(signal.SIGINT)
    try:
        proc.wait(timeout=30)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait()


def patient_config(config: str | None) -> str:
    """A temporary copy of ``config`` with a bus that waits longer (``--patient-bus``)."""
    import tempfile

    import yaml

    from trunkbot.config import default_config_path
    from trunkbot.files import builtin, load_yaml

    source = default_config_path() if config is None else (builtin("", config) or Path(config))
    doc = load_yaml(source, "trunk configuration")
    doc["bus"] = {**(doc.get("bus") or {}), "retries": 10, "watchdog_ms": 2000,
                  "comm_timeout_ms": 3000}
    out = Path(tempfile.mkdtemp(prefix="feed-port-")) / "patient.yaml"
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return str(out)


def one(p: dict, via: str, foods, config: list[str], feed_only: bool = False) -> dict:
    food = foods.food(p["food"])
    row = {"placement": describe_placement(p), "set": p["set"], "food": p["food"],
           "scene": p.get("scene"), "pos": p.get("pos"),
           "grasp": food.grasp}
    t0 = time.monotonic()
    if feed_only:  # feed plans with the same default (refuse) load check: its JSON says
        code, plan, err = 0, {}, ""
    else:
        code, plan, err = run_json(["plan", p["food"], *where(p), "--load-check", "refuse",
                                    "--json", *config], timeout=600)
    row["plan_s"] = round(time.monotonic() - t0, 1)
    row["plan_exit"] = code
    if code != 0:
        reason = plan.get("reason") or f"exit {code}"
        row.update(result="load" if reason == "unsafe_load" else COVERAGE, reason=reason,
                   why=plan.get("error") or err)
        return row
    row["worst_load_margin"] = plan.get("worst_load_margin")
    t0 = time.monotonic()
    if via == "port":
        width = 2 * food.radius_m if food.grasp == "pinch" else None
        proc, port = virtual_bus(width, config)
        try:
            code, fed, err = run_json(["feed", p["food"], *where(p), "--port", port,
                                       "--load-check", "refuse", "--no-progress", "--json",
                                       *config], timeout=900)
        finally:
            stop(proc)
    else:
        # a dry run only warns about the load by default; --port refuses: refuse here too
        code, fed, err = run_json(["feed", p["food"], *where(p), "--dry-run", "--load-check",
                                   "refuse", "--no-progress", "--json", *config], timeout=900)
    row["feed_s"] = round(time.monotonic() - t0, 1)
    row["feed_exit"] = code
    ex = fed.get("executed") or {}
    if feed_only:
        row["worst_load_margin"] = fed.get("worst_load_margin")
        if code == 3:  # the plan was refused: the same tally as a refused `plan`
            reason = fed.get("reason") or "exit 3"
            row.update(result="load" if reason == "unsafe_load" else COVERAGE, reason=reason,
                       why=fed.get("error") or err)
            return row
    if code == 0 and fed.get("ok"):
        row.update(result="pass", reason="eaten")
    else:
        row.update(result="feed failed", reason=f"exit {code}",
                   why=ex.get("stopped") or fed.get("error") or err,
                   grasped=ex.get("grasped"), reached_mouth=ex.get("reached_mouth"))
    return row


def plan_beyond(p: dict, config: list[str]) -> dict:
    """What `plan` says at a placement the oracle finds no held grasp pose for (its search is
    a local one: the planner may find one it missed)."""
    code, plan, _ = run_json(["plan", p["food"], *where(p), "--load-check", "refuse", "--json",
                              *config], timeout=600)
    return {"plan": "plans" if code == 0 else (plan.get("reason") or f"exit {code}"),
            "plan_margin": plan.get("worst_load_margin")}


def report(rows: list[dict], meta: dict) -> str:
    lines = ["# Plan and feed the default trunk with the default load check (issue 10)", "",
             f"`{meta['command']}` — {meta['date']}, commit {meta['commit']}.", "",
             f"Machine: {meta['machine']}", "",
             f"Feeds {meta['via_text']}. Placements: every item of the {meta['scenes']} built-in "
             f"scenes" + ("." if meta["scenes_only"] else
                          f", and the feeding benchmark's placements for the default trunk "
                          f"(`benchmarks/feeding.py`'s generator; {meta['sample_text']}) where "
                          f"the oracle finds a grasp pose: {meta['in_reach']} of "
                          f"{meta['sampled']}, and one this trunk's servos hold with the food "
                          f"(tests/oracle/load.py): {meta['holdable']} of those, the "
                          f"placements within reach.")
             + ("" if meta["config"] is None else f" Config: `{meta['config']}`.")
             + (" The bus: 10 retries, a 2 s Bus Watchdog, a 3 s communication timeout "
                "(`--patient-bus`)." if meta["patient_bus"] else ""), "",
             "| set | placements | plan and feed pass | load-check refusal | planner coverage "
             "refusal (issue 9) | plans, feed fails |", "|---|---|---|---|---|---|"]
    for name in ("scene", "grid", "random", "all"):
        sub = [r for r in rows if name == "all" or r["set"] == name]
        if not sub:
            continue
        c = Counter(r["result"] for r in sub)
        lines.append(f"| {name} | {len(sub)} | {c['pass']} | {c['load']} | {c[COVERAGE]} | "
                     f"{c['feed failed']} |")
    margins = [r["worst_load_margin"] for r in rows if r.get("worst_load_margin") is not None]
    if margins:
        lines += ["", f"worst_load_margin over the {len(margins)} plans: max {max(margins):.3f}, "
                      f"median {float(np.median(margins)):.3f} (the load check refuses above "
                      f"0.8)."]
    by_reason = Counter((r["result"], r["reason"]) for r in rows if r["result"] != "pass")
    if by_reason:
        lines += ["", "Refusals and failures by reason:", "", "| kind | reason | count |",
                  "|---|---|---|"]
        lines += [f"| {k} | `{why}` | {n} |" for (k, why), n in sorted(by_reason.items())]
        lines += ["", "| placement | grasp | kind | reason | message |", "|---|---|---|---|---|"]
        for r in rows:
            if r["result"] != "pass":
                why = (r.get("why") or "").replace("|", "/")[:160]
                lines.append(f"| {r['placement']} | {r['grasp']} | {r['result']} | "
                             f"`{r['reason']}` | {why} |")
    if meta.get("beyond"):
        lines += ["", f"Out of reach of this trunk: {len(meta['beyond'])} placements where the "
                      f"oracle finds a grasp pose but none that the servos hold (its first "
                      f"pose's worst servo, with the food), and what `plan` (the default "
                      f"load check) says there: the oracle's search is a local one, and "
                      f"where the planner plans, the load check has found its whole motion "
                      f"held:", "",
                  "| placement | worst servo | torque | of stall | `plan` |",
                  "|---|---|---|---|---|"]
        lines += [f"| {b['placement']} | {b['worst']} | {abs(b['torque_nm']):.2f} N·m | "
                  f"{b['fraction']:.2f} | "
                  + (f"plans ({b['plan_margin']:.3f})" if b.get("plan") == "plans"
                     else f"`{b.get('plan', '')}`") + " |" for b in meta["beyond"]]
        planned = sum(b.get("plan") == "plans" for b in meta["beyond"])
        lines += ["", f"The planner plans {planned} of these {len(meta['beyond'])} with the "
                      f"refusing load check."]
    plan_s = [r["plan_s"] for r in rows]
    feed_s = [r["feed_s"] for r in rows if "feed_s" in r]
    lines += ["", f"Wall time: plan median {float(np.median(plan_s)):.1f} s"
                  + (f", feed median {float(np.median(feed_s)):.1f} s" if feed_s else "")
                  + f"; whole run {meta['wall_min']:.1f} min.", ""]
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--every", type=int, default=8, metavar="K",
                    help="a seeded 1/K of the benchmark's placements, as feeding.py --every K "
                         "(default 8; 1: all)")
    ap.add_argument("--via", choices=("port", "dry-run"), default="port")
    ap.add_argument("--limit", type=int, default=None, help="only the first N placements")
    ap.add_argument("--scenes-only", action="store_true", help="only the built-in scenes")
    ap.add_argument("--feed-only", action="store_true",
                    help="no separate `plan`: feed's own plan (the same planner, the same "
                         "refusing load check) gives the refusals and margins (half the time)")
    ap.add_argument("--config", default=None, help="run every command with this config")
    ap.add_argument("--patient-bus", action="store_true",
                    help="10 bus retries, 2 s watchdog, 3 s communication timeout")
    ap.add_argument("--out", type=Path, default=RESULTS / "feed-port.md")
    args = ap.parse_args(argv)
    os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
    foods = load_foods()
    every = max(1, args.every)
    bench, sampled, in_reach = benchmark_placements(every)
    held = {} if args.scenes_only else holdable_rows(bench, args.config)
    beyond = [p for p in bench if not held.get(key_of(p), {}).get("holdable", True)]
    bench = [p for p in bench if p not in beyond]
    todo = scene_placements() + ([] if args.scenes_only else bench)
    config = [] if args.config is None else ["--config", args.config]
    if args.patient_bus:
        config = ["--config", patient_config(args.config)]
    if args.limit is not None:
        todo = todo[: args.limit]
    start = time.monotonic()
    rows = []
    for k, p in enumerate(todo):
        row = one(p, args.via, foods, config, args.feed_only)
        rows.append(row)
        print(f"[{k + 1}/{len(todo)}] {row['placement']}: {row['result']} ({row['reason']})",
              file=sys.stderr, flush=True)
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                            text=True, cwd=ROOT).stdout.strip()
    meta = {"command": "nice .venv/bin/python benchmarks/feed_port.py"
                       + ("" if every == 8 else f" --every {every}")
                       + ("" if args.via == "port" else f" --via {args.via}")
                       + ("" if args.limit is None else f" --limit {args.limit}")
                       + (" --scenes-only" if args.scenes_only else "")
                       + (" --feed-only" if args.feed_only else "")
                       + ("" if args.config is None else f" --config {args.config}")
                       + (" --patient-bus" if args.patient_bus else ""),
            "date": dt.datetime.now(dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
            "commit": commit, "machine": describe("dynamixel-sdk"),
            "via_text": ("over a port: `trunkbot feed --port` against `trunkbot virtual-bus` "
                         "(the emulated chain on a pty, real time, the real SDK)"
                         if args.via == "port" else
                         "as dry runs: `trunkbot feed --dry-run` (the same SDK code; the "
                         "emulator in virtual time)"),
            "sample_text": ("all of them" if every == 1 else
                            f"the seeded 1/{every} sample `feeding.py --every {every}` takes"),
            "scenes": len(builtin_scenes()), "sampled": sampled, "in_reach": in_reach,
            "scenes_only": args.scenes_only, "config": args.config,
            "holdable": len(bench),
            "beyond": [{"placement": describe_placement(p), **held[key_of(p)],
                        **plan_beyond(p, config)} for p in beyond],
            "patient_bus": args.patient_bus,
            "wall_min": (time.monotonic() - start) / 60}
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(report(rows, meta))
    args.out.with_suffix(".json").write_text(json.dumps({"meta": meta, "rows": rows}, indent=1))
    print(args.out.read_text())
    return 0


if __name__ == "__main__":
    sys.exit(main())
