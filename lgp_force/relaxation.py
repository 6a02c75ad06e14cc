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
  nothing only when the stage is symmetric about z_F (every wrench of the stage along z_F),
  or when the task has no free angle (``ForcefulTask.aligned``: a blade's edge along x_F):
  otherwise the action is not pruned.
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

from lgp_force import chain
from lgp_force.chain import Body, FixtureState, Friction
from lgp_force.collision import pose_to_vector
from lgp_force.conic import ConicStatus, NotConicError, conic_rows, solve_conic
from lgp_force.frames import Pose, const
from lgp_force.kinematics import GRAVITY_W
from lgp_force.nlp import POSE_PARAM, NLPWorkspace, TermKind, smooth_margins
from lgp_force.params import mu_param_name
from lgp_force.placement import clear_place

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


class _NoPlaceError(Exception):
    """A load has no placement clear of the tool at its contact (``placement``)."""


def _build(ws, problem, contact: str, state: FixtureState, scale, task, tool_grasp=None,
           lifter=None, notes: list | None = None, places: dict | None = None
           ) -> tuple[dict, dict]:
    """The chains on nominal frames into ``ws``; returns (stage parameters, descriptions).
    With a tool contact, each load's place shrinks to the outer box of its placements
    clear of the tool (``placement.clear_place``, memoised in ``places``; a note for each
    in ``notes``; raises ``_NoPlaceError`` when there is none).
    ``task``'s frame slides by a variable u along its x (``offset_range``); a continued
    contact's tool sits a variable stroke s along the contact frame's x; ``tool_grasp``:
    the grasp the tool is carried with (default ``ToolSpec.grasp``); ``lifter``: lift the
    joints' bilinear monomials (``_Lifter``)."""
    data, scene = problem.data, problem.scene
    notes = [] if notes is None else notes
    places = {} if places is None else places
    gr = data.gripper
    fr = Friction(ws, scene.params)
    obj = scene.movable(task.obj)
    rec = chain.ChainRecord()
    X_WF = _clean(obj.frame(task.frame))
    d_task = ca.DM.zeros(3)  # the task frame's shift along the part
    if task.offset_range is not None:
        lo, hi = task.offset_range
        u = ws.var("offset", 1, lo, hi, 0.5 * (lo + hi))
        d_task = ca.DM(X_WF.rotation @ np.asarray(task.offset_axis, float)) * u
    flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
    frames: dict[str, Pose] = {}
    grip = tool_body = tool_grasp_joint = None
    if contact == "grasp":
        frames["T"] = _pose_offset(ws, "h_exert", obj.frame(task.grasp.frame), task.grasp)
        grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
    elif contact in data.patches:
        X_H = _clean(X_WF * flip)
        frames["H"] = const(X_H)
        frames["T"] = const(_clean(X_H * data.patches[contact].X_TH.inverse()))
    else:
        tool = data.tool
        spec = tool_grasp or tool.grasp
        tobj = scene.movable(tool.name)
        X_J = _clean(X_WF * flip)
        X_Ot = _clean(X_J * tool.X_OJ.inverse())
        d_tool = d_task
        if task.stroke is not None:
            lo, hi = task.stroke
            d_tool = d_task + ca.DM(X_J.rotation[:, 0]) * ws.var("stroke", 1, lo, hi, lo)
        frames["J"] = (ca.DM(X_J.translation) + d_task, ca.DM(X_J.rotation))
        frames["T"] = _pose_offset(ws, "h_tool", X_Ot * tobj.frame(spec.frame), spec,
                                   shift=d_tool)
        grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
        tool_body = Body(tool.name, tobj.mass,
                         ca.DM(X_Ot.act(np.asarray(tobj.com_O))) + d_tool)
        tool_grasp_joint = _lifted(chain.grasp_joint(
            fr, gr, spec, "exerter", tool.name, frames["T"], grip, "relax/tool_grasp",
            what=f"the grasp on the {tool.name}"), lifter)
    w_F, forces = chain.stage_wrench(ws, 0, task.stage, scale=scale)
    R_F = ca.DM(X_WF.rotation)
    w_task = ca.vertcat(R_F @ w_F[0:3], R_F @ w_F[3:6])
    pF = ca.DM(X_WF.translation) + d_task
    effector = _lifted(chain.exertion_joint(fr, problem, contact, "exerter", obj.name, frames,
                                            grip, "relax", task=task), lifter)
    chain.exertion_chain(ws, 0, w_task_W=w_task, p_task=pF, contact=effector,
                         X_WT=frames["T"], tool=tool_body, tool_grasp=tool_grasp_joint,
                         rec=rec)
    # -- the fixture
    X_WO = const(pin.SE3.Identity())
    X_T2, grip2, N_s = None, None, 0.0
    n_max = SCALE_MAX * (obj.mass + sum(scene.movable(b).mass for b in state.loads)) * \
        float(np.linalg.norm(GRAVITY_W)) + task.stage.force_max
    if state.held_by is not None:
        spec = data.grasps[obj.name]
        X_T2 = _pose_offset(ws, "h_hold", obj.frame(spec.frame), spec)
        grip2 = ws.var("grip_fixture", 1, gr.grip_min, gr.grip_max, gr.grip_max)
    elif state.vise is not None:
        vise = scene.vise(state.vise)
        X_T2 = const(_clean(pin.SE3(vise.X_WG.rotation, np.array(
            [0.0, 0.0, vise.X_WG.translation[2] - vise.bed.top_z]))))
    if state.held_by is not None or state.vise is not None:
        N_s = ws.var("normal", 1, 0.0, n_max, 1.0)
    supports, closing = chain.fixture_joints(
        fr, problem, state, obj, X_WO=X_WO, X_WT_holder=X_T2, grip_holder=grip2,
        N_support=N_s, name="relax", scale=max(n_max / SCALE_MAX, 1.0))
    closing = _lifted(closing, lifter)
    loads = []
    for b in state.loads:
        region = next(r for r in scene.regions if r.obj == obj.name)
        bobj = scene.movable(b)
        lo, hi = np.array(region.lo), np.array(region.hi)
        if contact == "tool":  # where the load stands clear of the tool at its contact
            key = (task, obj.name, b, region)
            if key not in places:
                places[key] = clear_place(problem, task, obj.name, b, region)
            place = places[key]
            if place.empty:
                raise _NoPlaceError(place.note)
            lo, hi = np.array(place.lo), np.array(place.hi)
            if place.note:
                notes.append(place.note)
        uv = ws.var(f"place_{b}", 2, lo, hi, 0.5 * (lo + hi))
        X_R = const(_clean(obj.frame(region.frame)))
        p_base = X_R[0] + X_R[1] @ ca.vertcat(uv, 0)
        X_down = (p_base, X_R[1] @ ca.DM(_clean(flip).rotation))
        loads.append((Body(b, bobj.mass, p_base + X_R[1] @ ca.DM(bobj.com_O)),
                      chain.Joint(chain.SupportModel(), (b, obj.name), X_down,
                                  f"relax/{b}_load", f"the {b}")))
    chain.fixturing_chain(ws, 0, obj=Body(obj.name, obj.mass, ca.DM(obj.com_O)),
                          w_task_W=w_task, p_task=pF, loads=loads, supports=supports,
                          closing=closing, rec=rec)
    return forces, rec


class _Chains:
    """The chains of one action built once (``_build``), independent of the friction
    values and, lifted, of the envelopes' bounds: every program of ``check_action`` and
    every friction value of ``success_bound``'s bisection is a ``_Model`` of them. The
    scale is a variable within [0, ``SCALE_MAX``] that band programs fix at 1 by its
    bounds (and a lifted model's envelopes with it)."""

    def __init__(self, problem, contact, state, task, tool_grasp, lift, places=None):
        self.ws = ws = NLPWorkspace()
        self.band = task.stage.band
        self.lifter = _Lifter() if lift else None
        scale = ws.var("scale", 1, 0.0, SCALE_MAX, 1.0)
        #: what the relaxation assumed beyond the statics (a load's place clear of the tool)
        self.notes: list[str] = []
        _, rec = _build(ws, problem, contact, state, scale, task, tool_grasp, self.lifter,
                        self.notes, places)
        self.chain_of, self.what = rec.chain_of, rec.what
        self.X = ca.vertcat(*ws.x)
        self.P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        bounds = self.lifter.bounds if self.lifter is not None else {}
        self.bound_index = list(bounds)
        self.B = ca.vertcat(*(v for i in self.bound_index for v in bounds[i])) if bounds \
            else ca.SX(0, 1)
        # per term: whether an envelope bound enters it; the analysed rows of the others
        # per friction values (``_Model``)
        self.bounded = [bool(bounds) and ca.depends_on(gt, self.B) for gt in ws.g]
        self.analysed: dict[tuple, dict[int, list]] = {}
        self.g, self.g_scale = ca.vertcat(*ws.g), ca.vertcat(*ws.g_scale)
        self.x0 = np.concatenate(ws.x0)
        self.lbx, self.ubx = np.concatenate(ws.lbx), np.concatenate(ws.ubx)
        self.split = np.cumsum([v.numel() for v in ws.x])[:-1]
        self.scales = np.split(np.concatenate(ws.x_scale), self.split)
        self.index = dict(zip(ws.x_names, [0, *self.split.tolist()], strict=True))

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
    (the programs' variable bounds as well: ``program``)."""

    def __init__(self, chains: _Chains, problem, success, *, unit: bool = False,
                 relaxed: bool = False):
        self.chains = ch = chains
        self.ws, self.lifter, self.what = ch.ws, ch.lifter, ch.what
        self.p = param_values(problem, ch.ws, success=success)
        lb, ub = ch.lbx.copy(), ch.ubx.copy()
        if unit:
            lb[ch.index["scale"]] = ub[ch.index["scale"]] = 1.0
        if relaxed:
            lb[ch.index[f"{ch.band}_k0"]] = 0.0
        values = ca.DM([*self.p, *(v for i in ch.bound_index for v in (lb[i], ub[i]))])
        PB = ca.vertcat(ch.P, ch.B)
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

    def program(self, chains, mode: str, band_lo: float | None = None):
        """``mode`` max_scale | min_band | max_band over the terms of ``chains``;
        ``band_lo``: the band parameter's lower bound replaced (physical units). Returns
        (result, {variable: physical value}, [(term, normalised margin)])."""
        ch = self.chains
        keep = [lb for lb, c in ch.chain_of.items() if c in chains]
        kept = [any(t.name.startswith(lb) for lb in keep) for t in ch.ws.terms]
        lbx, ubx = ch.lbx.copy(), ch.ubx.copy()
        c = np.zeros(ch.X.numel())
        if mode == "max_scale":
            c[ch.index["scale"]] = -1.0
        else:
            if "scale" in ch.index:
                lbx[ch.index["scale"]] = ubx[ch.index["scale"]] = 1.0
            band = f"{ch.band}_k0"
            i = ch.index[band]
            s_band = ch.scales[ch.ws.x_names.index(band)][0]
            c[i] = (1.0 if mode == "min_band" else -1.0) * s_band
            if band_lo is not None:
                lbx[i] = band_lo / s_band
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
            if k and t.kind is TermKind.INEQ and "_mccormick_" not in t.name]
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
    if not _symmetric(stage) and not task.aligned:
        return _abstain(task, f"the {stage.name} stage is not symmetric about the task axis "
                              "(the exerter's free angle would have to be fixed)")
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
    if res.status is ConicStatus.INFEASIBLE and band_name and stage.required == 0.0:
        return _band_infeasible(problem, model, chains, task, lift, success)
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
    """A stage without a fixed part certified infeasible over its band: pruned. The reason
    gives the largest band value the chains hold with the band's lower bound dropped
    (itself a certified optimum), and the binding joint there."""
    stage = task.stage
    name = stage.band
    i = stage.params.index(name)
    unit = stage.units[i]
    lo, hi = stage.bounds[i]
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
