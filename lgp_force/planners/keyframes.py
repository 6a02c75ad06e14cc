"""The keyframe NLP of one skeleton, solved: its template per problem family
(``KeyframeTemplate``: built once with the movables' start poses as parameters), the seeded
restarts from IK starts, the two phases (the keyframes alone, then with every approach and
retreat pose) and the broad phase of their distance pairs (``solve_keyframes``)."""

from __future__ import annotations

import time
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.motion.ik import best_ik
from lgp_force.nlp.solver import NLPWorkspace, PairScreen, SolveOptions, compile_nlp
from lgp_force.physics.relaxation import (
    param_values,
)
from lgp_force.planners.chance import tighten_needed_friction
from lgp_force.planners.stage import FEAS_TOL, Context, KeyframeSolution, say, x_slices
from lgp_force.translate.approach import STANDOFF
from lgp_force.translate.translator import KeyframeTranslator


@dataclass(frozen=True)
class _Phase1:
    """What a solved phase 1 leaves for later checks: its NLP (solver built), parameters,
    workspace, and phase 2's workspace and pair screen."""

    nlp: object
    p: np.ndarray
    ws: NLPWorkspace
    ws2: NLPWorkspace
    screen2: PairScreen  # phase 2's template screen: bind ``p2`` before use
    p2: np.ndarray


#: keyframe pairs farther apart than this at the start stay out of the NLP [m] (a pair the
#: solution brings below its margin joins for a re-solve, ``_solve_phase``), tight from
#: phase 1's solution (phase 2). Measured on the vise cutting keyframes: 0.3 m kept 595-615
#: of 1203 pairs; every pair within 1 cm of its margin at the solution had started within
#: 0.034 m, and the distance rows were half of IPOPT's time. Same-run medians over 10-14
#: seeds, 0.3 / 0.15 / 0.1 m: vise 0.94 / 0.83 / 0.81 s, bottle with the vise 0.48 / 0.43 /
#: 0.56 s (more re-solves and failed restarts at 0.1 m)
KF_ACTIVE_DISTANCE = 0.15

#: the most robust plan's phase-1 iteration limit (``solve_keyframes``; else 100). Its
#: objective is the success probability, which IPOPT approaches slowly; past the limit the
#: joint phase 2 takes over, whose solver costs more to build than phase 1's iterations.
#: Measured on the one-arm nut's medium weight (seeds 2, 4): phase 1 stalled at 101 and
#: 174 iterations, 1.44 -> 1.04 s and 1.40 -> 1.19 s, P 0.9911 -> 0.9915, 0.9896 -> 0.9904
ROBUST_PHASE1_MAX_ITER = 300

#: a nominal phase 1's stall window (``_solve_phase``): iterations of a feasible objective
#: changing by less than ``_Stopper.STALL_RTOL`` that end it
PHASE1_STALL = 3

KF_ACTIVE_DISTANCE_WARM = 0.10

#: a solve out of iterations whose worst normalised margin is above -this continues once
CONTINUE_MARGIN = 0.05

#: keyframe restarts from IK starts per skeleton (then one kinematic start), and in the
#: search's second pass over the skeletons whose keyframes all failed
RESTARTS = 4

SECOND_PASS_RESTARTS = 8

#: phase 2's setup (walk, pair screen, approach seeds, frozen start) over phase 1's walk and
#: seeding (measured on the vise cutting problem: 0.35 s against 0.06 s)
PHASE2_SETUP = 6.0

#: a phase-1 start whose every normalised term margin is above -NEAR_START (and that is
#: clear of every body) is solved with a small first barrier (``CompiledNLP.solve(near=)``)
NEAR_START = 0.05

#: draws of a restart's random seed choices to find a start unlike the earlier ones
START_DRAWS = 20

#: distinct draws a restart scores (``_start_score``) before it takes the best one, unless
#: one is clean earlier (score at most CLEAN_START: every target reached, nothing below its
#: margin). Measured on the two-arm cutting board, 10 seeds, two runs each: 8 draws
#: 18.7-20.3 s in all, 16 draws 13.4-14.3 s (its failed restarts began 1.3-2.7 m deep; the
#: medians 1.25-1.5 s either way). A looser CLEAN_START of 2 cm
#: changed the bottle's starts and slowed its blue-mat plans (8 seeds: 8.4 -> 10.0 s)
SCORED_DRAWS = 16

CLEAN_START = 1e-4


