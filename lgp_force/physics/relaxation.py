"""Statics relaxation of one forceful action: can its two chains hold the task at all?

The same chains as the keyframe NLP (``chain.py``, the same walker and contact models),
built on *nominal* frames: the object at the origin on its support, the task frame where
the object has it, every grasp at the middle of its family with its offset along the part
kept as a variable (``GraspSpec.nominal_X_FT``), a weight resting on the object anywhere
in its place (position variables), the vise's jaws where they clamp. The arms'
kinematics, torque limits and collisions are dropped, and the scale ``s`` of the stage's
fixed wrench (the bottle's twist, the nut's torque) is a variable to *maximise*.

Sound pruning needs an outer bound, and a certificate:

* Fixing the free angle about the task axis (the exerter's yaw about the cap or nut) loses
  nothing when the stage is symmetric about z_F (every wrench of the stage along z_F),
  when the task has no free angle (``ForcefulTask.aligned``: a blade's edge along x_F), or
  when the exerter's model cannot see the angle (a hand patch on the face, a bar grasp:
  ``_free_angle``). Otherwise -- a top or side grasp on the task part, a tool about a
  vertical task axis -- the angle is covered by intervals (``_Turn``, ``_cover_chains``):
  the wrench the exerter sees is turned by (cos, sin) in the convex hull of the interval's
  arc, each product in its McCormick envelope, and an interval that still holds is halved
  down to ``COVER_MIN_WIDTH``; the action is pruned only when every interval is certified.
  Where a second free angle would be fixed too (a holding arm's or the vise's grasp with
  one), the action is not pruned and the reason says why (the planner prints it and keeps
  it in ``tried``).
* Where the task acts along the part (``offset_range``: a cut's position u), how far a
  continued contact moved the tool (``stroke``) and the grasps' offsets are variables; a
  stage with a variable force (or the scale) times such a position is bilinear. When
  neither the whole program nor a chain alone is conic, each bilinear monomial ``a b`` of
  a joint's wrench is replaced by a variable ``z`` within its McCormick envelope (four
  linear inequalities from the bounds of a and b, which every ``z = a b`` satisfies): an
  outer bound, so a certified infeasibility still proves the action infeasible.
* A stage with a band parameter and no fixed part (a press of at least F_min) is pruned
  when the program is certified infeasible; the reason gives the largest band value the
  chains hold (the band's lower bound dropped).
* Every term must be a second-order cone on these frames (limit surfaces multiplied out;
  the cone hull with friction components phi = N lambda is linear). Where a frame depends
  on an object-relative variable that multiplies a variable force (a hand's offset along a
  beam it holds times the support's normal force) the term is bilinear: ``conic.py``
  refuses it (``NotConicError``) and the action is not pruned -- the ``tried`` entry says so.
* A program certified infeasible at every scale (the band's least value cannot be held with
  any of the fixed part) prunes too; the reason gives how much of the fixed part the
  chains hold with the band down to 0, or the largest band value they hold.
* Clarabel returns a certified optimum or a certificate of infeasibility (``conic.py``);
  only a certified ``s < 1`` (or a certified infeasible program) prunes. The binding term
  names the joint for the readable reason.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.params import mu_param_name
from lgp_force.model.tasks import GraspKind
from lgp_force.nlp.collision import pose_to_vector
from lgp_force.nlp.kinematics import GRAVITY_W
from lgp_force.nlp.solver import POSE_PARAM, NLPWorkspace, TermKind, smooth_margins
from lgp_force.physics import chain
from lgp_force.physics.chain import Body, FixtureState, Friction
from lgp_force.physics.conic import ConicStatus, NotConicError, conic_rows, solve_conic
from lgp_force.physics.frames import Pose, const, move_wrench
from lgp_force.physics.placement import clear_place

#: largest stage scale the relaxation looks for (100 x the required wrench)
SCALE_MAX = 100.0


@dataclass(frozen=True)
class RelaxationResult:
    feasible: bool
    proven: bool  # a certified optimum (False: nothing is claimed, the action is not pruned)
    scale_max: float  # largest multiple of the stage's fixed wrench both chains hold
    required: float  # size of the stage's fixed wrench (the twist [N m])
    band_at_max: float  # the band parameter at that optimum (nan without a band)
    binding_term: str
    band: tuple[float, float] | None  # feasible band-parameter range at the required wrench
    reason: str

    @property
    def capacity(self) -> float:
        """The largest fixed wrench both chains hold (``scale_max * required``)."""
        return self.scale_max * self.required


def _clean(X: pin.SE3) -> pin.SE3:
    """Exact zeros for the round-off of nominal rotations (1e-16 entries would make
    vanishing products look like bilinear terms)."""
    R = np.where(np.abs(X.rotation) < 1e-12, 0.0, X.rotation)
    R = np.where(np.abs(np.abs(R) - 1.0) < 1e-12, np.sign(R), R)
    return pin.SE3(R, np.where(np.abs(X.translation) < 1e-12, 0.0, X.translation))


def _pose_offset(ws, name: str, X_WF: pin.SE3, spec, shift=None) -> Pose:
    """The grasp frame of ``spec`` on frame F, its offset along the part a variable;
    ``shift``: an SX vector added to F's position (F on a part that moves with variables)."""
    X_FT = _clean(spec.nominal_X_FT())
    h = ws.var(name, 1, *spec.h_range, float(np.mean(spec.h_range)))
    axis = np.array([1.0, 0.0, 0.0]) if spec.along_x else np.array([0, 0, 1.0])
    p_mid = X_FT.translation - axis * float(np.mean(spec.h_range))
    X = const(_clean(X_WF))
    p = X[0] + X[1] @ (ca.DM(p_mid) + ca.DM(axis) * h)
    if shift is not None:
        p = p + shift
    return p, X[1] @ ca.DM(X_FT.rotation)


class _Lifter:
    """McCormick lifting of the bilinear monomials of joints' wrenches (one variable per
    pair of decision variables, shared by every joint of the program). The envelopes'
    bounds are symbols (``bounds``: variable index -> its lower and upper bound), given
    values by each ``_Model``: one build serves the programs at the scale's bounds, at
    scale 1 and with the band's lower bound dropped."""

    def __init__(self):
        self.z: dict[tuple[int, int], ca.SX] = {}
        self.lifted: dict[str, tuple[object, ca.SX]] = {}  # label -> (model, lifted w)
        self.bounds: dict[int, tuple[ca.SX, ca.SX]] = {}

    def bound(self, i: int) -> tuple[ca.SX, ca.SX]:
        if i not in self.bounds:
            self.bounds[i] = (ca.SX.sym(f"lo_{i}"), ca.SX.sym(f"hi_{i}"))
        return self.bounds[i]

    def lift(self, ws: NLPWorkspace, k: int, label: str, w) -> ca.SX:
        """``w`` with every bilinear monomial ``c x_i x_j`` replaced by ``c z_ij`` (in the
        raw, unscaled variables), ``z_ij`` within the McCormick envelope of the bounds of
        x_i and x_j. ``NotConicError`` for squares, higher degrees or unbounded factors."""
        X = ca.vertcat(*ws.x)
        P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        lb, ub = np.concatenate(ws.lbx), np.concatenate(ws.ubx)
        x0 = np.concatenate(ws.x0)
        w = ca.vec(ca.SX(w))
        J = ca.jacobian(w, X)
        if not ca.depends_on(J, X):
            return w  # linear: nothing to lift
        # every row's Hessian at once: d vec(J) / dx, rows c + nw j -> H_c[j, :]
        HJ = ca.jacobian(ca.vec(J), X)
        nw, n = w.numel(), X.numel()
        if ca.depends_on(HJ, X):
            c = next(c for c in range(nw) if ca.depends_on(ca.jacobian(J[c, :], X), X))
            raise NotConicError(f"{label}: wrench row {c} is not quadratic")
        H_all = np.array(ca.Function("h", [X, P], [ca.densify(HJ)])(
            x0, np.zeros(P.numel()))).reshape(n, nw, n).transpose(1, 0, 2)
        rows = []
        for c in range(nw):
            wc = w[c]
            Hn = H_all[c]
            if np.any(np.abs(np.diag(Hn)) > 1e-12):
                raise NotConicError(f"{label}: wrench row {c} has a square of a variable")
            for i, j in zip(*np.nonzero(np.triu(np.abs(Hn) > 1e-12, 1)), strict=True):
                wc = wc - Hn[i, j] * X[i] * X[j] + Hn[i, j] * self._z(ws, k, label, i, j, lb,
                                                                       ub, x0, X)
            rows.append(wc)
        return ca.vertcat(*rows)

    def _z(self, ws, k, label, i, j, lb, ub, x0, X) -> ca.SX:
        if (i, j) in self.z:
            return self.z[(i, j)]
        if not np.all(np.isfinite([lb[i], ub[i], lb[j], ub[j]])):
            raise NotConicError(f"{label}: a bilinear factor is unbounded")
        # the rows' scale from the build's bounds (the envelope itself bounds z: the
        # McCormick hull over the box lies within the box's corner products)
        corners = [lb[i] * lb[j], lb[i] * ub[j], ub[i] * lb[j], ub[i] * ub[j]]
        z = ws.var(f"mccormick_{i}_{j}", 1, -np.inf, np.inf, x0[i] * x0[j])
        (aL, aU), (bL, bU) = self.bound(i), self.bound(j)
        a, b = X[i], X[j]
        env = ca.vertcat(z - (aL * b + a * bL - aL * bL), z - (aU * b + a * bU - aU * bU),
                         (aU * b + a * bL - aU * bL) - z, (aL * b + a * bU - aL * bU) - z)
        ws.ineq(f"{label}_mccormick_{i}_{j}", env, k,
                scale=max(max(corners) - min(corners), 1e-6))
        self.z[(i, j)] = z
        return z


