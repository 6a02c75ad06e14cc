"""Approach and retreat poses: every contact made or broken has one (phase 2).

For each ``AuxSpec`` a keyframe's modes declare: the keyframe pose with the approach's
(retreat's) gripper opening, which must be clear too (in both phases); and, in phase 2,
a configuration with the TCP ``s in [STANDOFF, STANDOFF_MAX]`` back along the contact's
approach axis and the keyframe's orientation (``aux_pose``), clear of everything, with
the payload's terms when it carries something. A retreat pose is the arm's configuration
for the following keyframes. The motion between it and the keyframe is a straight TCP
line (``lgp_force.motion.paths``).
"""

from __future__ import annotations

import casadi as ca

from lgp_force.nlp.clearance import COLLISION_MARGIN
from lgp_force.physics.frames import compose
from lgp_force.translate.records import AuxPose, AuxSpec, Step

#: least and largest TCP travel of an approach / retreat segment [m]
STANDOFF = 0.05
STANDOFF_MAX = 0.12


def aux_pose(tr, step: Step, *, robot: str, role: str, q_k, axis_W, opening: float,
             touch, carried) -> ca.SX:
    """A configuration with the TCP ``s`` (>= ``STANDOFF``) back along the contact's
    approach direction ``axis_W`` (unit, world; the TCP moves along +axis to make the
    contact) and the keyframe's orientation: ``p_T(q_a) = p_T(q_k) - s axis_W``,
    ``R_T(q_a) = R_T(q_k)`` (the skew part of ``R_a^T R_k`` zero, its trace >= 2)."""
    ws, k, name = step.ws, step.k, step.name
    rm = tr.robots[robot]
    qa = ws.var(f"q_{robot}_k{k}_{role}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                rm.q_home)
    s = ws.var(f"standoff_{robot}_k{k}_{role}", 1, STANDOFF, STANDOFF_MAX, STANDOFF)
    pk, Rk = tr.tcp(robot, q_k)
    pa, Ra = tr.tcp(robot, qa)
    ws.eq(f"{name}/{robot}_{role}_line", pa - (pk - s * axis_W), k)
    E = Ra.T @ Rk
    ws.eq(f"{name}/{robot}_{role}_orientation",
          ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]), k)
    ws.ineq(f"{name}/{robot}_{role}_orientation_sign", ca.trace(E) - 2.0, k)
    ws.add_cost(f"{name}/{robot}_{role}_standoff", (s - STANDOFF) / STANDOFF, 0.01)
    ws.add_cost(f"{name}/{robot}_{role}_displacement", qa - q_k, 0.05)
    step.rec.aux.append(AuxPose(robot, role, qa, opening, touch, carried, axis_W))
    return qa


def aux_from_spec(tr, step: Step, spec: AuxSpec) -> None:
    """The terms of one declared approach / retreat (module docstring): the keyframe at
    the segment's opening in both phases (measured on the two-arm bottle: without it in
    phase 1, the right hand's open fingers were in the left hand at every phase-1
    solution, so phase 2 was the joint NLP, 18-42 iterations, where the frozen one needs a
    few); with the walk's ``approach`` (phase 2) the pose itself."""
    w, rec, k = step.walk, step.rec, step.k
    robot = spec.robot
    op = dict(w.opening)
    op[robot] = spec.opening
    if spec.opening != rec.opening[robot]:
        objs, rules = _states(tr, step, spec, None)
        tr.clearance(step.ws, f"k{k}.{robot}.{spec.role}.at", k, rec.q, op, objs, rules,
                     margin=COLLISION_MARGIN)
    if not w.approach:
        return
    qa = aux_pose(tr, step, robot=robot, role=spec.role, q_k=rec.q[robot],
                  axis_W=spec.axis_W, opening=spec.opening, touch=spec.touch,
                  carried=spec.carried)
    q_aux = dict(w.q_cur)
    q_aux[robot] = qa
    objs, rules = _states(tr, step, spec, qa)
    tr.clearance(step.ws, f"k{k}.{robot}.{spec.role}", k, q_aux, op, objs, rules,
                 margin=COLLISION_MARGIN)
    if spec.carried is not None:
        tr.payload_terms(step.ws, k, f"{step.name}/{spec.role}", robot, qa, spec.carried,
                         tr.tcp(robot, qa), objs[spec.carried].pose, rec,
                         grip=rec.forces.get(f"grip_{robot}"), record=False,
                         spec=objs[spec.carried].grasp)
    if spec.role == "post":
        w.q_cur[robot] = qa


def _states(tr, step: Step, spec: AuxSpec, q_arm):
    """The objects' states and clearance rules along the segment of ``spec``, with the arm
    at ``q_arm`` (None: at the keyframe): what it carries rides on its TCP, its hand may
    touch what it approaches, every held or carried object touches its holder."""
    robot = spec.robot
    objs = {o: st.copy() for o, st in step.walk.objects.items()}
    if spec.carried is not None and q_arm is not None:
        st = objs[spec.carried]
        st.X_TO = spec.X_TO if spec.X_TO is not None else st.X_TO
        st.pose = compose(tr.tcp(robot, q_arm), st.X_TO)
        st.carried_by = robot
    contacts = {(robot, spec.touch)} if spec.touch else set()
    for o, st in objs.items():
        holder = st.carried_by or st.held_by
        if holder is not None:
            contacts.add((holder, o))
    touching = {frozenset(p) for p in spec.touching}
    return objs, tr.rules(objs, contacts, touching=touching,
                          closed=frozenset(step.walk.closed))
