"""Planner driver: skeleton tree search + one keyframe NLP per skeleton + motions.

``solve`` walks skeletons breadth-first (``skeletons.SkeletonTree``). For each skeleton:

1. every forceful action is checked by the statics relaxation (``relaxation.py``, cached
   per (contact, fixture)); an infeasible one labels the prefix ending in that action
   infeasible, which prunes its whole subtree (sound: the relaxation's constraints are a
   subset of those of every extension);
2. the keyframe NLP is built and solved with up to ``restarts`` seeded restarts from
   numeric IK seeds; the first solution whose every term holds wins;
3. the motion NLP is warm-started from the keyframes and solved; the plan is extracted.

Same problem + same seed -> same plan (all randomness flows from ``seed``).
"""

from __future__ import annotations

import sys
import time
from dataclasses import dataclass, field, replace
from enum import Enum

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.carry import carry_time_scale
from lgp_force.chain import FixtureState
from lgp_force.ik import best_ik
from lgp_force.kinematics import GRAVITY_W, SymbolicKinematics
from lgp_force.motion import (
    MOTION_OPTIONS,
    TIME_LIMIT_REASON,
    MotionSpec,
    Payload,
    solve_motions,
)
from lgp_force.nlp import FEASIBLE_ABS, NLPWorkspace, PairScreen, SolveOptions, compile_nlp
from lgp_force.params import friction_table_json
from lgp_force.plan import (
    PLAN_FORMAT,
    Plan,
    Status,
    Tried,
    execution_json,
    mechanism_json,
    pose7,
)
from lgp_force.relaxation import (
    SUCCESS_BISECTIONS,
    check_action,
    mu_values,
    success_bound,
)
from lgp_force.robot import MAX_OPENING_M, load_panda
from lgp_force.robust import log_success_expr
from lgp_force.tasks import GraspKind
from lgp_force.timing import polyline_times
from lgp_force.translate import PAYLOAD_SLACK, STANDOFF, Chance, KeyframeTranslator
from skeletons import ModeKind, SkeletonTree, simulate

FEAS_TOL = 1e-5  # normalised margin tolerance for "holds"


@dataclass
class Context:
    """Per-problem cache of robots, kinematics and relaxation results (Data side)."""

    problem: object
    robots: dict
    kin: dict
    relax: dict
    progress: object
    chance: Chance | None = None  # robust planning (``translate.Chance``)
    bounds: dict = field(default_factory=dict)  # forceful action -> ``SuccessBound``
    #: the IK seeds' solves (``best_ik(memo=)``): a restart's draws repeat many (measured
    #: on the two-arm cutting board: 24 of 62)
    ik: dict = field(default_factory=dict)
    #: actions whose exertion chain alone is infeasible, for every fixture
    #: (``check_action(exertion=)``)
    exertion: dict = field(default_factory=dict)
    #: the loads' places clear of the tool (``check_action(places=)``)
    places: dict = field(default_factory=dict)


def _context(problem, progress, chance=None) -> Context:
    robots = {r.name: load_panda(r.name, r.X_W_base) for r in problem.scene.robots}
    kin = {n: SymbolicKinematics(m) for n, m in robots.items()}
    return Context(problem, robots, kin, {}, progress, chance)


def _say(ctx, msg):
    if ctx.progress:
        print(msg, file=sys.stderr, flush=True)


def action_str(a) -> str:
    return f"{a.schema_name}({', '.join(a.args)})"


def _forceful(a):
    for m in a.modes:
        if m.kind is ModeKind.EXERT_WRENCH:
            return m.arg("contact"), m.arg("fixture")
        if m.kind is ModeKind.TOOL_WRENCH:
            return "tool", m.arg("fixture")
    return None


def fixture_of(problem, skeleton, i: int) -> FixtureState:
    """The fixture of action ``i``'s object from the skeleton's modes alone (the same
    resolution the translator makes from the object's state, ``chain.FixtureState``): held
    by an arm that took hold of it, clamped in a vise closed on it, else its own footprint
    on what it stands on; bodies put down on it earlier (and not picked up again) press
    on it whatever the fixture."""
    scene = problem.scene
    obj = problem.data.task_for(skeleton[i].schema_name).obj
    support, held, vise = scene.movable(obj).support, None, None
    loads: list[str] = []
    for a in skeleton[:i]:
        for m in a.modes:
            o = m.arg("obj")
            region = scene.region(m.arg("surface")) if m.kind is ModeKind.PLACE_ON else None
            if region is not None and region.obj == obj:
                loads.append(o)
            elif m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and o in loads:
                loads.remove(o)
            if o != obj:
                continue
            if m.kind is ModeKind.HOLD:
                held = m.arg("arm")
            elif m.kind is ModeKind.PLACE_ON:
                support = m.arg("surface")
            elif m.kind is ModeKind.PLACE_IN_VISE:
                support = scene.table.name
            elif m.kind is ModeKind.CLOSE_VISE:
                vise = m.arg("vise")
            elif m.kind is ModeKind.OPEN_VISE:
                vise = None
    return FixtureState(support, held, vise, tuple(sorted(loads)))


@dataclass
class KeyframeSolution:
    ok: bool
    x: np.ndarray
    p: np.ndarray
    nlp: object
    records: list
    margins: list
    reason: str
    build_s: float
    solve_s: float
    nlps: int
    compile_s: float = 0.0  # longest solver construction seen (estimates the motion NLP's)
    phase1: object = None  # _Phase1 of a two-phase solution (band verification reuses it)


@dataclass(frozen=True)
class _Phase1:
    """What a solved phase 1 leaves for later checks: its NLP (solver built), parameters,
    workspace, and phase 2's workspace and pair screen."""

    nlp: object
    p: np.ndarray
    ws: NLPWorkspace
    ws2: NLPWorkspace
    screen2: PairScreen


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
#: IPOPT's iteration limit in ``tighten_needed_friction``
TIGHTEN_MAX_ITER = 50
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


