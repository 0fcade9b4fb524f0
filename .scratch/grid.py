"""Quick coverage/time over the issue's grid (not the benchmark: plan-eval owns that)."""
import sys, time, json, collections, numpy as np, trunkbot
from trunkbot.behaviors.feeding import FeedOptions, plan_feed
from trunkbot.behaviors.foods import load_foods
from trunkbot.motion.keyframes import load_keyframes
from trunkbot.errors import PlanError, UsageError
cfg = None if sys.argv[1] == "-" else sys.argv[1]
kinds = sys.argv[2].split(",")
planner = sys.argv[3] if len(sys.argv) > 3 else "optimise"
m = trunkbot.load(cfg).model
L = m.total_length
foods, keys = load_foods(), load_keyframes()
res = collections.Counter(); times = []; fails = []
for kind in kinds:
    r = foods.food(kind).radius_m
    for x in np.linspace(0.2, 0.6, 5) * L:
        for y in (-0.25 * L, 0.0, 0.25 * L):
            for zb in np.linspace(-0.45, -0.9, 4) * L:
                t = time.perf_counter()
                try:
                    plan_feed(m, kind, np.array([x, y, zb + r]), options=FeedOptions(load_check="off", planner=planner), foods=foods, keys=keys)
                    res[(kind, "ok")] += 1
                except (PlanError, UsageError) as e:
                    res[(kind, getattr(e, "reason", None) or type(e).__name__)] += 1
                    fails.append((kind, round(x,3), round(y,3), round(zb+r,3), getattr(e, "reason", None), str(e)[:160]))
                times.append(time.perf_counter() - t)
print(cfg, planner, dict(res))
print("time median %.2f p95 %.2f max %.2f" % (np.median(times), np.percentile(times, 95), max(times)))
for f in fails: print(f)
