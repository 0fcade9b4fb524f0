"""Feeding benchmark (issue #9): where does the planner feed, how well, how fast — measured
against an independent grasp-pose solver and collision checker (tests/oracle/).

    .venv/bin/python benchmarks/feeding.py                  # this tree's planner
    .venv/bin/python benchmarks/feeding.py --planners current,main   # and main's, same run
    .venv/bin/python benchmarks/feeding.py --planners current,keyframes  # and the baseline
    .venv/bin/python benchmarks/feeding.py --quick          # a smoke test (seconds)

Writes benchmarks/results/feeding.md (and, per planner, the raw rows as
benchmarks/results/feeding-LABEL.json, so a later run can `--reuse` them).

Placements, per trunk (the built-in default trunk and `prototype8`; L = the trunk's length):
- the grid: every food of foods.yaml at x = 0.2 … 0.6 L (5), y = -0.25, 0, 0.25 L, food centre
  z = -0.45, -0.6, -0.75, -0.9 L: 60 per food, each on a table at its bottom (`--at`);
- 200 random placements (seed 9), uniform in the half ball in front of the root (x >= 0.1 L,
  z <= 0, within L of P0), the foods in turn.
Plans use `--load-check off`. "A grasp pose exists" = tests/oracle/grasp_pose finds one
(cached in benchmarks/results/feeding-grasp-poses.json; `--fresh` recomputes). "Feasible" =
a grasp pose exists AND the resting trunk, where every feed starts, is clear of the scene
(tests/oracle/start.py): where it is not, every motion's first sample breaks the clearance,
so no plan can be clean and the right answer is a refusal (`rest_blocked`) AND the trunk's
own rule allows the grasp (a wrap on a trunk too short to wrap is `too_short_to_wrap` for the
CLI and the library alike: feeding_report.too_short). Coverage is counted over the feasible
placements; the report also gives it over all placements with a grasp pose, and the numbers
the start check and the rule take out.

Each plan is checked at the control rate by tests/oracle/motion (tapered-capsule flesh vs the
table, the other items, the head, itself and — before the grasp — the food; joint, velocity and
acceleration limits), and measured: velocity reversals near each scene's goal (the last 20 % of
every scene), the largest step per control cycle, and path stability at two grid points per
food (y = 0.25 L, off the midline whose crossing mirrors the motion; x = 0.3, 0.5 L;
z = -0.6 L): the food moved 5 mm (seeded horizontal direction), planned again, the Hausdorff
distance in joint space between the two paths (2-norm over all servos, phase by phase: timing
differences do not count).
"""

from __future__ import annotations

import os

# The grasp-pose solver's SVDs are small: one BLAS thread per process (2-core machine).
for _var in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

import argparse  # noqa: E402
import datetime as dt  # noqa: E402
import hashlib  # noqa: E402
import json  # noqa: E402
import multiprocessing as mp  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import tempfile  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

HERE = Path(__file__).resolve().parent
ROOT = HERE.parent
sys.path.insert(0, str(ROOT / "tests"))  # the independent oracle
sys.path.insert(0, str(HERE))

from feeding_report import key_of, report  # noqa: E402
from machine import describe  # noqa: E402

TRUNKS = {"thesis": None, "prototype8": "prototype8"}  # built-in configs
FOODS = ("nut", "banana", "carrot", "apple", "cabbage")
GRID_X = (0.2, 0.3, 0.4, 0.5, 0.6)
GRID_Y = (-0.25, 0.0, 0.25)
GRID_Z = (-0.45, -0.6, -0.75, -0.9)
RANDOM_N = 200
RANDOM_SEED = 9
DISPLACE_M = 0.005
# path stability: 2 grid points per food, off the midline (at y = 0 a 5 mm move may cross it,
# and the thesis's side rule then rightly mirrors the whole motion)
STABLE_X, STABLE_Y, STABLE_Z = (0.3, 0.5), 0.25, (-0.6,)
TABLE_EDGE_MARGIN_M = 0.03  # the --at table's near edge, in front of the food (foods.py)
WORKERS = 2
RESULTS = HERE / "results"
CACHE = RESULTS / "feeding-grasp-poses.json"


# ---------------------------------------------------------------------------------------------
# Placements


