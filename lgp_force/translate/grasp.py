"""The grasp modes: pick (GRASP, or GRASP_AS with a named grasp) and hold (HOLD).

The pads close on the grasp part (``KeyframeTranslator.grasp_geometry``); the hand
approaches along its z axis with the fingers open. A pick carries the object from then on
(its pose rides on the TCP, the payload's grasp and torques are terms) and lifts it along
+z_W; a hold keeps it where it is, as a fixture for another arm's forceful action.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from lgp_force.model.robot import MAX_OPENING_M
from lgp_force.physics.frames import compose, inverse
from lgp_force.translate.records import AuxSpec, Step, grasp_contact, h_seed
from skeletons import ModeKind

#: a carried object is lowered onto (lifted off) its support along -z_W (+z_W)
DOWN = np.array([0.0, 0.0, -1.0])


def grasp_mode(tr, step: Step, mode) -> None:
    """A pick or a hold by ``step``'s robot (``tr``: the ``KeyframeTranslator``)."""
    ws, k, name, rec, kf, robot = step.ws, step.k, step.name, step.rec, step.kf, step.robot
    w = step.walk
    data = tr.problem.data
    oname = mode.arg("obj")
    st = w.objects[oname]
    pick = mode.kind in (ModeKind.GRASP, ModeKind.GRASP_AS)
    spec = data.grasp_option(oname, mode.arg("grasp")) if mode.kind is ModeKind.GRASP_AS \
        else data.grasps[oname]
    h = ws.var(f"h_{oname}_k{k}", 1, spec.h_range[0], spec.h_range[1], h_seed(spec))
    X_WT = tr.tcp(robot, w.q_cur[robot])
    tr.grasp_geometry(ws, k, name, spec, st.pose, X_WT, h)

    def seed(rng, num_pose, num_X_TO, spec=spec, oname=oname, robot=robot, pick=pick):
        X = tr.seed_tcp(spec, num_pose[oname], robot, rng)
        if pick:
            num_X_TO[oname] = X.actInv(num_pose[oname])
        return [X]

    step.seed(robot, seed)
    rec.geometry.append(grasp_contact(robot, oname, spec))
    kf.contacts.add((robot, oname))
    kf.exempt.add((robot, spec.part))
    w.opening[robot] = spec.width
    kf.aux.append(AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
    if pick:
        st.carried_by = robot
        st.picked_q = w.q_cur[robot]
        st.grasp = spec if mode.kind is ModeKind.GRASP_AS else None
        st.X_TO = compose(inverse(X_WT), st.pose)
        tr.payload_terms(ws, k, name, robot, w.q_cur[robot], oname, X_WT, st.pose, rec,
                         spec=st.grasp)
        kf.aux.append(AuxSpec(robot, "post", ca.DM(DOWN), w.opening[robot], None, oname))
    else:
        st.held_by = robot
        w0 = ca.DM.zeros(6)
        rec.ee_wrench_W[robot] = w0
        rec.torques[robot] = tr.torque_terms(ws, k, name, robot, w.q_cur[robot], w0)
