"""Collision-free motions of the sampling planner: OMPL RRT-Connect and straight lines.

Each motion of the plan (``planners.assembly.motion_specs``: retreat, transit / transfer, approach
of one arm, the others standing still) is planned in the moving arm's 7-D joint space:

* transit / transfer: OMPL's RRT-Connect (``ompl.geometric.RRTConnect``) between the two
  keyframe-side configurations, then OMPL's ``PathSimplifier`` (shortcutting, smoothing);
  OMPL checks every edge at ``resolution_rad`` (L2, so per joint too);
* approach / retreat: the straight TCP line (orientation held) by IK at ``line_step``
  interpolated TCP poses from the start configuration, ending exactly on the end
  configuration; each segment checked at the same resolution.

The state-validity checker applies the motion NLP's rules exactly: ``MotionValidity``
builds, for one symbolic configuration of the moving arm, the distance pairs of
``clearance.add_clearance`` with the rules ``motion.paths.solve_motions`` uses (margin
``motion.paths.MOTION_MARGIN``; touching allowed on approach / retreat), and while carrying the
payload's grasp limit surface and joint torques (``motion.paths.payload_terms``); it evaluates
them with ``nlp.PairScreen`` (coal) and one CasADi Function. Units: radians, metres.

OMPL's random stream is seeded from the planner's seed (``ompl.util.RNG.setSeed``), so a
seed gives the same plan.
"""

from __future__ import annotations

import atexit
import functools
import os
import time

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.motion.ik import solve_ik
from lgp_force.motion.paths import MOTION_MARGIN, MotionSpec, payload_terms
from lgp_force.nlp.clearance import ArmConfig, add_clearance
from lgp_force.nlp.solver import NLPWorkspace, PairScreen
from lgp_force.physics.frames import compose, const
from lgp_force.planners.sampling.bind import IK_TOL, LINE_JUMP, SamplingOptions, Stats

#: approach / retreat: the hand may touch the contact's object down to this [m] (the
#: checker's touching tolerance is -1e-3 m)
TOUCH_MARGIN = -5e-4


@functools.cache
def _ompl():
    """Import OMPL once, silence its log, and keep the nanobind reference-leak report its
    bindings print at interpreter exit out of the output (stderr is closed at exit)."""
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    ou.setLogLevel(ou.LOG_NONE)

    def _quiet_exit():
        try:
            import sys

            sys.stderr.flush()
            os.dup2(os.open(os.devnull, os.O_WRONLY), 2)
        except OSError:
            pass

    atexit.register(_quiet_exit)
    return ob, og, ou


class MotionValidity:
    """Validity of one configuration of a motion's moving arm (module docstring)."""

    def __init__(self, problem, robots, kin, spec: MotionSpec):
        rm = robots[spec.robot]
        self.rm = rm
        ws = NLPWorkspace()
        qv = ws.var("q", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3, spec.q_start)
        objects = {o: X for o, X in spec.bodies.items() if o != spec.carried}
        if spec.carried is not None:
            objects[spec.carried] = compose(kin[spec.robot].fk(rm.ee_frame)(qv),
                                            const(spec.X_TO))
        others = {r: ArmConfig(q, op, False) for r, (q, op) in spec.others.items()}
        add_clearance(ws, "m", 0, problem=problem, robots=robots, kin=kin,
                      arms={spec.robot: ArmConfig(qv, spec.opening, True), **others},
                      objects=objects, rules=spec.rules(), margin=MOTION_MARGIN,
                      touch_margin=TOUCH_MARGIN if spec.line else 0.0)
        if spec.payload is not None:
            payload_terms(ws, 0, 0, rm, kin[spec.robot], qv, spec.payload)
        self.screen = PairScreen(ws)
        self.payload = ca.Function("payload", [qv], [ca.vertcat(*ws.g)]) if ws.g else None
        self.lo, self.hi = rm.q_lower + 1e-3, rm.q_upper - 1e-3
        self.calls = 0

    def __call__(self, q: np.ndarray) -> bool:
        self.calls += 1
        if np.any(q < self.lo) or np.any(q > self.hi):
            return False
        if self.payload is not None and float(np.min(np.array(self.payload(q)))) < 0.0:
            return False
        return not len(self.screen.violated_indices(q, tol=0.0))

    def segment(self, a: np.ndarray, b: np.ndarray, step: float) -> bool:
        """Every configuration on the straight segment a -> b, ``step`` [rad] apart (the
        end b included, a not)."""
        n = max(1, int(np.ceil(np.linalg.norm(b - a) / step)))
        return all(self(a + (i / n) * (b - a)) for i in range(1, n + 1))


def _tcp(rm, q) -> pin.SE3:
    data = rm.model.createData()
    pin.framesForwardKinematics(rm.model, data, np.asarray(q, float))
    return data.oMf[rm.frame_id(rm.ee_frame)]


