"""Mutation testing of the safety path with mutmut (benchmarks/results/mutation.md).

    nice -n 19 .venv/bin/python benchmarks/mutation.py run      # mutmut on every target (slow)
    .venv/bin/python benchmarks/mutation.py report              # the table, from mutants/

``run`` calls ``mutmut run`` (configuration: ``[tool.mutmut]`` in pyproject.toml, the test
selection there) for the functions of each target below; ``report`` reads mutmut's results in
``mutants/`` and prints, per target, how many mutants were killed, survived, timed out, and
how many of the survivors are listed in ``benchmarks/mutation_equivalent.toml`` as equivalent
(they cannot change what a user sees; each with its reason). A listed mutant that no longer
survives is reported as stale, so that the list cannot hide a change.
"""

from __future__ import annotations

import argparse
import json
import re
import subprocess
import sys
from collections import Counter
from importlib.metadata import version
from pathlib import Path

from machine import describe

ROOT = Path(__file__).resolve().parent.parent
MUTANTS = ROOT / "mutants"
EQUIVALENT = ROOT / "benchmarks" / "mutation_equivalent.toml"
EARLIER = ROOT / "benchmarks" / "results" / "mutation-earlier.txt"
# A uniform random sample of a target's mutants, when the machine could not run them all.
SAMPLES: dict[str, Path] = {}

# target: (meta file, mutant-name prefixes)
TARGETS: dict[str, tuple[str, tuple[str, ...]]] = {
    "trunkbot/safety.py": ("trunkbot/safety.py.meta", ("trunkbot.safety.",)),
    "goal path (ServoBus.write_goals)": (
        "trunkbot/hardware/servo_bus.py.meta",
        ("trunkbot.hardware.servo_bus.xǁServoBusǁwrite_goals__",)),
    "trunkbot/controller.py": ("trunkbot/controller.py.meta", ("trunkbot.controller.",)),
    "trunkbot/brake.py": ("trunkbot/brake.py.meta", ("trunkbot.brake.",)),
}
PATTERNS = ["trunkbot.safety.*", "trunkbot.hardware.servo_bus.xǁServoBusǁwrite_goals*",
            "trunkbot.controller.*",
            "trunkbot.brake.*"]

KILLED = {1, 3, -11, -9}  # a test failed, pytest crashed, or the mutant crashed the process
TIMEOUT = {36, 24, -24, 152, 255}
SURVIVED = {0}
NO_TESTS = {5, 33}


def statuses(meta: str, prefixes: tuple[str, ...]) -> dict[str, int | None]:
    path = MUTANTS / meta
    if not path.exists():
        return {}
    codes = json.loads(path.read_text())["exit_code_by_key"]
    return {k: v for k, v in codes.items() if k.startswith(prefixes)}


def classify(code: int | None) -> str:
    if code in KILLED:
        return "killed"
    if code in TIMEOUT:
        return "timeout"
    if code in SURVIVED:
        return "survived"
    if code in NO_TESTS:
        return "no tests"
    return "not run" if code is None else f"other ({code})"


def load_equivalent() -> dict[str, str]:
    """``"name" = "reason"`` lines of the list (a TOML subset: Python 3.10 has no tomllib)."""
    pairs = re.findall(r'^"([^"]+)"\s*=\s*"(.*)"\s*$', EQUIVALENT.read_text(), re.MULTILINE)
    return dict(pairs)


def earlier_verdicts() -> dict[str, str]:
    """``status name`` lines: verdicts of earlier passes (on a subset of today's tests) for
    mutants the last pass did not run again. A kill stays a kill when tests are added
    (mutmut's own rule); an earlier survivor may since be killed, so it counts as survived."""
    if not EARLIER.exists():
        return {}
    pairs = (line.split(None, 1) for line in EARLIER.read_text().splitlines()
             if line.strip() and not line.startswith("#"))
    return {name.strip(): status for status, name in pairs}


def first_pass_kills() -> set[str]:
    """The kills of the first pass (the lines before the second pass's header)."""
    if not EARLIER.exists():
        return set()
    text = EARLIER.read_text().split("\n# Pass 2", 1)[0]
    return {line.split(None, 1)[1].strip() for line in text.splitlines()
            if line.startswith("killed ")}


