"""Motion NLP: waypoints of every motion of a plan, collision-free along every segment.

The planner splits the time between two keyframes into motions of one arm each (the others
stand still): ``retreat`` (from a contact just broken, a straight TCP line back to the
retreat pose of the keyframe NLP), ``transit`` / ``transfer`` (empty-handed / carrying), and
``approach`` (a straight TCP line from the approach pose onto the contact). Variables: the
interior waypoints of every motion; the ends are keyframe-NLP configurations.

Constraints, per interior waypoint AND per segment midpoint (``clearance.add_clearance``,
the same rules as the keyframe NLP, margin ``MOTION_MARGIN``): every link against every
body, the other arms and their own links; a carried object against the scene. Approach and
retreat waypoints: the TCP on the segment's straight line (at its fraction of the length)
with the end's orientation; only there may the hand shapes touch the contact's object and a
carried object its support. Carrying: the payload's grasp limit surface and the joint
torques at every waypoint. Steps: each segment moves every joint by at most ``MAX_STEP``.

Continuity between waypoints (why this is enough): the NLP keeps ``MOTION_MARGIN`` at the
waypoints and at each segment's midpoint, so the polyline's shapes are checked every half
step (<= 0.1 rad). The plan is executed as timed B-spline trajectories whose control
polygons are these polylines (``motion.trajectory``, scheduled by ``motion.schedule``);
the planner runs the independent checker (``lgp_force.check.plan_check``) densely along
those executed trajectories (<= 0.02 rad); where a sample is in collision, the trajectory
is repaired first (``motion.schedule.execute_and_check``: the corners next to it hug the
polyline closer), and a motion that repair cannot fix gets its segments halved and is
solved again (``solve_motions(..., split=...)``): a dense check with repair. Cost: the sum of
squared joint steps (smoothness, path length). All motions of a plan are ONE NLP with ONE
batched distance Callback; pairs farther than ``ACTIVE_DISTANCE`` at the warm start join
only if the solution brings them close (``PairScreen``). A motion whose warm start (the
straight joint line; on approach / retreat, IK waypoints on the TCP line) already satisfies
every one of its terms is settled and stays out of the NLP (``_numeric_check``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.motion.ik import solve_ik
from lgp_force.nlp.buffered import BufferedFunction
from lgp_force.nlp.clearance import ArmConfig, ClearanceRules, add_clearance
from lgp_force.nlp.kinematics import GRAVITY_W
from lgp_force.nlp.solver import (
    NLPWorkspace,
    PairScreen,
    SolveOptions,
    compile_nlp,
)
from lgp_force.physics import mechanics as mech
from lgp_force.physics.frames import compose, const, in_frame, move_wrench

MOTION_MARGIN = 0.005  # [m]
#: largest joint step of one segment [rad]; with midpoint checks: shapes checked every 0.1
MAX_STEP = 0.2
#: segments of an approach / retreat line
LINE_SEGMENTS = 3
#: pairs farther apart than this at the warm start are left out of the first solve [m]
ACTIVE_DISTANCE = 0.06


@dataclass(frozen=True)
class Payload:
    """A carried object's load on the grasp: mass [kg], centre of mass in the TCP frame,
    grip force per pad [N] and the grasp model's numbers (DESIGN 3(a))."""

    obj: str
    mass: float
    com_T: tuple[float, float, float]
    grip_N: float
    mu: float
    pad_radius: float
    c: float
    round_axis: str
    round_radius: float
    #: the motion NLP holds the grasp with this share of ``mu`` to spare (the dense check
    #: between its waypoints uses ``mu`` itself); 0 for nominal plans
    margin: float = 0.0

    def to_json(self) -> dict:
        return {"object": self.obj, "mass": self.mass, "com_T": list(self.com_T),
                "grip_N": self.grip_N, "mu": self.mu, "pad_radius": self.pad_radius,
                "c": self.c, "round_axis": self.round_axis, "round_radius": self.round_radius}