class _Compiled:
    """Keyframe NLPs of one skeleton, one per active pair set (built once, reused by every
    restart). Deadlines are enforced per solve by the IPOPT iteration callback; an NLP
    whose construction would end past the deadline (``compile_s`` estimates it: the
    longest seen, terms and solver, ``cost``) is not built."""

    def __init__(self, ws: NLPWorkspace, compile_s: float = 0.0, max_iter: int = 100):
        self.ws = ws
        self.max_iter = max_iter  # IPOPT's iteration limit of every NLP built here
        self.screen = PairScreen(ws)
        self.all_pairs = list(self.screen.pairs)  # duplicates removed
        self.compile_s = compile_s  # longest construction seen (or an estimate) [s]
        self._cache: dict = {}
        self._setup_s: dict = {}

    def get(self, active: frozenset, deadline: float):
        """The NLP of the pairs ``active`` (its solver is built on its first solve); None
        when building it would end past ``deadline`` (``compile_s``)."""
        t0 = time.perf_counter()
        nlp = self._cache.get(active)
        if nlp is None:
            if deadline - t0 < self.compile_s:
                return None
            self.ws.pairs = [self.all_pairs[i] for i in sorted(active)]
            nlp = compile_nlp(self.ws, options=SolveOptions(max_iter=self.max_iter))
            self.ws.pairs = self.all_pairs
            self._setup_s[active] = time.perf_counter() - t0
            self.compile_s = max(self.compile_s, self._setup_s[active])
            self._cache[active] = nlp
        return nlp

    def solver_in_time(self, nlp, deadline: float) -> bool:
        """Whether ``nlp``'s solver is built, or could be before ``deadline`` (the larger of
        ``compile_s`` and its size estimate; measured: the vise cutting search with a 0.6 s
        limit began its first keyframe solver at 0.45 s and ended at 0.9 s)."""
        return nlp.solver_built or deadline - time.perf_counter() >= max(
            self.compile_s, nlp.solver_build_estimate_s)

    def cost(self, active: frozenset) -> None:
        """After a solve: count the solver's own construction (built on the first solve)
        in ``compile_s``."""
        nlp = self._cache[active]
        self.compile_s = max(self.compile_s, self._setup_s[active] + nlp.solver_build_s)

    def near(self, x, cutoff) -> set[int]:
        return set(self.screen.near_indices(x, cutoff).tolist())

    def bind(self, p: np.ndarray) -> None:
        """Screen this template's pairs with the parameter values ``p`` (one problem of
        its family) from now on."""
        self.screen.bind(p)


@dataclass
class KeyframeTemplate:
    """The keyframe NLPs of one skeleton for a whole problem family (``Family``): built
    once with the movables' start poses and the frictions as parameters
    (``KeyframeTranslator(parametric=True)``), then only evaluated and solved -- every
    restart, seed, band end and later ``Planner.solve`` of the family instantiates it with
    its own parameter values (``param_values``) and seeds (``KeyframeTranslator.reseed``
    with its start poses). Phase 1's workspace, records and NLPs (per active pair set,
    with their solvers) are built on first use, phase 2's when a phase 1 first succeeds."""

    translator: KeyframeTranslator
    ws1: NLPWorkspace
    records1: list
    comp1: _Compiled
    ws2: NLPWorkspace | None = None
    records2: list | None = None
    comp2: _Compiled | None = None

    def phase2(self, skeleton, seed: int) -> None:
        """Build phase 2 (the plan's NLP, with the approach / retreat poses) once."""
        if self.comp2 is None:
            self.ws2 = NLPWorkspace()
            self.records2 = self.translator.build(skeleton, self.ws2,
                                                  np.random.default_rng([seed, 0]))
            # the full NLP is about three times phase 1's size to build
            self.comp2 = _Compiled(self.ws2, compile_s=3.0 * self.comp1.compile_s)


def keyframe_template(ctx: Context, skeleton, rng) -> tuple[KeyframeTemplate, bool]:
    """The ``KeyframeTemplate`` of ``skeleton`` in ``ctx``'s family, and whether it was
    built now (from ``ctx.problem``, its seeds drawn with ``rng`` as ``reseed`` would)."""
    key = tuple(skeleton)
    tpl = ctx.family.templates.get(key)
    built = tpl is None
    if built:
        translator = KeyframeTranslator(ctx.problem, ctx.robots, ctx.kin, chance=ctx.chance,
                                        parametric=True)
        ws1 = NLPWorkspace()
        records1 = translator.build(skeleton, ws1, rng, approach=False)
        most_robust = ctx.chance is not None and ctx.chance.min_success is None
        tpl = ctx.family.templates[key] = KeyframeTemplate(
            translator, ws1, records1,
            _Compiled(ws1, max_iter=ROBUST_PHASE1_MAX_ITER if most_robust else 100))
    return tpl, built


