"""Statics relaxation of one forceful action: can its two chains hold the task at all?

The forceful-chain terms of ``translate.push_twist_chain`` evaluated on *nominal* frames
(object upright, grasps at mid height, hand axis along the cap axis), with the arm's
kinematics, torque limits and collisions dropped, and the twist torque ``tau`` made a
variable to *maximise*. For the round parts of this domain (push along and twist about the
part's axis) the chain terms do not depend on the free grasp angles, so the nominal frames
lose nothing; dropping constraints only enlarges the feasible set. Every term is a
second-order cone in (F, N, tau) (limit surfaces multiplied out), solved by Clarabel with a
certified optimum (``conic.py``): ``tau_max < required`` proves every skeleton containing
this action infeasible (sound pruning, DESIGN section 4), and the binding term gives the
readable reason. (IPOPT's ``Infeasible_Problem_Detected`` is a local statement, not a
proof; it is no longer used here.)
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.conic import ConicStatus, solve_socp
from lgp_force.frames import const
from lgp_force.nlp import NLPWorkspace
from lgp_force.params import mu_param_name
from lgp_force.translate import fixture_kind, push_twist_chain


@dataclass(frozen=True)
class RelaxationResult:
    feasible: bool
    tau_max: float  # largest twist [N m] both chains can hold
    push_at_tau_max: float  # push force [N] at that optimum
    tau_required: float
    binding_term: str  # the term at its limit at the optimum
    push_band: tuple[float, float] | None  # feasible push range at the required twist
    reason: str


def _rx(angle):
    return pin.SE3(pin.rpy.rpyToMatrix(angle, 0.0, 0.0), np.zeros(3))


def nominal_frames(problem, contact: str, fixture: str) -> dict:
    obj = problem.scene.movable(problem.data.task.obj)
    task = problem.data.task
    X_WO = pin.SE3.Identity()
    X_top = X_WO * obj.frame(task.frame)
    down = _rx(np.pi)
    frames = {"O": const(X_WO)}
    if contact == "grasp":
        X_T = X_WO * obj.frame(task.grasp.frame) * pin.SE3(np.eye(3), np.array(
            [0, 0, np.mean(task.grasp.h_range)])) * down
        frames["T"] = const(X_T)
        frames["C"] = const(pin.SE3(X_T.rotation, X_top.translation))
    elif contact in ("palm", "fingertips"):
        X_H = X_top * down
        frames["H"] = const(X_H)
        frames["T"] = const(X_H * problem.data.patches[contact].X_TH.inverse())
        frames["C"] = const(X_H)
    else:
        tool = problem.data.tool
        tobj = problem.scene.movable(tool.name)
        X_Ot = pin.SE3(np.eye(3), X_top.translation)
        X_OT = tobj.frame(tool.grasp.frame) * pin.SE3(np.eye(3), np.array(
            [0, 0, np.mean(tool.grasp.h_range)])) * down
        X_tip = X_Ot * tool.X_OTip
        frames.update(Otool=const(X_Ot), T=const(X_Ot * X_OT), Tip=const(X_tip),
                      C=const(pin.SE3(X_tip.rotation, X_top.translation)))
    kind = fixture_kind(problem, fixture)
    if kind == "second_arm":
        g = problem.data.grasps[obj.name]
        R = np.column_stack([[0, 0, 1.0], [0, 1.0, 0], [-1.0, 0, 0]])
        X_T2 = X_WO * obj.frame(g.frame) * pin.SE3(R, np.array([0, 0, np.mean(g.h_range)]))
        frames["T2"] = const(X_T2)
    elif kind == "vise":
        vise = problem.scene.vise(fixture)
        X_rel = pin.SE3(vise.X_WG.rotation, np.array([0, 0, vise.X_WG.translation[2]]))
        frames["G"] = const(X_rel)
    return frames


def _margins(ws: NLPWorkspace, x, p) -> list[tuple[str, float]]:
    """Normalised margin of every term at ``x`` (as ``CompiledNLP.term_margins``)."""
    X, P = ca.vertcat(*ws.x), ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
    g, sc = (np.array(v).ravel() for v in ca.Function(
        "m", [X, P], [ca.vertcat(*ws.g), ca.vertcat(*ws.g_scale)])(x, p))
    out, i = [], 0
    for t in ws.terms:
        out.append((t.name, float(np.min(g[i:i + t.size] / (np.abs(sc[i:i + t.size]) +
                                                             1e-12)))))
        i += t.size
    return out


def check_action(problem, contact: str, fixture: str) -> RelaxationResult:
    """Solve max tau s.t. the chains hold; then the push band at the required twist.

    Each is a second-order-cone program solved by Clarabel (``conic.solve_socp``): an
    optimum is certified, and an infeasible band end comes with a certificate. Only a
    certified optimum below the required twist prunes (``feasible=False``); anything the
    solver cannot certify counts as feasible.
    """
    task = problem.data.task
    gr = problem.data.gripper
    results = {}
    for mode in ("max_tau", "min_push", "max_push"):
        ws = NLPWorkspace()
        F = ws.var("push", 1, task.push_min, task.push_max, 0.5 * (task.push_min +
                                                                   task.push_max))
        if mode == "max_tau":
            tau = ws.var("tau", 1, 0.0, 100.0, task.twist)
            objective = -tau
        else:
            tau = ca.DM(task.twist)
            objective = F if mode == "min_push" else -F
        grip = {
            "exert": ws.var("grip_exert", 1, gr.grip_min, gr.grip_max, gr.grip_max),
            "fixture": ws.var("grip_fixture", 1, gr.grip_min, gr.grip_max, gr.grip_max),
        }
        N_s = 0.0
        if fixture_kind(problem, fixture) != "surface":
            N_s = ws.var("normal", 1, 0.0, 1e3, task.push_max)
        frames = nominal_frames(problem, contact, fixture)
        push_twist_chain(ws, problem, 0, "relax", contact=contact, fixture=fixture,
                         frames=frames, F=F, tau=tau, grip=grip, N_surface=N_s)
        p = mu_values(problem, ws)
        X = ca.vertcat(*ws.x)
        P = ca.vertcat(*ws.p) if ws.p else ca.SX(0, 1)
        terms = [(t.name, ca.substitute(g, P, ca.DM(p)))
                 for t, g in zip(ws.terms, ws.g, strict=True)]
        res = solve_socp(ca.substitute(objective, P, ca.DM(p)), X, np.concatenate(ws.lbx),
                         np.concatenate(ws.ubx), np.concatenate(ws.x0), terms)
        names = dict(zip(ws.x_names, np.split(res.x, np.cumsum([v.numel() for v in ws.x])[:-1]),
                         strict=True)) if res.x.size else {}
        results[mode] = (res, names, _margins(ws, res.x, p) if res.x.size else [])
    res, parts, margins = results["max_tau"]
    proven = res.status is ConicStatus.OPTIMAL
    tau_max = float(parts["tau"][0]) if proven else 0.0
    F_at = float(parts["push"][0]) if proven else float("nan")
    binding = min(margins, key=lambda nm: nm[1])[0] if margins else ""
    # only a certified optimum prunes: anything else counts as feasible
    feasible = (not proven) or tau_max >= task.twist * (1 + 1e-6)
    band = None
    lo_r, hi_r = results["min_push"][0], results["max_push"][0]
    if proven and feasible and lo_r.status is ConicStatus.OPTIMAL and \
            hi_r.status is ConicStatus.OPTIMAL:
        band = (float(results["min_push"][1]["push"][0]),
                float(results["max_push"][1]["push"][0]))
    what = binding.split("/", 1)[-1].replace("_", " ")
    reason = (f"{what} resists at most {tau_max:.3f} N m at the largest feasible push of "
              f"{F_at:.1f} N; {task.twist:.3f} N m is required (certified by a conic "
              f"solver)")
    return RelaxationResult(feasible, tau_max, F_at, task.twist, binding, band,
                            "" if feasible else reason)


def mu_values(problem, ws: NLPWorkspace) -> np.ndarray:
    """Nominal friction for every ``mu_<a>_<b>`` parameter of a workspace, in its order."""
    P = problem.scene.params
    table = {mu_param_name(k): P[k] for k in P.keys() if k.startswith("friction.")}
    return np.array([table[n] for n in ws.p_names])
