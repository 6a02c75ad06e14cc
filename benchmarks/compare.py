"""LGP planner vs the sampling planner on the same problems, seeds and checker, on Dask.

    python benchmarks/compare.py [--seeds 25] [--budget 60] [--min-success 0.99]
        [--workers 2 | --scheduler tcp://HOST:PORT] [--problems bottle/fixturing,...]
        [--planners lgp,sampling] [--settings nominal,robust]
        [--out benchmarks/out/compare.json]

One Dask task per (problem, setting, planner, seed) (``lgp_force.output.sweep``: a LocalCluster
of single-threaded workers by default; results streamed to ``--out`` as they finish, an
interrupted run resumes). Settings: ``nominal`` (plan with the nominal friction) and
``robust`` (the plan's Monte-Carlo success probability over the friction distributions
must reach ``--min-success``; only the planners in ``ROBUST_PLANNERS``).

Every solved plan of either planner goes through the independent checker
(``lgp_force.check_plan``); a plan that fails it counts as a failure. Every plan's success
probability is estimated the same way (``lgp_force.check.montecarlo.monte_carlo``, 10^4
samples, seed 0, on the plan JSON with the problem's friction distributions).

Columns (per problem x setting x planner): success within the budget (solved AND passes
the check), time to the first plan (median and IQR over the successful runs), plan
success probability (median), plan length (actions, median), joint-space path length
(sum over the motions' segments of the L2 norm, rad, median), the motions' rest-to-rest
time (the waypoint polylines one motion after another, stopping at every waypoint:
``lgp_force.motion.timing``, median) and the makespan of the executed trajectories both planners
write (``execution_time_s``: smooth time-optimal trajectories, both arms at once where
they can; median).
Writes ``<out>`` (JSON), ``<out>.md`` (the table) and ``<out>_times.png`` (time
distributions per problem, log scale).
"""

from __future__ import annotations

import argparse
import os
import platform
import statistics
import time

#: the problems: (domain, setting, without). The cutting board is the seed system's own
#: cutting scene (the banana on the board: a 3 N press, then a 0.5 N slice)
PROBLEMS = (("bottle", "fixturing", ()), ("bottle", "fixturing", ("second_arm",)),
            ("bottle", "push-twist", ()), ("nut", "fixturing", ()),
            ("nut", "fixturing", ("second_arm",)), ("cutting", "board", ()))
PLANNERS = ("lgp", "sampling")
#: planners with a robust mode
ROBUST_PLANNERS = ("lgp", "sampling")
MC_SAMPLES = 10_000


def problem_name(domain: str, setting: str, without) -> str:
    return f"{domain}/{setting}" + (f" -{','.join(without)}" if without else "")


def _planner():
    """This Dask worker's LGP planner (``lgp_force.Planner``, kept on the worker): it keeps
    the problem families' keyframe templates from one task to the next, as a long-lived
    planner does (the sampling planner has nothing of the kind to keep). Outside a worker,
    a fresh one."""
    import lgp_force

    try:
        from distributed import get_worker

        worker = get_worker()
    except (ImportError, ValueError):
        return lgp_force.Planner()
    if not hasattr(worker, "lgp_force_planner"):
        worker.lgp_force_planner = lgp_force.Planner()
    return worker.lgp_force_planner