def line_path(valid: MotionValidity, spec: MotionSpec, opts: SamplingOptions, stats: Stats):
    """Straight TCP line q_start -> q_end (orientation of the end), or None."""
    rm = valid.rm
    Xa, Xb = _tcp(rm, spec.q_start), _tcp(rm, spec.q_end)
    d = Xb.translation - Xa.translation
    n = max(2, int(np.ceil(np.linalg.norm(d) / opts.line_step)))
    path = [spec.q_start.copy()]
    q = spec.q_start.copy()
    for i in range(1, n):
        stats.counts["ik_calls"] += 1
        qi, err = solve_ik(rm, pin.SE3(Xb.rotation, Xa.translation + (i / n) * d), q)
        if err >= IK_TOL or np.max(np.abs(qi - q)) > LINE_JUMP:
            return None
        path.append(qi)
        q = qi
    if np.max(np.abs(spec.q_end - q)) > LINE_JUMP:
        return None
    path.append(spec.q_end.copy())
    path = np.array(path)
    ends_ok = all(valid(p) for p in path[1:-1])  # the ends are keyframe-NLP poses
    if not ends_ok:
        return None
    for a, b in zip(path[:-1], path[1:], strict=True):
        n_sub = max(1, int(np.ceil(np.linalg.norm(b - a) / opts.resolution_rad)))
        inner = [a + (i / n_sub) * (b - a) for i in range(1, n_sub)]
        if not all(valid(p) for p in inner):
            return None
    return path


def rrt_path(valid: MotionValidity, spec: MotionSpec, opts: SamplingOptions, seed: int,
             deadline: float):
    """OMPL RRT-Connect + path simplification from q_start to q_end, or None."""
    ob, og, ou = _ompl()
    rm = valid.rm
    if valid.segment(spec.q_start, spec.q_end, opts.resolution_rad):
        return np.array([spec.q_start, spec.q_end])  # the straight joint segment is free
    ou.RNG.setSeed(int(seed) % (2 ** 31 - 1) + 1)
    space = ob.RealVectorStateSpace(rm.nq)
    bounds = ob.RealVectorBounds(rm.nq)
    for j in range(rm.nq):
        bounds.setLow(j, float(valid.lo[j]))
        bounds.setHigh(j, float(valid.hi[j]))
    space.setBounds(bounds)
    si = ob.SpaceInformation(space)
    buf = np.zeros(rm.nq)

    def check(s) -> bool:
        for j in range(rm.nq):
            buf[j] = s[j]
        return valid(buf)

    si.setStateValidityChecker(check)
    si.setStateValidityCheckingResolution(opts.resolution_rad / space.getMaximumExtent())
    si.setup()
    start, goal = space.allocState(), space.allocState()
    for j in range(rm.nq):
        start[j] = float(spec.q_start[j])
        goal[j] = float(spec.q_end[j])
    pdef = ob.ProblemDefinition(si)
    pdef.setStartAndGoalStates(start, goal)
    planner = og.RRTConnect(si)
    planner.setRange(opts.rrt_range)
    planner.setProblemDefinition(pdef)
    planner.setup()
    budget = min(opts.rrt_time_s, deadline - time.perf_counter())
    if budget <= 0:
        return None
    status = planner.solve(budget)
    if not pdef.hasExactSolution() or "Exact" not in str(status):
        return None
    path = pdef.getSolutionPath()
    # OMPL's shortcutting (deterministic for the seed, unlike the time-bounded
    # simplify()); no B-spline smoothing here: the executed trajectory is timed and
    # smoothed from these waypoints like the LGP planner's (lgp_force/motion/trajectory.py)
    simplifier = og.PathSimplifier(si)
    for _ in range(opts.simplify_rounds):
        if not simplifier.reduceVertices(path) or time.perf_counter() > deadline:
            break
    out = np.array([[path.getState(i)[j] for j in range(rm.nq)]
                    for i in range(path.getStateCount())])
    out[0], out[-1] = spec.q_start, spec.q_end
    return out


def plan_motions(problem, robots, kin, specs: list[MotionSpec], opts: SamplingOptions,
                 stats: Stats, *, seed: int, deadline: float):
    """Paths (n_i x 7 waypoints) of every motion, or (None, reason)."""
    paths = []
    for i, spec in enumerate(specs):
        t0 = time.perf_counter()
        valid = MotionValidity(problem, robots, kin, spec)
        t0 = stats.timed("motion_setup", t0)
        if spec.line:
            path = line_path(valid, spec, opts, stats)
            stats.timed("motion_lines", t0)
        else:
            path = rrt_path(valid, spec, opts, seed * 1000 + i, deadline)
            stats.timed("motion_rrt", t0)
        stats.counts["validity_checks"] += valid.calls
        if path is None:
            return None, f"no {spec.phase} motion for {spec.robot} after action " \
                         f"{spec.after_action}"
        paths.append(path)
    return paths, ""
