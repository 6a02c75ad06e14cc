"""Success rate, independent check and time of the fixturing strategies over many seeds.

    python benchmarks/seed_sweep.py [--seeds 15] [--out benchmarks/out/seed_sweep.json]

Each seed draws a new bottle pose. Every solved plan goes through ``lgp_force.check`` (the
independent checker: torques, joint limits, collisions of every link densely along every
motion, contact geometry, timing). Prints one row per setting: solved / seeds, plans that
pass the check, median and max planning time, the fixtures chosen, and the seeds that
failed with their reason. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import domains.bottle as bottle
import lgp_force
from lgp_force.check import check_plan

CASES = [(), ("second_arm",), ("second_arm", "mats")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=15)
    ap.add_argument("--out", default="benchmarks/out/seed_sweep.json")
    args = ap.parse_args()
    print(f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}")
    print("| without | solved | pass check | median [s] | max [s] | fixtures | failed seeds |")
    print("|---|---|---|---|---|---|---|")
    rows = []
    for without in CASES:
        times, fixtures, solved, passed, failed = [], set(), 0, 0, []
        for seed in range(args.seeds):
            t = time.perf_counter()
            plan = lgp_force.solve(bottle.problem("fixturing", without=without, seed=seed),
                                   seed=seed)
            times.append(time.perf_counter() - t)
            if not plan.solved:
                failed.append((seed, plan.reason[:160]))
                continue
            solved += 1
            report = check_plan(plan.to_json())
            passed += report.ok
            if not report.ok:
                failed.append((seed, "check: " + report.violations[0]))
            fixtures.add([a for a in plan.to_json()["actions"] if a["contact"]][-1][
                "fixture"])
        row = {"without": list(without), "seeds": args.seeds, "solved": solved,
               "passed_check": passed, "median_s": statistics.median(times),
               "max_s": max(times), "times_s": times, "fixtures": sorted(fixtures),
               "failed": failed}
        rows.append(row)
        print(f"| {','.join(without) or '-'} | {solved}/{args.seeds} | {passed}/{solved} | "
              f"{row['median_s']:.2f} | {row['max_s']:.2f} | {', '.join(sorted(fixtures))} | "
              f"{' '.join(str(s) for s, _ in failed) or '-'} |", flush=True)
        for s, why in failed:
            print(f"    seed {s}: {why}")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": platform.platform(), "rows": rows}, f, indent=1)


if __name__ == "__main__":
    main()