def _x_slices(ws: NLPWorkspace) -> dict[str, slice]:
    slices, i = {}, 0
    for name, v in zip(ws.x_names, ws.x, strict=True):
        slices[name] = slice(i, i + v.numel())
        i += v.numel()
    return slices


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
        x, stats = nlp.solve(x, p, deadline=deadline, near=near, stall_window=stall_window,
                             objective_is_result=objective_is_result, **bounds)
        comp.cost(active)
        n += 1
        bad = set(comp.screen.violated_indices(x).tolist())
        if not bad or bad <= active or time.perf_counter() > deadline:
            break
        active = active | frozenset(comp.near(x, active_distance)) | frozenset(bad)
    if nlp is None:
        return PhaseResult(x, {"return_status": "time limit", "iter_count": 0}, None, False,
                           "time limit reached", [], len(active), n)
    if stats.get("return_status") == "Maximum_Iterations_Exceeded" and \
            time.perf_counter() < deadline:
        # out of iterations but nearly feasible: go on from there once (measured on the
        # nut's one-arm skeleton: restarts ended with residuals of 2e-4 at 100 iterations)
        worst = min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0)
        if -CONTINUE_MARGIN < worst < -FEAS_TOL:  # a feasible iterate is a plan already
            x, stats = nlp.solve(x, p, deadline=deadline,
                                 objective_is_result=objective_is_result, **bounds)
            n += 1
    margins = nlp.term_margins(x, p)
    worst = sorted(((float(np.min(m)), t.name) for t, m in margins))
    bad = comp.screen.violated_indices(x).tolist()
    # accepted when every term holds at the returned point, whatever IPOPT's status
    # (a feasible iterate at the iteration limit is a valid plan, only not cost-optimal)
    ok = bool(np.all(np.isfinite(x))) and (not worst or worst[0][0] >= -FEAS_TOL) and \
        nlp.bound_violation(x) < 1e-6 and not bad
    viol = [f"{name} ({v:+.3g})" for v, name in worst[:3] if v < -FEAS_TOL]
    if bad and not viol:
        a_, b_, _, k_ = comp.all_pairs[bad[0]]
        viol = [f"k{k_}/collision/{a_}|{b_}"]
    reason = "" if ok else ("keyframe NLP failed after restarts; worst terms: " +
                            (", ".join(viol) if viol else stats["return_status"]))
    return PhaseResult(x, stats, nlp, ok, reason, margins, len(active), n)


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
    Returns the start and the mask of the variables phase 1 solved."""
    s1, s2 = _x_slices(ws1), _x_slices(ws2)
    x0 = np.concatenate(ws2.x0)
    frozen = np.zeros(x0.size, dtype=bool)
    for name, sl in s2.items():
        if name in s1:
            x0[sl] = x1[s1[name]]
            frozen[sl] = True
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
    axes_W = np.array(ws2.cache["aux_axes"](x0, mu_values(ctx.problem, ws2))).reshape(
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
    build_s = solve_s = 0.0
    last = None
    nlps = 0
    translator = KeyframeTranslator(ctx.problem, ctx.robots, ctx.kin, chance=ctx.chance)
    comp1 = comp2 = None
    starts: list[np.ndarray] = []  # the IK starts solved so far
    kinematic = first == 0
    most_robust = ctx.chance is not None and ctx.chance.min_success is None
    for r in range(first, first + restarts + kinematic):
        if time.perf_counter() >= deadline:
            break
        kin_start = kinematic and r == first + restarts
        t0 = time.perf_counter()
        # the seed targets' discrete choices (which side, which way round) are drawn at
        # random: a start equal to an earlier one is drawn again (the solve is
        # deterministic, it would only repeat; measured on the two-arm cutting skeleton:
        # restarts 0-2 had the same start and spent 5 s on the same failure); of up to
        # SCORED_DRAWS distinct draws the one nearest a clean start is taken
        best = None  # (score, x0, records)
        scored = 0
        for draw in range(1 if kin_start else START_DRAWS):
            rng = np.random.default_rng([seed, 0 if kin_start else r] + ([draw] if draw else []))
            # the NLP's structure does not depend on the restart: build it once; later
            # draws replay only its (random) IK seed steps (``KeyframeTranslator.reseed``;
            # measured on the two-arm cutting board: up to 8 draws a plan, a build 35 ms)
            if comp1 is None:
                ws1 = NLPWorkspace()
                records1 = records_r = translator.build(skeleton, ws1, rng, approach=False)
                comp1 = _Compiled(ws1, max_iter=ROBUST_PHASE1_MAX_ITER if most_robust
                                  else 100)
                p1 = mu_values(ctx.problem, ws1)
            else:
                records_r = translator.reseed(records1, rng)
            x0, ik_error = _seed_x0(ctx, ws1, records_r, rng, _x_slices(ws1))
            if kin_start:
                best = (0.0, x0, records_r)
                break
            if any(np.allclose(x0, s, rtol=0.0, atol=1e-9) for s in starts):
                continue
            score = _start_score(comp1, x0, ik_error)
            scored += 1
            if best is None or score < best[0]:
                best = (score, x0, records_r)
            if score <= CLEAN_START or scored >= SCORED_DRAWS or \
                    time.perf_counter() >= deadline:
                break
        if best is None:
            _say(ctx, f"    restart {r}: every start drawn equals an earlier one; skipped")
            continue
        _, x0, records_r = best
        starts.append(x0)
        t1 = time.perf_counter()
        if kin_start:  # every IK start failed: restart 0's seed, solved kinematically first
            x0 = _kinematic_start(comp1, x0, p1, deadline)
            nlps += 1
        # with a regulariser for objective (nominal, and --min-success: its success
        # probability is a constraint, and the needed frictions are tightened after the
        # solve, ``tighten_needed_friction``), phase 1 stops once its feasible objective
        # stalls for PHASE1_STALL iterations (measured on the vise cutting plans: feasible
        # from iteration 19-41, the objective then flat to 4 digits while IPOPT went on 6-11
        # iterations); for the most robust plan the objective is the success probability,
        # solved in full
        res = _solve_phase(comp1, x0, p1, deadline,
                           stall_window=None if most_robust else PHASE1_STALL,
                           objective_is_result=most_robust)
        if res.nlp is None:  # its solver could not be built in time: a time limit
            return None
        phase, comp, p, records = 1, comp1, p1, records_r
        nlps += res.n_solves
        phase1 = None
        if res.ok and deadline - time.perf_counter() < (PHASE2_SETUP * (t1 - t0) if comp2 is None
                                                        else 0.0):
            # phase 2's setup (its walk, pair screen and frozen start) would end past the
            # time limit
            return None
        if res.ok:
            phase1_nlp = res.nlp
            if comp2 is None:
                ws2 = NLPWorkspace()
                records2 = translator.build(skeleton, ws2, np.random.default_rng([seed, 0]))
                # the full NLP is about three times phase 1's size to build
                comp2 = _Compiled(ws2, compile_s=3.0 * comp1.compile_s)
                p2 = mu_values(ctx.problem, ws2)
            x0, frozen = _seed_approach(ctx, ws1, res.x, ws2, records2)
            # first with the keyframes frozen at phase 1's solution: only the approach and
            # retreat poses move (measured on the nut's one-arm skeleton: the joint phase 2
            # took 100 iterations, 1.0 s); the joint NLP when that fails
            # the most robust plan: when phase 1 ran out of iterations, its keyframes are
            # not the most robust ones and freezing them would keep their probability
            # (measured on the nut's medium weight: P 0.978 frozen, 0.989 by the joint NLP,
            # of a bound of 0.996); a converged or stalled phase 1 is frozen as nominally
            unfinished = most_robust and \
                res.stats.get("return_status") == "Maximum_Iterations_Exceeded"
            res = None if unfinished else _solve_phase(
                comp2, x0, p2, deadline, KF_ACTIVE_DISTANCE_WARM, frozen,
                objective_is_result=most_robust)
            nlps += 0 if res is None else res.n_solves
            if (res is None or not res.ok) and time.perf_counter() < deadline:
                res = _solve_phase(comp2, x0, p2, deadline, KF_ACTIVE_DISTANCE_WARM,
                                   objective_is_result=most_robust)
                nlps += res.n_solves
            phase, comp, p, records = 2, comp2, p2, records2
            phase1 = _Phase1(phase1_nlp, p1, ws1, ws2, comp2.screen)
        t2 = time.perf_counter()
        build_s += t1 - t0
        solve_s += t2 - t1
        ok = res.ok
        if ok and ctx.chance is not None and not most_robust:
            # the needed frictions at the plan's real needs (the most robust plan's
            # objective already pulls them there)
            x = tighten_needed_friction(res.nlp, res.x, p)
            res = replace(res, x=x, margins=res.nlp.term_margins(x, p))
        last = KeyframeSolution(ok, res.x, p, res.nlp, records, res.margins, res.reason,
                                build_s, solve_s, nlps, comp.compile_s, phase1)
        _say(ctx, f"    restart {r} (phase {phase}): {res.stats['return_status']} in "
                  f"{res.stats['iter_count']} it, {res.n_active}/{len(comp.all_pairs)} pairs, "
                  f"{t2 - t0:.2f} s" + ("" if ok else f"; {res.reason}"))
        if ok:
            return last
    return last


def tighten_needed_friction(nlp, x: np.ndarray, p: np.ndarray) -> np.ndarray:
    """``x`` with the needed frictions m_k (role ``needed_mu``) at the plan's real needs:
    with every other variable fixed at ``x`` except the friction models' own split
    variables (role ``friction_split``: a cone hull's friction components), a small NLP
    maximises ``sum_k log P(mu_k >= m_k)`` over them, subject to every constraint row they
    enter (built by evaluating the NLP's rows at ``x`` with those entries symbolic). Its
    solution is taken only when each of those rows then holds to
    ``nlp.FEASIBLE_ABS`` (or as well as at ``x``); else ``x`` is returned. So the
    reported P(mu >= m_k) is the plan's own: every term is monotone in mu
    (``chain.Friction``), the plan holds for mu >= m_k and, at the least such m_k, for no
    smaller mu. Measured: a phase 1 stopped at its stall reported P 0.9507 for the
    medium nut weight where the Monte-Carlo estimate was 0.9898."""
    roles = nlp.ws.x_roles
    pairs = nlp.ws.chance_pairs
    if not pairs:
        return x
    free = np.zeros(x.size, dtype=bool)
    for name, sl in nlp.x_slices.items():
        if roles.get(name) in ("needed_mu", "friction_split"):
            free[sl] = True
    cols = np.flatnonzero(free)
    rows = np.unique(nlp.jac_rows[np.isin(nlp.jac_cols, cols)])
    rows = rows[rows < nlp.n_smooth]  # distance rows do not depend on friction
    z = ca.SX.sym("z", cols.size)
    x_sx = ca.SX(ca.DM(x))
    for i, c in enumerate(cols):
        x_sx[int(c)] = z[i]
    g = nlp.eval_g(x_sx, p)[0][rows.tolist()]
    if "log_p" not in nlp.ws.cache:  # once per workspace: x -> sum_k log P_k
        nlp.ws.cache["log_p"] = ca.Function("log_p", [ca.vertcat(*nlp.ws.x)], [sum(
            (log_success_expr(spec, m) for spec, m in pairs.values()), ca.SX(0))])
    f = -nlp.ws.cache["log_p"](x_sx)
    lbg, ubg = nlp.lbg[rows], nlp.ubg[rows]
    solver = ca.nlpsol("tighten", "ipopt", {"x": z, "f": f, "g": g},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.max_iter": TIGHTEN_MAX_ITER, "ipopt.tol": 1e-10,
                        "ipopt.constr_viol_tol": 1e-9, "ipopt.bound_relax_factor": 0.0})
    sol = solver(x0=x[cols], lbx=nlp.lbx[cols], ubx=nlp.ubx[cols], lbg=lbg, ubg=ubg)
    z_opt = np.array(sol["x"]).ravel()
    x_new = x.copy()
    x_new[cols] = np.clip(z_opt, nlp.lbx[cols], nlp.ubx[cols])

    def violation(xv):
        gv = np.array(nlp.eval_g(xv, p)[0]).ravel()[rows]
        return np.where(np.isfinite(gv), np.maximum(lbg - gv, gv - ubg), np.inf)

    allowed = np.maximum(violation(x), FEASIBLE_ABS)
    return x_new if np.all(violation(x_new) <= allowed) else x


def _holds(nlp, x, p) -> bool:
    """Every term of ``nlp`` holds at ``x`` (normalised margins >= -FEAS_TOL)."""
    if not np.all(np.isfinite(x)):
        return False
    return min((float(np.min(m)) for _, m in nlp.term_margins(x, p)), default=0.0) >= -FEAS_TOL


def _within(nlp, x, p, lbx, ubx) -> bool:
    """Every term holds at ``x`` and ``x`` is within the bounds."""
    return _holds(nlp, x, p) and bool(np.all(x >= lbx - 1e-6) and np.all(x <= ubx + 1e-6))


def verify_bands(ctx: Context, kf: KeyframeSolution, statics: dict, *,
               deadline: float = np.inf) -> dict[int, list | None]:
    """Feasible band of each forceful keyframe's band parameter (the bottle's push),
    verified with the full keyframe NLP.

    The statics band (relaxation, kinematics dropped) is an outer bound of the true band;
    each of its ends (0.1 % inside) is checked with the whole keyframe NLP (kinematics,
    torques, collisions): first the plan itself with F moved there (and every grip force at
    its maximum, which no grasp term penalises), else a point built from phase 1's NLP
    (``_band_end_by_phase1``), else the NLP re-solved with F fixed there, warm-started at
    the plan. Both ends
    feasible -> the band holds for the full model; otherwise ``None`` (not verified).
    """
    out = {}
    roles = kf.nlp.ws.x_roles
    for rec in kf.records:
        if rec.band_var is None:
            continue
        k, sl = rec.index, kf.nlp.x_slices[rec.band_var]
        band = statics.get(k)
        if band is None:
            out[k] = None
            continue
        # ends nudged 0.1 % of the band inward: at the exact end a friction term is active
        # with zero slack for every remaining variable (degenerate for an interior point)
        inset = 1e-3 * (band[1] - band[0])
        ends = [band[0] + inset, band[1] - inset]
        ok_all = True
        for F in ends:
            lbx, ubx = kf.nlp.lbx.copy(), kf.nlp.ubx.copy()
            lbx[sl] = ubx[sl] = F / kf.nlp.x_scale[sl]
            x0 = kf.x.copy()
            x0[sl] = F / kf.nlp.x_scale[sl]
            for name, gsl in kf.nlp.x_slices.items():  # a firmer grip never hurts a grasp
                if roles.get(name) == "grip":
                    x0[gsl] = kf.nlp.ubx[gsl]
            if _holds(kf.nlp, x0, kf.p):  # the plan itself still holds with F moved there
                continue
            if ctx.chance is not None and _holds(
                    kf.nlp, tighten_needed_friction(kf.nlp, x0, kf.p), kf.p):
                # ... with the needed frictions (and a hull's friction split) re-solved
                # for the moved F, a chance row among their rows: robustly the plan's needs
                # are tight, so moving F fails a friction term (measured: the band's
                # re-solves took 0.3 of the most robust cutting plan's 0.67 s, and up to
                # 0.73 s at bottle P 0.99)
                continue
            if _band_end_by_phase1(ctx, kf, rec.band_var, x0, lbx, ubx, deadline):
                continue
            x, _ = kf.nlp.solve_warm(x0, kf.p, lbx=lbx, ubx=ubx, deadline=deadline)
            if not _within(kf.nlp, x, kf.p, lbx, ubx) and time.perf_counter() < deadline:
                # the warm start's 40 iterations were not enough (measured on a cutting
                # strategy whose 20 N end needs the arm to move): a full solve from there
                x, _ = kf.nlp.solve(x, kf.p, lbx=lbx, ubx=ubx, deadline=deadline)
            ok_all &= _within(kf.nlp, x, kf.p, lbx, ubx)
        out[k] = ends if ok_all else None
    return out


def _band_end_by_phase1(ctx, kf: KeyframeSolution, band_var: str, x0, lbx, ubx,
                        deadline) -> bool:
    """A point of the plan's NLP with the band parameter at its value in ``x0`` (fixed by
    ``lbx`` / ``ubx``), built without that NLP's
    solver: phase 1's NLP (its solver already built) re-solved warm with it fixed, then the
    approach / retreat poses by IK from its keyframes (``_seed_approach``). True when every
    term of the plan's NLP, every candidate distance pair and every bound (F fixed) holds
    there: a feasible point proves the end as a full solve would. Measured: on the cutting
    board the re-solve of the plan's NLP built its solver for 0.2 s."""
    ph = kf.phase1
    if ph is None or time.perf_counter() >= deadline:
        return False
    s1, s2 = _x_slices(ph.ws), kf.nlp.x_slices
    if band_var not in s1:
        return False
    x1 = np.concatenate(ph.ws.x0)
    for name, sl in s1.items():
        x1[sl] = x0[s2[name]]
    lb1, ub1 = ph.nlp.lbx.copy(), ph.nlp.ubx.copy()
    lb1[s1[band_var]] = ub1[s1[band_var]] = x0[s2[band_var]]
    x1, _ = ph.nlp.solve_warm(x1, ph.p, lbx=lb1, ubx=ub1, deadline=deadline,
                              feasible_only=True)
    if not _within(ph.nlp, x1, ph.p, lb1, ub1):
        return False
    x2, _ = _seed_approach(ctx, ph.ws, x1, ph.ws2, kf.records)
    return bool(kf.nlp.holds(x2, kf.p, tol=1e-7) and _within(kf.nlp, x2, kf.p, lbx, ubx)
                and not ph.screen2.violated_indices(x2).size)


