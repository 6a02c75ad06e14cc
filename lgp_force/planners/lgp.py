"""The LGP planner: skeleton tree search, one keyframe NLP per skeleton, motions, a checked plan.

``solve`` (``Planner().solve``; a ``Planner`` keeps per problem family what a later solve
can reuse) walks skeletons breadth-first (``skeletons.SkeletonTree``, ``_Search``). For
each skeleton:

1. screen: every forceful action is checked by the statics relaxation
   (``physics.relaxation``, cached per (contact, fixture) and family); an infeasible one
   labels the prefix ending in that action infeasible, which prunes its whole subtree
   (sound: the relaxation's constraints are a subset of those of every extension);
2. keyframes (``planners.keyframes.solve_keyframes``): the keyframe NLP from its family's
   template (``KeyframeTemplate``: built once, the movables' start poses parameters),
   seeded restarts from IK starts, each in two phases (the keyframes alone, then with
   every approach and retreat pose); the first solution whose every term holds wins;
3. motions (``planners.assembly.motions_checked``): the motion NLP warm-started from the
   keyframes, executed as timed B-spline trajectories on one clock (``motion.schedule``)
   and checked densely by the independent checker (``check.plan_check``); what it finds
   is repaired and solved again;
4. the plan (``Plan``); its forceful actions' feasible bands are verified when the plan is
   first read (``planners.bands.band_verification``).

When the first pass finds nothing, the skeletons whose keyframe NLP failed every restart
(a local failure, not a certificate) get a second pass with more restarts. The most
robust plan (``--robust``) takes every candidate first and solves them by decreasing
success-probability bound (``planners.chance``).

Same problem + same seed -> same plan (all randomness flows from ``seed``).
"""

from __future__ import annotations

import time
from dataclasses import replace
from enum import Enum

from lgp_force.errors import InputError
from lgp_force.model.plan import Plan, Status, Tried
from lgp_force.model.problem import family_key
from lgp_force.model.robot import load_panda
from lgp_force.nlp.kinematics import SymbolicKinematics
from lgp_force.planners.assembly import (
    TIME_LIMIT,
    check_json,
    extract_plan_data,
    motion_specs,
    motions_checked,
    record_values,
)
from lgp_force.planners.bands import band_verification
from lgp_force.planners.chance import (
    COARSE_BISECTIONS,
    carry_bound,
    robust_json,
    skeleton_success_bound,
)
from lgp_force.planners.keyframes import RESTARTS, SECOND_PASS_RESTARTS, solve_keyframes
from lgp_force.planners.stage import (
    Context,
    Family,
    action_str,
    fixture_of,
    forceful_contact,
    is_minimal,
    planning_arguments,
    relax_action,
    say,
    tool_grasp_of,
)
from lgp_force.translate.translator import Chance
from skeletons import SkeletonTree


class _Outcome(Enum):
    """What one skeleton's attempt (``_search``) came to."""

    SOLVED = "solved"
    NLP_FAILED = "keyframe NLP failed"  # every restart: a local failure, worth a second pass
    FAILED = "failed"  # motions or their check
    TIMEOUT = "timeout"


