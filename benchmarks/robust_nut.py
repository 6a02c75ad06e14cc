"""Robust nut planning: which weight holds the beam, per required success probability.

    python benchmarks/robust_nut.py [--seeds 10] [--placements 100]
                                    [--out benchmarks/out/robust_nut]
                                    [--workers 2 | --scheduler tcp://HOST:PORT]

1. The trade-off, per weight (statics, ``relaxation.check_action`` with the weight fixed
   at each of ``--placements`` positions along its place on the beam): the beam's
   friction the twist needs, mu_nominal * tau / capacity (the capacity is linear in mu),
   and its probability under friction.beam.table (*fixture robustness*; none where the
   weight has no room 10 mm clear of the spanner on the nut, ``placement``), against the
   pads' friction the carry needs, m g / (2 N_max) (*grasp robustness*, under
   friction.pad.steel); their product.
2. Planning, one arm (``--without second_arm``), a random beam pose per seed: the weight
   the plan puts on the beam for the nominal planner, ``--min-success`` 0.95 and 0.985,
   and ``--robust``; time per mode; analytic and Monte-Carlo success probability.
Writes ``<out>.json``, ``<out>.md``, ``<out>.png``. The planning runs are Dask tasks
(``lgp_force.output.sweep``; streamed to ``<out>_runs.json``, resumable). Not a test.
"""

from __future__ import annotations

import argparse
import collections
import json
import os
import platform
import statistics
import time
from dataclasses import replace

import numpy as np

import domains.nut as nut
import lgp_force
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.check.plan_check import check_plan
from lgp_force.physics.chain import FixtureState
from lgp_force.physics.placement import clear_place
from lgp_force.physics.relaxation import check_action

MODES = [("nominal", {}), ("P >= 0.95", {"min_success": 0.95}),
         ("P >= 0.985", {"min_success": 0.985}), ("most robust", {"robust": True})]


def tradeoff(n: int) -> dict:
    p0 = nut.problem("fixturing", without=("second_arm",))
    params = p0.scene.params
    bt, pad = params.friction("beam", "table"), params.friction("pad", "steel")
    tau = params["task.torque"]
    region = p0.scene.regions[0]
    out = {}
    for w in nut.scene.WEIGHTS:
        xs = np.linspace(region.lo[0], region.hi[0], n)
        p_fix = []
        for x in xs:
            r = replace(region, lo=(float(x), 0.0), hi=(float(x), 0.0))
            prob = replace(p0, scene=replace(p0.scene, regions=(r,)))
            res = check_action(prob, "tool", FixtureState("table", loads=(w,)))
            if res.capacity == 0.0:  # no room clear of the spanner: no plan (nan)
                p_fix.append(float("nan"))
                continue
            needed = params["friction.beam.table"] * tau / res.capacity
            p_fix.append(bt.survival(needed))
        needed_pad = params[f"mass.{w}"] * 9.81 / (2 * params["grip.max"])
        clear = clear_place(p0, p0.data.task_for("twist_nut_tool"), "beam", w, region)
        out[w] = {"x": xs.tolist(), "p_fixture": p_fix, "needed_pad": needed_pad,
                  "p_grasp": pad.survival(needed_pad), "clear_from": clear.lo[0]}
    return out


