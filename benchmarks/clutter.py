"""Planning among distractor boxes: the fixturing setting with N clutter boxes (not a test).

For each N (default 0, 8, 16, 32) and seed (default 5 seeds: 0..4) plan
``domains.bottle.problem("fixturing", seed=s, distractors=N)`` with ``lgp_force.solve``
(motions included) and record the status, the strategy, the fixture of the forceful
action and the wall-clock time. The bottle's pose for a seed is the same for every N
(the boxes come from their own random stream), and the boxes of a smaller N are a subset
of those of a larger one, so each column differs from N = 0 only by the clutter.

    python benchmarks/clutter.py [--seeds 5] [--n 0 8 16 32] [--time-limit 120]
        [--planner lgp|sampling] [--workers 2 | --scheduler tcp://HOST:PORT]
        [--out benchmarks/out]

One Dask task per (N, seed) (``lgp_force.output.sweep``: a LocalCluster of single-threaded
workers by default; the runs stream to ``clutter_runs.json``, an interrupted sweep
resumes). Writes ``clutter.md`` and ``clutter.json``; prints the table with the machine
it ran on and the number of workers.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import statistics
import time

import casadi

import domains.bottle as bottle
import lgp_force


def machine() -> dict:
    return {"platform": platform.platform(), "machine": platform.machine(),
            "cpus": os.cpu_count(), "python": platform.python_version(),
            "casadi": casadi.__version__}


def machine_line(m: dict) -> str:
    return (f"{m['platform']} ({m['machine']}), {m['cpus']} CPUs, Python {m['python']}, "
            f"casadi {m['casadi']}")


def run_case(case: dict) -> dict:
    """One (N, seed) as a Dask task (threads pinned), keyed for the sweep file."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    return {"key": case["key"], **run_one(case["n"], case["seed"], case["time_limit"],
                                           planner=case["planner"])}


def warmup() -> None:
    """Imports and model loading once per worker, outside the timed runs."""
    lgp_force.solve(bottle.problem("push-twist", seed=0), seed=0, time_limit_s=20.0)


def run_one(n: int, seed: int, time_limit: float, *, planner: str = "lgp") -> dict:
    run = {"n": n, "seed": seed, "planner": planner, "status": None, "strategy": None,
           "actions": None, "fixture": None, "contact": None, "time_s": None,
           "skeletons_tried": None, "reason": ""}
    try:
        problem = bottle.problem("fixturing", seed=seed, distractors=n)
    except bottle.ProblemError as exc:  # the boxes do not fit: nothing to plan
        run.update(status="unplaceable", reason=str(exc))
        return run
    t = time.perf_counter()
    plan = lgp_force.solve(problem, seed=seed, time_limit_s=time_limit, planner=planner)
    run["time_s"] = time.perf_counter() - t
    run["status"] = plan.status.value
    run["reason"] = plan.reason
    run["skeletons_tried"] = plan.timing.get("skeletons_tried")
    if plan.solved:
        forceful = [a for a in plan.to_json()["actions"] if a.get("contact")][-1]
        run["strategy"] = " ; ".join(s.split("(")[0] for s in plan.strategy)
        run["actions"] = list(plan.strategy)
        run["fixture"] = forceful.get("fixture")
        run["contact"] = forceful.get("contact")
    return run


def _key(run):
    """What "the same strategy" means: the action names and the fixture (arms may swap)."""
    return (run["strategy"], run["fixture"]) if run["status"] == "solved" else None


def summarise(runs: list[dict], ns: list[int], seeds: int) -> list[dict]:
    base = {r["seed"]: _key(r) for r in runs if r["n"] == 0}
    rows = []
    for n in ns:
        rs = [r for r in runs if r["n"] == n]
        solved = [r for r in rs if r["status"] == "solved"]
        times = sorted(r["time_s"] for r in solved)
        q1, q3 = (statistics.quantiles(times, n=4, method="inclusive")[::2]
                  if len(times) > 1 else (None, None))
        found = collections.Counter(f"{r['strategy']} [{r['fixture']}]" for r in solved)
        compared = [r for r in rs if r["seed"] in base and base[r["seed"]] is not None]
        same = sum(_key(r) == base[r["seed"]] for r in compared)
        rows.append({
            "n": n, "runs": len(rs), "solved": len(solved),
            "statuses": dict(collections.Counter(r["status"] for r in rs)),
            "median_s": statistics.median(times) if times else None, "q1_s": q1, "q3_s": q3,
            "strategies": dict(found), "same_as_n0": same, "compared_with_n0": len(compared),
            "skeletons_tried_mean": (statistics.mean(r["skeletons_tried"] for r in solved)
                                     if solved else None),
        })
    return rows