@dataclass(frozen=True)
class _Lifted:
    """A contact model whose wrench is lifted (``_Lifter``) before its terms are added."""

    model: object
    lifter: _Lifter

    @property
    def name(self) -> str:
        return self.model.name

    def add(self, ws, k, label, w) -> dict:
        w = self.lifter.lift(ws, k, label, w)
        self.lifter.lifted[label] = (self.model, w)
        return self.model.add(ws, k, label, w)


def _lifted(joint, lifter):
    if lifter is None or joint is None:
        return joint
    return replace(joint, model=_Lifted(joint.model, lifter))


def _symmetric(stage) -> bool:
    return all(abs(w[i]) < 1e-12 for w in (stage.w0, *stage.basis) for i in (0, 1, 3, 4))


# --------------------------------------------------------- the exerter's free angle
#: the first cover of the exerter's free angle: 4 intervals of pi / 2 over [-pi, pi)
COVER_START = 4
#: an interval that still holds at this width keeps the action (pi / 64 = 2.8 degrees)
COVER_MIN_WIDTH = math.pi / 64
#: label of the turn's rows (part of the exertion chain)
TURN = "relax/exerter_turn"


@dataclass(frozen=True)
class _Axis:
    """The exerter's free angle theta: a turn about the line through ``point`` along
    ``direction`` (world axes, nominal frames; unit), e.g. a top grasp's yaw about the cap
    axis. ``what`` names it for messages."""

    point: tuple[float, float, float]
    direction: tuple[float, float, float]
    what: str


def _free_angle(problem, contact: str, state: FixtureState, task):
    """How the relaxation treats the free angles it fixes when the stage is not
    symmetric about the task axis (and the task not ``aligned``): ``(None, "")`` -- fixing
    them loses nothing; ``(_Axis, "")`` -- the exerter's angle about that axis must be
    covered (``_cover``); ``(None, why)`` -- abstain.

    * A hand patch on the face (palm, fingertips) is exact: the patch model depends on the
      wrench only through f_z, f_x^2 + f_y^2, tau_z and tau_x^2 + tau_y^2, all invariant
      under a turn about its normal z_F (and the arm is dropped).
    * A BAR / BAR_SIDE grasp's flips (x_T = +-x_F, z_T = +-y_F) negate pairs of components,
      which the grasp model meets only squared or in absolute value: exact.
    * A TOP / SIDE grasp on the task part turns about its frame's z axis: covered.
    * A tool turns about the task axis with its weight: covered when that axis is vertical
      (the weight's direction relative to the tool does not change), else abstain.
    * A holding arm's or the vise's grasp of the object with a free angle (TOP / SIDE) is
      fixed too: abstain (only one angle is covered). A footprint on its support turns
      with the object about the vertical, which changes nothing.
    """
    data = problem.data
    obj = problem.scene.movable(task.obj)
    holder = state.held_by or state.vise
    if holder is not None and data.grasps[obj.name].kind in (GraspKind.TOP, GraspKind.SIDE):
        return None, (f"{holder}'s {data.grasps[obj.name].kind.value} grasp on the {obj.name} "
                      "has a free angle about its axis that the relaxation would fix")
    if contact in data.patches:
        return None, ""
    if task.offset_range is not None or task.stroke is not None:
        return None, ("the task's position along the part and the exerter's free angle "
                      "would both be variables")
    if contact == "grasp":
        spec = task.grasp
        if spec.kind in (GraspKind.BAR, GraspKind.BAR_SIDE):
            return None, ""
        X = _clean(obj.frame(spec.frame))
        return _Axis(tuple(X.translation), tuple(X.rotation[:, 2]),
                     f"angle of the {spec.kind.value} grasp about the "
                     f"{spec.part.split('/')[-1]}'s axis"), ""
    X = _clean(obj.frame(task.frame))
    axis = X.rotation[:, 2]
    if np.linalg.norm(np.cross(axis, [0.0, 0.0, 1.0])) > 1e-9:
        return None, (f"the {data.tool.name} turns about a task axis that is not vertical, "
                      "so its weight's direction relative to it changes with the angle")
    return _Axis(tuple(X.translation), tuple(axis),
                 f"angle of the {data.tool.name} about the task axis"), ""