def run_case(case: dict) -> dict:
    """One seed in one mode (a Dask task)."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    seed = case["seed"]
    problem = nut.problem("fixturing", without=("second_arm",), seed=seed)
    t = time.perf_counter()
    plan = lgp_force.solve(problem, seed=seed, time_limit_s=300, **case["kw"])
    row = {**case, "time_s": time.perf_counter() - t, "solved": plan.solved}
    if plan.solved:
        d = plan.to_json()
        row["weight"] = [a for a in d["actions"] if a["contact"]][-1]["fixture"].split(
            ":", 1)[1]
        row["check_ok"] = check_plan(d).ok
        if "robust" in d:
            row["p_analytic"] = d["robust"]["p_success"]
            row["p_mc"] = monte_carlo(d, n=10_000, seed=seed).fraction
    return row


def warmup() -> None:
    """Imports and model loading once per worker, outside the timed cases."""
    lgp_force.solve(nut.problem("fixturing", seed=0), seed=0, time_limit_s=30.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--placements", type=int, default=100)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--out", default="benchmarks/out/robust_nut")
    args = ap.parse_args()
    machine = f"{platform.platform()}, {os.cpu_count()} cpus, python {platform.python_version()}"
    print(f"machine: {machine}")
    curves = tradeoff(args.placements)
    lines = [f"machine: {machine}", "", "Trade-off (statics, best placement):", "",
             "| weight | P fixture (best x) | x_B [m] | pads need | P grasp | product |",
             "|---|---|---|---|---|---|"]
    for w, c in curves.items():
        i = int(np.nanargmax(c["p_fixture"]))
        lines.append(f"| {w} | {c['p_fixture'][i]:.4f} | {c['x'][i]:.3f} | "
                     f"{c['needed_pad']:.3f} | {c['p_grasp']:.4f} | "
                     f"{c['p_fixture'][i] * c['p_grasp']:.4f} |")
    from lgp_force.output.sweep import run_sweep

    cases = [{"key": f"{seed}|{label}", "seed": seed, "mode": label, "kw": kw}
             for seed in range(args.seeds) for label, kw in MODES]
    rows, info = run_sweep(run_case, cases, out=args.out + "_runs.json",
                           scheduler=args.scheduler, workers=args.workers,
                           meta={"machine": machine}, warmup=warmup)
    lines[0] += f"; {info.workers} Dask workers x {info.threads_per_worker} thread"
    lines += ["", "Planning (one arm):", "",
              "| mode | weight_light | weight_medium | weight_heavy | unsolved | median [s] | "
              "time / nominal | P analytic (median) | P MC (median) | pass check |",
              "|---|---|---|---|---|---|---|---|---|---|"]
    nominal = {r["seed"]: r["time_s"] for r in rows if r["mode"] == "nominal"}
    summary = []
    for label, _ in MODES:
        rs = [r for r in rows if r["mode"] == label]
        c = collections.Counter(r.get("weight") for r in rs)
        ratio = statistics.median(r["time_s"] / nominal[r["seed"]] for r in rs)
        pa = [r["p_analytic"] for r in rs if "p_analytic" in r]
        pm = [r["p_mc"] for r in rs if "p_mc" in r]
        summary.append({"mode": label, "counts": dict(c), "ratio": ratio,
                        "median_s": statistics.median(r["time_s"] for r in rs)})
        lines.append(f"| {label} | {c['weight_light']} | {c['weight_medium']} | "
                     f"{c['weight_heavy']} | {c[None]} | "
                     f"{statistics.median(r['time_s'] for r in rs):.1f} | {ratio:.2f} | "
                     f"{statistics.median(pa) if pa else float('nan'):.4f} | "
                     f"{statistics.median(pm) if pm else float('nan'):.4f} | "
                     f"{sum(r.get('check_ok', False) for r in rs)}/{len(rs)} |")
    text = "\n".join(lines)
    print(text)
    from lgp_force.output.sweep import publish

    print("published:", publish("robust_nut", text))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out + ".json", "w") as f:
        json.dump({"machine": machine, "tradeoff": curves, "rows": rows, "summary": summary},
                  f, indent=1)
    with open(args.out + ".md", "w") as f:
        f.write(text + "\n")
    _figure(curves, summary, args.out + ".png")


def _figure(curves, summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    for (w, c), col in zip(curves.items(), ["#6baed6", "#2171b5", "#08306b"], strict=True):
        ax[0].plot(c["x"], c["p_fixture"], color=col, label=f"{w}: fixture")
        ax[0].axhline(c["p_grasp"], color=col, ls=":", label=f"{w}: grasp")
        ax[0].plot(c["x"], np.array(c["p_fixture"]) * c["p_grasp"], color=col, ls="--",
                   label=f"{w}: both")
    ax[0].axvspan(min(c["x"][0] for c in curves.values()),
                  max(c["clear_from"] for c in curves.values()), color="0.85",
                  label="no room clear of the spanner")
    ax[0].set_xlabel("weight position x_B on the beam [m]")
    ax[0].set_ylabel("P(holds)")
    ax[0].set_title("fixture vs grasp robustness")
    ax[0].legend(fontsize=7)
    labels = [s["mode"] for s in summary]
    bottom = [0] * len(summary)
    for w, col in zip(curves, ["#6baed6", "#2171b5", "#08306b"], strict=True):
        vals = [s["counts"].get(w, 0) for s in summary]
        ax[1].bar(labels, vals, bottom=bottom, color=col, label=w)
        bottom = [b + v for b, v in zip(bottom, vals, strict=True)]
    ax[1].set_ylabel("plans (seeds)")
    ax[1].set_title("weight chosen")
    ax[1].legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)


if __name__ == "__main__":
    main()