def record_values(kf: KeyframeSolution) -> list[dict]:
    """Numeric values of every recorded expression (q, poses, wrenches, torques, forces) of
    every keyframe, from ONE CasADi Function built for this solution."""
    names, exprs = [], []

    def reg(key, e):
        names.append(key)
        exprs.append(ca.vec(ca.SX(e)))

    for i, rec in enumerate(kf.records):
        for r, q in rec.q.items():
            reg((i, "q", r), q)
        for o, (pp, R) in rec.poses.items():
            reg((i, "pose_p", o), pp)
            reg((i, "pose_R", o), R)
        for r, w in rec.ee_wrench_W.items():
            reg((i, "ee", r), w)
        for r, t in rec.torques.items():
            reg((i, "tau", r), t)
        for f, v in rec.forces.items():
            reg((i, "force", f), v)
        for aux in rec.aux:
            reg((i, "aux", (aux.robot, aux.role)), aux.q)
        for j, g in enumerate(rec.geometry):
            if g.X_W is not None:
                reg((i, "geom_p", j), g.X_W[0])
                reg((i, "geom_R", j), g.X_W[1])
        for j, link in enumerate(rec.chain.links):
            reg((i, "link_p", j), link.X_W[0])
            reg((i, "link_R", j), link.X_W[1])
            reg((i, "link_w", j), link.w)
            for pname, v in link.params.items():
                if isinstance(v, ca.SX):
                    reg((i, "link_param", (j, pname)), v)
        for j, body in enumerate(rec.chain.bodies):
            reg((i, "body_com", j), body.com_W)
        if rec.task_wrench_W is not None:
            reg((i, "task_w", None), rec.task_wrench_W)
            reg((i, "task_p", None), rec.task_point_W[0])
            reg((i, "task_R", None), rec.task_point_W[1])
    X = ca.vertcat(*kf.nlp.ws.x)
    P = ca.vertcat(*kf.nlp.ws.p) if kf.nlp.ws.p else ca.SX(0, 1)
    fn = ca.Function("plan_values", [X, P], [ca.vertcat(*exprs)])
    flat = np.array(fn(kf.x, kf.p)).ravel()
    out = [dict(q={}, poses={}, ee={}, tau={}, forces={}, task_w=None, task_X=None, aux={},
                geom={}, link={}, link_param={}, body_com={}) for _ in kf.records]
    i0 = 0
    raw: dict = {}
    for key, e in zip(names, exprs, strict=True):
        raw[key] = flat[i0:i0 + e.numel()]
        i0 += e.numel()
    for (i, kind, name), v in raw.items():
        o = out[i]
        if kind == "q":
            o["q"][name] = v
        elif kind == "pose_p":
            o["poses"][name] = pin.SE3(raw[(i, "pose_R", name)].reshape(3, 3, order="F"), v)
        elif kind == "ee":
            o["ee"][name] = v
        elif kind == "tau":
            o["tau"][name] = v
        elif kind == "force":
            o["forces"][name] = float(v[0])
        elif kind == "aux":
            o["aux"][name] = v
        elif kind == "geom_p":
            o["geom"][name] = pin.SE3(raw[(i, "geom_R", name)].reshape(3, 3, order="F"), v)
        elif kind == "link_p":
            o["link"][name] = (pin.SE3(raw[(i, "link_R", name)].reshape(3, 3, order="F"), v),
                               raw[(i, "link_w", name)])
        elif kind == "link_param":
            o["link_param"][name] = float(v[0]) if v.size == 1 else v.tolist()
        elif kind == "body_com":
            o["body_com"][name] = v
        elif kind == "task_w":
            o["task_w"] = v
            o["task_X"] = pin.SE3(raw[(i, "task_R", None)].reshape(3, 3, order="F"),
                                  raw[(i, "task_p", None)])
    return out


