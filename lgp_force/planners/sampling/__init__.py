"""Sampling planner (the baseline of Holladay et al.'s PDDLStream planner) on the same
problems, skeletons, physics, plan format and checker as the LGP planner.

``solve(problem, seed=..., options=SamplingOptions(...))``:

* skeletons in the LGP search's order (``skeletons.SkeletonTree``, breadth first), the
  fixture argument consistent with the object's state (``chain.FixtureState.names``);
* adaptive effort (PDDLStream's focused algorithm: optimistic plans first, failed
  bindings retried with new samples and growing effort): in round r every skeleton of
  L <= r + 1 actions gets ``2^(r + 1 - L)`` binding attempts, so short skeletons are
  retried more and longer ones enter later;
* one attempt: the keyframes bound action by action with backtracking
  (``sampling.bind``: streams, IK, forces, then the NLP's own terms as tests); in robust
  mode the keyframes' Monte-Carlo success probability (``montecarlo.monte_carlo`` on the
  plan JSON, the friction distributions of ``params``) must reach ``min_success`` (the
  cost bound ``-log p <= -log min_success``); then every motion (``sampling.motions``:
  OMPL RRT-Connect, straight approach / retreat lines); then the independent checker
  (``check.check_plan``): a plan that fails it is never returned;
* the first plan that passes is returned (``Plan``, ``lgp-force/plan@2``, with
  ``"planner": "sampling"``), with ``timing`` saying where the time went.

Same problem + same seed -> same plan (numpy generators and OMPL's RNG seeded from it).
"""

from __future__ import annotations

import math
import sys
import time
from collections import Counter

import numpy as np

from lgp_force.model.plan import PLAN_FORMAT, Plan, Status, Tried
from lgp_force.planners.sampling.bind import SamplingOptions, SkeletonProgram, Stats, bind_skeleton

__all__ = ["SamplingOptions", "solve"]

#: most adaptive rounds (the time limit ends the search long before)
MAX_ROUNDS = 30


def say(progress: bool, msg: str) -> None:
    if progress:
        print(msg, file=sys.stderr, flush=True)


def _skeletons(problem, max_depth: int, ctx, tried: list, opts: SamplingOptions, stats):
    """Every skeleton up to ``max_depth`` actions in the LGP search's order whose fixture
    arguments name what holds the object (the others duplicate a skeleton that does);
    with ``prune_statics`` also without those the statics relaxation proves infeasible."""
    from lgp_force.planners.stage import action_str, fixture_of, forceful_contact, relax_action
    from skeletons import SkeletonTree

    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=max_depth)
    out = []
    for skel in tree.iter_skeletons():
        ok = True
        for i, a in enumerate(skel):
            f = forceful_contact(a)
            if f is None:
                continue
            state = fixture_of(problem, skel, i)
            if not state.names(f[1]):
                tree.label_infeasible(tuple(skel[: i + 1]))
                ok = False
                break
            if opts.prune_statics:
                t0 = time.perf_counter()
                rel = relax_action(ctx, f[0], state)
                stats.timed("statics", t0)
                if not rel.feasible:
                    tree.label_infeasible(tuple(skel[: i + 1]))
                    tried.append(Tried(tuple(action_str(b) for b in skel), Status.INFEASIBLE,
                                       rel.reason))
                    ok = False
                    break
        if ok:
            out.append(skel)
    return out


def _plan_data(ctx, prog: SkeletonProgram, x: np.ndarray, motions: list):
    from lgp_force.model.params import friction_table_json
    from lgp_force.planners.assembly import extract_plan_data, record_values
    from lgp_force.planners.sampling.bind import NumericNLP
    from lgp_force.planners.stage import KeyframeSolution

    kf = KeyframeSolution(True, x, prog.p, NumericNLP(prog.ws), prog.records,
                          prog.plan_margins(x), "", 0.0, 0.0, 0)
    values = record_values(kf)
    data = extract_plan_data(ctx, prog.skeleton, kf, motions, {}, {}, values)
    data["friction"] = friction_table_json(ctx.problem.scene.params)
    data["planner"] = "sampling"
    return kf, values, data


