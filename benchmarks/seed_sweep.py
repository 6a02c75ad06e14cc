"""Success rate and time of the fixturing strategies over many seeds (not a test).

    python benchmarks/seed_sweep.py [--seeds 10]

Each seed draws a new bottle pose; prints one row per setting: solved / seeds, median
and max planning time, and the fixtures the plans chose.
"""

from __future__ import annotations

import argparse
import statistics
import time

import domains.bottle as bottle
import lgp_force

CASES = [(), ("second_arm",), ("second_arm", "mats")]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    args = ap.parse_args()
    print("| without | solved | median [s] | max [s] | fixtures |")
    print("|---|---|---|---|---|")
    for without in CASES:
        times, fixtures, solved = [], set(), 0
        for seed in range(args.seeds):
            t = time.perf_counter()
            plan = lgp_force.solve(bottle.problem("fixturing", without=without, seed=seed),
                                   seed=seed)
            times.append(time.perf_counter() - t)
            if plan.solved:
                solved += 1
                fixtures.add([a for a in plan.to_json()["actions"] if a["contact"]][-1][
                    "fixture"])
        print(f"| {','.join(without) or '-'} | {solved}/{args.seeds} | "
              f"{statistics.median(times):.2f} | {max(times):.2f} | "
              f"{', '.join(sorted(fixtures))} |", flush=True)


if __name__ == "__main__":
    main()