class _Turn:
    """The task wrench as the exerter sees it when turned by theta about ``axis``: the
    wrench turned by -theta about the axis (equivalent for the exertion chain, whose only
    other load -- a tool's weight -- is along a vertical axis, ``_free_angle``). With
    ``(c, s) = (cos theta, sin theta)`` decision variables and ``e1, e2, a`` an orthonormal
    basis (a the axis), a wrench ``(f, tau)`` about the axis point A becomes

        f' = a f_a + e1 (c f_1 + s f_2) + e2 (c f_2 - s f_1)     (tau the same way)

    Each product ``r q`` (r in {c, s}, q one of f_1, f_2, tau_1, tau_2, affine in the
    variables) is a variable z within its McCormick envelope over the interval of r and of
    q; (c, s) lies in the convex hull of the arc of the angle interval [lo, hi] (width <=
    pi): ``c^2 + s^2 <= 1`` and ``n . (c, s) >= cos(w / 2)``, n the midpoint's direction.
    Every true (theta, wrench) satisfies all of these, so the program is an outer bound of
    the interval. The interval's numbers are symbols (``params``) a ``_Model`` sets
    (``values``); the products' own bounds (needed where a later envelope multiplies
    them, e.g. by a grasp offset) are set in the model's variable bounds."""

    def __init__(self, ws: NLPWorkspace, axis: _Axis, rec):
        self.axis = axis
        self.c = ws.var("turn_cos", 1, -1.0, 1.0, 1.0)
        self.s = ws.var("turn_sin", 1, -1.0, 1.0, 0.0)
        self.chord = ca.SX.sym("turn_chord", 3)  # (n_x, n_y, cos(w / 2))
        self.products: list[tuple[str, str, ca.SX, ca.SX]] = []  # (z name, r, q, bounds sym)
        with ws.statics():
            ws.ineq(f"{TURN}/disc", 1.0 - self.c ** 2 - self.s ** 2, 0)
            ws.ineq(f"{TURN}/chord", self.chord[0] * self.c + self.chord[1] * self.s
                    - self.chord[2], 0)
        rec.chain_of[TURN] = "exertion"
        rec.what[TURN] = axis.what
        self.ws = ws

    def _product(self, r: str, q: ca.SX, name: str) -> ca.SX:
        ws = self.ws
        rv = self.c if r == "c" else self.s
        lo, hi = affine_range(q, ca.vertcat(*ws.x), np.concatenate(ws.lbx),
                              np.concatenate(ws.ubx))
        m = max(abs(lo), abs(hi))  # |r q| <= |q| at the build's bounds (models narrow it)
        z = ws.var(f"turn_{r}_{name}", 1, -m, m, 0.0)
        b = ca.SX.sym(f"turn_bounds_{r}_{name}", 4)  # (rL, rU, qL, qU)
        rL, rU, qL, qU = b[0], b[1], b[2], b[3]
        env = ca.vertcat(z - (rL * q + rv * qL - rL * qL), z - (rU * q + rv * qU - rU * qU),
                         (rU * q + rv * qL - rU * qL) - z, (rL * q + rv * qU - rL * qU) - z)
        with ws.statics():
            ws.ineq(f"{TURN}/mccormick_{r}_{name}", env, 0, scale=max(hi - lo, 1e-6))
        self.products.append((f"turn_{r}_{name}", r, q, b))
        return z

    def rotate(self, w_W, p_W):
        """``w_W`` (world axes, about ``p_W``) turned by -theta about the axis, about the
        axis point; returns (wrench, point)."""
        a = np.asarray(self.axis.direction, float)
        e1 = np.cross(a, [1.0, 0.0, 0.0])
        if np.linalg.norm(e1) < 0.5:
            e1 = np.cross(a, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(a, e1)
        A = ca.DM(np.asarray(self.axis.point, float))
        u = move_wrench(w_W, p_W, A)
        out = []
        for part, v in (("f", u[0:3]), ("t", u[3:6])):
            q1, q2 = ca.dot(ca.DM(e1), v), ca.dot(ca.DM(e2), v)
            qa = ca.dot(ca.DM(a), v)
            cq1, sq2 = (self._product(r, q, f"{part}{i}")
                        for r, q, i in (("c", q1, 1), ("s", q2, 2)))
            cq2, sq1 = (self._product(r, q, f"{part}{i}")
                        for r, q, i in (("c", q2, 2), ("s", q1, 1)))
            out.append(ca.DM(a) * qa + ca.DM(e1) * (cq1 + sq2) + ca.DM(e2) * (cq2 - sq1))
        return ca.vertcat(*out), A


def affine_range(q, X: ca.SX, lb, ub) -> tuple[float, float]:
    """The range of the affine expression ``q(X)`` over the box ``lb <= X <= ub`` (interval
    arithmetic, exact for an affine q); ``NotConicError`` if q is not affine or an
    unbounded variable enters it."""
    g, q0 = _affine(q, X)
    return _affine_range(g, q0, lb, ub)


def _affine(q, X: ca.SX) -> tuple[np.ndarray, float]:
    """``q = g . X + q0`` (``NotConicError`` if q is not affine in X)."""
    q = ca.SX(q)
    J = ca.jacobian(q, X)
    if ca.depends_on(J, X):
        raise NotConicError("a turned wrench component is not affine in the variables")
    fn = ca.Function("affine", [X], [J, q])
    J0, q00 = fn(np.zeros(X.numel()))
    return np.array(ca.densify(J0)).ravel(), float(q00)


def _affine_range(g, q0, lb, ub) -> tuple[float, float]:
    nz = np.abs(g) > 0
    if not np.all(np.isfinite(lb[nz])) or not np.all(np.isfinite(ub[nz])):
        raise NotConicError("a turned wrench component has an unbounded variable")
    lo = q0 + float(np.sum(np.minimum(g[nz] * lb[nz], g[nz] * ub[nz])))
    hi = q0 + float(np.sum(np.maximum(g[nz] * lb[nz], g[nz] * ub[nz])))
    return lo, hi


def _interval_values(lo: float, hi: float) -> tuple[tuple[float, float], tuple[float, float],
                                                     tuple[float, float, float]]:
    """For theta in [lo, hi] (width <= pi): the ranges of cos and sin, and the chord row's
    (n_x, n_y, cos(w / 2)) (module ``_Turn``)."""
    def extremes(fn, shift):
        vals = [fn(lo), fn(hi)]
        k0, k1 = math.ceil((lo - shift) / math.pi), math.floor((hi - shift) / math.pi)
        vals += [fn(shift + k * math.pi) for k in range(k0, k1 + 1)]
        return min(vals), max(vals)

    c_rng = extremes(math.cos, 0.0)
    s_rng = extremes(math.sin, math.pi / 2)
    mid, half = 0.5 * (lo + hi), 0.5 * (hi - lo)
    return c_rng, s_rng, (math.cos(mid), math.sin(mid), math.cos(half))


class _NoPlaceError(Exception):
    """A load has no placement clear of the tool at its contact (``placement``)."""


def _build(ws, problem, contact: str, state: FixtureState, scale, task, tool_grasp=None,
           lifter=None, notes: list | None = None, places: dict | None = None,
           axis: _Axis | None = None) -> tuple[dict, chain.ChainRecord, _Turn | None]:
    """The chains on nominal frames into ``ws`` (``_ChainBuild``, one step each).
    With a tool contact, each load's place shrinks to the outer box of its placements
    clear of the tool (``placement.clear_place``, memoised in ``places``; a note for each
    in ``notes``; raises ``_NoPlaceError`` when there is none).
    ``task``'s frame slides by a variable u along its x (``offset_range``); a continued
    contact's tool sits a variable stroke s along the contact frame's x; ``tool_grasp``:
    the grasp the tool is carried with (default ``ToolSpec.grasp``); ``lifter``: lift the
    joints' bilinear monomials (``_Lifter``). ``axis``: the exerter's free angle to cover
    (``_Turn``: the exertion chain gets the task wrench turned). Returns (stage parameters,
    the chains' record, the ``_Turn`` or None)."""
    build = _ChainBuild(ws, problem, contact, task, lifter)
    forces, w_task, pF, turn = build.exertion(scale, tool_grasp, axis)
    build.fixturing(state, w_task, pF, [] if notes is None else notes,
                    {} if places is None else places)
    return forces, build.rec, turn


#: the contact frame facing a frame: turned by pi about its x axis
_FLIP = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))


