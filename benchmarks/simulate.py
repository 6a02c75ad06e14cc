"""Predicted success probability against simulated success rate (MuJoCo, issue 25).

    python benchmarks/simulate.py [--trials 200] [--validate 20] [--seed 0]
                                  [--out benchmarks/out/simulate]
                                  [--workers 2 | --scheduler tcp://HOST:PORT]

Cases: the robust bottle plans at P >= 0.5 / 0.9 / 0.99 (one arm, uncertain table and mat
friction); the one-arm nut with each weight (the other two made 0.5 kg, too light to hold
the beam); the nut's spanner plan before the tilt fix (solved by the base commit
``--before``, in a git worktree, with this tree's execution data added: the scene's masses
and parts and the task's mechanism, which that planner did not write) and after it; the
cutting grasps (the top grasp on the board, banana; the side grasp in the vise, cucumber).

Predicted: the plan's own success probability (robust plans: ``robust.p_success``, the
chance constraints'), else the Monte-Carlo check of its chains over the friction
distributions (``lgp_force.montecarlo``, 10^4 samples). Simulated: ``--trials`` friction
draws (every uncertain pair from its distribution, as ``lgp-force simulate --friction
sampled``). A trial's outcome is monotone in each pair's friction (more friction never
hurts a holding contact, DESIGN 6) and the pairs act in different contacts, so the
simulation's own *needed friction* of each pair -- the least mu at which the trial
succeeds with the other pairs nominal, by bisection (``--steps``) -- decides every draw:
it succeeds when each pair reaches its need. The first ``--validate`` draws are simulated
in full as well, and the table reports how many the thresholds predicted right. Writes
``<out>.json``, ``<out>.md`` and ``<out>.png`` (the calibration figure), and the table to
``benchmarks/results/simulate.md``. Not a test.
"""

from __future__ import annotations

import argparse
import json
import math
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
sys.path.insert(0, str(ROOT))

from lgp_force.output.sweep import cli_module, worktree  # noqa: E402

#: the base commit: the spanner plan before the tilt limit
BEFORE = "5415f35"

CASES = [
    {"key": "bottle P>=0.5", "domain": "bottle",
     "args": ["--setting", "robust", "--min-success", "0.5"]},
    {"key": "bottle P>=0.9", "domain": "bottle",
     "args": ["--setting", "robust", "--min-success", "0.9"]},
    {"key": "bottle P>=0.99", "domain": "bottle",
     "args": ["--setting", "robust", "--min-success", "0.99"]},
    {"key": "nut 2.6 kg (spanner, after the tilt fix)", "domain": "nut",
     "args": ["--setting", "fixturing", "--without", "second_arm", "--set",
              "mass.weight_medium=0.5", "--set", "mass.weight_heavy=0.5"]},
    {"key": "nut 3.5 kg", "domain": "nut",
     "args": ["--setting", "fixturing", "--without", "second_arm", "--set",
              "mass.weight_light=0.5", "--set", "mass.weight_heavy=0.5"]},
    {"key": "nut 4.4 kg", "domain": "nut",
     "args": ["--setting", "fixturing", "--without", "second_arm", "--set",
              "mass.weight_light=0.5", "--set", "mass.weight_medium=0.5"]},
    {"key": "nut 2.6 kg (spanner, before the tilt fix)", "domain": "nut", "before": True,
     "args": ["--setting", "fixturing", "--without", "second_arm", "--set",
              "mass.weight_medium=0.5", "--set", "mass.weight_heavy=0.5"]},
    {"key": "cutting top grasp (board, banana)", "domain": "cutting",
     "args": ["--setting", "board"]},
    {"key": "cutting side grasp (vise, cucumber)", "domain": "cutting",
     "args": ["--setting", "vise"]},
]


def _solve(case: dict, seed: int, workdir: str) -> dict:
    """The case's plan: solved through the CLI (in the base commit's worktree for a
    ``before`` case, then given this tree's execution data)."""
    path = os.path.join(workdir, "plan.json")
    cwd = str(worktree(BEFORE)) if case.get("before") else str(ROOT)
    cmd = [sys.executable, "-m", cli_module(cwd), "solve", case["domain"], *case["args"],
           "--seed", str(seed), "--quiet", "--json", path]
    env = dict(os.environ, PYTHONPATH=cwd) if case.get("before") else dict(os.environ)
    res = subprocess.run(cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=900)
    if res.returncode != 0:
        raise RuntimeError(f"{case['key']}: solve failed: {res.stdout[-800:]}{res.stderr}")
    plan = json.load(open(path))
    if case.get("before"):
        _add_execution_data(plan, case)
    return plan