def _bodies_json(problem, poses: dict[str, pin.SE3], closed_vises=frozenset()):
    """Every body at its solved pose: world bodies (vise jaws in their state), objects."""
    scene = problem.scene
    out = []
    for part in scene.world_parts(closed_vises):
        out.append(_body(part.name, None, part.shape, part.X_OP, part.material))
    for m in scene.movables:
        X = poses[m.name]
        for part in m.parts:
            out.append(_body(part.name, m.name, part.shape, X * part.X_OP, part.material))
    return out


def _body(name, owner, shape, X, material):
    return {"name": name, "object": owner, "shape": shape.kind.value, "dims": list(shape.dims),
            "X_W": pose7(X), "material": material}


def _geometry_json(rec, v) -> list[dict]:
    out = []
    for j, g in enumerate(rec.geometry):
        d = {"kind": g.kind, "robot": g.robot, "object": g.obj, "part": g.part}
        if g.kind in ("patch", "rigid"):
            d.update(by=g.by, X_W=pose7(v["geom"][j]))
        out.append(d)
    return out


def _chains_json(rec, v) -> list[dict]:
    """``keyframe.chains``: every joint of the forceful chains with its frame, the wrench
    a exerts on b (in that frame's axes, about its origin) and the model's numbers, and the
    bodies (mass, centre of mass) whose balance the chains close (docs/plan_format.md)."""
    chains: dict[str, dict] = {}
    for j, link in enumerate(rec.chain.links):
        X, w = v["link"][j]
        params = {n: (v["link_param"][(j, n)] if isinstance(p, ca.SX) else p)
                  for n, p in link.params.items()}
        chains.setdefault(link.chain, {"name": link.chain, "links": []})["links"].append({
            "model": link.model, "between": list(link.between), "X_W": pose7(X),
            "w": [float(c) for c in w], "params": params})
    bodies = [{"name": b.name, "mass": b.mass, "com_W": v["body_com"][j].tolist()}
              for j, b in enumerate(rec.chain.bodies)]
    out = list(chains.values())
    for c in out:
        c["bodies"] = bodies
    return out


def extract_plan_data(ctx: Context, skeleton, kf: KeyframeSolution, motions, band: dict,
                      full_band: dict, values):
    problem = ctx.problem
    by_kf: dict[int, list] = {}
    for t, m in kf.margins:
        by_kf.setdefault(t.keyframe, []).append({
            "name": t.name, "kind": t.kind.value, "margin": float(np.min(m))})
    actions = []
    for rec, a in zip(kf.records, skeleton, strict=True):
        v = values[rec.index]
        kfj = {
            "q": {r: v["q"][r].tolist() for r in ctx.robots},
            "gripper_opening": dict(rec.opening),
            "bodies": _bodies_json(problem, v["poses"], rec.closed_vises),
            "contacts": [list(c) for c in rec.contacts],
            "contact_geometry": _geometry_json(rec, v),
            "chains": _chains_json(rec, v),
            "carried": {r: o for o, r in rec.carried.items()},
            "task_wrench_W": None if v["task_w"] is None else v["task_w"].tolist(),
            "task_frame_W": None if v["task_X"] is None else pose7(v["task_X"]),
            "ee_wrench_W": {r: w.tolist() for r, w in v["ee"].items()},
            "joint_torques": {r: t.tolist() for r, t in v["tau"].items()},
            "terms": by_kf.get(rec.index, []),
        }
        entry = {"name": a.schema_name, "args": list(a.args), "robot": a.robot,
                 "contact": rec.contact, "fixture": rec.fixture, "forces": v["forces"],
                 "keyframe": kfj}
        if rec.band is not None:
            entry["band"] = {"param": rec.band[0], "unit": rec.band[1],
                             "verified": full_band.get(rec.index),
                             "statics": band.get(rec.index)}
        if rec.task_wrench_W is not None:  # the task as a mechanism (lgp_force.sim)
            entry["task"] = mechanism_json(problem.data.task_for(a.schema_name))
        actions.append(entry)
    scene = problem.scene
    initial = {
        "q": {r: m.q_home.tolist() for r, m in ctx.robots.items()},
        "gripper_opening": {r: MAX_OPENING_M for r in ctx.robots},
        "bodies": _bodies_json(problem, {m.name: m.X_W_init for m in scene.movables}),
    }
    return {
        "scene": {"robots": [{"name": r.name, "model": "panda", "X_W_base": pose7(r.X_W_base),
                              "ee_frame": ctx.robots[r.name].ee_frame, "pedestal": r.pedestal}
                             for r in scene.robots], **execution_json(problem)},
        "initial": initial,
        "actions": actions,
        "motions": motions,
        "execution_time_s": float(sum(m["duration_s"] for m in motions)),
        "friction": friction_table_json(scene.params),
    }