def start_poses(problem) -> dict[str, pin.SE3]:
    """The movables' start poses of ``problem`` (what its template's seeds start from)."""
    return {m.name: m.X_W_init for m in problem.scene.movables}


@dataclass(frozen=True)
class PhaseResult:
    """One broad-phase keyframe solve (``_solve_phase``)."""

    x: np.ndarray
    stats: dict
    nlp: object  # the CompiledNLP of the last solve (None: no time to build one)
    ok: bool
    reason: str
    margins: list
    n_active: int
    n_solves: int


def _solve_phase(comp: _Compiled, x0, p, deadline, active_distance=KF_ACTIVE_DISTANCE,
                 frozen: np.ndarray | None = None, stall_window: int | None = None,
                 objective_is_result: bool = False) -> PhaseResult:
    """One broad-phase solve: the pairs near ``x0``; when the solution brings another pair
    below its margin, the pairs near the solution join and it is solved again from there
    (at most twice). ``frozen`` (a mask over x) fixes those variables at their ``x0``
    values (``CompiledNLP.frozen_bounds``); ``stall_window``, ``objective_is_result``:
    ``CompiledNLP.solve``'s."""
    active = frozenset(comp.near(x0, active_distance))
    x, stats, n = x0, {}, 0
    nlp = None
    bounds = {}
    last_nlp = None  # the NLP of the last solve (a re-solve is warm-started from it)
    for _ in range(3):
        built = comp.get(active, deadline)
        if built is None:  # no time left to build the solver
            break
        nlp = built
        if frozen is not None:
            bounds = nlp.frozen_bounds(x0, p, frozen)
            if bounds is None:  # phase 1 holds only to the planner's tolerance: no freeze
                return PhaseResult(x0, {"return_status": "not frozen", "iter_count": 0}, nlp,
                                   False, "a frozen row does not hold", [], len(active), n)
            if n == 0 and nlp.holds(x0, p, lbg=bounds["lbg"], ubg=bounds["ubg"]) and \
                    not comp.screen.violated_indices(x0).size:
                # the start is a solution already (the approach / retreat poses' IK seeds
                # hold every term): no solver is built
                x, stats = x0, {"return_status": "Start_Feasible", "iter_count": 0}
                break
        if not comp.solver_in_time(nlp, deadline):
            if n == 0:  # nothing solved: the time limit, not a failure
                nlp = None
            break
        near = False
        if frozen is None and n == 0:
            # a start within NEAR_START of every term and clear of every body: a small
            # first barrier (measured on the vise cutting plans, 10 seeds: from such IK
            # starts IPOPT's adaptive barrier walked off to tool-tip residuals of 100 in 3
            # restarts; with it none failed, 465 -> 318 phase-1 iterations)
            worst = min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0)
            near = worst >= -NEAR_START and not comp.screen.violated_indices(x).size
        if last_nlp is not None and frozen is None:
            # a re-solve from the last solution with the pairs it brought close: IPOPT
            # warm-started there (``CompiledNLP.solve_from``)
            x, stats = nlp.solve_from(x, p, last_nlp, deadline=deadline,
                                      stall_window=stall_window,
                                      objective_is_result=objective_is_result)
        else:
            x, stats = nlp.solve(x, p, deadline=deadline, near=near,
                                 stall_window=stall_window,
                                 objective_is_result=objective_is_result, **bounds)
        last_nlp = nlp
        comp.cost(active)
        n += 1
        bad = set(comp.screen.violated_indices(x).tolist())
        if not bad or bad <= active or time.perf_counter() > deadline:
            break
        active = active | frozenset(comp.near(x, active_distance)) | frozenset(bad)
    if nlp is None:
        return PhaseResult(x, {"return_status": "time limit", "iter_count": 0}, None, False,
                           "time limit reached", [], len(active), n)
    x, stats, more = _continue_near(nlp, x, p, stats, deadline, bounds, objective_is_result)
    return _phase_verdict(comp, nlp, x, p, stats, len(active), n + more)


