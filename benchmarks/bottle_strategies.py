"""The reference paper's strategy table for the bottle domain (not a test).

For each setting and strategy: number of actions, planning time (mean and standard error
over seeds, motions included), skeletons tried, NLP time share. Strategies of the
push-twist setting come from one enumeration per seed; the fixturing strategies from
removing the shorter options (second arm, then mats) as the paper did.

    python benchmarks/bottle_strategies.py [--seeds 5] [--out benchmarks/out]
                                           [--baseline REV]

Writes ``bottle_strategies.md`` and ``bottle_strategies.json``; prints the table with
the machine it ran on. ``--baseline REV`` first runs the same benchmark on commit REV
(checked out in a temporary git worktree, run in a subprocess) and then on this tree, and
prints both medians side by side with their ratio (same run: timings on this machine are
only comparable within one run).
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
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


def _row(rows, key, plan, seconds, share=1):
    forceful = [a for a in plan.to_json()["actions"] if a["contact"]][-1]
    r = rows.setdefault(key, {"setting": key[0], "without": ",".join(key[1]),
                              "strategy": " ; ".join(s.split("(")[0] for s in plan.strategy),
                              "contact": forceful["contact"], "fixture": forceful["fixture"],
                              "actions": len(plan.strategy), "times": [], "tried": [],
                              "nlp_share": [],
                              # plan@2 before the generic chain had "push_band"
                              "push_band": forceful.get("push_band") or
                              (forceful.get("band") or {}).get("verified")})
    r["times"].append(seconds)
    r["tried"].append(plan.timing["skeletons_tried"])
    r.setdefault("motion_s", []).append(plan.timing.get("motion_s", 0.0) / share)
    t = plan.timing
    r["nlp_share"].append((t["nlp_build_s"] + t["nlp_solve_s"]) / max(t["total_s"], 1e-9))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/out")
    ap.add_argument("--baseline", metavar="REV", help="also run commit REV (git worktree)")
    args = ap.parse_args()
    os.makedirs(args.out, exist_ok=True)
    base = _baseline(args.baseline, args.seeds) if args.baseline else None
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
            _row(rows, ("push-twist", ("second_arm",), c), p, dt / max(len(plans), 1),
                 share=max(len(plans), 1))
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
    lines.append("")
    lines.append("| setting | without | contact | median [s] | of it motions [s] |"
                 + (f" baseline {args.baseline} median [s] | ratio |" if base else ""))
    lines.append("|---|---|---|---|---|" + ("---|---|" if base else ""))
    for r in rows.values():
        med = statistics.median(r["times"])
        row = (f"| {r['setting']} | {r['without'] or '-'} | {r['contact']} | {med:.2f} | "
               f"{statistics.median(r['motion_s']):.2f} |")
        if base:
            old = base.get((r["setting"], r["without"], r["contact"]))
            row += (f" {old:.2f} | {med / old:.2f} |" if old else " - | - |")
        lines.append(row)
    text = "\n".join(lines)
    print(text)
    from lgp_force.output.sweep import publish

    print("published:", publish("bottle_strategies", text))
    with open(os.path.join(args.out, "bottle_strategies.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(args.out, "bottle_strategies.json"), "w") as f:
        json.dump({"machine": machine(), "rows": list(rows.values())}, f, indent=1)


def _baseline(rev: str, seeds: int) -> dict:
    """Medians of this benchmark at commit ``rev`` (worktree + subprocess)."""
    top = subprocess.run(["git", "rev-parse", "--show-toplevel"], capture_output=True,
                         text=True, check=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        wt = os.path.join(tmp, "baseline")
        subprocess.run(["git", "-C", top, "worktree", "add", "--detach", wt, rev], check=True,
                       capture_output=True)
        try:
            out = os.path.join(tmp, "out")
            env = dict(os.environ, PYTHONPATH=wt)
            subprocess.run([sys.executable, os.path.join(wt, "benchmarks",
                                                         "bottle_strategies.py"),
                            "--seeds", str(seeds), "--out", out], cwd=wt, env=env, check=True)
            with open(os.path.join(out, "bottle_strategies.json")) as f:
                rows = json.load(f)["rows"]
        finally:
            subprocess.run(["git", "-C", top, "worktree", "remove", "--force", wt],
                           capture_output=True)
    return {(r["setting"], r["without"], r["contact"]): statistics.median(r["times"])
            for r in rows}


if __name__ == "__main__":
    main()
