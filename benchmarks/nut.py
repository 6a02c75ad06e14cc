"""Nut plans over many seeds (the beam's pose random per seed), motions included.

    python benchmarks/nut.py [--seeds 10] [--out benchmarks/out/nut.json]

Cases: two arms (the second arm holds the beam), one arm (a weight goes on the beam),
one arm with a loose nut (``task.torque=0.5``: the fingers may do). Every solved plan goes
through ``lgp_force.check.plan_check``. Prints one row per case: solved / seeds, plans passing the
check, median / max planning time, the share of it in NLP solves and motions, the
strategies chosen, and the failed seeds with their reason. Not a test.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import statistics
import time

import domains.nut as nut
import lgp_force
from lgp_force.check.plan_check import check_plan

CASES = [("two arms", (), {}), ("one arm", ("second_arm",), {}),
         ("one arm, loose nut", ("second_arm",), {"task.torque": 0.5})]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--out", default="benchmarks/out/nut.json")
    args = ap.parse_args()
    from lgp_force.output.sweep import publish

    table: list[str] = []  # the printed table, published at the end

    def emit(line: str) -> None:
        print(line, flush=True)
        table.append(line)

    emit(f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}")
    emit("| case | solved | pass check | median [s] | max [s] | NLP share | motion share | "
          "strategies | failed seeds |")
    emit("|---|---|---|---|---|---|---|---|---|")
    rows = []
    for label, without, overrides in CASES:
        times, nlp, mot, strategies, solved, passed, failed = [], [], [], \
            collections.Counter(), 0, 0, []
        for seed in range(args.seeds):
            t = time.perf_counter()
            plan = lgp_force.solve(nut.problem("fixturing", without=without, seed=seed,
                                               overrides=overrides), seed=seed)
            dt = time.perf_counter() - t
            times.append(dt)
            tm = plan.timing
            nlp.append((tm.get("nlp_solve_s", 0.0) + tm.get("nlp_build_s", 0.0)) / dt)
            mot.append(tm.get("motion_s", 0.0) / dt)
            if not plan.solved:
                failed.append((seed, plan.reason[:200]))
                continue
            solved += 1
            report = check_plan(plan.to_json())
            passed += report.ok
            if not report.ok:
                failed.append((seed, "check: " + report.violations[0]))
            act = [a for a in plan.to_json()["actions"] if a["contact"]][-1]
            strategies[f"{act['contact']}/{act['fixture']}"] += 1
        row = {"case": label, "without": list(without), "overrides": overrides,
               "seeds": args.seeds, "solved": solved, "passed_check": passed,
               "median_s": statistics.median(times), "max_s": max(times), "times_s": times,
               "nlp_share": statistics.median(nlp), "motion_share": statistics.median(mot),
               "strategies": dict(strategies), "failed": failed}
        rows.append(row)
        emit(f"| {label} | {solved}/{args.seeds} | {passed}/{solved} | {row['median_s']:.2f} "
              f"| {row['max_s']:.2f} | {row['nlp_share']:.0%} | {row['motion_share']:.0%} | "
              f"{', '.join(f'{k} x{v}' for k, v in strategies.items())} | "
              f"{' '.join(str(s) for s, _ in failed) or '-'} |", flush=True)
        for s, why in failed:
            print(f"    seed {s}: {why}")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": platform.platform(), "rows": rows}, f, indent=1)

    print("published:", publish("nut", "\n".join(table)))

if __name__ == "__main__":
    main()