class _ChainBuild:
    """The two chains of one forceful action on nominal frames, step by step (``_build``).

    The object sits at the origin (world frame W = its support's nominal frame); its task
    frame F is ``obj.frame(task.frame)``, shifted along the part by ``d_task`` [m, W axes]
    (``u * offset_axis`` with a variable u within ``offset_range``; zero without one). The
    steps add their variables to ``ws`` in the order of the methods: the task shift, the
    exerter's contact frames and grip, the stage's wrench, the exertion chain; then the
    fixture's holder and support force, each load's place, the fixturing chain."""

    def __init__(self, ws, problem, contact: str, task, lifter):
        self.ws, self.problem, self.contact, self.task, self.lifter = \
            ws, problem, contact, task, lifter
        self.data, self.scene = problem.data, problem.scene
        self.gr = self.data.gripper
        self.fr = Friction(ws, self.scene.params)
        self.obj = self.scene.movable(task.obj)
        self.rec = chain.ChainRecord()
        self.X_WF = _clean(self.obj.frame(task.frame))
        self.d_task = self._task_shift()

    def _task_shift(self):
        """The task frame's shift along the part [m, W axes]: ``R_WF offset_axis u``, u a
        variable ``offset`` within ``offset_range`` (zero without one)."""
        task = self.task
        if task.offset_range is None:
            return ca.DM.zeros(3)
        lo, hi = task.offset_range
        u = self.ws.var("offset", 1, lo, hi, 0.5 * (lo + hi))
        return ca.DM(self.X_WF.rotation @ np.asarray(task.offset_axis, float)) * u

    # ------------------------------------------------------------- the exertion chain
    def exertion(self, scale, tool_grasp, axis: _Axis | None):
        """The exertion chain: the exerter's contact (``_exerter_contact``), the stage's
        wrench ``w_F`` at ``scale`` (in F's axes, rotated into W: ``w_task``, applied at
        ``pF`` = F's origin + the shift), turned back by the exerter's free angle when
        ``axis`` is given (``_Turn``). Returns (stage parameters, w_task, pF, the turn or
        None)."""
        ws, task = self.ws, self.task
        frames, grip, tool_body, tool_grasp_joint = self._exerter_contact(tool_grasp)
        w_F, forces = chain.stage_wrench(ws, 0, task.stage, scale=scale)
        R_F = ca.DM(self.X_WF.rotation)
        w_task = ca.vertcat(R_F @ w_F[0:3], R_F @ w_F[3:6])
        pF = ca.DM(self.X_WF.translation) + self.d_task
        effector = _lifted(chain.exertion_joint(self.fr, self.problem, self.contact,
                                                "exerter", self.obj.name, frames, grip,
                                                "relax", task=task), self.lifter)
        w_ex, p_ex, turn = w_task, pF, None
        if axis is not None:  # the exerter turned by theta: it sees the task wrench turned back
            turn = _Turn(ws, axis, self.rec)
            w_ex, p_ex = turn.rotate(w_task, pF)
        chain.exertion_chain(ws, 0, w_task_W=w_ex, p_task=p_ex, contact=effector,
                             X_WT=frames["T"], tool=tool_body, tool_grasp=tool_grasp_joint,
                             rec=self.rec)
        return forces, w_task, pF, turn

    def _exerter_contact(self, tool_grasp):
        """The exerter's frames (``"T"``: its TCP; a patch's ``"H"``, a tool's joint
        ``"J"``), its grip variable (None for a hand patch) and, with a tool, the tool's
        body and the grasp joint it is carried with. A grasp on the task part: the grasp
        at the middle of its family, a variable offset ``h_exert`` along the part; a hand
        patch: its frame H facing F (``_FLIP``), ``T = H X_TH^-1``."""
        ws, data, gr = self.ws, self.data, self.gr
        frames: dict[str, Pose] = {}
        if self.contact == "grasp":
            task = self.task
            frames["T"] = _pose_offset(ws, "h_exert", self.obj.frame(task.grasp.frame),
                                       task.grasp)
            grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
            return frames, grip, None, None
        if self.contact in data.patches:
            X_H = _clean(self.X_WF * _FLIP)
            frames["H"] = const(X_H)
            frames["T"] = const(_clean(X_H * data.patches[self.contact].X_TH.inverse()))
            return frames, None, None, None
        return self._tool_contact(frames, tool_grasp)

    def _tool_contact(self, frames: dict, tool_grasp):
        """A tool's contact: its joint frame J facing F (``_FLIP``) at the shifted task
        frame, the tool's object frame ``O_t = J X_OJ^-1``, moved a variable ``stroke``
        along J's x by a continued contact; the hand's TCP on the tool's grasp
        (``tool_grasp`` or ``ToolSpec.grasp``, a variable offset ``h_tool``), its grip,
        the tool's body (mass, centre of mass in W) and the grasp joint."""
        ws, task, gr = self.ws, self.task, self.gr
        tool = self.data.tool
        spec = tool_grasp or tool.grasp
        tobj = self.scene.movable(tool.name)
        X_J = _clean(self.X_WF * _FLIP)
        X_Ot = _clean(X_J * tool.X_OJ.inverse())
        d_tool = self.d_task
        if task.stroke is not None:
            lo, hi = task.stroke
            d_tool = self.d_task + ca.DM(X_J.rotation[:, 0]) * ws.var("stroke", 1, lo, hi, lo)
        frames["J"] = (ca.DM(X_J.translation) + self.d_task, ca.DM(X_J.rotation))
        frames["T"] = _pose_offset(ws, "h_tool", X_Ot * tobj.frame(spec.frame), spec,
                                   shift=d_tool)
        grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
        tool_body = Body(tool.name, tobj.mass,
                         ca.DM(X_Ot.act(np.asarray(tobj.com_O))) + d_tool)
        tool_grasp_joint = _lifted(chain.grasp_joint(
            self.fr, gr, spec, "exerter", tool.name, frames["T"], grip, "relax/tool_grasp",
            what=f"the grasp on the {tool.name}"), self.lifter)
        return frames, grip, tool_body, tool_grasp_joint

    # ----------------------------------------------------------- the fixturing chain
    def fixturing(self, state: FixtureState, w_task, pF, notes: list, places: dict) -> None:
        """The fixturing chain: the object on its support at the origin, held by the
        fixture of ``state`` (``_holder``; a support normal force variable ``normal`` in
        [0, n_max] with a holder, ``n_max = SCALE_MAX (m_obj + sum m_loads) |g| +
        force_max`` [N]), its loads (``_load``) and the task wrench ``w_task`` at ``pF``."""
        ws, scene, obj = self.ws, self.scene, self.obj
        X_WO = const(pin.SE3.Identity())
        N_s = 0.0
        n_max = SCALE_MAX * (obj.mass + sum(scene.movable(b).mass for b in state.loads)) * \
            float(np.linalg.norm(GRAVITY_W)) + self.task.stage.force_max
        X_T2, grip2 = self._holder(state)
        if state.held_by is not None or state.vise is not None:
            N_s = ws.var("normal", 1, 0.0, n_max, 1.0)
        supports, closing = chain.fixture_joints(
            self.fr, self.problem, state, obj, X_WO=X_WO, X_WT_holder=X_T2, grip_holder=grip2,
            N_support=N_s, name="relax", scale=max(n_max / SCALE_MAX, 1.0))
        closing = _lifted(closing, self.lifter)
        loads = [self._load(b, notes, places) for b in state.loads]
        chain.fixturing_chain(ws, 0, obj=Body(obj.name, obj.mass, ca.DM(obj.com_O)),
                              w_task_W=w_task, p_task=pF, loads=loads, supports=supports,
                              closing=closing, rec=self.rec)

    def _holder(self, state: FixtureState):
        """The holder's TCP frame and grip: a holding arm's grasp (its family's middle,
        a variable offset ``h_hold``, a grip ``grip_fixture``); the vise's grasp frame G
        at the jaws' height above the bed, no grip; (None, None) without a holder."""
        ws, gr = self.ws, self.gr
        if state.held_by is not None:
            spec = self.data.grasps[self.obj.name]
            X_T2 = _pose_offset(ws, "h_hold", self.obj.frame(spec.frame), spec)
            return X_T2, ws.var("grip_fixture", 1, gr.grip_min, gr.grip_max, gr.grip_max)
        if state.vise is not None:
            vise = self.scene.vise(state.vise)
            return const(_clean(pin.SE3(vise.X_WG.rotation, np.array(
                [0.0, 0.0, vise.X_WG.translation[2] - vise.bed.top_z])))), None
        return None, None

    def _load(self, b: str, notes: list, places: dict):
        """Load ``b`` resting on the object anywhere in its place: position variables
        ``place_<b>`` (u, v) [m] in the region's frame R within its box (``_load_box``), the
        load's body (its centre of mass above the point) and its support joint (frame
        facing down, ``_FLIP``)."""
        obj = self.obj
        region = next(r for r in self.scene.regions if r.obj == obj.name)
        bobj = self.scene.movable(b)
        lo, hi = self._load_box(b, region, notes, places)
        uv = self.ws.var(f"place_{b}", 2, lo, hi, 0.5 * (lo + hi))
        X_R = const(_clean(obj.frame(region.frame)))
        p_base = X_R[0] + X_R[1] @ ca.vertcat(uv, 0)
        X_down = (p_base, X_R[1] @ ca.DM(_clean(_FLIP).rotation))
        return (Body(b, bobj.mass, p_base + X_R[1] @ ca.DM(bobj.com_O)),
                chain.Joint(chain.SupportModel(), (b, obj.name), X_down,
                            f"relax/{b}_load", f"the {b}"))

    def _load_box(self, b: str, region, notes: list, places: dict):
        """The box [m] of the load's place in the region's frame: the region's, or with a
        tool contact the outer box of the placements clear of the tool
        (``placement.clear_place``, memoised in ``places``, its note in ``notes``;
        ``_NoPlaceError`` when there is none)."""
        lo, hi = np.array(region.lo), np.array(region.hi)
        if self.contact == "tool":  # where the load stands clear of the tool at its contact
            task = self.task
            key = (task, self.obj.name, b, region)
            if key not in places:
                places[key] = clear_place(self.problem, task, self.obj.name, b, region)
            place = places[key]
            if place.empty:
                raise _NoPlaceError(place.note)
            lo, hi = np.array(place.lo), np.array(place.hi)
            if place.note:
                notes.append(place.note)
        return lo, hi