def _add_execution_data(plan: dict, case: dict) -> None:
    """What the simulation needs that a plan of the base commit lacks: the scene's
    objects, vises and pads, and each forceful action's mechanism (problem data, not the
    planner's decisions)."""
    import importlib

    from lgp_force.model.plan import execution_json, mechanism_json

    mod = importlib.import_module(f"domains.{case['domain']}")
    args = case["args"]
    without = args[args.index("--without") + 1].split(",") if "--without" in args else ()
    sets = dict(args[i + 1].split("=", 1) for i, a in enumerate(args) if a == "--set")
    problem = mod.problem(args[args.index("--setting") + 1], without=tuple(without),
                          overrides=sets, seed=plan["seed"])
    plan["scene"].update(execution_json(problem))
    for a in plan["actions"]:
        if a["keyframe"].get("task_wrench_W") is not None:
            a["task"] = mechanism_json(problem.data.task_for(a["name"]))


def _predicted(plan: dict) -> tuple[float, str, dict]:
    """The plan's predicted success probability, where it comes from, and per pair the
    friction it needs."""
    from lgp_force.check.montecarlo import monte_carlo

    mc = monte_carlo(plan, n=10_000, seed=0)
    needs = {p.pair: p.needed for p in mc.pairs}
    rob = plan.get("robust")
    if rob:
        return float(rob["p_success"]), "chance constraints", needs
    return mc.fraction, "Monte-Carlo check", needs


def _run_case(case: dict) -> dict:
    from lgp_force.check.montecarlo import friction_map, sample_friction
    from lgp_force.output.sweep import pin_threads
    from lgp_force.sim.model import build_model
    from lgp_force.sim.trial import Trial

    pin_threads()
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        plan = _solve(case, case["seed"], tmp)
    t_plan = time.perf_counter() - t0
    fm = friction_map(plan)
    nominal = {k: (0.5 * (p[0] + p[1]) if d == "uniform" else p[0]) for k, (d, p) in fm.items()}
    sm = build_model(plan)
    used = {f"{a}.{b}" for a, b in sm.pairs} | {f"{b}.{a}" for a, b in sm.pairs}
    uncertain = [k for k, (d, p) in fm.items() if d != "fixed" and k in used]
    sims, t_sim = 0, 0.0

    def trial(friction: dict):
        nonlocal sims, t_sim
        t = time.perf_counter()
        sm.set_friction(friction, sm.params.incidental_friction)
        res = Trial(sm, plan).run()
        sims += 1
        t_sim += time.perf_counter() - t
        return res

    base = trial(nominal)
    needs, bracket = {}, {}
    for k in uncertain:
        d, p = fm[k]
        rng = np.random.default_rng(0)
        draws = sample_friction(d, tuple(p), rng, 20000)
        lo, hi = float(np.quantile(draws, 1e-4)), float(np.quantile(draws, 1 - 1e-4))
        if trial({**nominal, k: lo}).ok:
            needs[k], bracket[k] = lo, (0.0, lo)
            continue
        if not trial({**nominal, k: hi}).ok:
            needs[k], bracket[k] = math.inf, (hi, math.inf)
            continue
        for _ in range(case["steps"]):
            mid = 0.5 * (lo + hi)
            lo, hi = (lo, mid) if trial({**nominal, k: mid}).ok else (mid, hi)
        needs[k], bracket[k] = hi, (lo, hi)
    rng = np.random.default_rng(case["seed"] + 17)
    keys = sorted(fm)
    draws = {k: sample_friction(fm[k][0], tuple(fm[k][1]), rng, case["trials"]) for k in keys}
    ok = np.ones(case["trials"], dtype=bool)
    for k in uncertain:
        ok &= draws[k] >= needs[k]
    if not uncertain:
        ok[:] = base.ok
    # validation: the first draws simulated in full
    agree, checked, causes, full_ok = 0, [], {}, 0
    for i in range(min(case["validate"], case["trials"])):
        res = trial({k: float(draws[k][i]) for k in keys})
        agree += int(res.ok == bool(ok[i]))
        full_ok += int(res.ok)
        checked.append(int(i))
        if not res.ok:
            causes[res.failure.cause.value] = causes.get(res.failure.cause.value, 0) + 1
    p_pred, source, pred_needs = _predicted(plan)
    from lgp_force.sim import wilson

    n_ok = int(ok.sum())
    return {**case, "p_predicted": p_pred, "source": source, "rate": n_ok / case["trials"],
            "wilson95": wilson(n_ok, case["trials"]), "nominal_ok": base.ok,
            "nominal_failure": str(base.failure) if base.failure else "",
            "sim_needs": needs, "bracket": {k: list(v) for k, v in bracket.items()},
            "plan_needs": {k: pred_needs.get(k) for k in uncertain},
            "strategy": plan["strategy"], "validated": len(checked), "agree": agree,
            "full_ok": full_ok,
            "validation_causes": causes, "simulations": sims, "sim_seconds": t_sim,
            "seconds_per_sim": t_sim / max(sims, 1), "plan_seconds": t_plan,
            "execution_s": plan.get("execution_time_s")}


