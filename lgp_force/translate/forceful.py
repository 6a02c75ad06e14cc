"""The forceful modes: EXERT_WRENCH (a grasp, a hand patch) and TOOL_WRENCH (a tool).

A forceful action is the effector's contact geometry on the task (``_grasp_contact``,
``_patch_contact``, ``_tool_contact``), the stage's wrench applied to the object at the
task frame F, and both forceful chains of DESIGN section 3 (``lgp_force.physics.chain``):
the exertion chain from the contact to the acting arm's joints, and the fixturing chain
from the object to its fixture, resolved from the object's state at this keyframe
(``chain.FixtureState``: a holding arm, the vise, the support's friction, loads on it).

The task is the action's schema's (``DomainData.task_for``): its frame may slide along
the part (``offset_range``: a variable u), a tool's contact frame may be aligned with it
(``aligned``), and an action that continues an earlier one (``follows``) moves the tool by
its ``stroke`` along that contact frame's x axis: ``p_J = p_C + s x_C``, ``R_J = R_C``,
the contact frame C staying on the face (the motion between the two keyframes is that
straight TCP line).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.robot import MAX_OPENING_M
from lgp_force.nlp.kinematics import GRAVITY_W
from lgp_force.physics import chain
from lgp_force.physics.chain import Body
from lgp_force.physics.frames import Pose, compose, const
from lgp_force.translate.records import (
    AuxPose,
    AuxSpec,
    ContactGeometry,
    Step,
    fixture_state,
    grasp_contact,
    grip_var,
    load_joint,
    patch_on_face,
)
from skeletons import ModeKind

#: a frame turned over (its z axis reversed): a contact frame pressed on a face
FLIP = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))


def forceful(tr, step: Step, mode) -> None:
    """The forceful action of ``mode`` by ``step``'s robot (module docstring; ``tr``: the
    translator): contact, stage wrench, exertion and fixturing chains, the records."""
    ws, k, name, rec, robot = step.ws, step.k, step.name, step.rec, step.robot
    w = step.walk
    task = tr.problem.data.task_for(rec.action.schema_name)
    oname = mode.arg("obj")
    contact = "tool" if mode.kind is ModeKind.TOOL_WRENCH else mode.arg("contact")
    state = fixture_state(w.objects, oname)
    if not state.names(mode.arg("fixture")):  # the planner skips such skeletons
        raise ValueError(f"{name}: the skeleton names fixture {mode.arg('fixture')!r} "
                         f"but the object's state says {state.label}")
    rec.contact, rec.fixture = contact, state.label
    X_WF, X_FF, prev = _task_frame(tr, step, task, oname, contact)
    X_WT = tr.tcp(robot, w.q_cur[robot])
    frames: dict[str, Pose] = {"T": X_WT}
    tool_body = tool_grasp = None
    step.kf.contacts.add((robot, oname))
    if contact == "grasp":
        grip = _grasp_contact(tr, step, task, oname, X_WT)
    elif contact in tr.problem.data.patches:
        grip = None
        frames["H"] = _patch_contact(tr, step, task, contact, oname, X_WF, X_FF, X_WT)
    else:
        grip, tool_body, tool_grasp, frames["J"] = _tool_contact(
            tr, step, task, oname, X_WF, X_FF, prev, X_WT)
    gr = tr.problem.data.gripper
    if grip is not None:
        ws.add_cost(f"{name}/grip_{robot}", (grip - gr.grip_max) / gr.grip_max, 0.01)
        rec.forces[f"grip_{robot}"] = grip
    # -- the stage's wrench, applied TO the object at the task frame F
    w_F, forces = chain.stage_wrench(ws, k, task.stage)
    rec.forces.update(forces)
    if task.stage.band is not None:
        rec.band_var = f"{task.stage.band}_k{k}"
        rec.band = (task.stage.band, task.stage.units[task.stage.params.index(task.stage.band)])
    w_task_W = ca.vertcat(X_WF[1] @ w_F[0:3], X_WF[1] @ w_F[3:6])
    # -- the exertion chain
    effector = chain.exertion_joint(tr.friction(ws), tr.problem, contact, robot, oname,
                                    frames, grip, name, task=task)
    w_ee = chain.exertion_chain(ws, k, w_task_W=w_task_W, p_task=X_WF[0], contact=effector,
                                X_WT=X_WT, tool=tool_body, tool_grasp=tool_grasp,
                                rec=rec.chain)
    w_fix = _fixturing(tr, step, task, state, oname, w_task_W, X_WF[0])
    rec.task_wrench_W = w_task_W
    rec.task_point_W = X_WF
    rec.ee_wrench_W[robot] = w_ee
    rec.torques[robot] = tr.torque_terms(ws, k, name, robot, w.q_cur[robot], w_ee)
    if state.held_by is not None:
        rec.ee_wrench_W[state.held_by] = w_fix
        rec.torques[state.held_by] = tr.torque_terms(ws, k, name, state.held_by,
                                                     w.q_cur[state.held_by], w_fix)


def _task_frame(tr, step: Step, task, oname: str, contact: str):
    """The task frame F in the world (SX), its numeric pose in the object's frame for the
    seeds (the offset at mid range), and the earlier action's contact this one continues
    (``ForcefulTask.follows``: (X_WF, X_WC, q) of that action, else None)."""
    st = step.walk.objects[oname]
    obj = tr.problem.scene.movable(oname)
    X_WF = compose(st.pose, const(obj.frame(task.frame)))
    X_FF = obj.frame(task.frame)
    prev = st.last_task if task.follows else None
    if task.follows and (prev is None or contact != "tool"):
        raise ValueError(f"{step.name}: continues {task.follows!r} with a tool, but no tool "
                         f"acted on {oname} before")
    if task.offset_range is not None:
        lo, hi = task.offset_range
        axis_F = np.asarray(task.offset_axis, float)
        X_FF = X_FF * pin.SE3(np.eye(3), 0.5 * (lo + hi) * axis_F)
        if prev is None:
            u = step.ws.var(f"offset_{oname}_k{step.k}", 1, lo, hi, 0.5 * (lo + hi))
            X_WF = (X_WF[0] + X_WF[1] @ ca.DM(axis_F) * u, X_WF[1])
    if prev is not None:
        X_WF = prev[0]
    return X_WF, X_FF, prev


def _grasp_contact(tr, step: Step, task, oname: str, X_WT: Pose):
    """The pads on the task's part (its ``GraspSpec``), opened to approach and retreat
    along z_T; returns the grip force variable."""
    ws, k, robot, kf = step.ws, step.k, step.robot, step.kf
    spec = task.grasp
    h = ws.var(f"h_{spec.part.replace('/', '_')}_k{k}", 1, *spec.h_range,
               np.mean(spec.h_range))
    tr.grasp_geometry(ws, k, step.name, spec, step.walk.objects[oname].pose, X_WT, h)
    grip = grip_var(ws, tr.problem.data.gripper, robot, k)

    def seed(rng, num_pose, num_X_TO, spec=spec, oname=oname, robot=robot):
        return [tr.seed_tcp(spec, num_pose[oname], robot, rng)]

    step.seed(robot, seed)
    step.rec.geometry.append(grasp_contact(robot, oname, spec))
    kf.exempt.add((robot, spec.part))
    step.walk.opening[robot] = spec.width
    kf.aux.append(AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
    kf.aux.append(AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
    kf.released.append((robot, oname, spec.part))
    return grip


def _patch_contact(tr, step: Step, task, contact: str, oname: str, X_WF: Pose, X_FF,
                   X_WT: Pose) -> Pose:
    """The hand patch ``contact`` (palm, fingertips) pressed on the task face, approached
    and left along z_T at the patch's opening; returns the patch frame H in the world."""
    robot, kf = step.robot, step.kf
    patch = tr.problem.data.patches[contact]
    X_WH = compose(X_WT, const(patch.X_TH))
    patch_on_face(step.ws, step.k, f"{step.name}/{contact}", X_WH, X_WF)

    def seed(rng, num_pose, num_X_TO, oname=oname, X_FF=X_FF, patch=patch):
        yaw = rng.uniform(-np.pi, np.pi)
        X_H = num_pose[oname] * X_FF * FLIP * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw),
                                                      np.zeros(3))
        return [X_H * patch.X_TH.inverse()]

    step.seed(robot, seed)
    step.rec.geometry.append(ContactGeometry("patch", robot, oname, task.face_part, "hand",
                                             X_WH))
    kf.exempt.add((robot, task.face_part))
    step.walk.opening[robot] = patch.opening
    kf.aux.append(AuxSpec(robot, "pre", X_WT[1][:, 2], patch.opening, oname, None))
    kf.aux.append(AuxSpec(robot, "post", X_WT[1][:, 2], patch.opening, oname, None))
    return X_WH