@dataclass(frozen=True)
class MotionSpec:
    robot: str
    after_action: int  # index of the keyframe the motion starts from (-1: initial)
    phase: str  # transit | transfer | approach | retreat
    q_start: np.ndarray
    q_end: np.ndarray
    others: dict  # robot -> (q, opening), static during the motion
    bodies: dict  # object -> pin.SE3 (static during the motion, the carried one at start)
    opening: float
    closed_vises: frozenset
    carried: str | None = None  # object riding on the hand
    X_TO: pin.SE3 | None = None
    touch: str | None = None  # approach / retreat: object the hand shapes may touch
    resting: frozenset = frozenset()  # (object, world body) pairs that may touch
    touching: frozenset = frozenset()  # frozenset({obj, obj}) pairs that may touch
    exempt_parts: frozenset = frozenset()
    held: dict = field(default_factory=dict)  # object -> the other arm holding it
    payload: Payload | None = None

    @property
    def line(self) -> bool:
        return self.phase in ("approach", "retreat")

    def rules(self) -> ClearanceRules:
        """The clearance rules along this motion: the carried object and the objects other
        arms hold ride with their hands; the hands may touch what they carry, hold or
        approach."""
        return ClearanceRules(
            carried={**({self.carried: self.robot} if self.carried else {}), **self.held},
            touch=frozenset({(self.robot, self.touch)} if self.touch else set()) | frozenset(
                (r, o) for o, r in self.held.items()) | frozenset(
                {(self.robot, self.carried)} if self.carried else set()),
            resting=self.resting, exempt_parts=self.exempt_parts,
            touching_objects=self.touching, closed_vises=self.closed_vises)


@dataclass(frozen=True)
class MotionResult:
    ok: bool
    paths: list[np.ndarray]  # per motion: (n_waypoints, nq)
    min_distance: float
    iterations: int
    build_s: float
    solve_s: float
    reason: str = ""
    failing: frozenset = frozenset()  # indices of the motions with a violated term


MOTION_OPTIONS = SolveOptions(max_iter=300)
TIME_LIMIT_REASON = "time limit reached while building the motions"


def segment_count(spec: MotionSpec, split: int = 0) -> int:
    """Segments of a motion: enough for ``MAX_STEP`` on the straight joint line (plus
    margin for detours), at least 3 (``LINE_SEGMENTS`` on an approach / retreat line);
    ``split`` doubles it that many times (repair). A line gets as many as its joint span
    needs too (measured on the nut's spanner pick: 3 segments of a line stepped 0.24 rad,
    so the settled check failed on the step bound and the motion NLP was built)."""
    span = float(np.max(np.abs(spec.q_end - spec.q_start)))
    n = max(LINE_SEGMENTS if spec.line else 3, int(np.ceil(1.25 * span / MAX_STEP)))
    return n * 2 ** split


def _payload_function(rm, kin, pl: Payload) -> ca.Function:
    """``Function('payload', [q], [ellipsoid, tau_upper, tau_lower, tilt])``: the grasp
    limit surface and the joint torque margins of the carried payload ``pl`` at
    configuration q (DESIGN 3(a) and 3(d)). Built once per arm and payload
    (``Kinematics.function``): a motion's numeric check evaluates it at every waypoint with
    one call. Along a motion the pads' pressure alone holds the payload's tilting torque
    (``grasp_margins`` without a tilt split: sufficient, and no variables per waypoint)."""

    def build(q):
        X_WT = kin.fk(rm.ee_frame)(q)
        p_com = X_WT[0] + X_WT[1] @ ca.DM(pl.com_T)
        w_W = move_wrench(ca.vertcat(ca.DM(pl.mass * -GRAVITY_W), ca.DM.zeros(3)), p_com,
                          X_WT[0])
        mu = pl.mu * (1.0 - pl.margin)
        m = mech.grasp_margins(in_frame(w_W, X_WT), pl.grip_N, mu=mu, r=pl.pad_radius,
                               c=pl.c, round_axis=pl.round_axis,
                               part_radius=pl.round_radius)
        tq = mech.joint_torque_margins(kin.gravity(q), kin.jacobian(rm.ee_frame)(q), w_W,
                                       ca.DM(rm.tau_max))
        return ca.Function("payload", [q], [m["ellipsoid"], tq["tau_upper"], tq["tau_lower"],
                                            m["tilt"]],
                           ["q"], ["ellipsoid", "tau_upper", "tau_lower", "tilt"])

    return kin.function(("payload", rm.ee_frame, pl), build)


