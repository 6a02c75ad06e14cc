"""The reference paper's strategy table for the bottle domain (not a test).

For each setting and strategy: number of actions, planning time (mean and standard error
over seeds, motions included), skeletons tried, NLP time share. Strategies of the
push-twist setting come from one enumeration per seed; the fixturing strategies from
removing the shorter options (second arm, then mats) as the paper did.

    python benchmarks/bottle_strategies.py [--seeds 5] [--out benchmarks/out]

Writes ``bottle_strategies.md`` and ``bottle_strategies.json``; prints the table with
the machine it ran on.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import casadi

import domains.bottle as bottle
import lgp_force

CASES = [
    ("fixturing", ()),
    ("fixturing", ("second_arm",)),
    ("fixturing", ("second_arm", "mats")),
]


def machine() -> str:
    return (f"{platform.node()} {platform.machine()} {os.cpu_count()} cores, "
            f"Python {platform.python_version()}, casadi {casadi.__version__}")


def _row(rows, key, plan, seconds):
    forceful = [a for a in plan.to_json()["actions"] if a["contact"]][-1]
    r = rows.setdefault(key, {"setting": key[0], "without": ",".join(key[1]),
                              "strategy": " ; ".join(s.split("(")[0] for s in plan.strategy),
                              "contact": forceful["contact"], "fixture": forceful["fixture"],
                              "actions": len(plan.strategy), "times": [], "tried": [],
                              "nlp_share": [], "push_band": forceful.get("push_band")})
    r["times"].append(seconds)
    r["tried"].append(plan.timing["skeletons_tried"])
    t = plan.timing
    r["nlp_share"].append((t["nlp_build_s"] + t["nlp_solve_s"]) / max(t["total_s"], 1e-9))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/out")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    rows: dict = {}
    for seed in range(args.seeds):
        for setting, without in CASES:
            t = time.perf_counter()
            plan = lgp_force.solve(bottle.problem(setting, without=without, seed=seed),
                                   seed=seed)
            dt = time.perf_counter() - t
            if plan.solved:
                _row(rows, (setting, without, "solve"), plan, dt)
            print(f"seed {seed} {setting} -{','.join(without) or '-'}: {plan.status.value} "
                  f"{dt:.2f} s {' ; '.join(plan.strategy)}", flush=True)
        t = time.perf_counter()
        plans = lgp_force.enumerate_strategies(
            bottle.problem("push-twist", without=("second_arm",), seed=seed), max_depth=2,
            seed=seed)
        dt = time.perf_counter() - t
        for p in plans:
            c = [a for a in p.to_json()["actions"] if a["contact"]][-1]["contact"]
            _row(rows, ("push-twist", ("second_arm",), c), p, dt / max(len(plans), 1))
        print(f"seed {seed} push-twist enumeration: {len(plans)} strategies {dt:.2f} s",
              flush=True)

    def se(x):
        return statistics.stdev(x) / len(x) ** 0.5 if len(x) > 1 else 0.0

    lines = [f"Machine: {machine()}", "",
             "| setting | without | strategy | contact | fixture | actions | time mean [s] "
             "| s.e. | median | skeletons tried | NLP share | push band [N] |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows.values():
        band = r["push_band"]
        lines.append(
            f"| {r['setting']} | {r['without'] or '-'} | {r['strategy']} | {r['contact']} | "
            f"{r['fixture']} | {r['actions']} | {statistics.mean(r['times']):.2f} | "
            f"{se(r['times']):.2f} | {statistics.median(r['times']):.2f} | "
            f"{statistics.mean(r['tried']):.1f} | {statistics.mean(r['nlp_share']):.0%} | "
            + (f"{band[0]:.1f}-{band[1]:.1f}" if band else "-") + " |")
    lines.append("")
    lines.append("push-twist rows: one enumeration per seed; its time is split evenly "
                 "over the strategies it found.")
    text = "\n".join(lines)
    print(text)
    with open(os.path.join(args.out, "bottle_strategies.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(args.out, "bottle_strategies.json"), "w") as f:
        json.dump({"machine": machine(), "rows": list(rows.values())}, f, indent=1)


if __name__ == "__main__":
    main()