def _continue_near(nlp, x, p, stats, deadline, bounds, objective_is_result):
    """Out of iterations but nearly feasible (every term within ``CONTINUE_MARGIN``): go
    on from there once (measured on the nut's one-arm skeleton: restarts ended with
    residuals of 2e-4 at 100 iterations). Returns the point, its stats and the solves
    added (0 or 1)."""
    if stats.get("return_status") != "Maximum_Iterations_Exceeded" or \
            time.perf_counter() >= deadline:
        return x, stats, 0
    worst = min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0)
    if not -CONTINUE_MARGIN < worst < -FEAS_TOL:  # a feasible iterate is a plan already
        return x, stats, 0
    x, stats = nlp.solve(x, p, deadline=deadline, objective_is_result=objective_is_result,
                         **bounds)
    return x, stats, 1


def _phase_verdict(comp: _Compiled, nlp, x, p, stats, n_active: int, n: int) -> PhaseResult:
    """The phase's result at ``x``: accepted when every term holds there, whatever IPOPT's
    status (a feasible iterate at the iteration limit is a valid plan, only not
    cost-optimal), else the worst terms (or the first colliding pair) as the reason."""
    margins = nlp.term_margins(x, p)
    worst = sorted(((float(np.min(m)), t.name) for t, m in margins))
    bad = comp.screen.violated_indices(x).tolist()
    ok = bool(np.all(np.isfinite(x))) and (not worst or worst[0][0] >= -FEAS_TOL) and \
        nlp.bound_violation(x) < 1e-6 and not bad
    viol = [f"{name} ({v:+.3g})" for v, name in worst[:3] if v < -FEAS_TOL]
    if bad and not viol:
        a_, b_, _, k_ = comp.all_pairs[bad[0]]
        viol = [f"k{k_}/collision/{a_}|{b_}"]
    reason = "" if ok else ("keyframe NLP failed after restarts; worst terms: " +
                            (", ".join(viol) if viol else stats["return_status"]))
    return PhaseResult(x, stats, nlp, ok, reason, margins, n_active, n)


def _kinematic_start(comp: _Compiled, x0, p, deadline) -> np.ndarray:
    """A phase-1 start: its NLP solved from the IK seed with the statics rows unbounded
    (``CompiledNLP.kinematic_bounds``: grasps, placements, contacts and clearances alone),
    so the arms reach a kinematically feasible start before a contact model's terms pull
    them. Measured over 10 seeds each: as every restart's start it cut the failed phase-1
    restarts of the robust bottle (P 0.9) from 12 to 1, but made every restart of one
    bottle-vise seed fail, and slowed the cutting plans (median 5.8 -> 6.3 s, two arms 3.9
    -> 6.0 s); as one more restart after the IK starts failed it changes nothing the IK
    starts solve and saves the skeletons they do not (nut: two-arm max 10.3 -> 5.9 s)."""
    nlp = comp.get(frozenset(comp.near(x0, KF_ACTIVE_DISTANCE)), deadline)
    if nlp is None or not comp.solver_in_time(nlp, deadline):
        return x0
    x, _ = nlp.solve(x0, p, deadline=deadline, **nlp.kinematic_bounds())
    return x if np.all(np.isfinite(x)) else x0


def _seed_x0(ctx, ws, records, rng, slices) -> tuple[np.ndarray, float]:
    """Initial guess: numeric IK (damped least squares) for every keyframe's TCP target.
    Returns it and the sum of the IK errors left (``solve_ik``'s weighted SE(3) norm)."""
    x0 = np.concatenate(ws.x0)
    q_prev = {n: m.q_home.copy() for n, m in ctx.robots.items()}
    ik_error = 0.0
    for rec in records:
        for robot in ctx.robots:  # idle arms: start where they were
            key = f"q_{robot}_k{rec.index}"
            if robot not in rec.seeds and key in slices:
                x0[slices[key]] = q_prev[robot]
        for robot, targets in rec.seeds.items():
            rm = ctx.robots[robot]
            starts = [q_prev[robot], rm.q_home] + [
                np.clip(rm.q_home + rng.normal(0, 0.5, rm.nq), rm.q_lower, rm.q_upper)
                for _ in range(3)]
            q, err = best_ik(rm, targets[0], starts, memo=ctx.ik)
            ik_error += err
            key = f"q_{robot}_k{rec.index}"
            if key in slices:
                x0[slices[key]] = q
            q_prev[robot] = q
    return x0, ik_error