def placements(trunk: str, length: float, quick: bool) -> list[dict]:
    out = []
    if quick:
        for food, (x, y, z) in (("nut", (0.35, 0.05, -0.7)), ("apple", (0.3, 0.1, -0.7)),
                                ("nut", (0.9, 0.0, -0.2))):
            out.append({"trunk": trunk, "food": food, "set": "grid", "stable": food == "nut",
                        "pos": [round(v * length, 6) for v in (x, y, z)]})
        return out
    for food in FOODS:
        for x in GRID_X:
            for y in GRID_Y:
                for z in GRID_Z:
                    stable = y == STABLE_Y and x in STABLE_X and z in STABLE_Z
                    out.append({"trunk": trunk, "food": food, "set": "grid", "stable": stable,
                                "pos": [round(v * length, 6) for v in (x, y, z)]})
    rng = np.random.default_rng(RANDOM_SEED)
    k = 0
    while k < RANDOM_N:
        p = rng.uniform([0.1, -1.0, -1.0], [1.0, 1.0, 0.0]) * length
        if np.linalg.norm(p) > length:
            continue
        out.append({"trunk": trunk, "food": FOODS[k % len(FOODS)], "set": "random",
                    "stable": False, "pos": [round(float(v), 6) for v in p]})
        k += 1
    return out


# ---------------------------------------------------------------------------------------------
# The oracle: does a grasp pose exist?


def oracle_version() -> str:
    h = hashlib.sha256()
    # the files the grasp-pose answers depend on (not the motion checker's)
    for name in ("spec.py", "kinematics.py", "collision.py", "grasp_pose.py"):
        f = ROOT / "tests" / "oracle" / name
        h.update(f.read_bytes())
    return h.hexdigest()[:12]


def _scene(food_pos: np.ndarray, radius: float, others=()):
    from oracle.collision import Scene
    return Scene(float(food_pos[2] - radius), float(food_pos[0] - radius - TABLE_EDGE_MARGIN_M),
                 food_pos, radius, tuple(others))


_SPECS: dict = {}


def _spec(trunk: str):
    if trunk not in _SPECS:
        from oracle.spec import load_spec
        _SPECS[trunk] = load_spec(TRUNKS[trunk])
    return _SPECS[trunk]


def _oracle_group(group: list[dict]) -> list[dict]:
    """Solve one (trunk, food, set) group in order, warm-starting from the last solutions."""
    from oracle.grasp_pose import solve

    from trunkbot.behaviors.foods import load_foods
    foods = load_foods()
    out, warm = [], []
    for p in group:
        food = foods.foods[p["food"]]
        spec = _spec(p["trunk"])
        t0 = time.perf_counter()
        res = solve(spec, _scene(np.array(p["pos"]), food.radius_m), food.grasp,
                    warm=warm[-2:])
        if res.found:
            warm.append(res.angles)
        out.append({"key": key_of(p), "exists": bool(res.found), "why": res.why,
                    "seconds": time.perf_counter() - t0})
    return out


def grasp_poses(todo: list[dict], fresh: bool, workers: int) -> dict[str, dict]:
    version = oracle_version()
    cache: dict = {}
    if CACHE.exists() and not fresh:
        raw = json.loads(CACHE.read_text())
        if raw.get("oracle") == version:
            cache = raw["rows"]
    missing = [p for p in todo if key_of(p) not in cache]
    groups: dict[tuple, list[dict]] = {}
    for p in missing:
        groups.setdefault((p["trunk"], p["food"], p["set"]), []).append(p)
    # split big groups so two workers share the load; each part warm-starts on its own
    parts = [g[i:i + 20] for g in groups.values() for i in range(0, len(g), 20)]
    if parts:
        print(f"grasp-pose solver: {len(missing)} placements ...", file=sys.stderr)
        for rows in _map(_oracle_group, parts, workers, None):
            for r in rows:
                cache[r.pop("key")] = r
        CACHE.parent.mkdir(parents=True, exist_ok=True)
        CACHE.write_text(json.dumps({"oracle": version, "rows": cache}, indent=0))
    return cache


