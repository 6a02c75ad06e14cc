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
  OMPL RRT-Connect, straight approach / retreat lines); then the motions executed as the
  LGP planner's are (``motion.schedule.execute_and_check``: timed B-spline trajectories,
  scheduled on one clock) and checked densely by the independent checker
  (``check.plan_check.check_plan``): a plan that fails it is never returned;
* the first plan that passes is returned (``Plan`` in ``PLAN_FORMAT``,
  ``lgp-force/plan@3``, with ``"planner": "sampling"``), with ``timing`` saying where the
  time went.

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
    try:  # the same executed trajectories as the LGP planner's (``motion.schedule``), checked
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
    rounds = _Rounds(ctx, skels, options, stats, seed=seed, deadline=deadline,
                     progress=progress, t_start=t_start)
    rounds.run()
    tried += rounds.tried()
    timing = {"planner": "sampling", "total_s": time.perf_counter() - t_start,
              **{f"{k}_s": v for k, v in sorted(stats.seconds.items())},
              **dict(stats.counts), "failures": dict(stats.failures),
              "skeletons_tried": len(rounds.attempts)}
    if rounds.found is not None:
        skel, data = rounds.found
        strat = tuple(action_str(a) for a in skel)
        return Plan(Status.SOLVED, "", problem.domain, problem.setting, seed, strat, data,
                    tuple(tried), timing)
    status = rounds.status
    if status is not Status.TIMEOUT and time.perf_counter() > deadline:
        status = Status.TIMEOUT
    reason = ("time limit reached" if status is Status.TIMEOUT else
              f"no plan found by sampling up to {max_depth} actions")
    top = ", ".join(f"{k} {v}" for k, v in stats.failures.most_common(4))
    return Plan(status, reason + (f" (failed tests: {top})" if top else ""), problem.domain,
                problem.setting, seed, (), {}, tuple(tried), timing)


class _Rounds:
    """The adaptive rounds of binding attempts over the skeletons (module docstring): in
    round r, skeleton i of L actions gets ``2^(r + 1 - L)`` attempts (none while L > r + 1),
    until a plan passes, the deadline passes or ``MAX_ROUNDS`` end. One generator
    (``default_rng([seed, 104729])``) serves every attempt in this order; a skeleton's
    program is built at its first attempt."""

    def __init__(self, ctx, skels: list, options: SamplingOptions, stats: Stats, *,
                 seed: int, deadline: float, progress: bool, t_start: float):
        self.ctx, self.skels, self.options, self.stats = ctx, skels, options, stats
        self.seed, self.deadline, self.progress, self.t_start = seed, deadline, progress, t_start
        self.progs: dict[int, SkeletonProgram] = {}
        self.last_reason: dict[int, str] = {}
        self.failed: dict[int, Counter] = {}  # per skeleton: failed tests
        self.attempts: dict[int, int] = {}
        self.rng = np.random.default_rng([seed, 104729])
        #: (skeleton, plan data) of the plan found, or None
        self.found = None
        self.status = Status.INFEASIBLE

    def run(self) -> None:
        """Every round in turn until a plan is found or the time is up."""
        for r in range(MAX_ROUNDS):
            for i, skel in enumerate(self.skels):
                n = 2 ** (r + 1 - len(skel)) if len(skel) <= r + 1 else 0
                self._skeleton_round(r, i, skel, n)
                if self.found or self.status is Status.TIMEOUT:
                    return

    def _skeleton_round(self, r: int, i: int, skel, n: int) -> None:
        """Up to ``n`` attempts at skeleton ``i`` in round ``r`` (fewer when one passes or
        the deadline passes: then ``status`` is TIMEOUT)."""
        from lgp_force.planners.stage import action_str

        strat = tuple(action_str(a) for a in skel)
        for _ in range(n):
            if time.perf_counter() > self.deadline:
                self.status = Status.TIMEOUT
                return
            data, why = self._attempt(i, skel)
            say(self.progress, f"[{time.perf_counter() - self.t_start:6.2f} s] round {r} "
                               f"{' ; '.join(strat)}: " + ("solved" if data else why))
            if data is not None:
                self.found = (skel, data)
                return
            self.last_reason[i] = why

    def _attempt(self, i: int, skel):
        """One binding attempt at skeleton ``i`` (``_attempt``), its failed tests counted
        for the skeleton: (plan data, None) or (None, reason)."""
        stats = self.stats
        if i not in self.progs:
            t0 = time.perf_counter()
            self.progs[i] = SkeletonProgram(self.ctx, skel)
            stats.timed("build", t0)
        a = self.attempts.get(i, 0)
        self.attempts[i] = a + 1
        before = Counter(stats.failures)
        data, why = _attempt(self.ctx, self.progs[i], self.rng, self.options, stats,
                             seed=self.seed, attempt=a, deadline=self.deadline)
        self.failed.setdefault(i, Counter()).update(stats.failures - before)
        return data, why

    def tried(self) -> list[Tried]:
        """One ``Tried`` per skeleton attempted: SOLVED for the plan's, otherwise
        INFEASIBLE (not a proof) with its attempts, its three most failed tests and the
        last reason."""
        from lgp_force.planners.stage import action_str

        out = []
        for i, skel in enumerate(self.skels):
            if i in self.attempts:
                strat = tuple(action_str(a) for a in skel)
                ok = self.found is not None and self.found[0] is skel
                tests = ", ".join(f"{k} {v}" for k, v in
                                  self.failed.get(i, Counter()).most_common(3))
                out.append(Tried(strat, Status.SOLVED if ok else Status.INFEASIBLE,
                                 "" if ok else f"no plan in {self.attempts[i]} binding "
                                 f"attempts (not a proof); failed tests: {tests or '-'}; "
                                 f"last: {self.last_reason[i]}"))
        return out