def report() -> int:
    equivalent = load_equivalent()
    earlier = earlier_verdicts()
    print(f"mutmut {version('mutmut')}; {describe('mutmut')}\n")
    print("| target | mutants | killed | timeout | survived | of which equivalent | "
          "no tests | not run | killed / checked non-equivalent | killed / checked |")
    print("|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    stale, open_survivors = [], []
    for name, (meta, prefixes) in TARGETS.items():
        codes = statuses(meta, prefixes)
        # a kill recorded in any pass stands (tests were only added since)
        kinds = {k: "killed" if earlier.get(k) == "killed" else
                 earlier.get(k, "not run") if v is None else classify(v)
                 for k, v in codes.items()}
        c = Counter(kinds.values())
        eq = [k for k, kind in kinds.items() if kind == "survived" and k in equivalent]
        stale += [k for k in equivalent if kinds.get(k) in ("killed", "timeout")]
        open_survivors += [k for k, kind in kinds.items()
                           if kind in ("survived", "no tests") and k not in equivalent]
        total = len(codes)
        checked = total - c["not run"]
        detected = c["killed"] + c["timeout"]
        score = detected / max(checked - len(eq), 1)
        raw = detected / max(checked, 1)
        print(f"| {name} | {total} | {c['killed']} | {c['timeout']} | {c['survived']} | "
              f"{len(eq)} | {c['no tests']} | {c['not run']} | **{100 * score:.1f} %** | "
              f"{100 * raw:.1f} % |")
    print("\n(killed includes timeouts; checked = every mutant but those not run; equivalent: "
          "benchmarks/mutation_equivalent.toml)")
    for name, path in SAMPLES.items():
        if path.exists():
            estimate(name, set(path.read_text().split()), earlier, equivalent)
    if stale:
        print("\nListed as equivalent but no longer surviving (remove from the list):")
        print("\n".join(f"- {k}" for k in stale))
    if open_survivors:
        print(f"\nSurvivors not classified ({len(open_survivors)}): `mutmut show NAME`")
        print("\n".join(f"- {k}" for k in sorted(open_survivors)))
    return 0


def estimate(name: str, sample: set[str], earlier: dict[str, str],
             equivalent: dict[str, str]) -> None:
    """The score of ``name`` estimated from a uniform random sample of its mutants, stratified:
    those an earlier pass killed are known kills; the rest's kill rate is the sample's."""
    meta, prefixes = TARGETS[name]
    codes = statuses(meta, prefixes)
    known = {k for k in codes if k in first_pass_kills()}  # fixed before the sample was drawn
    rest = [k for k in codes if k not in known]
    verdict = {k: "killed" if earlier.get(k) == "killed" else
               earlier.get(k) if codes[k] is None else classify(codes[k]) for k in rest}
    seen = [k for k in rest if k in sample and verdict[k] not in (None, "not run")]
    if not seen:
        return
    kinds = Counter("equivalent" if verdict[k] == "survived" and k in equivalent
                    else verdict[k] for k in seen)
    n = len(seen)
    p_kill = (kinds["killed"] + kinds["timeout"]) / n
    p_eq = kinds["equivalent"] / n
    half = 1.96 * (p_kill * (1 - p_kill) / n) ** 0.5
    total = len(codes)

    def score(p: float) -> float:
        return (len(known) + p * len(rest)) / (total - p_eq * len(rest))

    print(f"\n{name}: {len(known)} mutants killed by the first pass; of the other {len(rest)}, "
          f"a uniform random sample of {len(sample & set(rest))} was run, {n} of them "
          f"finished: {dict(kinds)}. Estimated killed / non-equivalent: "
          f"**{100 * score(p_kill):.1f} %** (95 % interval {100 * score(p_kill - half):.1f}-"
          f"{100 * min(score(p_kill + half), 1.0):.1f} %); killed / all: "
          f"{100 * (len(known) + p_kill * len(rest)) / total:.1f} %.")


def run(children: int) -> int:
    cmd = [str(ROOT / ".venv" / "bin" / "mutmut"), "run", "--max-children", str(children),
           *PATTERNS]
    return subprocess.call(["nice", "-n", "19", *cmd], cwd=ROOT)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("what", choices=["run", "report"])
    ap.add_argument("--max-children", type=int, default=2)
    args = ap.parse_args()
    if args.what == "run":
        rc = run(args.max_children)
        if rc:
            return rc
    return report()


if __name__ == "__main__":
    sys.exit(main())
