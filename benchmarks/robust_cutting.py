"""Robust cutting: where along the handle a top grasp holds the knife, per required success.

    python benchmarks/robust_cutting.py [--seeds 10] [--out benchmarks/out/robust_cutting]
        [--workers 2 | --scheduler tcp://HOST:PORT]

The ``board`` setting (one arm, the soft vegetable on the board) with the top grasp only
(``--without side_grasp``): the press's pivot torque about the pads' normal grows with the
lever from the grasp to the blade's contact, so the pads' friction (normal(0.6, 0.1) on the
handle, ``domains/cutting/scene.py``) a plan needs falls as the grasp moves toward the
blade. For the nominal planner, ``--min-success`` 0.9 and 0.97, and ``--robust``, over
random vegetable poses: the grasp's position along the handle (x of the TCP in the handle's
frame: +0.025 m is the end toward the blade, -0.035 m the far end), the analytic and the
Monte-Carlo success probability, the time. Writes ``<out>.json``, ``<out>.md``,
``<out>.png``; the runs are Dask tasks (``lgp_force.output.sweep``; streamed to
``<out>_runs.json``, resumable). Not a test.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time

import numpy as np
import pinocchio as pin

import domains.cutting as cutting
import lgp_force
from lgp_force.check.montecarlo import monte_carlo
from lgp_force.check.plan_check import check_plan
from lgp_force.model.robot import load_panda

MODES = [("nominal", {}), ("P >= 0.9", {"min_success": 0.9}),
         ("P >= 0.97", {"min_success": 0.97}), ("most robust", {"robust": True})]


def grasp_offset(d: dict) -> float:
    """x of the TCP in the knife handle's frame at the pick (m; + toward the blade)."""
    a = next(a for a in d["actions"] if a["name"] == "pick_knife")
    spec = next(r for r in d["scene"]["robots"] if r["name"] == a["robot"])
    arm = load_panda(a["robot"], pin.XYZQUATToSE3(np.array(spec["X_W_base"])))
    data = arm.model.createData()
    pin.framesForwardKinematics(arm.model, data, np.asarray(a["keyframe"]["q"][a["robot"]]))
    T = data.oMf[arm.frame_id(arm.ee_frame)]
    H = pin.XYZQUATToSE3(np.array(next(b for b in a["keyframe"]["bodies"]
                                       if b["name"] == "knife/handle")["X_W"]))
    return float(H.actInv(T.translation)[0])


def run_case(case: dict) -> dict:
    """One seed in one mode (a Dask task)."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    seed = case["seed"]
    problem = cutting.problem("board", without=("side_grasp",), seed=seed)
    t = time.perf_counter()
    plan = lgp_force.solve(problem, seed=seed, **case["kw"])
    row = {**case, "time_s": time.perf_counter() - t, "solved": plan.solved}
    if plan.solved:
        d = plan.to_json()
        row["offset_m"] = grasp_offset(d)
        row["check_ok"] = check_plan(d).ok
        row["p_mc"] = monte_carlo(d, n=10_000, seed=seed).fraction
        if "robust" in d:
            row["p_analytic"] = d["robust"]["p_success"]
    return row


def warmup() -> None:
    """Imports and model loading once per worker, outside the timed cases."""
    lgp_force.solve(cutting.problem("board", seed=0), seed=0, time_limit_s=30.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--out", default="benchmarks/out/robust_cutting")
    args = ap.parse_args()
    machine = f"{platform.platform()}, {os.cpu_count()} cpus, python {platform.python_version()}"
    print(f"machine: {machine}")
    from lgp_force.output.sweep import run_sweep

    cases = [{"key": f"{seed}|{label}", "seed": seed, "mode": label, "kw": kw}
             for seed in range(args.seeds) for label, kw in MODES]
    rows, info = run_sweep(run_case, cases, out=args.out + "_runs.json",
                           scheduler=args.scheduler, workers=args.workers,
                           meta={"machine": machine}, warmup=warmup)
    machine += f"; {info.workers} Dask workers x {info.threads_per_worker} thread"
    lines = [f"machine: {machine}", "",
             "| mode | solved | grasp x on the handle [m], median (min-max) | P analytic | "
             "P Monte-Carlo | median [s] | pass check |", "|---|---|---|---|---|---|---|"]
    summary = []
    for label, _ in MODES:
        rs = [r for r in rows if r["mode"] == label]
        ok = [r for r in rs if r["solved"]]
        xs = [r["offset_m"] for r in ok]
        pa = [r["p_analytic"] for r in ok if "p_analytic" in r]
        pm = [r["p_mc"] for r in ok]
        summary.append({"mode": label, "offsets": xs})
        lines.append(
            f"| {label} | {len(ok)}/{len(rs)} | "
            f"{statistics.median(xs):+.4f} ({min(xs):+.4f} to {max(xs):+.4f}) | "
            f"{statistics.median(pa) if pa else float('nan'):.4f} | "
            f"{statistics.median(pm):.4f} | {statistics.median(r['time_s'] for r in rs):.1f} | "
            f"{sum(r.get('check_ok', False) for r in ok)}/{len(ok)} |")
    text = "\n".join(lines)
    print(text)
    from lgp_force.output.sweep import publish

    print("published:", publish("robust_cutting", text))
    os.makedirs(os.path.dirname(args.out) or ".", exist_ok=True)
    with open(args.out + ".json", "w") as f:
        json.dump({"machine": machine, "rows": rows, "summary": summary}, f, indent=1)
    with open(args.out + ".md", "w") as f:
        f.write(text + "\n")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.6))
    for i, s in enumerate(summary):
        ax.scatter([i] * len(s["offsets"]), s["offsets"], s=16)
    ax.set_xticks(range(len(summary)), [s["mode"] for s in summary])
    ax.axhline(0.025, color="k", ls=":", lw=0.8)
    ax.set_ylabel("grasp x on the handle [m] (+: toward the blade)")
    ax.set_title("top grasp on the knife, soft cut on the board")
    fig.tight_layout()
    fig.savefig(args.out + ".png", dpi=110)


if __name__ == "__main__":
    main()
