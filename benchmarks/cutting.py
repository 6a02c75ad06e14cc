"""Cutting plans, motions included: success, independent check and time per setting.

    python benchmarks/cutting.py [--seeds 10] [--settings vise,board,board-two-arm]
                                 [--out benchmarks/out/cutting.json]

Each seed draws a new vegetable pose (on the table for ``vise``, on the board for the
board settings; ``domains/cutting/scene.py``). Every solved plan goes through
``lgp_force.check.plan_check``. Prints one row per setting: solved / seeds, plans passing the check,
median, quartiles and max planning time, the share of it spent building and solving
NLPs (keyframes, motions, relaxation programs), the strategies found, and the seeds that
failed with their reason. Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import sys
import time

import numpy as np

import domains.cutting as cutting
import lgp_force
from lgp_force.check.plan_check import check_plan


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--settings", default=",".join(cutting.SETTINGS))
    ap.add_argument("--time-limit", type=float, default=120.0, help="per plan [s]")
    ap.add_argument("--out", default="benchmarks/out/cutting.json")
    args = ap.parse_args()
    from lgp_force.output.sweep import publish

    table: list[str] = []  # the printed table, published at the end

    def emit(line: str) -> None:
        print(line, flush=True)
        table.append(line)

    emit(f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}")
    emit("| setting | vegetable | solved | pass check | median [s] | IQR [s] | max [s] "
          "| NLP share | strategy (grasp, fixture) | failed seeds |")
    emit("|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for setting in args.settings.split(","):
        times, nlp, strategies, solved, passed, failed = [], [], set(), 0, 0, []
        kind = cutting.problems.DEFAULT_VEGETABLE[setting]
        for seed in range(args.seeds):
            t = time.perf_counter()
            plan = lgp_force.solve(cutting.problem(setting, seed=seed), seed=seed,
                                   max_depth=cutting.MAX_DEPTH, time_limit_s=args.time_limit)
            times.append(time.perf_counter() - t)
            print(f"    {setting} seed {seed}: {plan.status.value} in {times[-1]:.2f} s",
                  file=sys.stderr, flush=True)
            tm = plan.timing or {}
            nlp.append((tm.get("nlp_build_s", 0.0) + tm.get("nlp_solve_s", 0.0)) /
                       max(tm.get("total_s", times[-1]), 1e-9))
            if not plan.solved:
                failed.append((seed, plan.reason[:160]))
                continue
            solved += 1
            d = plan.to_json()
            report = check_plan(d)
            passed += report.ok
            if not report.ok:
                failed.append((seed, "check: " + report.violations[0]))
            grasp = next(a["args"][2] for a in d["actions"] if a["name"] == "pick_knife")
            strategies.add(f"{grasp}, {d['actions'][-1]['fixture']}")
        q1, q3 = np.percentile(times, [25, 75])
        row = {"setting": setting, "vegetable": kind, "seeds": args.seeds, "solved": solved,
               "passed_check": passed, "median_s": statistics.median(times),
               "q1_s": float(q1), "q3_s": float(q3), "max_s": max(times), "times_s": times,
               "nlp_share": statistics.median(nlp), "strategies": sorted(strategies),
               "failed": failed}
        rows.append(row)
        emit(f"| {setting} | {kind} | {solved}/{args.seeds} | {passed}/{solved} | "
              f"{row['median_s']:.2f} | {q1:.2f}-{q3:.2f} | {row['max_s']:.2f} | "
              f"{100 * row['nlp_share']:.0f} % | {'; '.join(sorted(strategies))} | "
              f"{' '.join(str(s) for s, _ in failed) or '-'} |", flush=True)
        for s, why in failed:
            print(f"    seed {s}: {why}")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": platform.platform(), "rows": rows}, f, indent=1)

    print("published:", publish("cutting", "\n".join(table)))

if __name__ == "__main__":
    main()