class _Chains:
    """The chains of one action built once (``_build``), independent of the friction
    values and, lifted, of the envelopes' bounds: every program of ``check_action`` and
    every friction value of ``success_bound``'s bisection is a ``_Model`` of them. The
    scale is a variable within [0, ``SCALE_MAX``] that band programs fix at 1 by its
    bounds (and a lifted model's envelopes with it)."""

    def __init__(self, problem, contact, state, task, tool_grasp, lift, places=None,
                 axis: _Axis | None = None):
        self.ws = ws = NLPWorkspace()
        self.band = task.stage.band
        self.lifter = _Lifter() if lift else None
        scale = ws.var("scale", 1, 0.0, SCALE_MAX, 1.0)
        #: what the relaxation assumed beyond the statics (a load's place clear of the tool)
        self.notes: list[str] = []
        _, rec, self.turn = _build(ws, problem, contact, state, scale, task, tool_grasp,
                                   self.lifter, self.notes, places, axis)
        self.chain_of, self.what = rec.chain_of, rec.what
        self.X = ca.vertcat(*ws.x)
        self.P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        bounds = self.lifter.bounds if self.lifter is not None else {}
        self.bound_index = list(bounds)
        self.B = ca.vertcat(*(v for i in self.bound_index for v in bounds[i])) if bounds \
            else ca.SX(0, 1)
        # the turn's interval symbols (chord, each product's factor ranges) and, per
        # product, its factor q = g . X + q0 (``_Model`` sets them per angle interval)
        t = self.turn
        self.T = ca.vertcat(t.chord, *(b for *_, b in t.products)) if t else ca.SX(0, 1)
        self.turn_products = [(self.index_of(z), r, *_affine(q, self.X))
                              for z, r, q, _ in t.products] if t else []
        # per term: whether an envelope bound (or the turn's interval) enters it; the
        # analysed rows of the others per friction values (``_Model``)
        BT = ca.vertcat(self.B, self.T)
        self.bounded = [bool(bounds or t) and ca.depends_on(gt, BT) for gt in ws.g]
        self.analysed: dict[tuple, dict[int, list]] = {}
        self.g, self.g_scale = ca.vertcat(*ws.g), ca.vertcat(*ws.g_scale)
        self.x0 = np.concatenate(ws.x0)
        self.lbx, self.ubx = np.concatenate(ws.lbx), np.concatenate(ws.ubx)
        self.split = np.cumsum([v.numel() for v in ws.x])[:-1]
        self.scales = np.split(np.concatenate(ws.x_scale), self.split)
        self.index = dict(zip(ws.x_names, [0, *self.split.tolist()], strict=True))

    def index_of(self, name: str) -> int:
        """Position of the (scalar) variable ``name`` in X."""
        i = 0
        for n, v in zip(self.ws.x_names, self.ws.x, strict=True):
            if n == name:
                return i
            i += v.numel()
        raise KeyError(name)

    def lifts(self, chains) -> bool:
        """A row of the terms of ``chains`` has a lifted monomial (a McCormick variable):
        without the lifting, those terms are not conic."""
        if self.lifter is None or not self.lifter.z:
            return False
        z = ca.vertcat(*self.lifter.z.values())
        keep = [lb for lb, c in self.chain_of.items() if c in chains]
        rows = [g for t, g in zip(self.ws.terms, self.ws.g, strict=True)
                if any(t.name.startswith(lb) for lb in keep)]
        return bool(rows) and ca.depends_on(ca.vertcat(*rows), z)

    def pairs(self, problem) -> frozenset[str]:
        """The uncertain friction table keys the chains' terms depend on."""
        params, ws = problem.scene.params, self.ws
        return frozenset(
            k for k in params.keys() if k.startswith("friction.") and
            params.param(k).dist is not None and params.param(k).dist.model.value != "fixed"
            and mu_param_name(k) in ws.p_names and
            ca.depends_on(self.g, ws.p[ws.p_names.index(mu_param_name(k))]))


class _Model:
    """``_Chains`` at one set of friction values (``success``): the friction substituted
    and every row analysed (``conic.conic_rows``), so each program (the largest scale, the
    band's ends; over both chains or one) is a linear objective and a subset of these rows,
    solved without building anything again. A lifted model's envelopes at the build's
    bounds, with ``unit`` the scale's at 1, with ``relaxed`` the band's lower bound at 0
    (the programs' variable bounds as well: ``program``).

    A build with the exerter's free angle (``_Chains.turn``) is modelled on one interval
    ``angle`` = (lo, hi) of it [rad]: cos and sin within their ranges there, the arc's
    chord, each turned product's envelope over its factors' ranges -- and the products'
    own bounds, which later envelopes use -- all at this model's variable bounds, the
    scale within [0, ``scale_hi``] (these bounds are also the programs' own)."""

    def __init__(self, chains: _Chains, problem, success, *, unit: bool = False,
                 relaxed: bool = False, angle: tuple[float, float] | None = None,
                 scale_hi: float | None = None):
        self.chains = ch = chains
        self.ws, self.lifter, self.what = ch.ws, ch.lifter, ch.what
        self.p = param_values(problem, ch.ws, success=success)
        lb, ub = ch.lbx.copy(), ch.ubx.copy()
        if unit:
            lb[ch.index["scale"]] = ub[ch.index["scale"]] = 1.0
        if relaxed:
            lb[ch.index[f"{ch.band}_k0"]] = 0.0
        self.solve_lbx, self.solve_ubx = ch.lbx, ch.ubx
        turn_values: list[float] = []
        if ch.turn is not None:
            if angle is None:
                raise ValueError("a build with the exerter's free angle needs an interval")
            if scale_hi is not None and not unit:
                ub[ch.index["scale"]] = scale_hi
            turn_values = self._turn_bounds(lb, ub, *angle)
            self.solve_lbx, self.solve_ubx = lb, ub
        values = ca.DM([*self.p, *(v for i in ch.bound_index for v in (lb[i], ub[i])),
                        *turn_values])
        PB = ca.vertcat(ch.P, ch.B, ch.T)
        g = ca.substitute(ch.g, PB, values)
        sizes = np.cumsum([0] + [t.size for t in ch.ws.terms])
        # a term without an envelope bound is the same at every bound set: analysed once
        # per friction values (``_Chains.analysed``), the envelopes per model
        done = ch.analysed.setdefault(tuple(self.p.tolist()), {})
        todo = [i for i in range(len(ch.ws.terms)) if ch.bounded[i] or i not in done]
        new = dict(zip(todo, conic_rows(ch.X, ch.x0, [
            (ch.ws.terms[i].name, g[int(sizes[i]):int(sizes[i + 1])],
             ch.ws.terms[i].kind is TermKind.EQ) for i in todo]), strict=True))
        done.update({i: r for i, r in new.items() if not ch.bounded[i]})
        self.rows = [new[i] if ch.bounded[i] else done[i] for i in range(len(ch.ws.terms))]
        self._margin_fn = ca.Function("m", [ch.X], [g, ca.substitute(ch.g_scale, PB,
                                                                      values)])

    def _turn_bounds(self, lb, ub, lo: float, hi: float) -> list[float]:
        """Set cos, sin and the turned products' bounds for theta in [lo, hi] (in place,
        in ``lb`` / ``ub``); returns the values of ``_Chains.T``."""
        ch = self.chains
        c_rng, s_rng, chord = _interval_values(lo, hi)
        ic, is_ = ch.index_of("turn_cos"), ch.index_of("turn_sin")
        lb[ic], ub[ic] = c_rng
        lb[is_], ub[is_] = s_rng
        out = list(chord)
        for zi, r, g, q0 in ch.turn_products:
            rL, rU = c_rng if r == "c" else s_rng
            qL, qU = _affine_range(g, q0, lb, ub)
            corners = (rL * qL, rL * qU, rU * qL, rU * qU)
            lb[zi], ub[zi] = min(corners), max(corners)
            out += [rL, rU, qL, qU]
        return out

    def program(self, chains, mode: str, band_lo: float | None = None):
        """``mode`` max_scale | min_band | max_band over the terms of ``chains``;
        ``band_lo``: the band parameter's lower bound replaced (physical units). Returns
        (result, {variable: physical value}, [(term, normalised margin)])."""
        ch = self.chains
        keep = [lb for lb, c in ch.chain_of.items() if c in chains]
        kept = [any(t.name.startswith(lb) for lb in keep) for t in ch.ws.terms]
        lbx, ubx = self.solve_lbx.copy(), self.solve_ubx.copy()
        c = np.zeros(ch.X.numel())
        if band_lo is not None:
            band = f"{ch.band}_k0"
            lbx[ch.index[band]] = band_lo / ch.scales[ch.ws.x_names.index(band)][0]
        if mode == "max_scale":
            c[ch.index["scale"]] = -1.0
        else:
            if "scale" in ch.index:
                lbx[ch.index["scale"]] = ubx[ch.index["scale"]] = 1.0
            band = f"{ch.band}_k0"
            i = ch.index[band]
            s_band = ch.scales[ch.ws.x_names.index(band)][0]
            c[i] = (1.0 if mode == "min_band" else -1.0) * s_band
        res = solve_conic(c, lbx, ubx, [r for rows, k in zip(self.rows, kept, strict=True)
                                        if k for r in rows])
        if not res.x.size:
            return res, {}, []
        names = dict(zip(ch.ws.x_names, [v * s for v, s in zip(
            np.split(res.x, ch.split), ch.scales, strict=True)], strict=True))
        gv, sv = (np.array(v).ravel() for v in self._margin_fn(res.x))
        # the lifting's envelopes say nothing about the physics: never the binding term
        margins = [(t.name, float(np.min(m))) for (t, m), k in zip(
            smooth_margins(ch.ws.terms, gv, sv), kept, strict=True)
            if k and t.kind is TermKind.INEQ and "_mccormick_" not in t.name
            and not t.name.startswith(TURN)]
        return res, names, margins


def _abstain(task, why: str) -> RelaxationResult:
    return RelaxationResult(True, False, np.inf, task.stage.required, np.nan, "", None,
                            f"not pruned: {why}")


