"""Robust bottle planning: the surface chosen per required success probability.

    python benchmarks/robust_bottle.py [--seeds 10] [--out benchmarks/out/robust_bottle]
        [--workers 2 | --scheduler tcp://HOST:PORT]

The bottle's ``robust`` setting (one arm, no vise; table, blue and red mat with uncertain
friction, ``domains/bottle/problems.py``), a random bottle pose per seed. For the nominal
planner and each threshold P (``--min-success``): the fixture chosen, the planning time
(robust / nominal, same run; and robust / the nominal plan of the robust plan's own
strategy: the same scene with the surfaces it passed over made nominally too slippery),
the analytic success probability and the Monte-Carlo one
(``lgp_force.check.montecarlo``, 10^4 samples, from the plan JSON). Writes ``<out>.json``,
``<out>.md`` and ``<out>.png`` (stacked bars of the chosen surface, times, probabilities).
One Dask task per (seed, threshold) (``lgp_force.output.sweep``: a LocalCluster of
single-threaded workers by default; results streamed to ``<out>_runs.json``, an
interrupted run resumes). Not a test.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import statistics
import time

import domains.bottle as bottle
import lgp_force
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.check.plan_check import check_plan

THRESHOLDS = [None, 0.5, 0.9, 0.99]
SURFACES = ["table", "blue_mat", "red_mat"]


def run_case(case: dict) -> dict:
    """One seed at one threshold (a Dask task)."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    seed, P = case["seed"], case["threshold"]
    problem = bottle.problem("robust", seed=seed)
    t = time.perf_counter()
    plan = lgp_force.solve(problem, seed=seed, min_success=P)
    row = {**case, "time_s": time.perf_counter() - t, "solved": plan.solved}
    if plan.solved:
        d = plan.to_json()
        fix = [a for a in d["actions"] if a["contact"]][-1]["fixture"]
        row["surface"] = fix.split(":", 1)[1]
        row["check_ok"] = check_plan(d).ok
        mc = monte_carlo(d, n=10_000, seed=seed)
        row["p_mc"], row["p_mc_se"] = mc.fraction, mc.standard_error
        row["p_analytic"] = d["robust"]["p_success"] if "robust" in d else None
        if P is not None:
            # the nominal planner on the same scene with each surface this plan passed over
            # nominally too slippery (mu 0.1: pruned by the relaxation's certificate, as the
            # robust search pruned it), so it plans the same strategy: the robust plan's
            # cost over the nominal one of its own strategy
            rejected = SURFACES[:SURFACES.index(row["surface"])]
            same = bottle.problem("robust", seed=seed, overrides={
                f"friction.bottle.{s}": 0.1 for s in rejected})
            t = time.perf_counter()
            ref = lgp_force.solve(same, seed=seed)
            row["same_strategy_s"] = time.perf_counter() - t
            row["same_strategy"] = ref.solved and ref.strategy == plan.strategy
    return row


def warmup() -> None:
    """Imports and model loading once per worker, outside the timed cases."""
    lgp_force.solve(bottle.problem("robust", seed=0), seed=0, time_limit_s=20.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--out", default="benchmarks/out/robust_bottle")
    args = ap.parse_args()
    machine = f"{platform.platform()}, {os.cpu_count()} cpus, python {platform.python_version()}"
    print(f"machine: {machine}")
    from lgp_force.output.sweep import run_sweep

    cases = [{"key": f"{seed}|{P}", "seed": seed, "threshold": P}
             for seed in range(args.seeds) for P in THRESHOLDS]
    rows, info = run_sweep(run_case, cases, out=args.out + "_runs.json",
                           scheduler=args.scheduler, workers=args.workers,
                           meta={"machine": machine}, warmup=warmup)
    machine += f"; {info.workers} Dask workers x {info.threads_per_worker} thread"
    lines = [f"machine: {machine}", "",
             "| threshold | table | blue mat | red mat | unsolved | median time [s] | "
             "time / nominal | time / nominal, same strategy | P analytic (median) | "
             "P Monte-Carlo (median) | pass check |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    nominal = {r["seed"]: r["time_s"] for r in rows if r["threshold"] is None}
    summary = []
    for P in THRESHOLDS:
        rs = [r for r in rows if r["threshold"] == P]
        c = collections.Counter(r.get("surface") for r in rs)
        ratio = statistics.median(r["time_s"] / nominal[r["seed"]] for r in rs)
        pa = [r["p_analytic"] for r in rs if r.get("p_analytic") is not None]
        pm = [r["p_mc"] for r in rs if "p_mc" in r]
        ok = sum(r.get("check_ok", False) for r in rs)
        same = [r["time_s"] / r["same_strategy_s"] for r in rs if r.get("same_strategy")]
        same_ratio = statistics.median(same) if same else 1.0
        summary.append({"threshold": P, "counts": {s: c[s] for s in SURFACES},
                        "median_s": statistics.median(r["time_s"] for r in rs),
                        "ratio": ratio, "ratio_same_strategy": same_ratio,
                        "same_strategy_runs": len(same) if P is not None else len(rs)})
        lines.append(
            f"| {'nominal' if P is None else P} | {c['table']} | {c['blue_mat']} | "
            f"{c['red_mat']} | {c[None]} | {statistics.median(r['time_s'] for r in rs):.2f} | "
            f"{ratio:.2f} | {same_ratio:.2f} ({len(same) if P is not None else len(rs)}) | "
            f"{statistics.median(pa) if pa else float('nan'):.4f} | "
            f"{statistics.median(pm) if pm else float('nan'):.4f} | {ok}/{len(rs)} |")
    text = "\n".join(lines)
    print(text)
    from lgp_force.output.sweep import publish

    print("published:", publish("robust_bottle", text))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out + ".json", "w") as f:
        json.dump({"machine": machine, "rows": rows, "summary": summary}, f, indent=1)
    with open(args.out + ".md", "w") as f:
        f.write(text + "\n")
    _figure(rows, summary, args.out + ".png")


def _figure(rows, summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    labels = ["nominal" if s["threshold"] is None else f"P >= {s['threshold']}"
              for s in summary]
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    bottom = [0] * len(summary)
    for surf, col in zip(SURFACES, ["#b08850", "#3b6fd6", "#d23b3b"], strict=True):
        vals = [s["counts"][surf] for s in summary]
        ax[0].bar(labels, vals, bottom=bottom, color=col, label=surf)
        bottom = [b + v for b, v in zip(bottom, vals, strict=True)]
    ax[0].set_ylabel("plans (seeds)")
    ax[0].set_title("surface chosen")
    ax[0].legend(fontsize=8)
    for P, lab in zip(THRESHOLDS, labels, strict=True):
        ts = [r["time_s"] for r in rows if r["threshold"] == P]
        ax[1].scatter([lab] * len(ts), ts, s=12)
    ax[1].set_ylabel("planning time [s]")
    ax[1].set_title("time (same run)")
    pa = [r["p_analytic"] for r in rows if r.get("p_analytic") is not None]
    pm = [r["p_mc"] for r in rows if r.get("p_analytic") is not None]
    ax[2].scatter(pa, pm, s=14)
    ax[2].plot([0.4, 1], [0.4, 1], "k--", lw=0.8)
    ax[2].set_xlabel("analytic P(success)")
    ax[2].set_ylabel("Monte-Carlo P(success)")
    ax[2].set_title("success probability")
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