def _payload(ctx, robot: str, obj: str, X_TO: pin.SE3, grip: float, needed: dict
             ) -> Payload:
    """The carried object's load on the hand; the pads' friction is the keyframes' (the
    nominal value, or the friction a robust plan needs)."""
    P = ctx.problem
    m = P.scene.movable(obj)
    spec = P.data.grasps[obj]
    gr = P.data.gripper
    params = P.scene.params
    key = params.friction_key(gr.pad_material, spec.material)
    # a robust plan's keyframes hold the payload with 2 PAYLOAD_SLACK of the needed
    # friction to spare, its motions with PAYLOAD_SLACK (translate.PAYLOAD_SLACK)
    return Payload(obj, m.mass, tuple(X_TO.act(np.array(m.com_O)).tolist()), grip,
                   needed.get(key, params[key]),
                   gr.pad_radius, gr.c_disc, spec.round_axis,
                   spec.round_radius, PAYLOAD_SLACK if key in needed else 0.0)


def motion_specs(ctx: Context, skeleton, kf: KeyframeSolution, values) -> list[MotionSpec]:
    """Split the plan into one-arm motions, in execution order (``motion.py``): after
    keyframe k-1 first the retreats of the contacts it broke, then the idle arms stepping
    aside, then the acting arm's transit / transfer to its approach pose and the approach."""
    P = ctx.problem
    scene = P.scene
    rmods = ctx.robots
    q_cur = {r: m.q_home.copy() for r, m in rmods.items()}
    op_cur = {r: MAX_OPENING_M for r in rmods}
    poses = {m.name: m.X_W_init for m in scene.movables}
    support = {m.name: frozenset({m.support, scene.table.name, *m.rests_also})
               for m in scene.movables}
    closed: frozenset = frozenset()
    carried: dict[str, str] = {}  # object -> robot
    held: dict[str, str] = {}
    X_TO: dict[str, pin.SE3] = {}
    grip: dict[str, float] = {}
    specs: list[MotionSpec] = []
    pending: list = []  # retreats of the keyframe just passed
    needed = needed_friction(kf)

    def tcp(r, q):
        data = rmods[r].model.createData()
        pin.framesForwardKinematics(rmods[r].model, data, q)
        return data.oMf[rmods[r].frame_id(rmods[r].ee_frame)]

    def emit(r, k, phase, q_end, opening, *, touch=None, carry=None, resting=frozenset(),
             touching=frozenset(), exempt_parts=frozenset()):
        if np.allclose(q_end, q_cur[r], atol=1e-9):
            return
        obj = carry if carry is not None else next(
            (o for o, rb in carried.items() if rb == r), None)
        if phase == "transit" and obj is not None:
            phase = "transfer"
        others = {o: (q_cur[o], op_cur[o]) for o in rmods if o != r}
        specs.append(MotionSpec(
            r, k, phase, q_cur[r].copy(), np.asarray(q_end, float).copy(), others,
            dict(poses), opening, closed, obj, X_TO.get(obj), touch, resting, touching,
            exempt_parts, {o: rb for o, rb in held.items() if rb != r},
            _payload(ctx, r, obj, X_TO[obj], grip[r], needed) if obj is not None else None))
        q_cur[r] = np.asarray(q_end, float).copy()
        if obj is not None:
            poses[obj] = tcp(r, q_cur[r]) * X_TO[obj]

    def retreats(k):
        for aux, q in pending:
            rs = support[aux.carried] if aux.carried else frozenset()
            touching = _tool_touching(P, aux)
            emit(aux.robot, k, "retreat", q, aux.opening, touch=aux.touch, carry=aux.carried,
                 resting=frozenset((aux.carried, b) for b in rs), touching=touching,
                 exempt_parts=_tool_parts(P, aux))
            op_cur[aux.robot] = aux.opening
        pending.clear()

    for rec, a in zip(kf.records, skeleton, strict=True):
        k = rec.index
        v = values[k]
        retreats(k - 1)
        changed = [r for r in rmods if not np.allclose(v["q"][r], q_cur[r], atol=1e-7)]
        pres = {aux.robot: aux for aux in rec.aux if aux.role == "pre"}
        for r in [r for r in changed if r != a.robot] + [r for r in changed if r == a.robot]:
            pre = pres.get(r)
            if pre is None:
                emit(r, k - 1, "transit", v["q"][r], op_cur[r])
                continue
            q_pre = v["aux"][(r, "pre")]
            emit(r, k - 1, "transit", q_pre, pre.opening if pre.carried is None else op_cur[r])
            lowering = pre.carried is not None and pre.carried != (P.data.tool.name if
                                                                     P.data.tool else None)
            rs = _place_support(P, a) if lowering else frozenset()
            host = _place_host(P, a) if lowering else None
            emit(r, k - 1, "approach", v["q"][r], pre.opening, touch=pre.touch,
                 carry=pre.carried, resting=frozenset((pre.carried, b) for b in rs),
                 touching=_tool_touching(P, pre) | (
                     {frozenset((pre.carried, host))} if host else frozenset()),
                 exempt_parts=_tool_parts(P, pre))
        # the keyframe: grasps close, objects change hands, vises change state
        for r in rmods:
            q_cur[r] = np.asarray(v["q"][r], float).copy()
            op_cur[r] = rec.opening[r]
        poses = dict(v["poses"])
        closed = rec.closed_vises
        for mode in a.modes:
            if mode.kind in (ModeKind.PLACE_ON, ModeKind.PLACE_IN_VISE):
                support[mode.arg("obj")] = _place_support(P, a)
        carried = {o: r for o, r in rec.carried.items()}
        held.update({mode.arg("obj"): a.robot for mode in a.modes if mode.kind is ModeKind.HOLD})
        for o, r in carried.items():
            if o not in X_TO or a.robot == r and any(
                    m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and m.arg("obj") == o
                    for m in a.modes):
                X_TO[o] = tcp(r, q_cur[r]).actInv(poses[o])
                grip[r] = v["forces"][f"grip_{r}"]
        pending.extend((aux, v["aux"][(aux.robot, "post")]) for aux in rec.aux
                       if aux.role == "post")
    retreats(len(kf.records) - 1)
    return specs


def _place_support(problem, action) -> frozenset:
    """World bodies an object placed by ``action`` rests on (the surface and the table;
    only the table under a place on a movable)."""
    for mode in action.modes:
        if mode.kind is ModeKind.PLACE_ON and problem.scene.region(mode.arg("surface")) is None:
            return frozenset({mode.arg("surface"), problem.scene.table.name})
        if mode.kind is ModeKind.PLACE_IN_VISE:  # the table and the vise's bed (if a body)
            return frozenset({problem.scene.table.name,
                              problem.scene.vise(mode.arg("vise")).bed.name})
    return frozenset({problem.scene.table.name})


def _place_host(problem, action) -> str | None:
    """The movable ``action`` puts an object down on (a weight on the beam), if any."""
    for mode in action.modes:
        if mode.kind is ModeKind.PLACE_ON:
            region = problem.scene.region(mode.arg("surface"))
            if region is not None:
                return region.obj
    return None


def _tool_touching(problem, aux) -> frozenset:
    tool = problem.data.tool
    if tool is None or aux.carried != tool.name:
        return frozenset()
    return frozenset({frozenset((tool.name, problem.data.task.obj))})


def _tool_parts(problem, aux) -> frozenset:
    tool = problem.data.tool
    if tool is None or aux.carried != tool.name:
        return frozenset()
    return frozenset({frozenset((part, problem.data.task.face_part))
                      for part in tool.contact_parts})


def motions_json(ctx, specs, paths) -> list[dict]:
    out = []
    for s, path in zip(specs, paths, strict=True):
        rm = ctx.robots[s.robot]
        t = polyline_times(path, rm.v_max, rm.a_max)
        if s.payload is not None:  # slowed so that the grasp holds the carry's inertia too
            t = t * carry_time_scale(rm, path, t, s.payload)
        out.append({"robot": s.robot, "after_action": s.after_action, "phase": s.phase,
                    "q": path.tolist(), "t": t.tolist(), "duration_s": float(t[-1]),
                    "gripper_opening": s.opening, "carried": s.carried, "touch": s.touch,
                    "payload": s.payload.to_json() if s.payload else None})
    return out