def run_case(case: dict) -> dict:
    """One (problem, setting, planner, seed): plan, check, Monte-Carlo (a Dask task)."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()

    import numpy as np

    import lgp_force
    from lgp_force.check.montecarlo import monte_carlo
    from lgp_force.check.plan_check import check_plan
    from lgp_force.model.domain import depth_of, load_domain
    from lgp_force.model.params import friction_table_json

    mod = load_domain(case["domain"])
    problem = mod.problem(case["setting"], without=tuple(case["without"]), seed=case["seed"])
    kwargs = {"max_depth": depth_of(mod, case["setting"])}
    if case["mode"] == "robust":
        if case["planner"] == "sampling":
            from lgp_force.planners.sampling import SamplingOptions

            kwargs["sampling"] = SamplingOptions(min_success=case["min_success"])
        else:
            kwargs["min_success"] = case["min_success"]
    solve = _planner().solve if case["planner"] == "lgp" else lgp_force.solve
    t0 = time.perf_counter()
    plan = solve(problem, seed=case["seed"], time_limit_s=case["budget"],
                 planner=case["planner"], **kwargs)
    elapsed = time.perf_counter() - t0
    out = {**case, "status": plan.status.value, "time_s": elapsed, "ok": False,
           "reason": plan.reason[:300], "pid": os.getpid(),
           "timing": {k: v for k, v in plan.timing.items() if isinstance(v, int | float)}}
    if not plan.solved:
        return out
    js = plan.to_json()
    js.setdefault("friction", friction_table_json(problem.scene.params))
    report = check_plan(js)
    mc = monte_carlo(js, MC_SAMPLES, seed=0)
    path = sum(float(np.sum(np.linalg.norm(np.diff(np.asarray(m["q"]), axis=0), axis=1)))
               for m in js["motions"])
    from lgp_force.model.robot import PANDA_ACCEL_LIMITS
    from lgp_force.motion.timing import polyline_times

    v_max = np.array([2.175] * 4 + [2.61] * 3)
    rest = sum(float(polyline_times(np.asarray(m["q"]), v_max, np.array(PANDA_ACCEL_LIMITS))[-1])
               for m in js["motions"])
    out.update(ok=bool(report.ok and elapsed <= case["budget"] * 1.1),
               check_ok=bool(report.ok), violations=list(report.violations[:2]),
               p_success=mc.fraction, plan_length=len(plan.strategy),
               strategy=list(plan.strategy), path_length_rad=path,
               rest_to_rest_s=rest, execution_s=float(js["execution_time_s"]))
    return out


def warmup() -> None:
    """Load everything both planners use once per worker (imports, robot models, the
    checker's URDF, OMPL), outside any timed case."""
    from lgp_force.output.sweep import pin_threads

    pin_threads()
    import domains.bottle as bottle
    import lgp_force

    for planner in PLANNERS:
        solve = _planner().solve if planner == "lgp" else lgp_force.solve
        solve(bottle.problem("push-twist", seed=0), seed=0, time_limit_s=20.0,
              planner=planner)


def cases(seeds: int, budget: float, min_success: float, problems) -> list[dict]:
    # submitted seed by seed, the planners of a seed next to each other: a change of the
    # machine's load during the sweep hits both alike
    out = []
    for domain, setting, without in problems:
        for seed in range(seeds):
            for mode in ("nominal", "robust"):
                for planner in PLANNERS:
                    if mode == "robust" and planner not in ROBUST_PLANNERS:
                        continue
                    key = (f"{problem_name(domain, setting, without)}|{mode}|{planner}|"
                           f"{seed}|budget {budget:g}"
                           + (f"|min_success {min_success:g}" if mode == "robust" else ""))
                    out.append({"key": key, "domain": domain, "setting": setting,
                                "without": list(without), "mode": mode, "planner": planner,
                                "seed": seed, "budget": budget, "min_success": min_success})
    return out


def _q(xs, p):
    xs = sorted(xs)
    if not xs:
        return float("nan")
    i = p * (len(xs) - 1)
    lo, hi = int(i), min(int(i) + 1, len(xs) - 1)
    return xs[lo] + (xs[hi] - xs[lo]) * (i - lo)


def table(results: list[dict], info, budget: float, min_success: float) -> str:
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        name = problem_name(r["domain"], r["setting"], r["without"])
        groups.setdefault((name, r["mode"], r["planner"]), []).append(r)
    lines = [f"{info.workers} Dask workers x {info.threads_per_worker} thread "
             f"({info.scheduler}); budget {budget:g} s per run; robust: Monte-Carlo success "
             f">= {min_success:g}; machine: {platform.platform()}, {os.cpu_count()} cpus",
             "",
             "| problem | setting | planner | success | time median [s] | time IQR [s] | "
             "P(success) median | plan length | path length [rad] | rest-to-rest [s] | "
             "makespan [s] |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    medians: dict[tuple, float] = {}
    for (name, mode, planner), rs in groups.items():
        good = [r for r in rs if r["ok"]]
        ts = [r["time_s"] for r in good]
        med = statistics.median(ts) if ts else float("nan")
        medians[(name, mode, planner)] = med

        def med_of(k, good=good):
            v = [r[k] for r in good]
            return statistics.median(v) if v else float("nan")

        failed_check = sum(1 for r in rs if r["status"] == "solved" and not r.get("check_ok"))
        lines.append(
            f"| {name} | {mode} | {planner} | {len(good)}/{len(rs)}"
            + (f" ({failed_check} fail check)" if failed_check else "")
            + f" | {med:.2f} | {_q(ts, 0.25):.2f}-{_q(ts, 0.75):.2f} | "
            f"{med_of('p_success'):.3f} | {med_of('plan_length'):.0f} | "
            f"{med_of('path_length_rad'):.1f} | {med_of('rest_to_rest_s'):.1f} | "
            f"{med_of('execution_s'):.2f} |")
    lines += ["", "| problem | setting | LGP median [s] | sampling median [s] | "
                  "LGP / sampling |", "|---|---|---|---|---|"]
    for (name, mode, planner), med in medians.items():
        if planner == "lgp" and (name, mode, "sampling") in medians:
            ms = medians[(name, mode, "sampling")]
            # a sampler that found no plan within the budget took at least the budget
            ratio = f"{med / ms:.3f}" if ms == ms else (
                f"< {med / budget:.3f} (sampling: no plan within {budget:g} s)")
            lines.append(f"| {name} | {mode} | {med:.3f} | {ms:.3f} | {ratio} |")
    return "\n".join(lines)


#: the sampling planner's timing categories (``Plan.timing``), in pipeline order
SAMPLING_STAGES = ("build", "streams", "ik", "force_qp", "tests", "collision", "extract",
                   "monte_carlo", "motion_setup", "motion_lines", "motion_rrt", "trajectory",
                   "check")
LGP_STAGES = ("nlp_build", "nlp_solve", "motion", "trajectory", "check")


def time_shares(results: list[dict]) -> str:
    """Where each planner's time goes: per problem and setting, the median total and the
    share of every stage (sum over the successful runs of the stage / sum of the
    totals)."""
    lines = ["| problem | setting | planner | median total [s] | shares of the time |",
             "|---|---|---|---|---|"]
    groups: dict[tuple, list[dict]] = {}
    for r in results:
        if r["ok"]:
            name = problem_name(r["domain"], r["setting"], r["without"])
            groups.setdefault((name, r["mode"], r["planner"]), []).append(r)
    for (name, mode, planner), rs in groups.items():
        total = sum(r["timing"].get("total_s", r["time_s"]) for r in rs)
        stages = SAMPLING_STAGES if planner == "sampling" else LGP_STAGES
        shares = [(st, sum(r["timing"].get(f"{st}_s", 0.0) for r in rs) / total)
                  for st in stages]
        if planner == "lgp":  # the motion NLPs are part of nlp_build / nlp_solve
            shares = [(st, v) for st, v in shares if st != "motion"] + [
                ("of it motions", dict(shares)["motion"])]
        text = ", ".join(f"{st} {100 * v:.0f} %" for st, v in shares if v >= 0.005)
        lines.append(f"| {name} | {mode} | {planner} | "
                     f"{statistics.median(r['time_s'] for r in rs):.2f} | {text} |")
    return "\n".join(lines)


def plot(results: list[dict], path: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    groups: dict[str, list[float]] = {}
    for r in results:
        if r["ok"]:
            label = (f"{problem_name(r['domain'], r['setting'], r['without'])}\n{r['mode']} "
                     f"{r['planner']}")
            groups.setdefault(label, []).append(r["time_s"])
    labels = sorted(groups)
    fig, ax = plt.subplots(figsize=(max(6.0, 1.1 * len(labels)), 4.5))
    ax.boxplot([groups[k] for k in labels], showfliers=True)
    for i, k in enumerate(labels, start=1):
        ax.scatter([i] * len(groups[k]), groups[k], s=8, alpha=0.5,
                   color="tab:blue" if k.endswith("lgp") else "tab:orange")
    ax.set_xticks(range(1, len(labels) + 1), labels, fontsize=7, rotation=30, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("time to first plan [s] (successful runs)")
    ax.set_title("LGP vs sampling planner")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def main(argv=None):
    from lgp_force.output.sweep import run_sweep

    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=25)
    ap.add_argument("--budget", type=float, default=60.0, help="time budget per run [s]")
    ap.add_argument("--min-success", type=float, default=0.99)
    ap.add_argument("--workers", type=int, default=2, help="LocalCluster workers")
    ap.add_argument("--scheduler", help="an existing Dask scheduler, tcp://HOST:PORT")
    ap.add_argument("--problems", help="comma-separated subset of problem names, e.g. "
                                       "'bottle/push-twist,nut/fixturing'")
    ap.add_argument("--planners", default=",".join(PLANNERS))
    ap.add_argument("--settings", default="nominal,robust")
    ap.add_argument("--out", default="benchmarks/out/compare.json")
    ap.add_argument("--quiet", action="store_true", help="no progress bar")
    args = ap.parse_args(argv)
    problems = PROBLEMS
    if args.problems:
        wanted = {p.strip() for p in args.problems.split(",")}
        problems = tuple(p for p in PROBLEMS if problem_name(*p) in wanted)
        if not problems:
            ap.error(f"--problems {args.problems!r}: choose from "
                     + ", ".join(problem_name(*p) for p in PROBLEMS))
    planners = tuple(p.strip() for p in args.planners.split(","))
    settings = tuple(p.strip() for p in args.settings.split(","))
    todo = [c for c in cases(args.seeds, args.budget, args.min_success, problems)
            if c["planner"] in planners and c["mode"] in settings]
    t0 = time.perf_counter()
    results, info = run_sweep(run_case, todo, out=args.out, scheduler=args.scheduler,
                              workers=args.workers, progress=not args.quiet, warmup=warmup,
                              meta={"seeds": args.seeds, "budget_s": args.budget,
                                    "min_success": args.min_success,
                                    "machine": platform.platform(),
                                    "cpus": os.cpu_count()})
    md = table(results, info, args.budget, args.min_success) + "\n\n" + time_shares(results)
    md += f"\n\n{len(results)} runs ({info.ran} now) in {time.perf_counter() - t0:.0f} s wall."
    print(md)
    from lgp_force.output.sweep import publish

    # a run with its own --out (a test's, a trial's) publishes next to it
    default = args.out == ap.get_default("out")
    print("published:", publish("compare", md, results_dir=None if default else
                                os.path.dirname(os.path.abspath(args.out))))
    base = os.path.splitext(args.out)[0]
    with open(base + ".md", "w") as f:
        f.write(md + "\n")
    plot(results, base + "_times.png")
    print(f"written: {args.out}, {base}.md, {base}_times.png")


if __name__ == "__main__":
    main()