def start_checks(todo: list[dict], oracle: dict[str, dict]) -> dict[str, dict]:
    """Each placement's oracle row with ``rest``: '' when the resting trunk is clear of its
    scene (tests/oracle/start.py), else why not: no plan can start there."""
    from oracle.start import rest_why_not

    from trunkbot.behaviors.foods import load_foods
    foods = load_foods()
    out = {}
    for p in todo:
        k = key_of(p)
        if k in oracle:
            scene = _scene(np.array(p["pos"]), foods.foods[p["food"]].radius_m)
            out[k] = {**oracle[k], "rest": rest_why_not(_spec(p["trunk"]), scene)}
    return out


# ---------------------------------------------------------------------------------------------
# The planner under test (imported from its own tree in worker processes)


def _use_tree(tree: str | None) -> None:
    if tree:
        sys.path.insert(0, tree)


_MODELS: dict = {}


def _model(trunk: str):
    if trunk not in _MODELS:
        import trunkbot
        _MODELS[trunk] = trunkbot.load(TRUNKS[trunk]).model
    return _MODELS[trunk]


def _plan(trunk: str, food: str, pos: np.ndarray, planner: str = "optimise"):
    """(plan | None, reason, message, seconds)."""
    from trunkbot.behaviors.feeding import FeedOptions, plan_feed
    from trunkbot.errors import PlanError, TrunkbotError
    model = _model(trunk)
    t0 = time.perf_counter()
    opts = FeedOptions(load_check="off") if planner == "optimise" else \
        FeedOptions(load_check="off", planner=planner)
    try:
        plan = plan_feed(model, food, pos, options=opts)
        return plan, "planned", "", time.perf_counter() - t0
    except PlanError as exc:
        reason = getattr(exc, "reason", None) or "unlabelled"
        return None, str(reason), str(exc)[:160], time.perf_counter() - t0
    except TrunkbotError as exc:
        return None, f"error:{type(exc).__name__}", str(exc)[:160], time.perf_counter() - t0
    except Exception as exc:  # a crash is a finding, not a reason to stop the benchmark
        return None, f"crash:{type(exc).__name__}", str(exc)[:160], time.perf_counter() - t0


def _phases(plan) -> list[tuple[str, float, float]]:
    return [(p.name, float(p.start_s), float(p.end_s)) for p in plan.trajectory.phases]


def _measure(trunk: str, food_kind: str, pos: np.ndarray, plan) -> dict:
    from oracle import motion
    spec = _spec(trunk)
    traj = plan.trajectory
    phases = _phases(plan)
    grasp_t = phases[0][2] if phases else float(traj.times[-1])
    scene = _scene(pos, float(plan.food.radius_m))
    chk = motion.check(spec, traj.times, traj.angles, scene, plan.grasp, grasp_t, phases)
    rev = 0
    for _, a, b in phases:
        rev += motion.reversals(traj.times, traj.angles, b - 0.2 * (b - a), b)
    goal = motion.goal_reversals(traj.times, traj.angles, spec, phases)
    step_limit = float((spec.velocity / spec.rate_hz).min())
    return {"faults": chk.faults, "clearance": chk.clearance_m, "where": chk.where,
            "press": chk.contact_press_m, "vel": chk.velocity_fraction,
            "acc": chk.acceleration_fraction, "step_deg": float(np.degrees(chk.max_step_rad)),
            "step_fraction": chk.max_step_rad / step_limit, "reversals": rev,
            "rest_gap_m": chk.rest_gap_m, "relaxed_s": chk.relaxed_s,
            "rev_moving": goal.moving, "rev_small": goal.small, "rev_at_stops": goal.at_stops,
            "rev_moving_deg": goal.moving_deg,
            "duration_s": float(traj.duration_s), "side": plan.side}