def check_action(problem, contact: str, state: FixtureState, *, task=None,
                 tool_grasp=None, success: float | None = None,
                 exertion: dict | None = None, places: dict | None = None
                 ) -> RelaxationResult:
    """Solve ``max s`` s.t. both chains hold ``s w0 + sum F_i b_i``; then, at ``s = 1``,
    the band parameter's least and largest feasible value. Each is a second-order-cone
    program solved by Clarabel (``conic.solve_conic``). Only a certified optimum below 1
    (or, for a stage without a fixed part, a certified infeasibility) prunes
    (``feasible=False``); anything the solver cannot certify, a non-conic term or an
    asymmetric stage counts as feasible (``proven=False``). ``task``: the action's task
    (default ``DomainData.task``); ``tool_grasp``: the grasp the tool is carried with.
    ``success`` (robust planning, DESIGN section 6): every uncertain friction at the value
    it exceeds with probability ``success`` (its ``1 - success`` quantile). A plan that
    succeeds with probability >= P needs every pair's friction m_k with P(mu >= m_k) >= P
    (the product of the pairs' probabilities is at most each one), and every term is
    monotone in mu: so ``success = P`` keeps pruning sound for ``min_success = P``, and
    ``success = 1e-9`` (the most favourable value) for the most robust plan.

    ``exertion``: a dict of the actions whose exertion chain alone is certified infeasible,
    by (contact, task, tool grasp, success): that chain is built on the task's nominal
    frame whatever the fixture (``_build``), so such an action is pruned for every fixture
    state with that result, without a build. ``places``: a dict memoising the loads'
    clear places (``placement.clear_place``) across calls on one problem."""
    return _check_action(problem, contact, state, task or problem.data.task, tool_grasp,
                         success, {"places": {} if places is None else places}, exertion)


def _chains(problem, contact, state, task, tool_grasp, built: dict, lift: bool = False
            ) -> _Chains:
    """The built chains, from ``built`` when there: one unlifted and one lifted build serve
    every program (bounds fix the scale and move the band; a lifted model gives its
    envelopes their bounds). A lifted build that lifted nothing is the unlifted build
    (the same terms)."""
    key = lift
    lifted = built.get(True)
    if not lift and key not in built and lifted is not None and not lifted.lifts(
            ("exertion", "fixturing")):
        built[key] = lifted
    if key not in built:
        built[key] = _Chains(problem, contact, state, task, tool_grasp, lift,
                             built.setdefault("places", {}))
    return built[key]


def _check_action(problem, contact, state, task, tool_grasp, success, built: dict,
                  exertion: dict | None = None) -> RelaxationResult:
    """``check_action`` with the chains' builds kept in ``built`` (``success_bound`` calls
    it at many friction values; the builds do not depend on them)."""
    stage = task.stage
    only = None  # the chain sets a nominal-angle build still bounds (None: all)
    if not _symmetric(stage) and not task.aligned:
        axis, why = _free_angle(problem, contact, state, task)
        if why:
            return _abstain(task, f"the {stage.name} stage is not symmetric about the task "
                                  f"axis and {why}")
        if axis is not None:  # cover the exerter's angle; the fixturing chain alone below
            res = _cover(problem, contact, state, task, tool_grasp, success, built, axis)
            if res is not None:
                return res
            only = (("fixturing",),)
    ex_key = (contact, task, tool_grasp, success)
    if exertion is not None and ex_key in exertion:
        return exertion[ex_key]
    models: dict[tuple, _Model] = {}

    def model(lift: bool, unit: bool = False, relaxed: bool = False) -> _Model:
        key = (lift, unit, relaxed) if lift else (False, False, False)
        if key not in models:
            models[key] = _Model(_chains(problem, contact, state, task, tool_grasp, built,
                                         lift), problem, success, unit=lift and unit,
                                 relaxed=lift and relaxed)
            if not lift:  # an unlifted program, if on a lifted build that lifted nothing
                models[key].lifter = None
        return models[key]

    # both chains together; if that is not conic, each chain alone (dropping the other
    # chain's terms only enlarges the feasible set: still an outer bound), unlifted, then
    # lifted where it has bilinear monomials (McCormick: an outer bound too); last, both
    # chains lifted. The lifted build comes first: the programs over chains it lifted
    # nothing of are the unlifted ones on its terms (``_chains``), and where it lifted a
    # monomial the unlifted terms are not conic (measured on the cutting and nut searches:
    # one build fewer per action, every result the same)
    why = ""
    try:
        lifted = _chains(problem, contact, state, task, tool_grasp, built, lift=True)
    except NotConicError:
        lifted = None
    except _NoPlaceError as exc:
        return RelaxationResult(False, True, 0.0, stage.required, np.nan, "", None,
                                f"{exc} (certified by branch and bound over its place and "
                                "the tool's free angle)")
    for chains, lift in ((("exertion", "fixturing"), False), (("exertion",), False),
                         (("fixturing",), False), (("exertion",), True), (("fixturing",), True),
                         (("exertion", "fixturing"), True)):
        if lift and len(chains) == 1 and (lifted is None or not lifted.lifts(chains)):
            continue  # unlifted above (the same terms), or no lifted build
        if only is not None and chains not in only:
            continue  # the exertion chain at a fixed angle bounds nothing (``_cover``)
        try:
            if not lift and lifted is not None and lifted.lifts(chains):
                raise NotConicError(f"{'+'.join(chains)}: a bilinear monomial (lifted "
                                    "below)")
            res = _solve(problem, model, chains, task, lift, success)
        except NotConicError as exc:
            why = str(exc)
            continue
        if len(chains) == 2 or not res.feasible:
            if chains == ("exertion",) and not res.feasible and res.proven and \
                    exertion is not None:
                exertion[ex_key] = res
            return res
    return _abstain(task, f"{why} (an object-relative frame multiplies a variable force; no "
                          "convex outer bound of both chains is claimed, and neither chain "
                          "alone is infeasible)")


def _cover(problem, contact, state, task, tool_grasp, success, built: dict,
           axis: _Axis) -> RelaxationResult | None:
    """The relaxation over every value of the exerter's free angle ``axis`` (``_Turn``):
    both chains with the angle covered, else the exertion chain alone (its certificate
    prunes for any fixture). None when neither is conic (the caller tries the fixturing
    chain alone, which the angle does not enter)."""
    stage = task.stage
    key = ("turn", axis)
    try:
        if key not in built:
            built[key] = _Chains(problem, contact, state, task, tool_grasp, True,
                                 built.setdefault("places", {}), axis)
    except NotConicError:
        return None
    except _NoPlaceError as exc:
        return RelaxationResult(False, True, 0.0, stage.required, np.nan, "", None,
                                f"{exc} (certified by branch and bound over its place and "
                                "the tool's free angle)")
    for chains in (("exertion", "fixturing"), ("exertion",)):
        try:
            res = _cover_chains(problem, built[key], chains, task, success, axis)
        except NotConicError:
            continue
        if len(chains) == 2 or not res.feasible:
            return res
    return None


