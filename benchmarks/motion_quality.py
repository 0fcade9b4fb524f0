"""Motion-quality benchmark (issue #9): limits at the control rate, clearance, back-and-forth
near goals and path stability of the feeding planner, on a seeded sample of the placements of
benchmarks/feeding.py where the independent solver finds a grasp pose — this tree's planner
and a git ref's (default main), in one run, checked by the same oracle (tests/oracle/).

    .venv/bin/python benchmarks/motion_quality.py                 # 20 per trunk, vs main
    .venv/bin/python benchmarks/motion_quality.py --per-trunk 40 --against main

Writes benchmarks/results/motion-quality.md. The measures are benchmarks/feeding.py's
(`_measure`): the largest |v|/v_max and |a|/a_max at the 100 Hz control rate; the smallest
flesh clearance to itself and to anything (table, items, head, itself, the food before the
grasp); back-and-forth near goals (`oracle.motion.goal_reversals`: in the last 20 % of a
scene a servo's velocity changes sign with > 2 °/s and > 1° of travel on both sides without
the motion coming to rest between); path stability (the food moved 5 mm, the joint-space
Hausdorff distance between the two paths).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

import feeding as fb  # noqa: E402
from feeding_report import key_of  # noqa: E402


def sample(per_trunk: int, seed: int) -> list[dict]:
    """A seeded sample of the placements the grasp-pose cache of benchmarks/feeding.py has
    answered "a pose exists" for (run that benchmark first to fill it)."""
    raw = json.loads(fb.CACHE.read_text()) if fb.CACHE.exists() else {}
    oracle = raw.get("rows", {}) if raw.get("oracle") == fb.oracle_version() else {}
    out = []
    for t in fb.TRUNKS:
        ps = [p for p in fb.placements(t, fb._spec(t).length, False)
              if oracle.get(key_of(p), {}).get("exists")]
        pick = np.random.default_rng(seed).permutation(len(ps))[:per_trunk]
        chosen = set(sorted(pick))
        # and every path-stability placement (2 per food: the wraps' too, where nearby
        # placements once converged to different wraps)
        out += [ps[i] for i in sorted(chosen)] + [p for k, p in enumerate(ps)
                                                   if p["stable"] and k not in chosen]
    return out


def _q(v: list[float], q: float) -> str:
    return f"{np.percentile(v, q):.2f}" if v else "-"


def table(runs: list[dict], todo: list[dict]) -> list[str]:
    lines = ["| planner | trunk | planned / with a grasp pose | checker faults | max v/limit | "
             "max a/limit | min self clearance (mm) | min clearance, any (mm) | "
             "back-and-forth: plans; max | under 1°: plans | at stops: median | "
             "stability median / p95 / max (°) | wall time median / p95 (s) | "
             "CPU time median / p95 (s) |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for run in runs:
        for t in fb.TRUNKS:
            rows = [run["rows"][key_of(p)] for p in todo if p["trunk"] == t]
            ok = [r for r in rows if r["reason"] == "planned"]
            if not ok:
                continue
            selfc = [r["clearance"].get("self", np.inf) * 1000 for r in ok]
            anyc = [min(r["clearance"].values()) * 1000 for r in ok]
            stab = [r["stability_deg"] for r in ok if "stability_deg" in r]
            secs = [r["seconds"] for r in rows]
            cpu = [r["cpu_s"] for r in rows]
            lines.append(
                f"| {run['label']} | {t} | {len(ok)}/{len(rows)} | "
                f"{sum(bool(r['faults']) for r in ok)} | {max(r['vel'] for r in ok):.2f} | "
                f"{max(r['acc'] for r in ok):.2f} | {min(selfc):.1f} | {min(anyc):.1f} | "
                f"{sum(r['rev_moving'] > 0 for r in ok)}; {max(r['rev_moving'] for r in ok)} | "
                f"{sum(r['rev_small'] > 0 for r in ok)} | "
                f"{np.median([r['rev_at_stops'] for r in ok]):.0f} | "
                f"{_q(stab, 50)} / {_q(stab, 95)} / "
                f"{max(stab) if stab else float('nan'):.2f} | "
                f"{_q(secs, 50)} / {_q(secs, 95)} | {_q(cpu, 50)} / {_q(cpu, 95)} |")
    return lines


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--per-trunk", type=int, default=20)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--against", default="main", help="a git ref ('' for none)")
    ap.add_argument("--out", type=Path, default=HERE / "results" / "motion-quality.md")
    ap.add_argument("--rows", type=Path, help="also write the raw rows here (JSON)")
    args = ap.parse_args(argv)
    todo = sample(args.per_trunk, args.seed)
    runs = [fb.run_planner("current", None, todo, fb.WORKERS)]
    if args.against:
        runs.append(fb.run_planner(args.against, fb.export_ref(args.against), todo, fb.WORKERS))
    if args.rows:
        args.rows.write_text(json.dumps(runs))
    faults = [f"- {run['label']} {k}: {'; '.join(r['faults'])}" for run in runs
              for k, r in run["rows"].items() if r.get("faults")]
    text = "\n".join([
        "# Motion quality of the feeding planner", "",
        f"`benchmarks/motion_quality.py --per-trunk {args.per_trunk} --seed {args.seed}"
        f"{' --against ' + args.against if args.against else ''}` (see its docstring for "
        f"the measures). {len(todo)} placements: a seeded sample of those where the "
        f"independent solver finds a grasp pose, and the path-stability ones.", "",
        *[f"- {run['label']}: {run['commit']}, {run['when']}, {run['wall_s']:.0f} s wall; "
          f"{run['machine']}" for run in runs], "",
        *table(runs, todo), "",
        "Checker faults:" if faults else "No checker faults.", *faults, ""])
    args.out.write_text(text)
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