def _attempt(ctx, prog: SkeletonProgram, rng, opts: SamplingOptions, stats: Stats, *,
             seed: int, attempt: int, deadline: float):
    """One binding attempt of a skeleton: (plan data, None) or (None, reason)."""
    from lgp_force.check.montecarlo import monte_carlo
    from lgp_force.check.plan_check import check_plan
    from lgp_force.motion.schedule import execute_and_check
    from lgp_force.motion.trajectory import TimingError
    from lgp_force.planners.assembly import check_json, motion_specs, motions_json
    from lgp_force.planners.sampling.motions import plan_motions

    stats.counts["binds"] += 1
    x = bind_skeleton(prog, rng, opts, stats, deadline)
    if x is None:
        return None, "no binding of the keyframes"
    stats.counts["keyframe_bindings"] += 1
    t0 = time.perf_counter()
    kf, values, data = _plan_data(ctx, prog, x, [])
    t0 = stats.timed("extract", t0)
    p_success = None
    if opts.min_success is not None:
        mc = monte_carlo({"format": PLAN_FORMAT, "status": "solved", **data},
                         n=opts.mc_samples, seed=seed)
        stats.timed("monte_carlo", t0)
        p_success = mc.fraction
        if p_success < opts.min_success:
            stats.failures["success_probability"] += 1
            return None, (f"Monte-Carlo success probability {p_success:.3f} < "
                          f"{opts.min_success}")
    t0 = time.perf_counter()
    specs = motion_specs(ctx, prog.skeleton, kf, values)
    stats.timed("motion_setup", t0)
    paths, why = plan_motions(ctx.problem, ctx.robots, ctx.kin, specs, opts, stats,
                              seed=seed * 7919 + attempt, deadline=deadline)
    if paths is None:
        stats.failures["motion"] += 1
        return None, why
    t0 = time.perf_counter()
    motions = motions_json(ctx, specs, paths)
    t0 = stats.timed("extract", t0)
    try:  # the same executed trajectories as the LGP planner's (schedule.py), checked
        run = execute_and_check(data, motions, ctx.robots, check=check_plan,
                                plan_format=PLAN_FORMAT, deadline=deadline)
    except TimingError as exc:
        stats.failures["timing"] += 1
        return None, f"motions not executable: {exc}"
    stats.seconds["trajectory"] += run.timing_s
    stats.seconds["check"] += run.check_s
    report = run.report
    if not run.ok:
        stats.failures["check"] += 1
        return None, "plan fails the independent check: " + "; ".join(report.violations[:2])
    data = run.data
    data["check"] = check_json(report)
    if p_success is not None:
        data["success_probability"] = {"monte_carlo": p_success, "samples": opts.mc_samples,
                                       "min_success": opts.min_success,
                                       "cost": -math.log(max(p_success, 1e-300))}
    return data, None


def solve(problem, *, seed: int = 0, time_limit_s: float = 120.0, max_depth: int = 4,
          progress: bool = False, options: SamplingOptions | None = None) -> Plan:
    """Find a plan by sampling (module docstring).

    >>> import lgp_force, domains.bottle
    >>> plan = lgp_force.solve(domains.bottle.problem("push-twist"), planner="sampling")
    >>> plan.status.value  # doctest: +SKIP
    'solved'

    Returns a ``Plan`` (``Status.SOLVED``, or ``TIMEOUT`` / ``INFEASIBLE`` with the
    failure statistics of every skeleton tried).
    """
    from lgp_force.planners.stage import action_str, make_context

    options = options or SamplingOptions()
    t_start = time.perf_counter()
    deadline = t_start + time_limit_s
    stats = Stats()
    ctx = make_context(problem, progress)
    tried: list[Tried] = []
    skels = _skeletons(problem, max_depth, ctx, tried, options, stats)
    stats.timed("search", t_start)
    progs: dict[int, SkeletonProgram] = {}
    last_reason: dict[int, str] = {}
    failed: dict[int, Counter] = {}  # per skeleton: failed tests
    attempts: dict[int, int] = {}
    rng = np.random.default_rng([seed, 104729])
    found = None
    status = Status.INFEASIBLE
    for r in range(MAX_ROUNDS):
        for i, skel in enumerate(skels):
            n = 2 ** (r + 1 - len(skel)) if len(skel) <= r + 1 else 0
            strat = tuple(action_str(a) for a in skel)
            for _ in range(n):
                if time.perf_counter() > deadline:
                    status = Status.TIMEOUT
                    break
                if i not in progs:
                    t0 = time.perf_counter()
                    progs[i] = SkeletonProgram(ctx, skel)
                    stats.timed("build", t0)
                a = attempts.get(i, 0)
                attempts[i] = a + 1
                before = Counter(stats.failures)
                data, why = _attempt(ctx, progs[i], rng, options, stats, seed=seed, attempt=a,
                                     deadline=deadline)
                failed.setdefault(i, Counter()).update(stats.failures - before)
                say(progress, f"[{time.perf_counter() - t_start:6.2f} s] round {r} "
                               f"{' ; '.join(strat)}: " + ("solved" if data else why))
                if data is not None:
                    found = (skel, data)
                    break
                last_reason[i] = why
            if found or status is Status.TIMEOUT:
                break
        if found or status is Status.TIMEOUT:
            break
    for i, skel in enumerate(skels):
        if i in attempts:
            strat = tuple(action_str(a) for a in skel)
            ok = found is not None and found[0] is skel
            tests = ", ".join(f"{k} {v}" for k, v in failed.get(i, Counter()).most_common(3))
            tried.append(Tried(strat, Status.SOLVED if ok else Status.INFEASIBLE,
                               "" if ok else f"no plan in {attempts[i]} binding attempts (not "
                               f"a proof); failed tests: {tests or '-'}; last: "
                               f"{last_reason[i]}"))
    total = time.perf_counter() - t_start
    timing = {"planner": "sampling", "total_s": total,
              **{f"{k}_s": v for k, v in sorted(stats.seconds.items())},
              **dict(stats.counts), "failures": dict(stats.failures),
              "skeletons_tried": len(attempts)}
    if found is not None:
        skel, data = found
        strat = tuple(action_str(a) for a in skel)
        return Plan(Status.SOLVED, "", problem.domain, problem.setting, seed, strat, data,
                    tuple(tried), timing)
    if status is not Status.TIMEOUT and time.perf_counter() > deadline:
        status = Status.TIMEOUT
    reason = ("time limit reached" if status is Status.TIMEOUT else
              f"no plan found by sampling up to {max_depth} actions")
    top = ", ".join(f"{k} {v}" for k, v in stats.failures.most_common(4))
    return Plan(status, reason + (f" (failed tests: {top})" if top else ""), problem.domain,
                problem.setting, seed, (), {}, tuple(tried), timing)