def _cover_chains(problem, ch: _Chains, chains, task, success, axis: _Axis
                  ) -> RelaxationResult:
    """Cover theta in [-pi, pi) by intervals, ``COVER_START`` of them first, each a
    conic program of ``chains`` (``_Model(angle=)``) with the scale within [0, 1]: an
    interval is pruned when its program is certified infeasible or its largest scale is
    certified below 1 (no angle in it holds the stage); one that holds is halved, depth
    first, down to ``COVER_MIN_WIDTH`` -- where it still holds, the action is kept (its
    band the hull of the bands of the intervals not pruned, its capacity their largest
    scale). Every interval pruned prunes the action: the certificate is the union of the
    intervals' certificates."""
    stage = task.stage
    width = 2.0 * math.pi / COVER_START
    todo = [(-math.pi + k * width, -math.pi + (k + 1) * width) for k in range(COVER_START)]
    pruned: list[tuple] = []  # (scale, lo, hi, model, margins)
    kept: list[tuple[float, float]] = []
    while todo:
        lo, hi = todo.pop(0)
        m = _Model(ch, problem, success, angle=(lo, hi), scale_hi=1.0)
        res, parts, margins = m.program(chains, "max_scale")
        if res.status is ConicStatus.INFEASIBLE or (
                res.status is ConicStatus.OPTIMAL and parts["scale"][0] < 1.0 - 1e-6):
            sv = float(parts["scale"][0]) if res.status is ConicStatus.OPTIMAL else 0.0
            pruned.append((sv, lo, hi, m, margins, parts))
            continue
        if hi - lo <= COVER_MIN_WIDTH * (1.0 + 1e-9):
            kept.append((lo, hi))
            break
        mid = 0.5 * (lo + hi)
        todo[:0] = [(lo, mid), (mid, hi)]
    n = len(pruned) + len(kept)
    if kept:
        return _cover_kept(problem, ch, chains, task, success, kept + todo)
    sv, lo, hi, m, margins, parts = max(pruned, key=lambda p: p[0])
    binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
    label = max((lb for lb in m.what if binding.startswith(lb)), key=len, default="")
    desc = m.what.get(label, binding) if label or binding else "the chains"
    keys = _friction_keys(problem, m.ws, label or binding, success) if label or binding else ""
    any_angle = f"at any {axis.what} (a cover of {n} angle intervals, each certified)"
    band_name = stage.band
    if sv > 0.0 or not band_name:
        unit = task.required_unit
        at = ""
        if band_name and parts:
            b_unit = stage.units[stage.params.index(band_name)]
            at = f" at the largest feasible {band_name} of {parts[f'{band_name}_k0'][0]:.1f} " \
                 f"{b_unit}"
        reason = (f"{desc} resists at most {sv * stage.required:.3f} {unit}{at} {any_angle}; "
                  f"{stage.required:.3f} {unit} of {task.what} is required"
                  + (f" ({keys})" if keys else "") + " (certified by a conic solver)")
        return RelaxationResult(False, True, sv, stage.required,
                                float(parts[f"{band_name}_k0"][0]) if band_name and parts
                                else np.nan, binding, None, reason)
    # infeasible on every interval even at scale 0: the band's lower bound cannot be held
    i = stage.params.index(band_name)
    b_unit, (b_lo, b_hi) = stage.units[i], stage.bounds[i]
    best, best_desc = -1.0, "the chains"
    for _, lo, hi, *_ in pruned:
        mr = _Model(ch, problem, success, unit=True, relaxed=True, angle=(lo, hi))
        r, x, mg = mr.program(chains, "max_band", band_lo=0.0)
        if r.status is ConicStatus.OPTIMAL and x[f"{band_name}_k0"][0] > best:
            best = float(x[f"{band_name}_k0"][0])
            bnd = min(mg, key=lambda nm: nm[1])[0] if mg else ""
            lb_ = max((lb for lb in mr.what if bnd.startswith(lb)), key=len, default="")
            best_desc = mr.what.get(lb_, bnd) or "the chains"
    if best < 0.0:
        reason = (f"the chains cannot hold any {band_name} in [0, {b_hi:g}] {b_unit} {any_angle}"
                  " (certified infeasible by a conic solver)")
    else:
        reason = (f"{best_desc} resists at most {best:.3f} {b_unit} of {band_name} "
                  f"{any_angle}; at least {b_lo:.3f} {b_unit} of {band_name} is required"
                  + (f" ({keys})" if keys else "") + " (certified by a conic solver)")
    return RelaxationResult(False, True, 0.0, stage.required, best if best >= 0 else np.nan,
                            binding, None, reason)


def _cover_kept(problem, ch: _Chains, chains, task, success, intervals) -> RelaxationResult:
    """A covered action that holds on some interval: its band is the hull of the band
    programs' ends over ``intervals`` (those not pruned), its capacity the largest scale
    within [0, ``SCALE_MAX``] over them -- both outer bounds."""
    stage = task.stage
    band_name = stage.band
    s_max, F_at, band = 0.0, np.nan, None
    lows, highs, complete = [], [], True
    for lo, hi in intervals:
        m = _Model(ch, problem, success, angle=(lo, hi), scale_hi=SCALE_MAX)
        res, parts, _ = m.program(chains, "max_scale")
        if res.status is ConicStatus.INFEASIBLE:
            continue
        if res.status is not ConicStatus.OPTIMAL:
            s_max, complete = np.inf, False
            continue
        if parts["scale"][0] > s_max:
            s_max = float(parts["scale"][0])
            F_at = float(parts[f"{band_name}_k0"][0]) if band_name else np.nan
        if band_name:
            mb = _Model(ch, problem, success, unit=True, angle=(lo, hi))
            r_lo, x_lo, _ = mb.program(chains, "min_band")
            r_hi, x_hi, _ = mb.program(chains, "max_band")
            if r_lo.status is ConicStatus.INFEASIBLE and r_hi.status is ConicStatus.INFEASIBLE:
                continue
            if r_lo.status is not ConicStatus.OPTIMAL or r_hi.status is not ConicStatus.OPTIMAL:
                complete = False
                continue
            lows.append(float(x_lo[f"{band_name}_k0"][0]))
            highs.append(float(x_hi[f"{band_name}_k0"][0]))
    if band_name and complete and lows:
        band = (min(lows), max(highs))
    return RelaxationResult(True, True, s_max, stage.required, F_at, "", band, "")


#: bisection steps of ``success_bound`` over v = -log(1 - S) in [0, -log(1e-9)]: the bound
#: is within 0.5 % of 1 - S above the certified value
SUCCESS_BISECTIONS = 12
#: v's largest value (S = 1 - 1e-9)
V_MAX = -math.log(1e-9)


@dataclass(frozen=True)
class SuccessBound:
    """No plan with this action has ``prod_k P(mu_k >= m_k)`` over ``pairs`` (the uncertain
    friction table keys its chains depend on) of ``p_max`` or more. ``v_lo``, ``v_hi``:
    the bisection's bracket over v = -log(1 - S) (p_max = 1 - exp(-v_hi); the relaxation
    holds at v_lo), ``steps`` the bisection steps taken; ``success_bound(start=)`` goes on
    from it."""

    p_max: float
    pairs: frozenset[str]
    v_lo: float = 0.0
    v_hi: float = V_MAX
    steps: int = SUCCESS_BISECTIONS

    @property
    def exact(self) -> bool:
        """Bisected to ``SUCCESS_BISECTIONS`` steps (or decided without a bracket)."""
        return self.steps >= SUCCESS_BISECTIONS


def success_bound(problem, contact: str, state: FixtureState, *, task=None,
                  tool_grasp=None, steps: int = SUCCESS_BISECTIONS,
                  start: SuccessBound | None = None, places: dict | None = None
                  ) -> SuccessBound:
    """An upper bound on the success probability of an action (robust planning, DESIGN
    section 6): the least S at which ``check_action(success=S)`` prunes with a certificate,
    by bisection over ``v = -log(1 - S)`` (``steps`` steps in all; ``start``: a coarser
    bound of the same action, whose bracket the bisection continues; ``places``:
    ``check_action``'s).

    Why it bounds: a plan whose product over the action's uncertain pairs is s has every
    factor P_k >= s, so each needed friction m_k is at most the value its pair exceeds with
    probability s; with every pair at that value the chains hold what the plan's do (every
    term is monotone in mu), so the relaxation at S = s is feasible. A certified
    infeasibility at S therefore proves s < S for every plan; the relaxation's feasible
    set shrinks as S grows, which makes the bisection valid. ``p_max`` is 1 when the
    relaxation holds at S = 1 - 1e-9 (or proves nothing)."""
    task = task or problem.data.task
    if start is not None and start.steps >= steps:
        return start
    # the chains are built once for every friction value below
    built: dict = {"places": {} if places is None else places}
    try:  # the build ``_check_action`` makes first (both builds have the same terms)
        chains = _chains(problem, contact, state, task, tool_grasp, built, lift=True)
    except NotConicError:
        chains = _chains(problem, contact, state, task, tool_grasp, built)
    except _NoPlaceError:  # no placement at all: no plan
        return SuccessBound(0.0, frozenset())
    pairs = chains.pairs(problem)
    if not pairs:
        return SuccessBound(1.0, pairs)

    def pruned(v: float) -> bool:
        res = _check_action(problem, contact, state, task, tool_grasp, -math.expm1(-v),
                            built)
        return (not res.feasible) and res.proven

    if start is None:
        lo, hi, done = 0.0, V_MAX, 0
        if not pruned(hi):
            return SuccessBound(1.0, pairs)
    else:
        lo, hi, done = start.v_lo, start.v_hi, start.steps
    for _ in range(steps - done):
        mid = 0.5 * (lo + hi)
        if pruned(mid):
            hi = mid
        else:
            lo = mid
    return SuccessBound(-math.expm1(-hi), pairs, lo, hi, steps)


