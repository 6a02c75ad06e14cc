"""Motion NLP: waypoints per moving arm between consecutive keyframes (DESIGN section 5).

For action k, every arm whose configuration changes between keyframes k-1 and k moves:
first the idle arms that step out of the way, then the acting arm, each while the others
stay where they are (the home configuration before the first action). Variables:
``n_waypoints - 2`` interior waypoints per motion (the ends are the keyframe solution).
Cost: the sum of squared joint steps (smoothness, path length). Constraints at every
interior waypoint: joint limits (bounds) and coal distances >= ``margin`` against the
table and vise, the other arm, resting objects, between the arm's own links (the link
pairs the Panda SRDF leaves enabled), and for a carried object against the table and
vise. The hand may touch the object it grasps or releases at either end of the motion
(declared contact). Warm start: linear interpolation of the keyframes. All motions of a
plan are ONE NLP with ONE batched distance Callback; pairs farther than
``ACTIVE_DISTANCE`` at the warm start join only if the first solution brings them close.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.collision import CollisionObject, symbolic_pose_vector
from lgp_force.frames import compose, const
from lgp_force.nlp import NLPWorkspace, SolveOptions, compile_nlp
from lgp_force.robot import self_collision_link_pairs
from lgp_force.translate import BASE_LINKS, HAND_LINKS

MOTION_MARGIN = 0.005  # [m]


@dataclass(frozen=True)
class MotionSpec:
    robot: str
    after_action: int  # index of the keyframe the motion starts from (-1: initial)
    q_start: np.ndarray
    q_end: np.ndarray
    others: dict  # robot -> q (static during the motion)
    bodies: dict  # object -> pin.SE3 (static during the motion)
    carried: str | None  # object moving with the hand
    X_TO: pin.SE3 | None
    touch: tuple[str, ...]  # objects the hand may touch (grasped/released at an end)


@dataclass(frozen=True)
class MotionResult:
    ok: bool
    paths: list[np.ndarray]  # per motion: (n_waypoints, nq)
    min_distance: float
    iterations: int
    build_s: float
    solve_s: float


MOTION_OPTIONS = SolveOptions(max_iter=300)
#: pairs farther apart than this at the warm start are left out of the first solve [m]
ACTIVE_DISTANCE = 0.15


class _AllPairs:
    """Plain coal distances of every candidate pair of a motion workspace as a function of
    the decision vector (one DistanceModel and one pose Function, built once)."""

    def __init__(self, ws: NLPWorkspace, pairs):
        from lgp_force.collision import DistanceModel

        sources = list(ws.source_exprs)
        self.pairs = list(pairs)
        self.margins = np.array([m for _, _, m, _ in self.pairs])
        self.model = DistanceModel(list(ws.geometries.values()),
                                   [(a, b) for a, b, _, _ in self.pairs], sources)
        xs = ca.vertcat(*ws.x)
        self.pose = ca.Function("poses", [xs], [ca.vertcat(*[ws.source_exprs[s]
                                                            for s in sources])])

    def distances(self, x) -> np.ndarray:
        return self.model.distances(np.array(self.pose(x)).ravel())

    def near(self, x, cutoff):
        d = self.distances(x)
        return [pr for pr, di in zip(self.pairs, d, strict=True) if di < cutoff]

    def hold(self, x) -> bool:
        return bool(np.all(self.distances(x) - self.margins >= -1e-5))


def solve_motions(problem, robots, kin, specs: list[MotionSpec], *, n_waypoints: int = 8,
                  options: SolveOptions = MOTION_OPTIONS) -> MotionResult:
    import time

    t0 = time.perf_counter()
    if not specs:
        return MotionResult(True, [], np.inf, 0, 0.0, 0.0)
    ws = NLPWorkspace()
    scene = problem.scene
    world = []
    for part in scene.collision_parts():
        obj = CollisionObject(f"world/{part.name}", part.shape, None, part.X_OP)
        ws.add_geometry(obj, None)
        world.append(obj.name)
    waypoints = []
    for m_i, spec in enumerate(specs):
        rm = robots[spec.robot]
        # static geometry of this motion: other arms, resting objects
        static = []
        for other, q_o in spec.others.items():
            data = robots[other].model.createData()
            pin.framesForwardKinematics(robots[other].model, data, q_o)
            for c in robots[other].capsules:
                if c.frame in BASE_LINKS:
                    continue
                X = data.oMf[robots[other].frame_id(c.frame)] * c.X_FC
                obj = CollisionObject(f"m{m_i}/{c.name}", c.coal_geometry(), None, X)
                ws.add_geometry(obj, None)
                static.append((obj.name, None))
        for oname, X_WO in spec.bodies.items():
            if oname == spec.carried:
                continue
            for part in scene.movable(oname).parts:
                obj = CollisionObject(f"m{m_i}/{part.name}", part.shape, None, X_WO * part.X_OP)
                ws.add_geometry(obj, None)
                static.append((obj.name, oname))
        qs = []
        for t in range(1, n_waypoints - 1):
            s = t / (n_waypoints - 1)
            q0 = (1 - s) * spec.q_start + s * spec.q_end
            qv = ws.var(f"q_m{m_i}_t{t}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3, q0)
            qs.append(qv)
            for c in rm.capsules:
                if c.frame in BASE_LINKS:
                    continue
                src = f"m{m_i}/t{t}/{spec.robot}/{c.frame}"
                p, R = kin[spec.robot].fk(c.frame)(qv)
                obj = CollisionObject(f"m{m_i}/t{t}/{c.name}", c.coal_geometry(), src, c.X_FC)
                ws.add_geometry(obj, symbolic_pose_vector(p, R))
                for w in world:
                    ws.distance(obj.name, w, MOTION_MARGIN, m_i)
                for sname, owner in static:
                    if owner is not None and owner in spec.touch and c.frame in HAND_LINKS:
                        continue
                    ws.distance(obj.name, sname, MOTION_MARGIN, m_i)
            for a, b in self_collision_link_pairs(rm, BASE_LINKS):
                ws.distance(f"m{m_i}/t{t}/{a.name}", f"m{m_i}/t{t}/{b.name}", MOTION_MARGIN, m_i)
            if spec.carried is not None:
                X_WT = kin[spec.robot].fk(rm.ee_frame)(qv)
                X_WO = compose(X_WT, const(spec.X_TO))
                src = f"m{m_i}/t{t}/{spec.carried}"
                for part in scene.movable(spec.carried).parts:
                    obj = CollisionObject(f"m{m_i}/t{t}/{part.name}", part.shape, src,
                                          part.X_OP)
                    ws.add_geometry(obj, symbolic_pose_vector(*X_WO))
                    for w in world:
                        ws.distance(obj.name, w, -0.001, m_i)
        path = [ca.DM(spec.q_start), *qs, ca.DM(spec.q_end)]
        for t in range(len(path) - 1):
            ws.add_cost(f"m{m_i}/smooth_{t}", path[t + 1] - path[t], 1.0)
        waypoints.append(qs)
    all_pairs = list(ws.pairs)
    checker = _AllPairs(ws, all_pairs)
    ws.pairs = checker.near(np.concatenate(ws.x0), ACTIVE_DISTANCE)
    nlp = compile_nlp(ws, options=options)
    t1 = time.perf_counter()
    x, stats = nlp.solve(nlp.x0, np.zeros(0))
    all_hold = checker.hold(x)
    if not all_hold:
        # a pair that was far at the warm start came close: solve again with every pair
        ws.pairs = all_pairs
        nlp = compile_nlp(ws, options=options)
        x, stats = nlp.solve(x, np.zeros(0))
        all_hold = checker.hold(x)
    t2 = time.perf_counter()
    parts = nlp.split(x)
    paths = []
    for m_i, spec in enumerate(specs):
        inner = [parts[f"q_m{m_i}_t{t}"] for t in range(1, n_waypoints - 1)]
        paths.append(np.vstack([spec.q_start, *inner, spec.q_end]))
    d = np.array(nlp.eval_d(x)).ravel() if nlp.eval_d is not None else np.array([np.inf])
    margins = np.array([m for _, _, m, _ in ws.pairs]) if ws.pairs else np.zeros(1)
    # accepted when every distance holds at the returned waypoints (also at the iteration
    # limit: a collision-free path that is not yet the smoothest is still collision-free)
    ok = bool(np.all(np.isfinite(x))) and nlp.bound_violation(x) < 1e-6 and \
        bool(np.all(d - margins >= -1e-5)) and all_hold
    d_all = checker.distances(x) if all_pairs else np.array([np.inf])
    return MotionResult(ok, paths, float(np.min(d_all)), int(stats.get("iter_count", 0)),
                        t1 - t0, t2 - t1)

