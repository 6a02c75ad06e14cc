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
  nothing only when the stage is symmetric about z_F (every wrench of the stage along z_F):
  otherwise the action is not pruned.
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

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force import chain
from lgp_force.chain import Body, FixtureState, Friction
from lgp_force.conic import ConicStatus, NotConicError, solve_socp
from lgp_force.frames import Pose, const
from lgp_force.kinematics import GRAVITY_W
from lgp_force.nlp import NLPWorkspace, TermKind
from lgp_force.params import mu_param_name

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


def _pose_offset(ws, name: str, X_WF: pin.SE3, spec) -> Pose:
    """The grasp frame of ``spec`` on frame F, its offset along the part a variable."""
    X_FT = _clean(spec.nominal_X_FT())
    h = ws.var(name, 1, *spec.h_range, float(np.mean(spec.h_range)))
    axis = np.array([1.0, 0.0, 0.0]) if spec.kind.value == "bar" else np.array([0, 0, 1.0])
    p_mid = X_FT.translation - axis * float(np.mean(spec.h_range))
    X = const(_clean(X_WF))
    p = X[0] + X[1] @ (ca.DM(p_mid) + ca.DM(axis) * h)
    return p, X[1] @ ca.DM(X_FT.rotation)


def _symmetric(stage) -> bool:
    return all(abs(w[i]) < 1e-12 for w in (stage.w0, *stage.basis) for i in (0, 1, 3, 4))


def _build(ws, problem, contact: str, state: FixtureState, scale) -> tuple[dict, dict]:
    """The chains on nominal frames into ``ws``; returns (stage parameters, descriptions)."""
    data, scene = problem.data, problem.scene
    task, gr = data.task, data.gripper
    fr = Friction(ws, scene.params)
    obj = scene.movable(task.obj)
    rec = chain.ChainRecord()
    X_WF = _clean(obj.frame(task.frame))
    flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
    frames: dict[str, Pose] = {}
    grip = tool_body = tool_grasp = None
    if contact == "grasp":
        frames["T"] = _pose_offset(ws, "h_exert", obj.frame(task.grasp.frame), task.grasp)
        grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
    elif contact in data.patches:
        X_H = _clean(X_WF * flip)
        frames["H"] = const(X_H)
        frames["T"] = const(_clean(X_H * data.patches[contact].X_TH.inverse()))
    else:
        tool = data.tool
        tobj = scene.movable(tool.name)
        X_J = _clean(X_WF * flip)
        X_Ot = _clean(X_J * tool.X_OJ.inverse())
        frames["J"] = const(X_J)
        frames["T"] = _pose_offset(ws, "h_tool", X_Ot * tobj.frame(tool.grasp.frame),
                                   tool.grasp)
        grip = ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max)
        tool_body = Body(tool.name, tobj.mass, ca.DM(X_Ot.act(np.asarray(tobj.com_O))))
        tool_grasp = chain.grasp_joint(fr, gr, tool.grasp, "exerter", tool.name, frames["T"],
                                       grip, "relax/tool_grasp",
                                       what=f"the grasp on the {tool.name}")
    w_F, forces = chain.stage_wrench(ws, 0, task.stage, scale=scale)
    R_F = ca.DM(X_WF.rotation)
    w_task = ca.vertcat(R_F @ w_F[0:3], R_F @ w_F[3:6])
    pF = ca.DM(X_WF.translation)
    effector = chain.exertion_joint(fr, problem, contact, "exerter", obj.name, frames, grip,
                                    "relax")
    chain.exertion_chain(ws, 0, w_task_W=w_task, p_task=pF, contact=effector,
                         X_WT=frames["T"], tool=tool_body, tool_grasp=tool_grasp, rec=rec)
    # -- the fixture
    X_WO = const(pin.SE3.Identity())
    X_T2, grip2, N_s = None, None, 0.0
    n_max = SCALE_MAX * (obj.mass + sum(scene.movable(b).mass for b in state.loads)) * \
        float(np.linalg.norm(GRAVITY_W)) + sum(max(abs(lo), abs(hi)) for lo, hi in
                                               task.stage.bounds)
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
    loads = []
    for b in state.loads:
        region = next(r for r in scene.regions if r.obj == obj.name)
        bobj = scene.movable(b)
        uv = ws.var(f"place_{b}", 2, np.array(region.lo), np.array(region.hi),
                    0.5 * (np.array(region.lo) + np.array(region.hi)))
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


def _margins(ws: NLPWorkspace, x, p) -> list[tuple[str, float]]:
    """Normalised margin of every inequality term at ``x`` (as ``term_margins``)."""
    X, P = ca.vertcat(*ws.x), ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
    g, sc = (np.array(v).ravel() for v in ca.Function(
        "m", [X, P], [ca.vertcat(*ws.g), ca.vertcat(*ws.g_scale)])(x, p))
    out, i = [], 0
    for t in ws.terms:
        if t.kind is TermKind.INEQ:
            out.append((t.name, float(np.min(g[i:i + t.size] / (np.abs(sc[i:i + t.size]) +
                                                                 1e-12)))))
        i += t.size
    return out


def _abstain(task, why: str) -> RelaxationResult:
    return RelaxationResult(True, False, np.inf, task.stage.required, np.nan, "", None,
                            f"not pruned: {why}")