def _check_json(report) -> dict:
    """What ``lgp_force.check`` said of the plan when it was solved (``solve`` reports a
    plan as solved only if it passes)."""
    def clear(c):
        return None if c is None else {"distance_m": c.distance, "pair": c.pair,
                                       "where": c.where}
    return {"ok": report.ok, "samples": report.n_samples, "seconds": report.seconds,
            "keyframe_clearance": clear(report.keyframe_clearance),
            "motion_clearance": clear(report.motion_clearance)}


TIME_LIMIT = "time limit reached while planning motions"
#: repair rounds of the dense motion check (each splits the failing motions' segments)
REPAIR_ROUNDS = 2


def _motions_checked(ctx, skel, kf, specs, values, band, timing, deadline=np.inf):
    """Solve the motions, check the whole plan densely with the independent checker
    (``lgp_force.check``), and split the segments of every motion it finds in collision;
    at most ``REPAIR_ROUNDS`` times. Returns (result, motions JSON, report) or
    (None, None, reason)."""
    from lgp_force.check import check_plan

    split: dict[int, int] = {}
    last = 0.0  # duration of the previous round: a round that cannot finish is not begun
    for _attempt in range(REPAIR_ROUNDS + 1):
        t_round = time.perf_counter()
        left = deadline - t_round
        if left <= 0 or left < last:
            return None, None, TIME_LIMIT
        mres = solve_motions(ctx.problem, ctx.robots, ctx.kin, specs, split=split,
                             options=replace(MOTION_OPTIONS, max_wall_time=min(60.0, left)),
                             deadline=deadline)
        timing["nlp_build_s"] += mres.build_s
        timing["nlp_solve_s"] += mres.solve_s
        timing["motion_s"] = timing.get("motion_s", 0.0) + mres.build_s + mres.solve_s
        timing["nlps_solved"] += 1
        _say(ctx, f"    motions: {'ok' if mres.ok else 'FAILED'} ({mres.iterations} it, "
                  f"{sum(len(p) for p in mres.paths)} waypoints, min clearance "
                  f"{mres.min_distance * 1000:.1f} mm beyond margin)"
                  + ("" if mres.ok else f"; {mres.reason}"))
        if mres.reason == TIME_LIMIT_REASON:
            return None, None, TIME_LIMIT
        if not mres.ok:
            if not mres.failing or _attempt == REPAIR_ROUNDS:
                return None, None, ("keyframes feasible but no collision-free motion: "
                                    f"{mres.reason}")
            for i in mres.failing:  # more (shorter) segments for the motions that failed
                split[i] = split.get(i, 0) + 1
            last = time.perf_counter() - t_round
            continue
        motions = motions_json(ctx, specs, mres.paths)
        t0 = time.perf_counter()
        data = extract_plan_data(ctx, skel, kf, motions, band, {}, values)
        report = check_plan({"format": PLAN_FORMAT, "status": "solved", **data})
        timing["check_s"] = timing.get("check_s", 0.0) + time.perf_counter() - t0
        if report.ok:
            return mres, motions, report
        bad = sorted(report.failed_motions)
        _say(ctx, f"    dense check: {len(report.violations)} violations "
                  f"({report.violations[0]}); splitting motions {bad}")
        if not bad:
            break
        for i in bad:
            split[i] = split.get(i, 0) + 1
        last = time.perf_counter() - t_round
    return None, None, "plan fails the independent check: " + "; ".join(report.violations[:3])


def is_minimal(problem, skeleton) -> bool:
    """False when dropping one action still reaches the goal symbolically (the action is
    idle in the strategy, e.g. a hold that is not the fixture). ``enumerate_strategies``
    lists only minimal strategies; ``solve`` tries every skeleton."""
    goal = set(problem.symbolic_problem.goal)
    for i in range(len(skeleton)):
        sub = tuple(skeleton[:i]) + tuple(skeleton[i + 1:])
        try:
            states = simulate(problem.symbolic_domain, problem.symbolic_problem, sub)
        except ValueError:
            continue
        if goal <= set(states[-1]):
            return False
    return True


def tool_grasp_of(problem, skeleton, i: int):
    """The grasp the tool is carried with at action ``i``: the one a ``GRASP_AS`` pick
    named last before it (None: ``ToolSpec.grasp``)."""
    tool = problem.data.tool
    spec = None
    for a in skeleton[:i]:
        for m in a.modes:
            if tool is not None and m.arg("obj") == tool.name and m.kind in (
                    ModeKind.GRASP, ModeKind.GRASP_AS):
                spec = problem.data.grasp_option(tool.name, m.arg("grasp")) \
                    if m.kind is ModeKind.GRASP_AS else None
    return spec


def _relax(ctx, contact: str, state: FixtureState, schema: str | None = None,
           tool_grasp=None):
    task = ctx.problem.data.task_for(schema) if schema else ctx.problem.data.task
    key = (contact, state, task, tool_grasp)
    if key not in ctx.relax:
        success = None if ctx.chance is None else (
            ctx.chance.min_success if ctx.chance.min_success is not None else 1e-9)
        ctx.relax[key] = check_action(ctx.problem, contact, state, task=task,
                                      tool_grasp=tool_grasp, success=success,
                                      exertion=ctx.exertion, places=ctx.places)
    return ctx.relax[key]


def carry_needs(problem, skeleton) -> dict[str, float]:
    """The least friction each pad pair needs to lift what the skeleton picks (table key ->
    m): for a grasp family with the approach against the part frame's z (TOP, BAR: z_T =
    -z_F, the pads' normal y_T across it), the weight's component along z_T lies in the
    pads' plane, |f| >= m g |z_F . z_W|, with the object at its start pose or upright
    (every place stands it upright, any yaw): the pick keyframe's payload ellipsoid,
    (2 mu' N)^2 >= |f|^2 with N <= grip_max and a robust keyframe's mu' = m (1 - 2
    PAYLOAD_SLACK) (``translate.payload_terms``), needs m >= m g |z_F . z_W| / (2 grip_max
    (1 - 2 PAYLOAD_SLACK)). Other grasp families: no claim (their pads may carry the
    weight along their normal)."""
    data, scene = problem.data, problem.scene
    gr = data.gripper
    g = float(np.linalg.norm(GRAVITY_W))
    needs: dict[str, float] = {}
    for a in skeleton:
        for m in a.modes:
            if m.kind not in (ModeKind.GRASP, ModeKind.GRASP_AS):
                continue
            o = m.arg("obj")
            spec = data.grasp_option(o, m.arg("grasp")) if m.kind is ModeKind.GRASP_AS \
                else data.grasps[o]
            if spec.kind not in (GraspKind.TOP, GraspKind.BAR):
                continue
            obj = scene.movable(o)
            z_F = obj.frame(spec.frame).rotation[:, 2]
            c = min(abs(float((obj.X_W_init.rotation @ z_F)[2])), abs(float(z_F[2])))
            key = scene.params.friction_key(gr.pad_material, spec.material)
            need = obj.mass * g * c / (2.0 * gr.grip_max * (1.0 - 2.0 * PAYLOAD_SLACK))
            needs[key] = max(needs.get(key, 0.0), need)
    return needs


def _carry_factors(problem, skeleton) -> dict[str, tuple[float, float]]:
    """Per uncertain pad pair of ``carry_needs``: (need, P(mu >= need))."""
    params = problem.scene.params
    out = {}
    for key, need in carry_needs(problem, skeleton).items():
        spec = params.param(key).dist
        if spec is not None and spec.model.value != "fixed":
            out[key] = (need, spec.survival(need))
    return out


def carry_bound(problem, skeleton) -> tuple[float, str]:
    """``prod P(mu >= need)`` over the uncertain pad pairs of ``carry_needs`` (a bound on
    the plan's success probability: its other factors are at most 1), and the needs."""
    factors = _carry_factors(problem, skeleton)
    return float(np.prod([p for _, p in factors.values()])), ", ".join(
        f"{key} >= {need:.3f}: P {p:.4f}" for key, (need, p) in factors.items())