def _plan_group(args: tuple[str | None, dict, list[dict], str]) -> list[dict]:
    _, specs, group, planner = args  # the tree is on sys.path already (the pool initializer)
    _SPECS.update(specs)  # this tree's specs: the same checks whichever planner is measured
    # imports and models before the clock: a worker's first placement would pay them
    import trunkbot.behaviors.feeding  # noqa: F401
    for p in group:
        _model(p["trunk"])
    out = []
    for p in group:
        pos = np.array(p["pos"], dtype=float)
        cpu = time.process_time()  # CPU time: the machine is shared, wall time is not ours
        plan, reason, msg, secs = _plan(p["trunk"], p["food"], pos, planner)
        row = {"key": key_of(p), "reason": reason, "message": msg, "seconds": secs,
               "cpu_s": time.process_time() - cpu}
        if plan is not None:
            row.update(_measure(p["trunk"], p["food"], pos, plan))
            if p["stable"]:
                seed = int(hashlib.sha256(key_of(p).encode()).hexdigest()[:8], 16)
                rng = np.random.default_rng(seed)
                a = rng.uniform(0, 2 * np.pi)
                moved = pos + DISPLACE_M * np.array([np.cos(a), np.sin(a), 0.0])
                plan2, reason2, _, _ = _plan(p["trunk"], p["food"], moved, planner)
                if plan2 is not None:
                    from oracle.motion import phase_distance
                    d = phase_distance((plan.trajectory.times, plan.trajectory.angles,
                                        _phases(plan)),
                                       (plan2.trajectory.times, plan2.trajectory.angles,
                                        _phases(plan2)))
                    row["stability_deg"] = float(np.degrees(d))
                else:
                    row["stability_refused"] = reason2
        out.append(row)
    return out


def _map(fn, items: list, workers: int, tree: str | None,
         deadline: float | None = None) -> list:
    """``fn`` over ``items`` in order; with ``deadline`` (time.time()), the results of the
    items finished by then, a prefix of ``items`` (the rest are not run)."""
    if workers <= 1:
        _use_tree(tree)
        out = []
        for x in items:
            if deadline is not None and time.time() > deadline:
                break
            out.append(fn(x))
        return out
    ctx = mp.get_context("spawn")  # a fresh interpreter: it imports the tree's own trunkbot
    with ctx.Pool(workers, initializer=_use_tree, initargs=(tree,)) as pool:
        if deadline is None:
            return pool.map(fn, items, chunksize=1)
        out = []
        it = pool.imap(fn, items, chunksize=1)
        for _ in items:
            try:
                out.append(it.next(timeout=max(1.0, deadline - time.time())))
            except mp.TimeoutError:
                break
            if time.time() > deadline:
                break
        pool.terminate()
        return out


def sample_rank(todo: list[dict]) -> list[int]:
    """Each placement's rank in the seeded order that `--every K` samples: K keeps the
    path-stability placements and those of rank < len // K."""
    rank = [0] * len(todo)
    for r, k in enumerate(np.random.default_rng(RANDOM_SEED).permutation(len(todo))):
        rank[int(k)] = r
    return rank