def _start_score(comp: _Compiled, x0, ik_error: float) -> float:
    """How far a phase-1 start is from a clean one: the IK error left plus the depth of
    every candidate distance pair below its margin [m] (0: every target reached, nothing
    in collision). The IK seeds know no other body; measured on the two-arm cutting board
    (10 seeds), most failed restarts started with the right arm reaching the knife through
    the hand holding the vegetable, or an unreachable knife grasp."""
    d = comp.screen.distances(x0, float(np.max(comp.screen.margins, initial=0.0)) + 1e-3)
    depth = float(np.sum(np.maximum(comp.screen.margins - d, 0.0)))
    return ik_error + depth


def _seed_approach(ctx, ws1, x1, ws2, records2) -> tuple[np.ndarray, np.ndarray]:
    """Phase-2 start: the phase-1 solution (by variable name), and every approach / retreat
    pose by IK ``STANDOFF`` back from the solved keyframe TCP along its approach axis.
    Returns the start and the mask of the variables phase 1 solved that phase 2 keeps
    fixed (all but the idle arms' configurations)."""
    s1, s2 = x_slices(ws1), x_slices(ws2)
    x0 = np.concatenate(ws2.x0)
    frozen = np.zeros(x0.size, dtype=bool)
    for name, sl in s2.items():
        if name in s1:
            x0[sl] = x1[s1[name]]
            # an idle arm (it acts on nothing there) stays free: phase 1 knows no approach
            # line, and may have left it where the acting arm's approach passes (measured
            # on the push-twist setting: the idle right hand 1-3 cm into the left arm's
            # approach poses in every frozen phase 2, which then failed)
            frozen[sl] = ws2.x_roles.get(name) != "idle"
    seeded = [(rec, aux) for rec in records2 for aux in rec.aux
              # not an earlier keyframe's configuration (a continued contact)
              if f"q_{aux.robot}_k{rec.index}_{aux.role}" in s2]
    if not seeded:
        return x0, frozen
    # each line's own direction at phase 1's solution (it depends on the keyframe, e.g. a
    # tool's approach axis at the solved contact; measured on the nut: seeded along the
    # axis of the IK target instead, the spanner's lines started 0.09 m off and phase 2
    # took 100 iterations)
    if "aux_axes" not in ws2.cache:  # built once per workspace (band checks call again)
        x_sx = ca.vertcat(*ws2.x)
        p_sx = ca.vertcat(*ws2.p) if ws2.p else ca.SX(0, 1)
        ws2.cache["aux_axes"] = ca.Function(
            "aux_axes", [x_sx, p_sx], [ca.horzcat(*(ca.SX(aux.axis_W) for _, aux in seeded))])
    axes_W = np.array(ws2.cache["aux_axes"](x0, param_values(ctx.problem, ws2))).reshape(
        3, -1, order="F")
    for j, (rec, aux) in enumerate(seeded):
        rm = ctx.robots[aux.robot]
        q = x0[s2[f"q_{aux.robot}_k{rec.index}"]]
        data = rm.model.createData()
        pin.framesForwardKinematics(rm.model, data, q)
        X = data.oMf[rm.frame_id(rm.ee_frame)]
        # to round-off: a start that holds every term needs no phase-2 solve
        qa, _ = best_ik(rm, pin.SE3(X.rotation, X.translation - STANDOFF * axes_W[:, j]), [q],
                        tol=1e-12, iters=300)
        x0[s2[f"q_{aux.robot}_k{rec.index}_{aux.role}"]] = qa
    return x0, frozen


def solve_keyframes(ctx: Context, skeleton, *, seed: int, restarts: int = RESTARTS,
                    deadline: float = np.inf, first: int = 0) -> KeyframeSolution | None:
    """Solve the keyframe NLP of ``skeleton``, in two phases from up to ``restarts`` seeded
    IK starts, then once more from restart 0's IK seed solved kinematically first
    (``_kinematic_start``): (1) the keyframes alone; (2) from its solution, the whole NLP with the
    approach / retreat poses (seeded by IK along each contact's approach axis). Phase 2 is
    the plan's NLP; phase 1 only gives it a start close to feasible (measured: the joint
    NLP solved from IK seeds alone failed on about half the vise restarts).

    Broad phase: only the distance pairs closer than ``KF_ACTIVE_DISTANCE`` at the start
    enter the NLP (``_solve_phase``). Every solve gets the time left until ``deadline``
    (``time.perf_counter()`` seconds) as IPOPT's ``max_wall_time``.

    ``first``: the index of the first restart (its random stream ``[seed, r]``); a later
    round (``first > 0``, the search's second pass) has no kinematic start. None: the time
    limit came first (before any restart, or before a solver could be built)."""
    return _KeyframeSolve(ctx, skeleton, seed, deadline).run(first, restarts)