class _Search:
    """One search (Data side): breadth-first over the skeletons of ``ctx``'s problem
    (``skeletons.SkeletonTree``), each screened by the statics relaxation
    (``screen``), then solved (``attempt``: keyframes, motions, the plan); the most robust
    search solves its candidates by decreasing success bound (``by_bound``), and
    skeletons whose keyframe NLP failed every restart get a second pass
    (``second_pass``). ``collect``: every minimal plan up to ``limit`` (else the first)."""

    def __init__(self, ctx: Context, *, seed, time_limit_s, max_depth, collect, limit,
                 motions=True, t_start: float | None = None):
        self.ctx, self.seed, self.time_limit_s = ctx, seed, time_limit_s
        self.collect, self.limit, self.motions = collect, limit, motions
        self.t_start = time.perf_counter() if t_start is None else t_start
        problem = ctx.problem
        self.tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem,
                                 max_depth=max_depth)
        self.tried: list[Tried] = []
        self.found: list[Plan] = []
        self.timing = {"search_s": 0.0, "nlp_build_s": 0.0, "nlp_solve_s": 0.0,
                       "skeletons_tried": 0, "nlps_solved": 0}
        self.status = Status.INFEASIBLE
        self.retry = []  # (skeleton, strategy, band) whose keyframe NLP failed every restart
        # the most robust plan (``--robust``): branch and bound on the success probability
        self.bnb = collect and ctx.chance is not None and ctx.chance.min_success is None
        self.candidates = []  # (order, skeleton, strategy, band) of the most robust search
        self.abstained: dict[tuple, str] = {}  # strategy -> why the relaxation proved nothing

    @property
    def elapsed(self) -> float:
        return time.perf_counter() - self.t_start

    def run(self):
        """The search; returns (plans found, skeletons tried, timing, status)."""
        for skel in self.tree.iter_skeletons():
            if self.elapsed > self.time_limit_s:
                self.status = Status.TIMEOUT
                break
            strat = tuple(action_str(a) for a in skel)
            if self.collect and not is_minimal(self.ctx.problem, skel):
                continue
            self.timing["skeletons_tried"] += 1
            say(self.ctx, f"[{self.elapsed:6.2f} s] skeleton {self.timing['skeletons_tried']}: "
                          f"{' ; '.join(strat)}")
            band = self.screen(skel, strat)
            if band is None:
                continue
            if self.bnb:  # the most robust plan: every candidate first, then branch and bound
                self.candidates.append((len(self.candidates), skel, strat, band))
                continue
            outcome = self.first_pass(skel, strat, band)
            if outcome is _Outcome.TIMEOUT:
                self.status = Status.TIMEOUT
                break
            if outcome is _Outcome.SOLVED and (not self.collect or len(self.found) >= self.limit):
                break
        else:
            if self.candidates:
                self.by_bound(self.candidates)
            self.second_pass()
        timing = self.timing
        timing["total_s"] = self.elapsed
        timing["search_s"] = timing["total_s"] - timing["nlp_build_s"] - timing["nlp_solve_s"]
        # a skeleton the relaxation could not bound says so in ``tried``, whatever came of it
        self.tried[:] = [replace(t, reason="; ".join(filter(None, (
            t.reason, f"statics relaxation abstained ({self.abstained[t.strategy]})"))))
            if t.strategy in self.abstained else t for t in self.tried]
        return self.found, self.tried, timing, self.status

    def screen(self, skel, strat) -> dict | None:
        """The statics relaxation of every forceful action of ``skel`` (and, with
        ``--min-success``, the lifting bound): None when one is infeasible (the prefix
        ending in it is labelled infeasible, with the reason), else each action's statics
        band."""
        ctx, problem = self.ctx, self.ctx.problem
        band = {}
        for i, a in enumerate(skel):
            f = forceful_contact(a)
            if f is None:
                continue
            t0 = time.perf_counter()
            state = fixture_of(problem, skel, i)
            if not state.names(f[1]):
                self.tree.label_infeasible(tuple(skel[: i + 1]))
                return None
            rel = relax_action(ctx, f[0], state, a.schema_name,
                               tool_grasp_of(problem, skel, i) if f[0] == "tool" else None)
            self.timing["nlp_solve_s"] += time.perf_counter() - t0
            if not rel.proven:  # the relaxation abstained: it proves nothing; say why
                if strat not in self.abstained:
                    say(ctx, f"    statics relaxation abstained: {rel.reason}")
                self.abstained.setdefault(strat, rel.reason)
            if not rel.feasible:
                self.tree.label_infeasible(tuple(skel[: i + 1]))
                self.tried.append(Tried(strat, Status.INFEASIBLE, rel.reason))
                say(ctx, f"    pruned: {rel.reason}")
                return None
            band[i] = list(rel.band) if rel.band else None
        if ctx.chance is not None and ctx.chance.min_success is not None:
            p_carry, why = carry_bound(problem, skel)
            if p_carry < ctx.chance.min_success:
                reason = (f"lifting what it picks succeeds with probability at most "
                          f"{p_carry:.4f} < {ctx.chance.min_success:g} ({why})")
                self.tried.append(Tried(strat, Status.INFEASIBLE, reason))
                say(ctx, f"    pruned: {reason}")
                return None
        return band

    def attempt(self, skel, strat, band, first: int) -> _Outcome:
        """Keyframes (restarts ``first`` on), motions and the plan of one skeleton."""
        ctx, timing = self.ctx, self.timing
        deadline = self.t_start + self.time_limit_s
        kf = solve_keyframes(ctx, skel, seed=self.seed, deadline=deadline, first=first,
                             restarts=RESTARTS if first == 0 else SECOND_PASS_RESTARTS)
        if kf is None:
            return _Outcome.TIMEOUT
        timing["nlp_build_s"] += kf.build_s
        timing["nlp_solve_s"] += kf.solve_s
        timing["nlps_solved"] += kf.nlps
        if not kf.ok and time.perf_counter() >= deadline:
            return _Outcome.TIMEOUT
        if not kf.ok:
            if first == 0:
                self.tree.label_infeasible(tuple(skel))
                self.tried.append(Tried(strat, Status.INFEASIBLE, kf.reason))
            return _Outcome.NLP_FAILED
        # a second pass's plan replaces the first pass's failure
        self.tried[:] = [t for t in self.tried if t.strategy != strat]
        values = record_values(kf)
        executed = report = None  # schedule.Execution: the timed, checked motions
        if self.motions and deadline - time.perf_counter() < kf.compile_s:
            return _Outcome.TIMEOUT  # the motion NLP (larger) could not even be built
        if self.motions:
            specs = motion_specs(ctx, skel, kf, values)
            mres, executed, report = motions_checked(ctx, skel, kf, specs, values, band,
                                                     timing, deadline)
            if mres is None and (time.perf_counter() >= deadline or report == TIME_LIMIT):
                return _Outcome.TIMEOUT
            if mres is None:
                self.tried.append(Tried(strat, Status.INFEASIBLE, report))
                self.tree.label_infeasible(tuple(skel))
                return _Outcome.FAILED
        self.tried.append(Tried(strat, Status.SOLVED, ""))
        self.found.append(self.plan(skel, strat, band, kf, values, executed, report))
        return _Outcome.SOLVED

    def plan(self, skel, strat, band, kf, values, executed, report) -> Plan:
        """The ``Plan`` of a solved skeleton; its feasible bands are verified when the plan
        is first read (``Plan.data``): nothing of the plan depends on them, and a solve
        need not pay for them."""
        ctx, problem = self.ctx, self.ctx.problem
        statics = {i: band.get(i) for i, a in enumerate(skel) if forceful_contact(a)}
        data = extract_plan_data(ctx, skel, kf, executed.motions if executed else [], band,
                                 {}, values)
        if executed:  # the executed plan: trajectories, action times, makespan
            data = executed.apply(data)
        if ctx.chance is not None:
            data["robust"] = robust_json(ctx, kf)
        if self.motions:
            data["check"] = check_json(report)
        return Plan(Status.SOLVED, "", problem.domain, problem.setting, self.seed, strat,
                    data, pending=[band_verification(ctx, kf, statics, self.time_limit_s)])

    def first_pass(self, skel, strat, band) -> _Outcome:
        """``attempt`` from restart 0; a keyframe failure is queued for the second pass."""
        outcome = self.attempt(skel, strat, band, 0)
        if outcome is _Outcome.NLP_FAILED:
            self.retry.append((skel, strat, band))
        return outcome

    def by_bound(self, cands) -> None:
        """``--robust``: attempt ``cands`` ((order, skeleton, strategy, band)) by
        decreasing success bound (``skeleton_success_bound``; a lone candidate needs
        none); one whose bound does not exceed the best plan's probability cannot beat it
        and is not solved."""
        ctx = self.ctx
        bounded = []
        for order, skel, strat, band in cands:
            bound, why = skeleton_success_bound(ctx, skel, steps=COARSE_BISECTIONS) \
                if len(cands) > 1 else (1.0, "")
            if len(cands) > 1:
                say(ctx, f"    success probability at most {bound:.4f} ({why}): "
                         f"{' ; '.join(strat)}")
            bounded.append((bound, order, skel, strat, band, why))
        for bound, _, skel, strat, band, why in sorted(bounded, key=lambda c: (-c[0], c[1])):
            best = max((p.get("robust")["p_success"] for p in self.found), default=-1.0)
            if self.found and bound > best and len(cands) > 1:
                # the coarse bound does not decide: bisect on to the fine one
                bound, why = skeleton_success_bound(ctx, skel)
            if bound <= best:
                self.tried.append(Tried(strat, Status.DOMINATED,
                                        f"success probability at most {bound:.4f} ({why}) "
                                        f"<= {best:.4f}, the best plan's"))
                continue
            if self.elapsed > self.time_limit_s:
                self.status = Status.TIMEOUT
                return
            if len(cands) > 1:
                say(ctx, f"[{self.elapsed:6.2f} s] bound {bound:.4f}: {' ; '.join(strat)}")
            if self.first_pass(skel, strat, band) is _Outcome.TIMEOUT:
                self.status = Status.TIMEOUT
                return

    def second_pass(self) -> None:
        """Nothing found: while time is left, the skeletons whose keyframe NLP failed (a
        local failure, not a certificate) get more restarts, shortest first (measured on the
        two-arm cutting board, seed 9: every one of the first four restarts failed,
        restart 7 solved)."""
        for skel, strat, band in self.retry:
            if self.found:  # a plan (``collect``: every plan of the first pass) ends the pass
                break
            if self.elapsed > self.time_limit_s:
                self.status = Status.TIMEOUT
                break
            say(self.ctx, f"[{self.elapsed:6.2f} s] second pass: {' ; '.join(strat)}")
            if self.attempt(skel, strat, band, RESTARTS) is _Outcome.TIMEOUT:
                self.status = Status.TIMEOUT
                break