def payload_terms(ws, m_i, t, rm, kin, qv, pl: Payload):
    """Grasp limit surface and joint torques of the carried payload at one waypoint."""
    ellipsoid, upper, lower, tilt = _payload_function(rm, kin, pl)(qv)
    mu = pl.mu * (1.0 - pl.margin)
    ws.ineq(f"m{m_i}/t{t}/payload_ellipsoid", ellipsoid, m_i, scale=(2 * mu * pl.grip_N) ** 2)
    ws.ineq(f"m{m_i}/t{t}/payload_tilt", tilt, m_i, scale=(2 * pl.pad_radius * pl.grip_N) ** 2)
    ws.ineq(f"m{m_i}/t{t}/torque_upper", upper, m_i, scale=ca.DM(rm.tau_max))
    ws.ineq(f"m{m_i}/t{t}/torque_lower", lower, m_i, scale=ca.DM(rm.tau_max))


def _line_residuals(p, R, t: int, n: int, X_a: pin.SE3, X_b: pin.SE3) -> tuple:
    """The TCP ``(p, R)`` (SX or numbers) against fraction t/n of the straight line
    X_a -> X_b with the orientation of X_b: the position residual and the skew part of
    ``R^T R_b`` (three entries), both zero on the line."""
    s = t / n
    E = R.T @ ca.DM(X_b.rotation) if isinstance(R, ca.SX) else R.T @ X_b.rotation
    return (p - ca.DM((1 - s) * X_a.translation + s * X_b.translation) if isinstance(
        p, ca.SX) else p - ((1 - s) * X_a.translation + s * X_b.translation),
        [E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]])


def _line_terms(ws, m_i, t, n, rm, kin, qv, X_a: pin.SE3, X_b: pin.SE3):
    """TCP at fraction t/n of the straight line X_a -> X_b, orientation of X_b."""
    dp, skew = _line_residuals(*kin.fk(rm.ee_frame)(qv), t, n, X_a, X_b)
    ws.eq(f"m{m_i}/t{t}/line", dp, m_i)
    ws.eq(f"m{m_i}/t{t}/orientation", ca.vertcat(*skew), m_i)


def _tcp(rm, q) -> pin.SE3:
    data = rm.model.createData()
    pin.framesForwardKinematics(rm.model, data, np.asarray(q, float))
    return data.oMf[rm.frame_id(rm.ee_frame)]


@dataclass(frozen=True)
class _Span:
    """One motion in a workspace: ``[start, stop)`` of its variables; its terms and
    distance pairs carry its index as their keyframe."""

    x: tuple[int, int]


def _straight_start(rm, spec: MotionSpec, n: int) -> list[np.ndarray]:
    """A motion's warm start: the straight joint line at ``n`` segments; on an approach /
    retreat, each waypoint by IK on the TCP line (from the joint interpolation, to 1e-10)."""
    X_a, X_b = _tcp(rm, spec.q_start), _tcp(rm, spec.q_end)
    out = []
    for t in range(1, n):
        s = t / n
        q0 = (1 - s) * spec.q_start + s * spec.q_end
        if spec.line:
            q_ik, err = solve_ik(rm, pin.SE3(X_b.rotation, (1 - s) * X_a.translation +
                                             s * X_b.translation), q0, tol=1e-12, iters=50)
            q0 = q_ik if err < 1e-10 else q0
        out.append(q0)
    return out


def _place(ws, tag, m_i, problem, robots, kin, spec: MotionSpec, qv) -> None:
    """The clearance of motion ``spec`` with its arm at ``qv`` (SX or numeric; the moving
    arm and what it carries count as moving either way), named ``tag``."""
    rm = robots[spec.robot]
    objects = {o: X for o, X in spec.bodies.items() if o != spec.carried}
    if spec.carried is not None:
        objects[spec.carried] = compose(kin[spec.robot].fk(rm.ee_frame)(qv), const(spec.X_TO))
    others = {r: ArmConfig(q, op, False) for r, (q, op) in spec.others.items()}
    add_clearance(ws, tag, m_i, problem=problem, robots=robots, kin=kin,
                  arms={spec.robot: ArmConfig(qv, spec.opening, True), **others},
                  objects=objects, rules=spec.rules(), margin=MOTION_MARGIN,
                  moving_objects=frozenset({spec.carried} if spec.carried else ()))