#: the most robust plan's branch and bound orders (and first tries to dominate) its
#: candidates by bounds bisected this far (``relaxation.success_bound``: 1 - S within a
#: factor exp(20.7 / 2^6) = 1.38), and bisects on to ``SUCCESS_BISECTIONS`` only a bound
#: that does not decide (measured on the one-arm nut: the three bounds took 0.24 s)
COARSE_BISECTIONS = 6


def skeleton_success_bound(ctx: Context, skeleton, *, steps: int = SUCCESS_BISECTIONS
                           ) -> tuple[float, str]:
    """An upper bound on the success probability of any plan of ``skeleton`` and what
    sets it: per forceful action its relaxation's bound (``relaxation.success_bound``,
    over that action's uncertain pairs, bisected ``steps`` steps: fewer give a looser
    bound, as sound; a later call with more goes on from the cached bracket; the least
    over the actions bounds the product over their union, each factor being at least the
    product), times the lifting bound ``P(mu >= need)`` of every carried pair outside that
    union (``carry_needs``; one inside it lowers the forceful bound instead). The pairs
    are independent and every factor is at most 1, so the product over disjoint groups
    bounds the plan's."""
    p_forceful, pairs, why = 1.0, frozenset(), []
    for i, a in enumerate(skeleton):
        f = _forceful(a)
        if f is None:
            continue
        state = fixture_of(ctx.problem, skeleton, i)
        tg = tool_grasp_of(ctx.problem, skeleton, i) if f[0] == "tool" else None
        task = ctx.problem.data.task_for(a.schema_name)
        key = (f[0], state, task, tg)
        if key not in ctx.bounds or ctx.bounds[key].steps < steps:
            ctx.bounds[key] = success_bound(ctx.problem, f[0], state, task=task,
                                            tool_grasp=tg, steps=steps,
                                            start=ctx.bounds.get(key), places=ctx.places)
        b = ctx.bounds[key]
        pairs = pairs | b.pairs
        p_forceful = min(p_forceful, b.p_max)
        if b.p_max < 1.0:
            why.append(f"{action_str(a)}: statics at most {b.p_max:.4f} over "
                       f"{', '.join(sorted(k.split('.', 1)[1] for k in b.pairs))}")
    p_carry = 1.0
    for key, (need, p) in _carry_factors(ctx.problem, skeleton).items():
        if p < 1.0:
            why.append(f"lifting needs {key.split('.', 1)[1]} >= {need:.3f} (P {p:.4f})")
        if key in pairs:
            p_forceful = min(p_forceful, p)
        else:
            p_carry *= p
    return p_forceful * p_carry, "; ".join(why) or "no uncertain friction bounds it below 1"


def needed_friction(kf: KeyframeSolution) -> dict[str, float]:
    """The friction each chance-constrained pair needs in the solved plan (table key ->
    m_k); empty for a nominal plan."""
    pairs = kf.nlp.ws.chance_pairs
    if not pairs:
        return {}
    X = ca.vertcat(*kf.nlp.ws.x)
    vals = ca.Function("needed", [X], [ca.vertcat(*(m for _, m in pairs.values()))])(kf.x)
    return dict(zip(pairs, np.array(vals).ravel().tolist(), strict=True))


def robust_json(ctx: Context, kf: KeyframeSolution) -> dict | None:
    """``data["robust"]``: per uncertain pair its distribution, the friction the plan
    needs and P(mu >= needed); the plan's success probability (their product: the pairs
    are independent and every term is monotone in mu)."""
    if ctx.chance is None:
        return None
    params = ctx.problem.scene.params
    pairs = []
    for key, m in needed_friction(kf).items():
        spec = params.param(key).dist
        pairs.append({"pair": key.split(".", 1)[1], "dist": spec.to_json(),
                      "needed_mu": m, "p": spec.survival(m)})
    mode = "min_success" if ctx.chance.min_success is not None else "max_success"
    return {"mode": mode, "min_success": ctx.chance.min_success, "pairs": pairs,
            "p_success": float(np.prod([q["p"] for q in pairs])) if pairs else 1.0}


class _Outcome(Enum):
    """What one skeleton's attempt (``_search``) came to."""

    SOLVED = "solved"
    NLP_FAILED = "keyframe NLP failed"  # every restart: a local failure, worth a second pass
    FAILED = "failed"  # motions or their check
    TIMEOUT = "timeout"