class _KeyframeSolve:
    """One ``solve_keyframes`` call (Data side): the family's template of the skeleton
    (built on first need), this problem's parameter values, the IK starts solved so far and
    the statistics of the restarts."""

    def __init__(self, ctx: Context, skeleton, seed: int, deadline: float):
        self.ctx, self.skeleton, self.seed, self.deadline = ctx, skeleton, seed, deadline
        self.tpl = None  # the template (its phase 1 bound to ``p1``; phase 2 to ``p2``)
        self.p1 = self.p2 = None
        self.starts: list[np.ndarray] = []  # the IK starts solved so far
        self.build_s = self.solve_s = 0.0
        self.nlps = 0
        self.most_robust = ctx.chance is not None and ctx.chance.min_success is None
        self.poses0 = start_poses(ctx.problem)

    def run(self, first: int, restarts: int) -> KeyframeSolution | None:
        last = None
        kinematic = first == 0
        for r in range(first, first + restarts + kinematic):
            if time.perf_counter() >= self.deadline:
                break
            kin_start = kinematic and r == first + restarts
            t0 = time.perf_counter()
            best = self.draw(r, kin_start)
            if best is None:
                say(self.ctx, f"    restart {r}: every start drawn equals an earlier one; "
                              "skipped")
                continue
            _, x0, records_r = best
            self.starts.append(x0)
            got = self.restart(x0, records_r, kin_start, t0)
            if got is None:  # the time limit, before a solver could be built
                return None
            last, res, comp, phase, t2 = got
            say(self.ctx, f"    restart {r} (phase {phase}): {res.stats['return_status']} in "
                          f"{res.stats['iter_count']} it, {res.n_active}/"
                          f"{len(comp.all_pairs)} pairs, {t2 - t0:.2f} s"
                          + ("" if res.ok else f"; {res.reason}"))
            if last.ok:
                return last
        return last

    def draw(self, r: int, kin_start: bool):
        """Restart r's start: (score, x0, records). The seed targets' discrete choices
        (which side, which way round) are drawn at random: a start equal to an earlier one
        is drawn again (the solve is deterministic, it would only repeat; measured on the
        two-arm cutting skeleton: restarts 0-2 had the same start and spent 5 s on the same
        failure); of up to SCORED_DRAWS distinct draws the one nearest a clean start is
        taken. The NLP's structure depends neither on the restart nor on the start poses:
        the family's template is built once; every draw replays only its (random) IK seed
        steps from this problem's start poses (``KeyframeTranslator.reseed``; measured on
        the two-arm cutting board: up to 8 draws a plan, a build 35 ms). None: every draw
        repeated an earlier start."""
        ctx = self.ctx
        best = None
        scored = 0
        for draw in range(1 if kin_start else START_DRAWS):
            rng = np.random.default_rng([self.seed, 0 if kin_start else r] +
                                        ([draw] if draw else []))
            built = False
            if self.tpl is None:
                self.tpl, built = keyframe_template(ctx, self.skeleton, rng)
                self.p1 = param_values(ctx.problem, self.tpl.ws1)
                self.tpl.comp1.bind(self.p1)
            tpl = self.tpl
            # a template built now drew its seeds from this problem with ``rng`` (as
            # ``reseed`` does): the same starts whether or not the family had it
            records_r = tpl.records1 if built else tpl.translator.reseed(tpl.records1, rng,
                                                                          self.poses0)
            x0, ik_error = _seed_x0(ctx, tpl.ws1, records_r, rng, x_slices(tpl.ws1))
            if kin_start:
                return (0.0, x0, records_r)
            if any(np.allclose(x0, s, rtol=0.0, atol=1e-9) for s in self.starts):
                continue
            score = _start_score(tpl.comp1, x0, ik_error)
            scored += 1
            if best is None or score < best[0]:
                best = (score, x0, records_r)
            if score <= CLEAN_START or scored >= SCORED_DRAWS or \
                    time.perf_counter() >= self.deadline:
                break
        return best

    def restart(self, x0, records_r, kin_start: bool, t0: float):
        """Phase 1 from ``x0`` and, when it holds, phase 2 (``phase2``): returns (the
        solution, the last phase's result, its template NLPs, the phase, the time it ended)
        or None at the time limit.

        With a regulariser for objective (nominal, and --min-success: its success
        probability is a constraint, and the needed frictions are tightened after the
        solve, ``tighten_needed_friction``), phase 1 stops once its feasible objective
        stalls for PHASE1_STALL iterations (measured on the vise cutting plans: feasible
        from iteration 19-41, the objective then flat to 4 digits while IPOPT went on 6-11
        iterations); for the most robust plan the objective is the success probability,
        solved in full."""
        ctx, tpl, deadline = self.ctx, self.tpl, self.deadline
        t1 = time.perf_counter()
        if kin_start:  # every IK start failed: restart 0's seed, solved kinematically first
            x0 = _kinematic_start(tpl.comp1, x0, self.p1, deadline)
            self.nlps += 1
        res = _solve_phase(tpl.comp1, x0, self.p1, deadline,
                           stall_window=None if self.most_robust else PHASE1_STALL,
                           objective_is_result=self.most_robust)
        if res.nlp is None:  # its solver could not be built in time: a time limit
            return None
        phase, comp, p, records = 1, tpl.comp1, self.p1, records_r
        self.nlps += res.n_solves
        phase1 = None
        if res.ok and deadline - time.perf_counter() < (
                PHASE2_SETUP * (t1 - t0) if tpl.comp2 is None else 0.0):
            # phase 2's setup (its walk, pair screen and frozen start) would end past the
            # time limit
            return None
        if res.ok:
            phase1 = _Phase1(res.nlp, self.p1, tpl.ws1, None, None, None)
            res = self.phase2(res)
            phase, comp, p, records = 2, tpl.comp2, self.p2, tpl.records2
            phase1 = replace(phase1, ws2=tpl.ws2, screen2=tpl.comp2.screen, p2=self.p2)
        t2 = time.perf_counter()
        self.build_s += t1 - t0
        self.solve_s += t2 - t1
        if res.ok and ctx.chance is not None and not self.most_robust:
            # the needed frictions at the plan's real needs (the most robust plan's
            # objective already pulls them there)
            x = tighten_needed_friction(res.nlp, res.x, p)
            res = replace(res, x=x, margins=res.nlp.term_margins(x, p))
        last = KeyframeSolution(res.ok, res.x, p, res.nlp, records, res.margins, res.reason,
                                self.build_s, self.solve_s, self.nlps, comp.compile_s, phase1)
        return last, res, comp, phase, t2

    def phase2(self, res1: PhaseResult) -> PhaseResult:
        """The plan's NLP from phase 1's solution ``res1``: first with the keyframes frozen
        there, only the approach and retreat poses moving (measured on the nut's one-arm
        skeleton: the joint phase 2 took 100 iterations, 1.0 s); the joint NLP when that
        fails. The most robust plan: when phase 1 ran out of iterations, its keyframes are
        not the most robust ones and freezing them would keep their probability (measured
        on the nut's medium weight: P 0.978 frozen, 0.989 by the joint NLP, of a bound of
        0.996); a converged or stalled phase 1 is frozen as nominally."""
        ctx, tpl, deadline = self.ctx, self.tpl, self.deadline
        if tpl.comp2 is None or self.p2 is None:
            tpl.phase2(self.skeleton, self.seed)
            self.p2 = param_values(ctx.problem, tpl.ws2)
            tpl.comp2.bind(self.p2)
        x0, frozen = _seed_approach(ctx, tpl.ws1, res1.x, tpl.ws2, tpl.records2)
        unfinished = self.most_robust and \
            res1.stats.get("return_status") == "Maximum_Iterations_Exceeded"
        res = None if unfinished else _solve_phase(
            tpl.comp2, x0, self.p2, deadline, KF_ACTIVE_DISTANCE_WARM, frozen,
            objective_is_result=self.most_robust)
        self.nlps += 0 if res is None else res.n_solves
        if (res is None or not res.ok) and time.perf_counter() < deadline:
            res = _solve_phase(tpl.comp2, x0, self.p2, deadline, KF_ACTIVE_DISTANCE_WARM,
                               objective_is_result=self.most_robust)
            self.nlps += res.n_solves
        return res