def check_action(problem, contact: str, state: FixtureState, *,
                 success: float | None = None) -> RelaxationResult:
    """Solve ``max s`` s.t. both chains hold ``s w0 + sum F_i b_i``; then, at ``s = 1``,
    the band parameter's least and largest feasible value. Each is a second-order-cone
    program solved by Clarabel (``conic.solve_socp``). Only a certified optimum below 1
    prunes (``feasible=False``); anything the solver cannot certify, a non-conic term or
    an asymmetric stage counts as feasible (``proven=False``). ``success``
    (robust planning, DESIGN section 6): every uncertain friction at the value it exceeds
    with probability ``success`` (its ``1 - success`` quantile). A plan that succeeds with
    probability >= P needs every pair's friction m_k with P(mu >= m_k) >= P (the product
    of the pairs' probabilities is at most each one), and every term is monotone in mu:
    so ``success = P`` keeps pruning sound for ``min_success = P``, and ``success =
    1e-9`` (the most favourable value) for the most robust plan."""
    task = problem.data.task
    stage = task.stage
    if not _symmetric(stage):
        return _abstain(task, f"the {stage.name} stage is not symmetric about the task axis "
                              "(the exerter's free angle would have to be fixed)")
    # both chains together; if that is not conic, each chain alone (dropping the other
    # chain's terms only enlarges the feasible set: still an outer bound)
    why = ""
    for chains in (("exertion", "fixturing"), ("exertion",), ("fixturing",)):
        try:
            res = _solve(problem, contact, state, chains, success)
        except NotConicError as exc:
            why = str(exc)
            continue
        if len(chains) == 2 or not res.feasible:
            return res
    return _abstain(task, f"{why} (an object-relative frame multiplies a variable force; no "
                          "convex outer bound of both chains is claimed, and neither chain "
                          "alone is infeasible)")


def _solve(problem, contact: str, state: FixtureState, chains, success: float | None
           ) -> RelaxationResult:
    """The relaxation with the terms of ``chains`` (raises ``NotConicError``)."""
    task = problem.data.task
    stage = task.stage
    results = {}
    modes = ["max_scale"] + (["min_band", "max_band"] if stage.band else [])
    for mode in modes:
        ws = NLPWorkspace()
        scale = ws.var("scale", 1, 0.0, SCALE_MAX, 1.0) if mode == "max_scale" else 1.0
        forces, rec = _build(ws, problem, contact, state, scale)
        what = rec.what
        keep = [lb for lb, c in rec.chain_of.items() if c in chains]
        if mode == "max_scale":
            objective = -scale
        else:
            objective = forces[stage.band] if mode == "min_band" else -forces[stage.band]
        p = mu_values(problem, ws, success=success)
        X = ca.vertcat(*ws.x)
        P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        terms = [(t.name, ca.substitute(g, P, ca.DM(p)), t.kind is TermKind.EQ)
                 for t, g in zip(ws.terms, ws.g, strict=True)
                 if any(t.name.startswith(lb) for lb in keep)]
        res = solve_socp(ca.substitute(objective, P, ca.DM(p)), X, np.concatenate(ws.lbx),
                         np.concatenate(ws.ubx), np.concatenate(ws.x0), terms)
        split = np.cumsum([v.numel() for v in ws.x])[:-1]
        scales = np.split(np.concatenate(ws.x_scale), split)
        names = dict(zip(ws.x_names, [v * s for v, s in zip(
            np.split(res.x, split), scales, strict=True)], strict=True)) if res.x.size else {}
        margins = [(nm, m) for nm, m in _margins(ws, res.x, p)
                   if any(nm.startswith(lb) for lb in keep)] if res.x.size else []
        results[mode] = (res, names, margins, what, p, ws)
    res, parts, margins, what, p, ws = results["max_scale"]
    proven = res.status is ConicStatus.OPTIMAL
    s_max = float(parts["scale"][0]) if proven else np.inf
    band_name = stage.band
    F_at = float(parts[f"{band_name}_k0"][0]) if proven and band_name else np.nan
    binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
    feasible = (not proven) or s_max >= 1.0 + 1e-6
    band = None
    if proven and feasible and band_name:
        lo_r, hi_r = results["min_band"][0], results["max_band"][0]
        if lo_r.status is ConicStatus.OPTIMAL and hi_r.status is ConicStatus.OPTIMAL:
            band = (float(results["min_band"][1][f"{band_name}_k0"][0]),
                    float(results["max_band"][1][f"{band_name}_k0"][0]))
    reason = ""
    if not feasible:
        label = max((lb for lb in what if binding.startswith(lb)), key=len, default="")
        desc = what.get(label, binding)
        unit = task.required_unit
        at = ""
        if band_name:
            b_unit = stage.units[stage.params.index(band_name)]
            at = f" at the largest feasible {band_name} of {F_at:.1f} {b_unit}"
        keys = _friction_keys(problem, ws, label or binding, success)
        reason = (f"{desc} resists at most {s_max * stage.required:.3f} {unit}{at}; "
                  f"{stage.required:.3f} {unit} of {task.what} is required"
                  + (f" ({keys})" if keys else "") + " (certified by a conic solver)")
    return RelaxationResult(feasible, proven, s_max, stage.required, F_at, binding, band,
                            reason)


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


def mu_values(problem, ws: NLPWorkspace, *, success: float | None = None) -> np.ndarray:
    """Friction for every ``mu_<a>_<b>`` parameter of a workspace, in its order: the
    nominal value, or (``success``) the value each uncertain pair exceeds with that
    probability."""
    P = problem.scene.params
    table = {}
    for k in P.keys():
        if k.startswith("friction."):
            spec = P.param(k).dist
            uncertain = spec is not None and spec.model.value != "fixed"
            table[mu_param_name(k)] = _at(spec, success) if success is not None and \
                uncertain else P[k]
    return np.array([table[n] for n in ws.p_names])


__all__ = ["RelaxationResult", "check_action", "mu_values"]