def _tool_contact(tr, step: Step, task, oname: str, X_WF: Pose, X_FF, prev, X_WT: Pose):
    """The carried tool's contact frame J on the task face (or, continuing an earlier
    action, moved by its stroke from that contact C); the tool made and broken along its
    approach direction, in hand. Returns the grip variable, the tool as a chain body, the
    grasp on it as a chain joint, and the contact frame in the world."""
    ws, k, name, robot, kf, rec = step.ws, step.k, step.name, step.robot, step.kf, step.rec
    w = step.walk
    tool = tr.problem.data.tool
    tst = w.objects[tool.name]
    X_WOt = compose(X_WT, tst.X_TO)
    X_WJ = compose(X_WOt, const(tool.X_OJ))
    X_CJ = pin.SE3.Identity()  # the tool joint's target in the contact frame
    if prev is None:
        patch_on_face(ws, k, f"{name}/tool", X_WJ, X_WF)
        if task.aligned:  # x_J along x_F (0.9 keeps the branch)
            ws.eq(f"{name}/tool_aligned", ca.dot(X_WJ[1][:, 0], X_WF[1][:, 1]), k)
            ws.ineq(f"{name}/tool_aligned_sign", ca.dot(X_WJ[1][:, 0], X_WF[1][:, 0]) - 0.9,
                    k)
        X_WC = X_WJ
    else:  # the stroke: J moved by s along x_C from the contact frame C
        X_WC = prev[1]
        lo, hi = task.stroke
        stroke = ws.var(f"stroke_{tool.name}_k{k}", 1, lo, hi, lo)
        ws.eq(f"{name}/stroke_line", X_WJ[0] - (X_WC[0] + stroke * X_WC[1][:, 0]), k)
        E = X_WC[1].T @ X_WJ[1]
        ws.eq(f"{name}/stroke_orientation",
              ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]), k)
        ws.ineq(f"{name}/stroke_orientation_sign", ca.trace(E) - 2.0, k)
        X_CJ = pin.SE3(np.eye(3), np.array([lo, 0.0, 0.0]))
    gr = tr.problem.data.gripper
    grip = grip_var(ws, gr, robot, k)
    t_obj = tr.problem.scene.movable(tool.name)
    tool_body = Body(tool.name, t_obj.mass, X_WOt[0] + X_WOt[1] @ ca.DM(t_obj.com_O))
    tool_grasp = chain.grasp_joint(tr.friction(ws), gr, tst.grasp or tool.grasp, robot,
                                   tool.name, X_WT, grip, f"{name}/tool_grasp",
                                   what=f"the grasp on the {tool.name}")

    def seed(rng, num_pose, num_X_TO, oname=oname, X_FF=X_FF, X_CJ=X_CJ, tool=tool,
             aligned=task.aligned):
        yaw = 0.0 if aligned else rng.uniform(-np.pi, np.pi)
        X_J = num_pose[oname] * X_FF * FLIP * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw),
                                                      np.zeros(3)) * X_CJ
        return [X_J * tool.X_OJ.inverse() * num_X_TO[tool.name].inverse()]

    step.seed(robot, seed)
    rec.contacts.append((tool.name, oname))
    if (task.tool_contact or tool.contact) == "rigid":  # J on the face, parts touching
        rec.geometry.append(ContactGeometry("rigid", robot, oname, task.face_part,
                                            list(tool.contact_parts), X_WC))
    else:
        rec.geometry.append(ContactGeometry("patch", robot, oname, task.face_part,
                                            tool.contact_parts[0], X_WC))
    for part in tool.contact_parts:
        kf.exempt_parts.add(frozenset((part, task.face_part)))
    kf.touching.add(frozenset((tool.name, oname)))
    # the tool makes (breaks) the contact along its approach direction, in hand; a
    # continued contact was made by the stroke (from the earlier keyframe's q), one kept
    # for the next action is not broken here
    axis = X_WC[1] @ ca.DM(tool.approach_J)
    roles = (("pre",) if prev is None else ()) + (("post",) if task.retreat else ())
    for role in roles:
        kf.aux.append(AuxSpec(robot, role, axis, w.opening[robot], None, tool.name,
                              X_TO=tst.X_TO, touching=((tool.name, oname),)))
    if prev is not None:
        rec.aux.append(AuxPose(robot, "pre", prev[2], w.opening[robot], None, tool.name,
                               axis))
    w.objects[oname].last_task = (X_WF, X_WC, w.q_cur[robot])
    return grip, tool_body, tool_grasp, X_WC


