"""The place modes: place (PLACE_ON a surface of the table or a place on a movable) and
place_in_vise (PLACE_IN_VISE).

The carried object is lowered along -z_W onto its support, upright, its base on the
support's top face and inside it (a surface inset by the footprint's radius, an
``ObjectRegion`` in the movable's frame) or at the vise's bed centre (a rectangular base
across the jaws); then the hand opens and retreats along -z_T.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.robot import MAX_OPENING_M
from lgp_force.physics.frames import compose, const
from lgp_force.translate.grasp import DOWN
from lgp_force.translate.records import AuxSpec, Step, turned_across
from skeletons import ModeKind


def place_mode(tr, step: Step, mode) -> None:
    """The carried object put down by ``step``'s robot (``tr``: the translator)."""
    ws, k, name, kf, robot = step.ws, step.k, step.name, step.kf, step.robot
    w = step.walk
    oname = mode.arg("obj")
    st = w.objects[oname]
    X_WT = tr.tcp(robot, w.q_cur[robot])
    X_WO = compose(X_WT, st.X_TO)
    tr.payload_terms(ws, k, name, robot, w.q_cur[robot], oname, X_WT, X_WO, step.rec,
                     spec=st.grasp)
    zO = X_WO[1][:, 2]
    ws.eq(f"{name}/upright", ca.vertcat(zO[0], zO[1]), k)
    ws.ineq(f"{name}/upright_sign", zO[2] - 0.5, k)
    scene = tr.problem.scene
    on_object = None
    if mode.kind is ModeKind.PLACE_ON and scene.region(mode.arg("surface")) is not None:
        target, support_bodies = _on_region(tr, step, oname, X_WO, mode.arg("surface"))
        on_object = scene.region(mode.arg("surface")).obj
        kf.touching.add(frozenset((oname, on_object)))
    elif mode.kind is ModeKind.PLACE_ON:
        target, support_bodies = _on_surface(tr, step, oname, X_WO, mode.arg("surface"))
    else:
        target, support_bodies = _in_vise(tr, step, oname, X_WO, mode.arg("vise"))

    def seed(rng, num_pose, num_X_TO, target=target, oname=oname):
        X = num_pose[oname] = target(num_pose)
        return [X * num_X_TO[oname].inverse()]

    step.seed(robot, seed)
    # lowered onto the support: the pre-place pose is above it, object in hand
    kf.aux.append(AuxSpec(robot, "pre", ca.DM(DOWN), w.opening[robot], None, oname,
                          X_TO=st.X_TO, touching=((oname, on_object),) if on_object else ()))
    st.pose = X_WO
    st.rests_on = frozenset(support_bodies)
    st.on = mode.arg("surface") if mode.kind is ModeKind.PLACE_ON else mode.arg("vise")
    st.on_object = on_object
    st.carried_by = None
    st.X_TO = None
    kf.aux.append(AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
    kf.released.append((robot, oname, (st.grasp or tr.problem.data.grasps[oname]).part))
    st.grasp = None


def _on_region(tr, step: Step, oname: str, X_WO, region_name: str):
    """On a place of a movable (a weight on the beam): the base centre on the region's
    face, its frame coordinates inside ``[lo, hi]``, pulled towards the middle. Returns
    the seed's numeric target and the world bodies the object then rests on (none)."""
    ws, k, name = step.ws, step.k, step.name
    scene = tr.problem.scene
    region = scene.region(region_name)
    host = step.walk.objects[region.obj]
    if host.carried_by is not None:
        raise ValueError(f"{name}: {region.obj} is carried; nothing can be put on it")
    X_WR = compose(host.pose, const(scene.movable(region.obj).frame(region.frame)))
    p_R = X_WR[1].T @ (X_WO[0] - X_WR[0])  # the base centre in the region's frame
    ws.eq(f"{name}/on_{region.name}", p_R[2], k)
    lo, hi = np.array(region.lo), np.array(region.hi)
    ws.ineq(f"{name}/in_{region.name}", ca.vertcat(p_R[0:2] - lo, hi - p_R[0:2]), k,
            scale=0.05)
    ws.add_cost(f"{name}/centre_{region.name}", (p_R[0:2] - (lo + hi) / 2) / 0.05, 0.01)

    def target(num_pose, oname=oname, region=region, mid=(lo + hi) / 2):
        X_num_R = num_pose[region.obj] * scene.movable(region.obj).frame(region.frame)
        return pin.SE3(num_pose[oname].rotation, X_num_R.act(np.array([*mid, 0.0])))

    return target, set()


def _on_surface(tr, step: Step, oname: str, X_WO, surface: str):
    """On a surface of the table: the base at its height, its footprint's disc inside it,
    pulled towards its centre. Returns the seed's target and the bodies it rests on."""
    ws, k, name = step.ws, step.k, step.name
    scene = tr.problem.scene
    surf = scene.surface(surface)
    ws.eq(f"{name}/on_{surf.name}", X_WO[0][2] - surf.top_z, k)
    r = scene.movable(oname).footprint.radius
    lo = np.array(surf.center_xy) - np.array(surf.size_xy) / 2 + r
    hi = np.array(surf.center_xy) + np.array(surf.size_xy) / 2 - r
    ws.ineq(f"{name}/in_{surf.name}", ca.vertcat(X_WO[0][0:2] - lo, hi - X_WO[0][0:2]), k,
            scale=0.05)
    ws.add_cost(f"{name}/centre_{surf.name}", (X_WO[0][0:2] - ca.DM(surf.center_xy)) / 0.05,
                0.01)

    def target(num_pose, oname=oname, surf=surf):
        return pin.SE3(num_pose[oname].rotation, np.array([*surf.center_xy, surf.top_z]))

    return target, {surf.name, scene.table.name}


def _in_vise(tr, step: Step, oname: str, X_WO, vise_name: str):
    """Into the vise: the base at its bed's centre; a rectangular base with its length
    across the jaws' closing direction y_G (``x_O . y_G = 0``), its width clamped. Returns
    the seed's target and the bodies it rests on (the table and the bed, if a body)."""
    ws, k, name = step.ws, step.k, step.name
    scene = tr.problem.scene
    vise = scene.vise(vise_name)
    ws.eq(f"{name}/in_vise", X_WO[0] - ca.DM([*vise.bed.center_xy, vise.bed.top_z]), k)
    rect = scene.movable(oname).footprint.kind == "rect"
    if rect:
        y_G = ca.DM(vise.X_WG.rotation[:, 1])
        ws.eq(f"{name}/in_vise_across", ca.dot(X_WO[1][:, 0], y_G), k)

    def target(num_pose, oname=oname, vise=vise, rect=rect):
        R = num_pose[oname].rotation
        if rect:
            R = turned_across(R, vise.X_WG.rotation[:, 1])
        return pin.SE3(R, np.array([*vise.bed.center_xy, vise.bed.top_z]))

    return target, {scene.table.name, vise.bed.name}