def sample(todo: list[dict], every: int) -> list[dict]:
    """The seeded 1/``every`` of the placements, and the path-stability ones (a stride would
    pick one food only)."""
    if every <= 1:
        return list(todo)
    rank = sample_rank(todo)
    return [p for k, p in enumerate(todo) if rank[k] < len(todo) // every or p["stable"]]


def run_planner(label: str, tree: str | None, todo: list[dict], workers: int,
                planner: str = "optimise", deadline: float | None = None) -> dict:
    """Plan every placement of ``todo``, in the seeded sampling order (the path-stability
    ones first): a run stopped at ``deadline`` has planned a prefix of that order, which
    holds whole `--every K` samples."""
    specs = {t: _spec(t) for t in dict.fromkeys(p["trunk"] for p in todo)}
    rank = sample_rank(todo)
    order = sorted(range(len(todo)), key=lambda k: (not todo[k]["stable"], rank[k]))
    ordered = [todo[k] for k in order]
    parts = [(tree, specs, ordered[i:i + 10], planner) for i in range(0, len(ordered), 10)]
    print(f"planner {label}: {len(todo)} placements ...", file=sys.stderr)
    t0, cpu0 = time.perf_counter(), _children_cpu()
    rows = [r for rows in _map(_plan_group, parts, workers, tree, deadline) for r in rows]
    wall = time.perf_counter() - t0
    return {"label": label, "when": f"{dt.datetime.now(dt.timezone.utc):%Y-%m-%d %H:%M} UTC",
            "commit": _commit(tree), "wall_s": wall, "cpu_s": _children_cpu() - cpu0,
            "machine": describe("scipy"), "rows": {r.pop("key"): r for r in rows}}


def _children_cpu() -> float:
    """CPU seconds (user + system) of this process and its finished children."""
    import resource
    me, kids = (resource.getrusage(w) for w in (resource.RUSAGE_SELF,
                                                 resource.RUSAGE_CHILDREN))
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _commit(tree: str | None) -> str:
    if tree:
        stamp = Path(tree) / ".commit"
        return stamp.read_text().strip() if stamp.exists() else tree
    try:
        return subprocess.run(["git", "-C", str(ROOT), "describe", "--always", "--dirty"],
                              capture_output=True, text=True, check=True).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "?"


def export_ref(ref: str) -> str:
    """`git archive REF` into a temporary directory: that planner, untouched by this tree."""
    out = Path(tempfile.mkdtemp(prefix=f"trunkbot-{ref.replace('/', '_')}-"))
    sha = subprocess.run(["git", "-C", str(ROOT), "rev-parse", "--short", ref],
                         capture_output=True, text=True, check=True).stdout.strip()
    archive = subprocess.run(["git", "-C", str(ROOT), "archive", ref, "trunkbot"],
                             capture_output=True, check=True).stdout
    subprocess.run(["tar", "-x", "-C", str(out)], input=archive, check=True)
    (out / ".commit").write_text(f"{ref} {sha}\n")
    return str(out)


# ---------------------------------------------------------------------------------------------


def _deadline(hhmm: str) -> float:
    """time.time() of today's HH:MM UTC (tomorrow's if that has passed)."""
    h, m = (int(x) for x in hhmm.split(":"))
    now = dt.datetime.now(dt.timezone.utc)
    at = now.replace(hour=h, minute=m, second=0, microsecond=0)
    if at <= now:
        at += dt.timedelta(days=1)
    return at.timestamp()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="3 placements, the default trunk")
    ap.add_argument("--planners", default="current",
                    help="comma-separated: 'current' (this tree) and/or git refs (e.g. main)")
    ap.add_argument("--reuse", default="", help="comma-separated labels whose saved rows "
                    "(results/feeding-LABEL.json) join the report without re-running")
    ap.add_argument("--workers", type=int, default=WORKERS, help="processes (at most 2)")
    ap.add_argument("--fresh", action="store_true", help="recompute the grasp-pose cache")
    ap.add_argument("--every", type=int, default=1, metavar="K",
                    help="only a seeded 1/K of the placements (and the path-stability ones): "
                    "a shorter run; the report says so")
    ap.add_argument("--out", type=Path, default=RESULTS / "feeding.md")
    ap.add_argument("--stop-at", metavar="HH:MM", help="UTC: stop planning then, and report "
                    "the largest `--every K` sample (K = 1, 2, 4, 8, ...) planned in full")
    args = ap.parse_args(argv)
    workers = max(1, min(WORKERS, args.workers))
    trunks = ["thesis"] if args.quick else list(TRUNKS)
    every_todo = [p for t in trunks for p in placements(t, _spec(t).length, args.quick)]
    every = max(1, args.every)
    todo = sample(every_todo, every)
    deadline = _deadline(args.stop_at) if args.stop_at else None
    oracle = grasp_poses(todo, args.fresh, workers) if not args.quick else \
        {r.pop("key"): r for r in _oracle_group(todo)}
    oracle = start_checks(todo, oracle)
    runs = []
    for label in [s for s in args.planners.split(",") if s]:
        # 'keyframes': this tree's thesis baseline (`--planner keyframes`)
        tree = None if label in ("current", "keyframes") else export_ref(label)
        run = run_planner(label, tree, todo, workers,
                          "keyframes" if label == "keyframes" else "optimise", deadline)
        run["every"] = every
        if len(run["rows"]) < len(todo):  # stopped: the largest whole sample it planned
            k = every
            while any(key_of(p) not in run["rows"] for p in sample(every_todo, k)):
                k *= 2
            todo = sample(every_todo, k)
            keep = {key_of(p) for p in todo}
            print(f"stopped at {args.stop_at} UTC: {len(run['rows'])} placements planned; "
                  f"reporting --every {k} ({len(todo)})", file=sys.stderr)
            run["every"], run["rows"] = k, {x: r for x, r in run["rows"].items() if x in keep}
        runs.append(run)
        if not args.quick:
            (RESULTS / f"feeding-{label}.json").write_text(json.dumps(run))
    for label in [s for s in args.reuse.split(",") if s]:
        runs.append(json.loads((RESULTS / f"feeding-{label}.json").read_text()))
    text = report(todo, oracle, runs, quick=args.quick, machine=describe("scipy"))
    args.out.parent.mkdir(parents=True, exist_ok=True)
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