def _fixturing(tr, step: Step, task, state, oname: str, w_task_W, p_task):
    """The fixturing chain of the object: its support (the normal force, bounded by the
    stage's force plus the weights, a variable when a holder or the vise takes the
    rest), the holding arm's grasp or the vise's, and the loads on it; returns the wrench
    the holding arm's hand exerts (its torques are the caller's)."""
    ws, k, name, rec = step.ws, step.k, step.name, step.rec
    w = step.walk
    P = tr.problem
    gr = P.data.gripper
    obj = P.scene.movable(oname)
    X_WO = w.objects[oname].pose
    X_WT2, grip2, N_support = None, None, 0.0
    n_max = task.stage.force_max + (obj.mass + sum(
        P.scene.movable(b).mass for b in state.loads)) * float(np.linalg.norm(GRAVITY_W))
    if state.held_by is not None:
        X_WT2 = tr.tcp(state.held_by, w.q_cur[state.held_by])
        grip2 = grip_var(ws, gr, state.held_by, k)
        ws.add_cost(f"{name}/grip_{state.held_by}", (grip2 - gr.grip_max) / gr.grip_max,
                    0.01)
        rec.forces[f"grip_{state.held_by}"] = grip2
        step.kf.contacts.add((state.held_by, oname))
    elif state.vise is not None:
        X_WT2 = const(P.scene.vise(state.vise).X_WG)
    if state.held_by is not None or state.vise is not None:
        # the support pushes back at most the stage's force plus the weights (more would
        # have to be pulled down again by the fixture)
        N_support = ws.var(f"normal_{oname}_k{k}", 1, 0.0, n_max, 0.5 * n_max, scale=n_max)
        ws.add_cost(f"{name}/normal_reg", N_support / 100.0, 1e-4)
    supports, closing = chain.fixture_joints(
        tr.friction(ws), P, state, obj, X_WO=X_WO, X_WT_holder=X_WT2, grip_holder=grip2,
        N_support=N_support, name=name, scale=max(n_max, 1.0))
    loads = [load_joint(P, w.objects, b, oname, name) for b in state.loads]
    return chain.fixturing_chain(
        ws, k, obj=Body(oname, obj.mass, X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)),
        w_task_W=w_task_W, p_task=p_task, loads=loads, supports=supports, closing=closing,
        rec=rec.chain)
