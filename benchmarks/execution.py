"""Executed trajectories per setting: how long the plans take to run, before and after.

    python benchmarks/execution.py [--seeds 10] [--settings bottle-two-arms,...]
        [--planner lgp|sampling] [--baseline 5415f35] [--out benchmarks/out/execution.json]

Settings: bottle two arms / one arm / vise (``fixturing`` with nothing, ``second_arm``,
``second_arm,mats`` removed), nut two arms / one arm, cutting vise / board. For each seed
one plan (``lgp_force.solve``, after a warm-up solve: imports, robot models, toppra);
every plan passed ``lgp-force check`` on its sampled trajectories when it was solved.

* **before**: the same plan's motions executed as the planner's polylines were before
  executed trajectories (plan@2): one motion after another, each segment rest-to-rest
  (``lgp_force.motion.timing.polyline_times``, URDF velocities, datasheet accelerations);
* **after**: ``execution_time_s``, the makespan of the executed trajectories (both arms at
  once where they can);
* **stops**: the times an arm comes to rest before its last motion ends (before: at every
  waypoint; after: between motions, and where a motion stops inside);
* **peak speed**: the largest joint speed of the executed samples over its URDF limit;
* **planning**: the median planning time, and of it the median time spent timing and
  scheduling the trajectories (``timing.trajectory_s``) and checking the executed plan
  (``timing.check_s``, repairs included); ``extra`` = timing + checking - the check the
  planner ran before (the base commit's checker, read from git, on the same plan's
  polylines), the cost of this change, as a share of the planning time.

Prints a Markdown table of medians with the machine and writes the rows to ``--out``.
Not a test.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = {
    "bottle-two-arms": ("bottle", "fixturing", ()),
    "bottle-one-arm": ("bottle", "fixturing", ("second_arm",)),
    "bottle-vise": ("bottle", "fixturing", ("second_arm", "mats")),
    "nut-two-arms": ("nut", "fixturing", ()),
    "nut-one-arm": ("nut", "fixturing", ("second_arm",)),
    "cutting-vise": ("cutting", "vise", ()),
    "cutting-board": ("cutting", "board", ()),
}


def problem(name: str, seed: int):
    domain, setting, without = SETTINGS[name]
    if domain == "bottle":
        import domains.bottle as d

        return d.problem(setting, without=without, seed=seed), {}
    if domain == "nut":
        import domains.nut as d

        return d.problem(setting, without=without, seed=seed), {}
    import domains.cutting as d

    return d.problem(setting, without=without, seed=seed), {"max_depth": d.MAX_DEPTH}


def base_checker(commit: str):
    """The checker module of ``commit`` (``git show``), imported from a temporary file."""
    src = subprocess.run(["git", "-C", str(ROOT), "show", f"{commit}:lgp_force/check.py"],
                         check=True, capture_output=True, text=True).stdout
    # the base's flat layout: its robot module's two path helpers live in model.robot now
    src = src.replace("from lgp_force.robot import", "from lgp_force.model.robot import")
    path = Path(tempfile.mkdtemp()) / f"check_{commit}.py"
    path.write_text(src)
    spec = importlib.util.spec_from_file_location(f"check_{commit}", path)
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up
    spec.loader.exec_module(mod)
    return mod


def polyline_plan(d: dict, robots: dict) -> dict:
    """The plan as it executed before (plan@2): its waypoints rest to rest, one motion
    after another."""
    from lgp_force.motion.timing import polyline_times

    old = {k: v for k, v in d.items() if k != "motions"}
    old["format"] = "lgp-force/plan@2"
    motions = []
    for m in d["motions"]:
        rm = robots[m["robot"]]
        t = polyline_times(np.asarray(m["q"]), rm.v_max, rm.a_max)
        motions.append({**{k: v for k, v in m.items() if k not in ("traj", "t0_s")},
                        "t": t.tolist(), "duration_s": float(t[-1])})
    old["motions"] = motions
    old["execution_time_s"] = float(sum(m["duration_s"] for m in motions))
    old["actions"] = [{k: v for k, v in a.items() if k != "t_s"} for a in d["actions"]]
    return old


def stops_after(d: dict) -> int:
    """Times an arm is at rest between its first motion's start and its last one's end."""
    n = 0
    for r in {m["robot"] for m in d["motions"]}:
        ms = sorted((m for m in d["motions"] if m["robot"] == r), key=lambda m: m["t0_s"])
        for i, m in enumerate(ms):
            qd = np.abs(np.asarray(m["traj"]["qd"])).max(axis=1)
            inner = qd[1:-1]
            # rest points inside a motion (its stops), and its end unless the arm's last
            n += int(np.sum((inner < 1e-12) & (np.r_[1.0, inner[:-1]] >= 1e-12)))
            n += i < len(ms) - 1
    return n


def stops_before(d: dict) -> int:
    n = 0
    for r in {m["robot"] for m in d["motions"]}:
        n += sum(len(m["q"]) - 1 for m in d["motions"] if m["robot"] == r) - 1
    return n


def peak_speed(d: dict) -> float:
    v = np.array([2.175] * 4 + [2.61] * 3)
    return max(float(np.max(np.abs(np.asarray(m["traj"]["qd"])) / v)) for m in d["motions"])


def run_case(name: str, seed: int, planner: str, old_check, robots_cache: dict) -> dict:
    import lgp_force
    from lgp_force.model.robot import load_panda
    from lgp_force.motion.schedule import robots_of

    p, kw = problem(name, seed)
    t = time.perf_counter()
    plan = lgp_force.solve(p, seed=seed, planner=planner, **kw)
    total = time.perf_counter() - t
    row = {"setting": name, "seed": seed, "status": plan.status.value, "planning_s": total}
    if not plan.solved:
        row["reason"] = plan.reason[:200]
        return row
    d = plan.to_json()
    robots = robots_of(d, load_panda)
    old = polyline_plan(d, robots)
    t = time.perf_counter()
    rep = old_check.check_plan(old)
    row.update({
        "before_s": old["execution_time_s"], "after_s": d["execution_time_s"],
        "stops_before": stops_before(d), "stops_after": stops_after(d),
        "peak_speed": peak_speed(d), "check_ok": bool(d["check"]["ok"]),
        "trajectory_s": plan.timing.get("trajectory_s", 0.0),
        "check_s": plan.timing.get("check_s", plan.timing.get("check_s", 0.0)),
        "old_check_s": time.perf_counter() - t, "old_check_ok": rep.ok,
        "motions": len(d["motions"]), "waypoints": sum(len(m["q"]) for m in d["motions"]),
    })
    row["extra_s"] = row["trajectory_s"] + row["check_s"] - row["old_check_s"]
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--settings", default=",".join(SETTINGS))
    ap.add_argument("--planner", default="lgp", choices=("lgp", "sampling"))
    ap.add_argument("--baseline", default="5415f35",
                    help="commit whose checker the planner ran before (for 'extra')")
    ap.add_argument("--out", default="benchmarks/out/execution.json")
    args = ap.parse_args()
    from lgp_force.output.sweep import publish

    table: list[str] = []  # the printed table, published at the end

    def emit(line: str) -> None:
        print(line, flush=True)
        table.append(line)

    names = args.settings.split(",")
    for n in names:
        if n not in SETTINGS:
            ap.error(f"unknown setting {n!r}; choose from {', '.join(SETTINGS)}")
    if args.seeds < 1:
        ap.error(f"--seeds must be >= 1, got {args.seeds}")
    import lgp_force

    old_check = base_checker(args.baseline)
    p, kw = problem("bottle-two-arms", 1000)  # warm-up: imports, models, toppra
    lgp_force.solve(p, seed=1000, planner=args.planner, **kw)
    emit(f"machine: {platform.platform()}, {os.cpu_count()} cpus, python "
          f"{platform.python_version()}; planner {args.planner}; {args.seeds} seeds; "
          f"medians")
    emit("| setting | solved | before [s] | after [s] | after / before | stops before | "
          "stops after | peak speed / limit | planning [s] | timing [s] | check [s] | "
          "check before [s] | extra / planning |")
    emit("|---|---|---|---|---|---|---|---|---|---|---|---|---|")
    rows = []
    for name in names:
        rs = []
        for seed in range(args.seeds):
            r = run_case(name, seed, args.planner, old_check, {})
            rs.append(r)
            print(f"    {name} seed {seed}: {r['status']} {r['planning_s']:.2f} s"
                  + (f", {r['before_s']:.2f} -> {r['after_s']:.2f} s" if "after_s" in r
                     else ""), file=sys.stderr, flush=True)
        rows += rs
        ok = [r for r in rs if "after_s" in r]
        if not ok:
            emit(f"| {name} | 0/{len(rs)} | - | - | - | - | - | - | - | - | - | - | - |")
            continue

        def med(key, rows=ok):
            return statistics.median(r[key] for r in rows)

        before, after = med("before_s"), med("after_s")
        emit(f"| {name} | {len(ok)}/{len(rs)} | {before:.2f} | {after:.2f} | "
              f"{after / before:.2f} | {med('stops_before'):.0f} | {med('stops_after'):.0f} | "
              f"{med('peak_speed'):.2f} | {med('planning_s'):.2f} | {med('trajectory_s'):.3f} | "
              f"{med('check_s'):.3f} | {med('old_check_s'):.3f} | "
              f"{statistics.median(r['extra_s'] / r['planning_s'] for r in ok):.1%} |")
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out, "w") as f:
        json.dump({"machine": platform.platform(), "planner": args.planner,
                   "baseline": args.baseline, "rows": rows}, f, indent=1)

    print("published:", publish("execution", "\n".join(table)))


if __name__ == "__main__":
    main()