def _build_motions(problem, robots, kin, specs: list[MotionSpec], split: dict,
                   deadline: float, *, only=None, starts: dict | None = None
                   ) -> tuple[NLPWorkspace, dict[int, _Span]] | None:
    """The terms of the motions ``only`` (default: all; tags and keyframe fields: the
    motion index) in a new workspace, and each one's span in it; None when ``deadline``
    passes. ``starts``: motion index -> its interior waypoints (their count sets its
    segments), instead of ``_straight_start``."""
    ws = NLPWorkspace()
    spans = {}
    for m_i in (range(len(specs)) if only is None else only):
        spec = specs[m_i]
        if time.perf_counter() > deadline:
            return None
        x0_ = len(ws.x)
        rm = robots[spec.robot]
        inner = (starts or {}).get(m_i)
        if inner is None:
            inner = _straight_start(rm, spec, segment_count(spec, split.get(m_i, 0)))
        n = len(inner) + 1
        X_a, X_b = _tcp(rm, spec.q_start), _tcp(rm, spec.q_end)
        qs = [ws.var(f"q_m{m_i}_t{t}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3, q0)
              for t, q0 in enumerate(inner, start=1)]
        path = [ca.DM(spec.q_start), *qs, ca.DM(spec.q_end)]
        for t, qv in enumerate(qs, start=1):
            if time.perf_counter() > deadline:
                return None
            _place(ws, f"m{m_i}/t{t}", m_i, problem, robots, kin, spec, qv)
            if spec.line:
                _line_terms(ws, m_i, t, n, rm, kin[spec.robot], qv, X_a, X_b)
            if spec.payload is not None:
                payload_terms(ws, m_i, t, rm, kin[spec.robot], qv, spec.payload)
        for t in range(n):
            _place(ws, f"m{m_i}/t{t}h", m_i, problem, robots, kin, spec,
                   0.5 * (path[t] + path[t + 1]))
            step = path[t + 1] - path[t]
            ws.ineq(f"m{m_i}/s{t}/step", ca.vertcat(MAX_STEP - step, MAX_STEP + step), m_i,
                    scale=MAX_STEP)
            ws.add_cost(f"m{m_i}/smooth_{t}", step, 1.0)
        spans[m_i] = _Span((x0_, len(ws.x)))
    return ws, spans


#: heights [m] a transit / transfer is lifted by (``_lifted``) when its straight joint
#: line is not settled, tried in order; then the detour through the arm's home
#: configuration. Measured on the two-arm nut (8 seeds): the right arm's transfer of the
#: spanner passed through the left arm on its straight line and both lower lifts in 2
#: seeds, which then built the motion NLP (0.4-0.9 s); lifted 0.25 m or through home every
#: one settled
LIFTS = (0.08, 0.15, 0.25)


def _lifted_corners(rm, spec: MotionSpec, lift: float) -> np.ndarray | None:
    """The corners of a lifted path: the start, its TCP pose ``lift`` higher (world z, same
    orientation, by IK from the start), the end's lifted pose, the end; None when an IK
    misses (1e-6)."""
    up = np.array([0.0, 0.0, lift])
    corners = [spec.q_start]
    for q in (spec.q_start, spec.q_end):
        X = _tcp(rm, q)
        q_up, err = solve_ik(rm, pin.SE3(X.rotation, X.translation + up), q)
        if err > 1e-6:
            return None
        corners.append(q_up)
    corners.append(spec.q_end)
    return np.array(corners)


def _maxnorm_segments(Q: np.ndarray) -> np.ndarray:
    """The max-norm length of each segment of the polyline ``Q`` (rows: corners) [rad]."""
    return np.max(np.abs(np.diff(Q, axis=0)), axis=1)


def _on_polyline(Q: np.ndarray, n: int) -> list[np.ndarray]:
    """The ``n - 1`` interior waypoints at equal spacing of the polyline ``Q``'s max-norm
    arc length: no step exceeds the total over n (triangle inequality at the corners)."""
    seg = _maxnorm_segments(Q)
    arc = np.concatenate([[0.0], np.cumsum(seg)])
    total = float(arc[-1])
    out = []
    for t in range(1, n):
        a = total * t / n
        i = min(int(np.searchsorted(arc, a, side="right")) - 1, len(seg) - 1)
        f = 0.0 if seg[i] == 0.0 else (a - arc[i]) / seg[i]
        out.append((1.0 - f) * Q[i] + f * Q[i + 1])
    return out


def _lifted(problem, robots, kin, specs: list[MotionSpec], m: int, deadline,
            memo: dict | None = None) -> tuple[np.ndarray, float] | None:
    """A settled lifted path for motion ``m`` (its straight joint line is not settled),
    with its least clearance beyond the margin; None if no lift of ``LIFTS`` and not the
    detour through the arm's home configuration settles it. Each is straight joint lines,
    checked numerically with the motion's own terms (``_numeric_check``) at enough
    segments for ``MAX_STEP``."""
    spec = specs[m]
    rm = robots[spec.robot]
    for lift in (*LIFTS, None):
        if time.perf_counter() > deadline:
            return None
        Q = _lifted_corners(rm, spec, lift) if lift is not None else np.array(
            [spec.q_start, rm.q_home, spec.q_end])
        if Q is None:
            continue
        total = float(np.sum(_maxnorm_segments(Q)))
        n = max(segment_count(spec), int(np.ceil(total / (MAX_STEP * 0.98))))
        inner = _on_polyline(Q, n)
        d = _numeric_check(problem, robots, kin, spec, inner, memo)
        if d is not None:
            return np.vstack([spec.q_start, *inner, spec.q_end]), d
    return None


def _numeric_check(problem, robots, kin, spec: MotionSpec, inner: list,
                   memo: dict | None = None) -> float | None:
    """Whether the motion through the interior waypoints ``inner`` satisfies every term
    its NLP (``_build_motions``) would have there, with numbers: at each waypoint the
    joint bounds (1e-3 inside), the TCP on its line with the end's orientation (approach /
    retreat, to 1e-9) and the payload's grasp limit surface and torques; every step within
    ``MAX_STEP``; every distance pair of the motion's clearance at each waypoint and each
    segment's midpoint at its margin. Returns the least clearance beyond the margin over
    those points, or None when a term fails. Such a motion needs no NLP: a straight joint
    line between fixed ends minimises the sum of squared steps exactly (the NLP would only
    return it); a lifted one is a valid path, not the shortest.

    The pairs are those of one ``add_clearance`` (the moving arm and what it carries
    moving), built once per motion (``memo``: the motion's key -> its pair screen) and
    screened at every point at once (``PairScreen.least_clearance_poses``) with the
    sources' poses from the arm's symbolic forward kinematics, evaluated into numpy
    buffers (``BufferedFunction``): no workspace or DM per point."""
    rm = robots[spec.robot]
    path = np.vstack([spec.q_start, *inner, spec.q_end])
    n = len(path) - 1
    step = np.diff(path, axis=0)
    if np.any(MAX_STEP - step < 0.0) or np.any(MAX_STEP + step < 0.0):
        return None
    Q = path[1:-1]
    if np.any(Q - (rm.q_lower + 1e-3) < 0.0) or np.any((rm.q_upper - 1e-3) - Q < 0.0):
        return None
    screen, frames, fk = _clearance_screen(problem, robots, kin, spec, memo)
    points = np.vstack([Q, 0.5 * (path[:-1] + path[1:])])
    poses = np.empty((len(points), 12 * len(frames)))
    for i, q in enumerate(points):
        poses[i] = fk(q)[0]
    P = poses.reshape(len(points), -1, 12)
    p_T, R_T = P[:, -1, :3], P[:, -1, 3:].reshape(-1, 3, 3).transpose(0, 2, 1)
    if spec.line:
        X_a, X_b = _tcp(rm, spec.q_start), _tcp(rm, spec.q_end)
        for t in range(1, n):
            dp, skew = _line_residuals(p_T[t - 1], R_T[t - 1], t, n, X_a, X_b)
            if np.max(np.abs(dp)) > 1e-9 or np.max(np.abs(skew)) > 1e-9:
                return None
    if spec.payload is not None:
        key = ("payload_buffered", rm.ee_frame, spec.payload)
        fn = kin[spec.robot].function(key, lambda _q: BufferedFunction(
            _payload_function(rm, kin[spec.robot], spec.payload), dense=True))
        for q in Q:
            if min(float(np.min(v)) for v in fn(q)) < 0.0:
                return None
    src = poses[:, :-12]  # the capsule frames (the TCP last)
    if spec.carried is not None:  # the carried object rides on the TCP: X_WO = X_WT X_TO
        X_TO = spec.X_TO
        p_O = p_T + np.einsum("sij,j->si", R_T, X_TO.translation)
        R_O = R_T @ X_TO.rotation
        src = np.hstack([src, p_O, R_O.transpose(0, 2, 1).reshape(-1, 9)])
    least = screen.least_clearance_poses(src, ACTIVE_DISTANCE)
    return None if least < 0.0 else least


def _clearance_screen(problem, robots, kin, spec: MotionSpec, memo: dict | None):
    """The pair screen of ``spec``'s clearance (one ``add_clearance`` with the moving arm
    and what it carries as sources), its capsule frames plus the TCP, and their forward
    kinematics into numpy buffers; kept in ``memo`` under the motion's key."""
    key = id(spec)
    if memo is not None and key in memo and memo[key][0] is spec:
        return memo[key][1]
    rm = robots[spec.robot]
    ws = NLPWorkspace()
    _place(ws, "w", 0, problem, robots, kin, spec, spec.q_start)
    frames = list(dict.fromkeys(rm.capsule_mount(c, spec.opening)[0] for c in rm.capsules))
    expected = [f"w/{spec.robot}/{f}" for f in frames] + (
        [f"w/{spec.carried}"] if spec.carried is not None else [])
    if list(ws.source_exprs) != expected:
        raise AssertionError(f"motion clearance sources {list(ws.source_exprs)} are not "
                             f"{expected}")
    tup = tuple(frames) + (rm.ee_frame,)
    k = kin[spec.robot]
    fk = k.function(("frames_buffered", tup),
                    lambda _q: BufferedFunction(k.frames_fk(tup), dense=True))
    out = (PairScreen(ws, pose_fn=lambda x: x), tup, fk)
    if memo is not None:
        memo[key] = (spec, out)
    return out


def solve_motions(problem, robots, kin, specs: list[MotionSpec], *,
                  split: dict[int, int] | None = None,
                  options: SolveOptions = MOTION_OPTIONS,
                  deadline: float = np.inf) -> MotionResult:
    """Solve every motion of a plan in one NLP (see the module docstring). ``split``: motion
    index -> how many times its segments were doubled by repair. Building stops when
    ``deadline`` (``time.perf_counter()`` seconds) passes; IPOPT gets ``options``'s
    ``max_wall_time``.

    A motion whose straight joint line already satisfies all its terms (``_numeric_check``)
    stays
    out of the NLP, unless the dense check has split it (a collision between its check
    points: the NLP must move it). Measured on the nut's one-arm plans: 3 or 4 of the 4
    transits were settled, a third to two thirds of the waypoints."""
    t0 = time.perf_counter()
    if not specs:
        return MotionResult(True, [], np.inf, 0, 0.0, 0.0)
    split = split or {}
    timeout = MotionResult(False, [], np.inf, 0, 0.0, 0.0, TIME_LIMIT_REASON)
    settled = _settle(problem, robots, kin, specs, split, deadline)
    if settled is None:
        return replace(timeout, build_s=time.perf_counter() - t0)
    starts, fixed_paths, d_settled = settled
    rest = [m for m in range(len(specs)) if m not in fixed_paths]
    if not rest:
        return MotionResult(True, [fixed_paths[m] for m in range(len(specs))], d_settled, 0,
                            time.perf_counter() - t0, 0.0)
    built = _build_motions(problem, robots, kin, specs, split, deadline, only=rest,
                           starts={m: list(starts[m]) for m in rest})
    if built is None or time.perf_counter() > deadline:
        return replace(timeout, build_s=time.perf_counter() - t0)
    ws, spans = built
    screen = PairScreen(ws)
    any_pairs = bool(ws.pairs)
    ws.pairs = screen.near(np.concatenate(ws.x0), ACTIVE_DISTANCE)
    # the solver's construction cannot be interrupted: measured, it takes up to three times
    # as long as building the terms did; do not begin one that would end past the deadline
    if deadline - time.perf_counter() < 4.0 * (time.perf_counter() - t0):
        return replace(timeout, build_s=time.perf_counter() - t0)
    nlp = compile_nlp(ws, options=options)
    t1 = time.perf_counter()
    if t1 > deadline:
        return replace(timeout, build_s=t1 - t0)
    nlp, x, stats, iters = _solve_screened(nlp, ws, screen, options, deadline)
    t2 = time.perf_counter()
    parts = nlp.split(x)
    paths = []
    for m_i, spec in enumerate(specs):
        if m_i in fixed_paths:
            paths.append(fixed_paths[m_i])
            continue
        n_inner = spans[m_i].x[1] - spans[m_i].x[0]
        inner = [parts[f"q_m{m_i}_t{t}"] for t in range(1, n_inner + 1)]
        paths.append(np.vstack([spec.q_start, *inner, spec.q_end]))
    ok, reason, failing = _verdict(nlp, screen, x, stats)
    d_min = screen.least_clearance(x, ACTIVE_DISTANCE) if any_pairs else np.inf
    return MotionResult(ok, paths, min(d_min, d_settled), iters, t1 - t0, t2 - t1, reason,
                        failing)


def _settle(problem, robots, kin, specs: list[MotionSpec], split: dict[int, int],
            deadline: float) -> tuple[dict, dict, float] | None:
    """The motions settled without an NLP: every warm start (the straight joint line)
    checked numerically, then an unsettled transit / transfer tried lifted (measured on
    the vise cutting plans: the hand, or what it carries, swept through the object it had
    just released or lifted out of the vise). A motion the dense check split must move.

    Returns ``(warm starts {m: inner waypoints}, settled paths {m: (n, nq)}, the settled
    motions' least clearance beyond the margin)``, or None past ``deadline``."""
    starts, fixed_paths = {}, {}
    memo: dict = {}  # motion -> its clearance screen (``_numeric_check``)
    d_settled = np.inf
    for m, spec in enumerate(specs):
        if time.perf_counter() > deadline:
            return None
        starts[m] = _straight_start(robots[spec.robot], spec,
                                    segment_count(spec, split.get(m, 0)))
        d = None if split.get(m, 0) else _numeric_check(problem, robots, kin, spec,
                                                         starts[m], memo)
        if d is not None:
            fixed_paths[m] = np.vstack([spec.q_start, *starts[m], spec.q_end])
            d_settled = min(d_settled, d)
    for m, spec in enumerate(specs):
        if m not in fixed_paths and not spec.line and not split.get(m, 0):
            got = _lifted(problem, robots, kin, specs, m, deadline, memo)
            if got is not None:
                fixed_paths[m], d_m = got
                d_settled = min(d_settled, d_m)
    return starts, fixed_paths, d_settled


def _solve_screened(nlp, ws, screen: PairScreen, options: SolveOptions, deadline: float):
    """Solve with the pairs near the warm start; pairs that were far at the warm start
    and came close are added (every pair near the solution) and the NLP re-solved from
    there, at most twice. Returns ``(nlp, x, stats, total IPOPT iterations)``."""
    x, stats = nlp.solve(nlp.x0, np.zeros(0), deadline=deadline)
    iters = int(stats.get("iter_count", 0))
    for _ in range(2):
        if not screen.violated(x) or time.perf_counter() > deadline:
            break
        active = {(a, b) for a, b, _, _ in ws.pairs}
        extra = [p for p in screen.near(x, ACTIVE_DISTANCE) if (p[0], p[1]) not in active]
        if not extra:
            break
        ws.pairs = ws.pairs + extra
        nlp = compile_nlp(ws, options=options)
        x, stats = nlp.solve(x, np.zeros(0), deadline=deadline)
        iters += int(stats.get("iter_count", 0))
    return nlp, x, stats, iters


def _verdict(nlp, screen: PairScreen, x: np.ndarray, stats: dict
             ) -> tuple[bool, str, frozenset]:
    """Whether the motions' solution holds (finite, in bounds, every term within 1e-5,
    no screened pair violated), the reason when not, and the keyframes of failing terms."""
    margins = nlp.term_margins(x, np.zeros(0))
    worst = min(((float(np.min(m)), t.name) for t, m in margins), default=(np.inf, ""))
    failing = frozenset(t.keyframe for t, m in margins if float(np.min(m)) < -1e-5)
    bad = screen.violated(x)
    failing = failing | frozenset(k for _, _, _, k in bad)
    ok = bool(np.all(np.isfinite(x))) and nlp.bound_violation(x) < 1e-6 and \
        worst[0] >= -1e-5 and not bad
    reason = "" if ok else (f"worst motion term {worst[1]} ({worst[0]:+.3g})" if
                            worst[0] < -1e-5 else f"{len(bad)} collision pairs violated, "
                            f"e.g. {bad[0][0]}|{bad[0][1]}" if bad else stats["return_status"])
    return ok, reason, failing
