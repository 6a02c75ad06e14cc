"""Success rate, independent check and time of the fixturing strategies over many seeds.

    python benchmarks/seed_sweep.py [--seeds 15] [--planner lgp|sampling]
        [--workers 2 | --scheduler tcp://HOST:PORT] [--out benchmarks/out/seed_sweep.json]

Each seed draws a new bottle pose. One Dask task per (setting, seed) (``lgp_force.output.sweep``:
a LocalCluster of single-threaded workers by default, or an existing cluster; results
streamed to ``--out``, an interrupted run resumes). Every solved plan goes through
``lgp_force.check.plan_check`` (the independent checker: torques, joint limits, collisions of every
link densely along every motion, contact geometry, timing). Prints one row per setting:
solved / seeds, plans that pass the check, median and max planning time, the fixtures
chosen, and the seeds that failed with their reason. Not a test.
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics

CASES = [(), ("second_arm",), ("second_arm", "mats")]


def run_case(case: dict) -> dict:
    """One seed of one setting (a Dask task)."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    import time

    import domains.bottle as bottle
    import lgp_force
    from lgp_force.check.plan_check import check_plan

    t = time.perf_counter()
    plan = lgp_force.solve(bottle.problem("fixturing", without=tuple(case["without"]),
                                          seed=case["seed"]), seed=case["seed"],
                           planner=case["planner"])
    out = {**case, "time_s": time.perf_counter() - t, "solved": plan.solved,
           "passed": False, "fixture": None, "why": "" if plan.solved else plan.reason[:160]}
    if plan.solved:
        report = check_plan(plan.to_json())
        out["passed"] = report.ok
        out["why"] = "" if report.ok else "check: " + report.violations[0]
        out["fixture"] = [a for a in plan.to_json()["actions"] if a["contact"]][-1]["fixture"]
    return out


def warmup() -> None:
    """Imports and model loading once per worker, outside the timed cases."""
    import domains.bottle as bottle
    import lgp_force

    lgp_force.solve(bottle.problem("push-twist", seed=0), seed=0, time_limit_s=20.0)


def main():
    from lgp_force.output.sweep import run_sweep

    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=15)
    ap.add_argument("--planner", choices=("lgp", "sampling"), default="lgp")
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--out", default="benchmarks/out/seed_sweep.json")
    args = ap.parse_args()
    from lgp_force.output.sweep import publish

    table: list[str] = []  # the printed table, published at the end

    def emit(line: str) -> None:
        print(line, flush=True)
        table.append(line)

    cases = [{"key": f"{','.join(w) or '-'}|{args.planner}|{s}", "without": list(w),
              "seed": s, "planner": args.planner} for w in CASES for s in range(args.seeds)]
    results, info = run_sweep(run_case, cases, out=args.out, scheduler=args.scheduler,
                              workers=args.workers, meta={"machine": platform.platform()},
                              warmup=warmup)
    emit(f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}; planner {args.planner}; {info.workers} Dask workers "
          f"x {info.threads_per_worker} thread")
    emit("| without | solved | pass check | median [s] | max [s] | fixtures | failed seeds |")
    emit("|---|---|---|---|---|---|---|")
    for without in CASES:
        rs = [r for r in results if tuple(r["without"]) == without]
        times = [r["time_s"] for r in rs]
        solved = sum(r["solved"] for r in rs)
        passed = sum(r["passed"] for r in rs)
        fixtures = sorted({r["fixture"] for r in rs if r["fixture"]})
        failed = [(r["seed"], r["why"]) for r in rs if not r["passed"]]
        emit(f"| {','.join(without) or '-'} | {solved}/{len(rs)} | {passed}/{solved} | "
              f"{statistics.median(times):.2f} | {max(times):.2f} | {', '.join(fixtures)} | "
              f"{' '.join(str(s) for s, _ in failed) or '-'} |", flush=True)
        for s, why in failed:
            print(f"    seed {s}: {why}")

    print("published:", publish("seed_sweep", "\n".join(table)))

if __name__ == "__main__":
    main()