def markdown(rows: list[dict], m: dict, seeds: int, time_limit: float, workers: int = 1,
             planner: str = "lgp") -> str:
    def f(x):
        return "-" if x is None else f"{x:.2f}"

    lines = [f"Machine: {machine_line(m)}; planner {planner}; {workers} Dask workers x 1 "
             "thread", "",
             f"fixturing setting, seeds 0..{seeds - 1}, time limit {time_limit:g} s per solve",
             "", "| N boxes | solved | median [s] | IQR [s] | skeletons tried | strategies found "
             "[fixture] (seeds) | same strategy as N=0 |",
             "|---|---|---|---|---|---|---|"]
    for r in rows:
        other = {k: v for k, v in r["statuses"].items() if k != "solved"}
        solved = f"{r['solved']}/{r['runs']}" + (
            f" ({', '.join(f'{v} {k}' for k, v in sorted(other.items()))})" if other else "")
        iqr = "-" if r["q1_s"] is None else f"{r['q1_s']:.2f}-{r['q3_s']:.2f}"
        strategies = "; ".join(f"{k} ({v})" for k, v in
                               sorted(r["strategies"].items(), key=lambda kv: -kv[1])) or "-"
        same = (f"{r['same_as_n0']}/{r['compared_with_n0']}" if r["compared_with_n0"]
                else "-")
        lines.append(f"| {r['n']} | {solved} | {f(r['median_s'])} | {iqr} | "
                     f"{f(r['skeletons_tried_mean'])} | {strategies} | {same} |")
    lines += ["", "Times: wall clock of `lgp_force.solve` (motions included) over the solved "
              "runs; IQR = first to third quartile. \"Same strategy\": the same action names "
              "and fixture as the seed's N=0 plan (over the seeds N=0 solved)."]
    return "\n".join(lines)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=5, help="seeds 0..SEEDS-1")
    ap.add_argument("--n", type=int, nargs="+", default=[0, 8, 16, 32], metavar="N",
                    help="numbers of distractor boxes")
    ap.add_argument("--time-limit", type=float, default=120.0, help="per solve [s]")
    ap.add_argument("--planner", choices=("lgp", "sampling"), default="lgp")
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers")
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--out", default="benchmarks/out")
    args = ap.parse_args(argv)
    if args.seeds < 1 or min(args.n) < 0 or not args.time_limit > 0:
        ap.error("--seeds must be >= 1, every --n >= 0, --time-limit > 0")
    ns = sorted(set(args.n))
    os.makedirs(args.out, exist_ok=True)
    m = machine()
    from lgp_force.output.sweep import run_sweep

    cases = [{"key": f"{args.planner}|N={n}|seed={seed}|limit={args.time_limit:g}", "n": n,
              "seed": seed, "time_limit": args.time_limit, "planner": args.planner}
             for seed in range(args.seeds) for n in ns]
    runs, info = run_sweep(run_case, cases, out=os.path.join(args.out, "clutter_runs.json"),
                           scheduler=args.scheduler, workers=args.workers, warmup=warmup,
                           meta={"machine": m})
    for run in runs:
        t = "-" if run["time_s"] is None else f"{run['time_s']:.2f} s"
        print(f"seed {run['seed']} N={run['n']}: {run['status']} {t} "
              f"{run['strategy'] or run['reason']}"
              + (f" [{run['fixture']}]" if run["fixture"] else ""), flush=True)
    rows = summarise(runs, ns, args.seeds)
    text = markdown(rows, m, args.seeds, args.time_limit, info.workers, args.planner)
    print(text)
    from lgp_force.output.sweep import publish

    print("published:", publish("clutter", text))
    with open(os.path.join(args.out, "clutter.md"), "w") as f:
        f.write(text + "\n")
    with open(os.path.join(args.out, "clutter.json"), "w") as f:
        json.dump({"machine": m, "seeds": args.seeds, "n": ns, "time_limit_s": args.time_limit,
                   "rows": rows, "runs": runs}, f, indent=1)


if __name__ == "__main__":
    main()