def _search(ctx: Context, **kwargs):
    """``_Search(ctx, **kwargs).run()``."""
    return _Search(ctx, **kwargs).run()


def _finish(plan: Plan, tried, timing) -> Plan:
    return replace(plan, tried=tuple(tried), timing=dict(timing))

#: planners ``solve`` dispatches to
PLANNERS = ("lgp", "sampling")


class Planner:
    """The LGP planner as a long-lived object (Model side of repeated solves): it keeps
    what a solve builds and a later solve can use again -- the robots' models and symbolic
    kinematics, and per problem family (``problem.family_key``: problems that differ only
    in the movables' start poses) the statics relaxation's results and the keyframe
    NLP templates (``KeyframeTemplate``: every NLP, derivative and IPOPT instance built
    once, then only evaluated). ``solve`` and ``enumerate_strategies`` are the module's;
    ``lgp_force.solve`` is ``Planner().solve``, the one-call API.

    >>> planner = Planner()
    >>> plans = [planner.solve(domains.bottle.problem("fixturing", seed=s), seed=s)
    ...          for s in range(3)]  # doctest: +SKIP

    Not thread-safe (one per thread or process); ``max_families`` bounds the families
    kept (the least recently used goes first)."""

    def __init__(self, *, max_families: int = 8):
        if max_families < 1:
            raise ValueError(f"max_families={max_families!r} must be >= 1")
        self.max_families = max_families
        self._robots: dict = {}  # (name, X_W_base bytes) -> (RobotModel, SymbolicKinematics)
        self._families: dict = {}  # (family key, chance) -> Family
        self._keys: dict = {}  # id(problem) -> (problem, its family key)

    def context(self, problem, *, progress: bool = False, chance: Chance | None = None
                ) -> Context:
        """One solve's context: the robots (built once per name and base pose) and the
        family's caches."""
        robots, kin = {}, {}
        for r in problem.scene.robots:
            key = (r.name, r.X_W_base.homogeneous.tobytes())
            if key not in self._robots:
                rm = load_panda(r.name, r.X_W_base)
                self._robots[key] = (rm, SymbolicKinematics(rm))
            robots[r.name], kin[r.name] = self._robots[key]
        hit = self._keys.get(id(problem))
        if hit is None or hit[0] is not problem:  # the key of a problem object, once
            hit = self._keys[id(problem)] = (problem, family_key(problem))
            while len(self._keys) > 64:
                self._keys.pop(next(iter(self._keys)))
        fkey = (hit[1], chance)
        family = self._families.pop(fkey, None) or Family()
        self._families[fkey] = family  # most recently used last
        while len(self._families) > self.max_families:
            self._families.pop(next(iter(self._families)))
        return Context(problem, robots, kin, progress, chance, family)

    def solve(self, problem, *, seed: int = 0, time_limit_s: float = 120.0,
              max_depth: int = 4, progress: bool = False, min_success: float | None = None,
              robust: bool = False, planner: str = "lgp", sampling=None) -> Plan:
        """Find the shortest feasible strategy and its continuous parameters.

        Robust variants (uncertain friction, DESIGN section 6; ``translate.Chance``):
        ``min_success=P`` -- the first strategy whose plan succeeds with probability >= P
        (the friction each uncertain pair needs is a decision variable; the usual cost);
        ``robust=True`` -- every strategy's most robust plan, within the time limit, and
        the one with the highest success probability (the others are listed in ``tried``).

        ``planner="sampling"`` runs the sampling baseline instead (``lgp_force.planners.sampling``,
        options ``sampling``: a ``SamplingOptions``, e.g. its ``min_success``): same
        skeletons, physics, plan format and checker.

        Returns a ``Plan`` with ``Status.SOLVED``, or ``INFEASIBLE`` / ``TIMEOUT`` with the
        reasons of every skeleton tried. Bad arguments raise ``InputError`` naming the
        value (``lgp_force.planners.stage.planning_arguments``, the command line's checks)."""
        t_start = time.perf_counter()
        planning_arguments(problem, seed=seed, time_limit_s=time_limit_s, max_depth=max_depth,
                           progress=progress, min_success=min_success, robust=robust,
                           planner=planner, planners=PLANNERS)
        if planner not in PLANNERS:
            raise ValueError(f"unknown planner {planner!r}; choose one of "
                             f"{', '.join(PLANNERS)}")
        if sampling is not None or planner == "sampling":
            from lgp_force.planners import sampling as sampling_planner

            if sampling is not None and not isinstance(sampling,
                                                       sampling_planner.SamplingOptions):
                raise InputError(f"sampling=a {type(sampling).__name__} is not a "
                                 "SamplingOptions")
        if planner == "sampling":
            if robust:
                raise ValueError("robust=True is the LGP planner's; the sampling planner "
                                 "takes SamplingOptions(min_success=...)")
            if min_success is not None:
                sampling = replace(sampling or sampling_planner.SamplingOptions(),
                                   min_success=min_success)
            return sampling_planner.solve(problem, seed=seed, time_limit_s=time_limit_s,
                                          max_depth=max_depth, progress=progress,
                                          options=sampling)
        if min_success is not None and robust:
            raise ValueError("choose min_success or robust, not both")
        if min_success is not None and not 0.0 < min_success < 1.0:
            raise ValueError(f"min_success={min_success!r} must lie in (0, 1)")
        chance = Chance(min_success) if (min_success is not None or robust) else None
        ctx = self.context(problem, progress=progress, chance=chance)
        found, tried, timing, status = _search(
            ctx, seed=seed, time_limit_s=time_limit_s, max_depth=max_depth, collect=robust,
            limit=10 ** 6 if robust else 1, t_start=t_start)
        if robust and found:
            found.sort(key=lambda p: -p.get("robust")["p_success"])
            best = found[0]
            runners = [Tried(p.strategy, Status.SOLVED, f"runner-up: success probability "
                             f"{p.get('robust')['p_success']:.4f} < "
                             f"{best.get('robust')['p_success']:.4f}") for p in found[1:]]
            tried = [t for t in tried if not (t.status is Status.SOLVED and t.strategy in
                                              {p.strategy for p in found[1:]})] + runners
            return _finish(best, tried, timing)
        if found:
            return _finish(found[0], tried, timing)
        reasons = sorted({t.reason for t in tried if t.reason})
        reason = ("time limit reached" if status is Status.TIMEOUT else
                  f"no feasible strategy up to {max_depth} actions") + (
            ": " + " | ".join(reasons) if reasons else "")
        return Plan(status, reason, problem.domain, problem.setting, seed, (), {},
                    tuple(tried), timing)

    def enumerate_strategies(self, problem, *, max_depth: int = 2, limit: int = 20,
                             seed: int = 0, time_limit_s: float = 300.0,
                             progress: bool = False) -> list[Plan]:
        """All feasible strategies up to ``max_depth`` actions, ranked (shortest first,
        then search order), each with its plan; at most ``limit``."""
        planning_arguments(problem, seed=seed, time_limit_s=time_limit_s, max_depth=max_depth,
                           progress=progress, limit=limit)
        ctx = self.context(problem, progress=progress)
        found, tried, timing, _ = _search(ctx, seed=seed, time_limit_s=time_limit_s,
                                          max_depth=max_depth, collect=True, limit=limit)
        return [_finish(p, tried, timing) for p in found]