def _solve(problem, model, chains, task, lift: bool, success: float | None = None
           ) -> RelaxationResult:
    """The relaxation with the terms of ``chains`` (raises ``NotConicError``); ``model``:
    ``(lift, unit, relaxed) -> _Model``."""
    stage = task.stage
    m = model(lift)
    res, parts, margins = m.program(chains, "max_scale")
    band_name = stage.band
    if res.status is ConicStatus.INFEASIBLE and band_name:  # at every scale, even 0
        return _band_infeasible(problem, model, chains, task, lift, success)
    if res.status is ConicStatus.INFEASIBLE:
        return RelaxationResult(False, True, 0.0, stage.required, np.nan, "", None,
                                f"the chains cannot hold the {task.obj} even without its "
                                f"{task.what} (certified infeasible by a conic solver)")
    proven = res.status is ConicStatus.OPTIMAL
    s_max = float(parts["scale"][0]) if proven else np.inf
    F_at = float(parts[f"{band_name}_k0"][0]) if proven and band_name else np.nan
    binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
    feasible = (not proven) or s_max >= 1.0 + 1e-6
    band = None
    if proven and feasible and band_name:  # the band only where the action is kept
        mb = model(lift, unit=True)
        lo_r, lo_x, _ = mb.program(chains, "min_band")
        hi_r, hi_x, _ = mb.program(chains, "max_band")
        if lo_r.status is ConicStatus.OPTIMAL and hi_r.status is ConicStatus.OPTIMAL:
            band = (float(lo_x[f"{band_name}_k0"][0]), float(hi_x[f"{band_name}_k0"][0]))
    reason = ""
    if not feasible:
        label = max((lb for lb in m.what if binding.startswith(lb)), key=len, default="")
        desc = m.what.get(label, binding)
        unit = task.required_unit
        at = ""
        if band_name:
            b_unit = stage.units[stage.params.index(band_name)]
            at = f" at the largest feasible {band_name} of {F_at:.1f} {b_unit}"
        keys = _friction_keys(problem, m.ws, label or binding, success)
        detail = _grasp_detail(m.lifter, label, res.x, m.p, m.ws)
        notes = "; ".join(m.chains.notes)
        reason = (f"{desc} resists at most {s_max * stage.required:.3f} {unit}{at}"
                  f"{detail}; {stage.required:.3f} {unit} of {task.what} is required"
                  + (f" ({keys})" if keys else "") + (f" ({notes})" if notes else "")
                  + " (certified by a conic solver)")
    return RelaxationResult(feasible, proven, s_max, stage.required, F_at, binding, band,
                            reason)


def _band_infeasible(problem, model, chains, task, lift, success=None) -> RelaxationResult:
    """A stage certified infeasible over its band at every scale of its fixed part (even
    0): pruned. The reason gives, when the fixed part itself cannot be held with the
    band's lower bound dropped, how much of it can; else the largest band value the
    chains hold with the band's lower bound dropped (each a certified optimum), and the
    binding joint there."""
    stage = task.stage
    name = stage.band
    i = stage.params.index(name)
    unit = stage.units[i]
    lo, hi = stage.bounds[i]
    if stage.required > 0.0:
        m = model(lift, relaxed=True)
        res, parts, margins = m.program(chains, "max_scale", band_lo=0.0)
        if res.status is ConicStatus.OPTIMAL and parts["scale"][0] < 1.0 - 1e-6:
            s0 = float(parts["scale"][0])
            binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
            label = max((lb for lb in m.what if binding.startswith(lb)), key=len, default="")
            keys = _friction_keys(problem, m.ws, label or binding, success)
            r_unit = task.required_unit
            reason = (f"{m.what.get(label, binding)} resists at most "
                      f"{s0 * stage.required:.3f} {r_unit} of {task.what} even with the {name}"
                      f" down to 0 {unit}; {stage.required:.3f} {r_unit} is required, with at "
                      f"least {lo:.3f} {unit} of {name}" + (f" ({keys})" if keys else "")
                      + " (certified by a conic solver)")
            return RelaxationResult(False, True, s0, stage.required,
                                    float(parts[f"{name}_k0"][0]), binding, None, reason)
    m = model(lift, unit=True, relaxed=True)
    res, parts, margins = m.program(chains, "max_band", band_lo=0.0)
    binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
    label = max((lb for lb in m.what if binding.startswith(lb)), key=len, default="")
    if res.status is ConicStatus.OPTIMAL:
        F_max = float(parts[f"{name}_k0"][0])
        desc = m.what.get(label, binding)
        keys = _friction_keys(problem, m.ws, label or binding, success)
        detail = _grasp_detail(m.lifter, label, res.x, m.p, m.ws)
        notes = "; ".join(m.chains.notes)
        reason = (f"{desc} resists at most {F_max:.3f} {unit} of {name}{detail}; at least "
                  f"{lo:.3f} {unit} of {name} is required" + (f" ({keys})" if keys else "")
                  + (f" ({notes})" if notes else "") + " (certified by a conic solver)")
    else:
        F_max = np.nan
        reason = (f"the chains cannot hold any {name} in [0, {hi:g}] {unit} (certified "
                  "infeasible by a conic solver)")
    return RelaxationResult(False, True, 0.0, stage.required, F_max, binding, None, reason)


def _grasp_detail(lifter, label: str, x, p, ws: NLPWorkspace) -> str:
    """For a binding two-pad grasp (lifted program): which part of its limit surface is
    at the limit -- the pivot torque about the pad normal (tau_y against 2 mu N c r) or
    the force in the pads' plane (against 2 mu N). Empty otherwise."""
    if lifter is None or label not in lifter.lifted or x.size == 0:
        return ""
    model, w = lifter.lifted[label]
    if not isinstance(model, chain.GraspModel):
        return ""
    X = ca.vertcat(*ws.x)
    P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
    fn = ca.Function("g", [X, P], [ca.vertcat(w, ca.SX(model.N), ca.SX(model.mu))])
    v = np.array(fn(x, p)).ravel()
    f_inplane, tau_y, N, mu = float(np.hypot(v[0], v[2])), abs(float(v[4])), v[6], v[7]
    f_cap = 2 * mu * N
    tau_cap = f_cap * model.c * model.r
    if tau_cap > 0 and tau_y / tau_cap >= f_inplane / max(f_cap, 1e-12):
        return (f" (its pivot torque about the pad normal, tau_y = {tau_y:.3f} N m, meets "
                f"2 mu N c r = 2 x {mu:g} x {N:.1f} N x {model.c:g} x {model.r:g} m = "
                f"{tau_cap:.3f} N m)")
    return (f" (the force in the pads' plane, {f_inplane:.2f} N, meets 2 mu N = "
            f"{f_cap:.2f} N)")


def _friction_keys(problem, ws: NLPWorkspace, label: str, success: float | None = None
                   ) -> str:
    """The friction coefficients the binding joint's terms (names starting with
    ``label``) depend on, as ``key = value``."""
    rows = [g for t, g in zip(ws.terms, ws.g, strict=True) if t.name.startswith(label)]
    if not rows:
        return ""
    g = ca.vertcat(*rows)
    P = problem.scene.params
    out = []
    for k in P.keys():
        if k.startswith("friction.") and mu_param_name(k) in ws.p_names:
            sym = ws.p[ws.p_names.index(mu_param_name(k))]
            if ca.depends_on(g, sym):
                spec = P.param(k).dist
                if success is not None and spec is not None and spec.model.value != "fixed":
                    out.append(f"{k} = {_at(spec, success):.4g}, exceeded with probability "
                               f"{success:g} under {spec}")
                else:
                    out.append(f"{k} = {P[k]:g}")
    return ", ".join(out)


def _at(spec, success: float) -> float:
    """The friction a distribution exceeds with probability ``success``."""
    return spec.upper(success) if success < 1e-6 else spec.quantile(1.0 - success)


def param_values(problem, ws: NLPWorkspace, *, success: float | None = None) -> np.ndarray:
    """The value of every parameter of a workspace, in its order: for each ``mu_<a>_<b>``
    the nominal friction, or (``success``) the value each uncertain pair exceeds with that
    probability; for each pose parameter ``X_W_<movable>`` (``NLPWorkspace.param_pose``) the
    movable's start pose ``[p; vec(R)]`` in the problem's scene."""
    P = problem.scene.params
    table = {}
    for k in P.keys():
        if k.startswith("friction."):
            spec = P.param(k).dist
            uncertain = spec is not None and spec.model.value != "fixed"
            table[mu_param_name(k)] = _at(spec, success) if success is not None and \
                uncertain else P[k]
    out = []
    for name in ws.p_names:
        if name.startswith(POSE_PARAM):
            X = problem.scene.movable(name[len(POSE_PARAM):]).X_W_init
            out.append(pose_to_vector(X.translation, X.rotation))
        else:
            out.append([table[name]])
    return np.concatenate(out) if out else np.zeros(0)


__all__ = ["RelaxationResult", "SuccessBound", "check_action", "param_values", "success_bound"]