def _search(problem, *, seed, time_limit_s, max_depth, progress, collect, limit,
            motions=True, chance=None):
    t_start = time.perf_counter()
    ctx = _context(problem, progress, chance)
    tree = SkeletonTree(problem.symbolic_domain, problem.symbolic_problem, max_depth=max_depth)
    tried: list[Tried] = []
    found: list[Plan] = []
    timing = {"search_s": 0.0, "nlp_build_s": 0.0, "nlp_solve_s": 0.0, "skeletons_tried": 0,
              "nlps_solved": 0}
    status = Status.INFEASIBLE
    retry = []  # (skeleton, strategy, band) whose keyframe NLP failed every restart
    # the most robust plan (``--robust``): branch and bound on the success probability
    bnb = collect and ctx.chance is not None and ctx.chance.min_success is None
    candidates = []  # (order, skeleton, strategy, band) of the most robust search

    def attempt(skel, strat, band, first: int) -> _Outcome:
        """Keyframes (restarts ``first`` on), motions, bands and the plan of one skeleton."""
        deadline = t_start + time_limit_s
        kf = solve_keyframes(ctx, skel, seed=seed, deadline=deadline, first=first,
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
                tree.label_infeasible(tuple(skel))
                tried.append(Tried(strat, Status.INFEASIBLE, kf.reason))
            return _Outcome.NLP_FAILED
        # a second pass's plan replaces the first pass's failure
        tried[:] = [t for t in tried if t.strategy != strat]
        values = record_values(kf)
        motions_json = []
        if motions and deadline - time.perf_counter() < kf.compile_s:
            return _Outcome.TIMEOUT  # the motion NLP (larger) could not even be built
        if motions:
            specs = motion_specs(ctx, skel, kf, values)
            mres, motions_json, report = _motions_checked(ctx, skel, kf, specs, values, band,
                                                          timing, deadline)
            if mres is None and (time.perf_counter() >= deadline or report == TIME_LIMIT):
                return _Outcome.TIMEOUT
            if mres is None:
                tried.append(Tried(strat, Status.INFEASIBLE, report))
                tree.label_infeasible(tuple(skel))
                return _Outcome.FAILED
        tried.append(Tried(strat, Status.SOLVED, ""))
        t0 = time.perf_counter()
        statics = {i: band.get(i) for i, a in enumerate(skel) if _forceful(a)}
        # the bands are verified only while time is left (else reported as not verified)
        full_band = verify_bands(ctx, kf, statics, deadline=deadline) \
            if time.perf_counter() < deadline else {}
        timing["nlp_solve_s"] += time.perf_counter() - t0
        timing["nlps_solved"] += 2 * len(full_band)
        data = extract_plan_data(ctx, skel, kf, motions_json, band, full_band, values)
        if ctx.chance is not None:
            data["robust"] = robust_json(ctx, kf)
        if motions:
            data["check"] = _check_json(report)
        found.append(Plan(Status.SOLVED, "", problem.domain, problem.setting, seed, strat, data))
        return _Outcome.SOLVED

    def first_pass(skel, strat, band) -> _Outcome:
        """``attempt`` from restart 0; a keyframe failure is queued for the second pass."""
        outcome = attempt(skel, strat, band, 0)
        if outcome is _Outcome.NLP_FAILED:
            retry.append((skel, strat, band))
        return outcome

    def by_bound(cands) -> None:
        """``--robust``: attempt ``cands`` ((order, skeleton, strategy, band)) by
        decreasing success bound (``skeleton_success_bound``; a lone candidate needs
        none); one whose bound does not exceed the best plan's probability cannot beat it
        and is not solved."""
        nonlocal status
        bounded = []
        for order, skel, strat, band in cands:
            bound, why = skeleton_success_bound(ctx, skel, steps=COARSE_BISECTIONS) \
                if len(cands) > 1 else (1.0, "")
            if len(cands) > 1:
                _say(ctx, f"    success probability at most {bound:.4f} ({why}): "
                          f"{' ; '.join(strat)}")
            bounded.append((bound, order, skel, strat, band, why))
        for bound, _, skel, strat, band, why in sorted(bounded, key=lambda c: (-c[0], c[1])):
            best = max((p.data["robust"]["p_success"] for p in found), default=-1.0)
            if found and bound > best and len(cands) > 1:
                # the coarse bound does not decide: bisect on to the fine one
                bound, why = skeleton_success_bound(ctx, skel)
            if bound <= best:
                tried.append(Tried(strat, Status.DOMINATED,
                                   f"success probability at most {bound:.4f} ({why}) <= "
                                   f"{best:.4f}, the best plan's"))
                continue
            elapsed = time.perf_counter() - t_start
            if elapsed > time_limit_s:
                status = Status.TIMEOUT
                return
            if len(cands) > 1:
                _say(ctx, f"[{elapsed:6.2f} s] bound {bound:.4f}: {' ; '.join(strat)}")
            if first_pass(skel, strat, band) is _Outcome.TIMEOUT:
                status = Status.TIMEOUT
                return

    for skel in tree.iter_skeletons():
        elapsed = time.perf_counter() - t_start
        if elapsed > time_limit_s:
            status = Status.TIMEOUT
            break
        strat = tuple(action_str(a) for a in skel)
        if collect and not is_minimal(problem, skel):
            continue
        timing["skeletons_tried"] += 1
        _say(ctx, f"[{elapsed:6.2f} s] skeleton {timing['skeletons_tried']}: {' ; '.join(strat)}")
        pruned = False
        band = {}
        for i, a in enumerate(skel):
            f = _forceful(a)
            if f is None:
                continue
            t0 = time.perf_counter()
            state = fixture_of(problem, skel, i)
            if not state.names(f[1]):
                tree.label_infeasible(tuple(skel[: i + 1]))
                pruned = True
                break
            rel = _relax(ctx, f[0], state, a.schema_name,
                         tool_grasp_of(problem, skel, i) if f[0] == "tool" else None)
            timing["nlp_solve_s"] += time.perf_counter() - t0
            if not rel.feasible:
                tree.label_infeasible(tuple(skel[: i + 1]))
                tried.append(Tried(strat, Status.INFEASIBLE, rel.reason))
                _say(ctx, f"    pruned: {rel.reason}")
                pruned = True
                break
            band[i] = list(rel.band) if rel.band else None
        if pruned:
            continue
        if ctx.chance is not None and ctx.chance.min_success is not None:
            p_carry, why = carry_bound(ctx.problem, skel)
            if p_carry < ctx.chance.min_success:
                reason = (f"lifting what it picks succeeds with probability at most "
                          f"{p_carry:.4f} < {ctx.chance.min_success:g} ({why})")
                tried.append(Tried(strat, Status.INFEASIBLE, reason))
                _say(ctx, f"    pruned: {reason}")
                continue
        if bnb:  # the most robust plan: every candidate first, then branch and bound
            candidates.append((len(candidates), skel, strat, band))
            continue
        outcome = first_pass(skel, strat, band)
        if outcome is _Outcome.TIMEOUT:
            status = Status.TIMEOUT
            break
        if outcome is _Outcome.SOLVED and (not collect or len(found) >= limit):
            break
    else:
        if candidates:
            by_bound(candidates)
        # nothing found: a second pass, while time is left. The skeletons whose keyframe NLP
        # failed (a local failure, not a certificate) get more restarts, shortest first
        # (measured on the two-arm cutting board, seed 9: every one of the first four
        # restarts failed, restart 7 solved)
        for skel, strat, band in retry:
            if found:  # a plan (``collect``: every plan of the first pass) ends the pass
                break
            elapsed = time.perf_counter() - t_start
            if elapsed > time_limit_s:
                status = Status.TIMEOUT
                break
            _say(ctx, f"[{elapsed:6.2f} s] second pass: {' ; '.join(strat)}")
            outcome = attempt(skel, strat, band, RESTARTS)
            if outcome is _Outcome.TIMEOUT:
                status = Status.TIMEOUT
                break
    timing["total_s"] = time.perf_counter() - t_start
    timing["search_s"] = timing["total_s"] - timing["nlp_build_s"] - timing["nlp_solve_s"]
    return found, tried, timing, status


def _finish(plan: Plan, tried, timing) -> Plan:
    return replace(plan, tried=tuple(tried), timing=dict(timing))


#: planners ``solve`` dispatches to
PLANNERS = ("lgp", "sampling")


def solve(problem, *, seed: int = 0, time_limit_s: float = 120.0, max_depth: int = 4,
          progress: bool = False, min_success: float | None = None,
          robust: bool = False, planner: str = "lgp", sampling=None) -> Plan:
    """Find the shortest feasible strategy and its continuous parameters.

    Robust variants (uncertain friction, DESIGN section 6; ``translate.Chance``):
    ``min_success=P`` -- the first strategy whose plan succeeds with probability >= P
    (the friction each uncertain pair needs is a decision variable; the usual cost);
    ``robust=True`` -- every strategy's most robust plan, within the time limit, and the
    one with the highest success probability (the others are listed in ``tried``).

    ``planner="sampling"`` runs the sampling baseline instead (``lgp_force.sampling``,
    options ``sampling``: a ``SamplingOptions``, e.g. its ``min_success``): same
    skeletons, physics, plan format and checker.

    >>> import lgp_force, domains.bottle
    >>> plan = lgp_force.solve(domains.bottle.problem("fixturing"), seed=0)
    >>> plan.status.value, plan.strategy[-1].startswith("push_twist")
    ('solved', True)

    Returns a ``Plan`` with ``Status.SOLVED``, or ``INFEASIBLE`` / ``TIMEOUT`` with the
    reasons of every skeleton tried.
    """
    if planner not in PLANNERS:
        raise ValueError(f"unknown planner {planner!r}; choose one of {', '.join(PLANNERS)}")
    if planner == "sampling":
        from lgp_force import sampling as sampling_planner

        if robust:
            raise ValueError("robust=True is the LGP planner's; the sampling planner takes "
                             "SamplingOptions(min_success=...)")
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
    found, tried, timing, status = _search(problem, seed=seed, time_limit_s=time_limit_s,
                                           max_depth=max_depth, progress=progress,
                                           collect=robust, limit=10 ** 6 if robust else 1,
                                           chance=chance)
    if robust and found:
        found.sort(key=lambda p: -p.data["robust"]["p_success"])
        best = found[0]
        runners = [Tried(p.strategy, Status.SOLVED, f"runner-up: success probability "
                         f"{p.data['robust']['p_success']:.4f} < "
                         f"{best.data['robust']['p_success']:.4f}") for p in found[1:]]
        tried = [t for t in tried if not (t.status is Status.SOLVED and t.strategy in
                                          {p.strategy for p in found[1:]})] + runners
        return _finish(best, tried, timing)
    if found:
        return _finish(found[0], tried, timing)
    reasons = sorted({t.reason for t in tried if t.reason})
    reason = ("time limit reached" if status is Status.TIMEOUT else
              f"no feasible strategy up to {max_depth} actions") + (
        ": " + " | ".join(reasons) if reasons else "")
    return Plan(status, reason, problem.domain, problem.setting, seed, (), {}, tuple(tried),
                timing)


def enumerate_strategies(problem, *, max_depth: int = 2, limit: int = 20, seed: int = 0,
                         time_limit_s: float = 300.0, progress: bool = False) -> list[Plan]:
    """All feasible strategies up to ``max_depth`` actions, ranked (shortest first, then
    search order), each with its plan; at most ``limit``.

    >>> import lgp_force, domains.bottle
    >>> plans = lgp_force.enumerate_strategies(domains.bottle.problem("push-twist"),
    ...                                        max_depth=2)
    """
    found, tried, timing, _ = _search(problem, seed=seed, time_limit_s=time_limit_s,
                                      max_depth=max_depth, progress=progress, collect=True,
                                      limit=limit)
    return [_finish(p, tried, timing) for p in found]


__all__ = ["enumerate_strategies", "solve"]