def solve(problem, *, seed: int = 0, time_limit_s: float = 120.0, max_depth: int = 4,
          progress: bool = False, min_success: float | None = None,
          robust: bool = False, planner: str = "lgp", sampling=None) -> Plan:
    """Find the shortest feasible strategy and its continuous parameters: one call of a
    fresh ``Planner`` (its ``solve`` documents the options; keep a ``Planner`` to solve
    many problems of a family fast).

    >>> import lgp_force, domains.bottle
    >>> plan = lgp_force.solve(domains.bottle.problem("fixturing"), seed=0)
    >>> plan.status.value, plan.strategy[-1].startswith("push_twist")
    ('solved', True)

    Bad arguments raise ``InputError`` naming the value
    (``lgp_force.planners.stage.planning_arguments``, the command line's checks).
    """
    return Planner().solve(problem, seed=seed, time_limit_s=time_limit_s,
                           max_depth=max_depth, progress=progress, min_success=min_success,
                           robust=robust, planner=planner, sampling=sampling)


def enumerate_strategies(problem, *, max_depth: int = 2, limit: int = 20, seed: int = 0,
                         time_limit_s: float = 300.0, progress: bool = False) -> list[Plan]:
    """All feasible strategies up to ``max_depth`` actions, ranked (shortest first, then
    search order), each with its plan; at most ``limit``.

    >>> import lgp_force, domains.bottle
    >>> plans = lgp_force.enumerate_strategies(domains.bottle.problem("push-twist"),
    ...                                        max_depth=2)
    """
    return Planner().enumerate_strategies(problem, max_depth=max_depth, limit=limit,
                                          seed=seed, time_limit_s=time_limit_s,
                                          progress=progress)

__all__ = ["Planner", "enumerate_strategies", "solve"]