def _table(rows: list[dict]) -> str:
    head = ("| case | strategy | predicted P | source | simulated rate (Wilson 95 %) | "
            "needed mu: plan / simulation | nominal run | simulated in full: succeeded, "
            "agree | sims | s/sim |")
    lines = [head, "|" + "---|" * 10]  # "<= v": the trial held at the lowest draw tried
    for r in rows:
        lo, hi = r["wilson95"]
        needs = "; ".join(f"{k} {_f(r['plan_needs'].get(k))} / "
                          f"{'<= ' if r['bracket'][k][0] == 0.0 else ''}"
                          f"{_f(r['sim_needs'][k])}" for k in r["sim_needs"]) or "-"
        strat = " ; ".join(s.split("(")[0] for s in r["strategy"])
        nom = "ok" if r["nominal_ok"] else r["nominal_failure"].split(" at t")[0]
        lines.append(f"| {r['key']} | {strat} | {r['p_predicted']:.3f} | {r['source']} | "
                     f"{r['rate']:.3f} ({lo:.3f}-{hi:.3f}) | {needs} | {nom} | "
                     f"{r['full_ok']}/{r['validated']}, {r['agree']}/{r['validated']} | "
                     f"{r['simulations']} | "
                     f"{r['seconds_per_sim']:.1f} |")
    return "\n".join(lines)


def _f(v) -> str:
    if v is None:
        return "-"
    return "never" if not math.isfinite(v) else f"{v:.3f}"


def _figure(rows: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.6, 5.2))
    ax.plot([0, 1], [0, 1], color="0.6", lw=1, ls="--", label="calibrated")
    for r in rows:
        lo, hi = r["wilson95"]
        ax.errorbar(r["p_predicted"], r["rate"], yerr=[[max(r["rate"] - lo, 0.0)],
                                                       [max(hi - r["rate"], 0.0)]],
                    fmt="o", capsize=3, label=r["key"])
    ax.set_xlabel("predicted success probability (the planner)")
    ax.set_ylabel("simulated success rate (MuJoCo), Wilson 95 %")
    ax.set_xlim(-0.02, 1.02)
    ax.set_ylim(-0.02, 1.02)
    ax.legend(fontsize=6.5, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--trials", type=int, default=200)
    ap.add_argument("--validate", type=int, default=20)
    ap.add_argument("--steps", type=int, default=7, help="bisection steps per pair")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "benchmarks" / "out" / "simulate"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--only", action="append", default=[], help="cases whose key has this")
    ap.add_argument("--report", action="store_true",
                    help="only rewrite the table and figure from <out>.json")
    args = ap.parse_args(argv)
    if args.report:
        saved = json.load(open(args.out + ".json"))
        text = (f"{_table(saved['rows'])}\n\n{saved['summary']}" if "summary" in saved
                else _table(saved["rows"]))
        print(text)
        _figure(saved["rows"], args.out + ".png")
        return 0
    from lgp_force.output.sweep import publish, run_sweep

    cases = [{**c, "seed": args.seed, "trials": args.trials, "validate": args.validate,
              "steps": args.steps} for c in CASES
             if not args.only or any(o in c["key"] for o in args.only)]
    t0 = time.perf_counter()
    rows, info = run_sweep(_run_case, cases, out=args.out + "_runs.json",
                           scheduler=args.scheduler, workers=args.workers)
    wall = time.perf_counter() - t0
    table = _table(rows)
    per = [r["seconds_per_sim"] for r in rows]
    machine = (f"{platform.node()}: {os.cpu_count()} cores, Python "
               f"{platform.python_version()}, {info.workers} workers")
    text = (f"{table}\n\n{sum(r['simulations'] for r in rows)} simulations in {wall:.0f} s "
            f"wall ({machine}); median {statistics.median(per):.1f} s per simulation")
    print(text)
    with open(args.out + ".md", "w") as f:
        f.write(text + "\n")
    with open(args.out + ".json", "w") as f:
        json.dump({"rows": rows, "wall_s": wall, "machine": machine,
                   "summary": text.split("\n\n")[-1]}, f, indent=1, default=float)
    _figure(rows, args.out + ".png")
    print("wrote", publish("simulate", text))
    return 0


if __name__ == "__main__":
    sys.exit(main())
