"""Skeleton -> keyframe NLP: the only place that knows how a mode becomes constraints.

One keyframe per action (DESIGN section 5). Walking the skeleton keeps, per object, its
pose as an SX expression of the decision variables (constant until an arm picks it;
``X_WO = X_WT(q_place) X_TO`` after a place, ``X_TO = X_WT(q_pick)^-1 X_WO`` fixed while it
is carried) and, per arm, its configuration (a new variable at each keyframe where the arm
acts, else the previous one: idle arms do not move).

Modes -> terms (names ``k<i>/<action>/<term>``):

* GRASP / HOLD: grasp geometry of the object's ``GraspSpec`` (TOP: TCP on the axis at
  height h, approach along -z_F; SIDE: TCP on the axis, fingers across it, x_T parallel to
  z_F); joint torques with the payload's weight while carrying.
* PLACE_ON / PLACE_IN_VISE: the carried object upright, its base on the region's top face,
  inside the region (or at the vise centre).
* EXERT_WRENCH / TOOL_WRENCH: contact geometry (grasp of the cap / patch frame on the cap
  top / tool tip on the cap top), the push force ``F`` in ``[push_min, push_max]``, and both
  forceful chains of DESIGN section 3 via ``push_twist_chain`` -- the same function the
  statics relaxation (``relaxation.py``) evaluates on nominal frames.
* every keyframe: coal distances >= 1 cm between arms, arms and scene parts, and between
  the links of one arm (self-collision: every link pair the Panda SRDF does not disable),
  except the declared contacts (a hand and the object it grasps/touches/carries).

Friction coefficients are NLP *parameters* ``mu_<a>_<b>`` (robust variants replace them by
decision variables).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force import mechanics as mech
from lgp_force.collision import CollisionObject, symbolic_pose_vector
from lgp_force.frames import Pose, compose, const, in_frame, inverse, move_wrench
from lgp_force.kinematics import GRAVITY_W, SymbolicKinematics
from lgp_force.nlp import NLPWorkspace
from lgp_force.params import mu_param_name
from lgp_force.robot import RobotModel, self_collision_link_pairs
from lgp_force.tasks import GraspKind, GraspSpec
from skeletons import ModeKind

COLLISION_MARGIN = 0.01  # [m] at keyframes
#: capsules near the base never reach the workspace (skipped to keep the pair count low)
BASE_LINKS = ("panda_link0", "panda_link1")
#: capsules of the hand that may touch a grasped / pushed / carried object
HAND_LINKS = ("panda_hand", "panda_leftfinger", "panda_rightfinger", "panda_link7")


@dataclass
class ObjState:
    pose: Pose
    support: str | None  # surface or vise it rests on
    carried_by: str | None = None
    X_TO: Pose | None = None
    held_by: str | None = None


@dataclass
class ActionRecord:
    """What the translator decided for one action (read back when extracting a plan)."""

    index: int
    action: object
    robot: str | None
    contact: str | None = None
    fixture: str | None = None
    forces: dict[str, ca.SX] = field(default_factory=dict)
    task_wrench_W: ca.SX | None = None
    task_point_W: Pose | None = None
    ee_wrench_W: dict[str, ca.SX] = field(default_factory=dict)
    torques: dict[str, ca.SX] = field(default_factory=dict)
    contacts: list[tuple[str, str]] = field(default_factory=list)
    seeds: dict[str, list[pin.SE3]] = field(default_factory=dict)  # IK targets per robot
    q: dict[str, ca.SX] = field(default_factory=dict)  # every robot's q at this keyframe
    poses: dict[str, Pose] = field(default_factory=dict)  # every object's pose at it
    carried: dict[str, str] = field(default_factory=dict)  # object -> robot after it


def fixture_kind(problem, fixture: str) -> str:
    """'second_arm' | 'vise' | 'surface' for a symbolic fixture object."""
    scene = problem.scene
    if fixture in [r.name for r in scene.robots]:
        return "second_arm"
    if fixture in [v.name for v in scene.vises]:
        return "vise"
    return "surface"


def fixture_label(problem, fixture: str) -> str:
    kind = fixture_kind(problem, fixture)
    return {"second_arm": "second_arm", "vise": "vise"}.get(kind, f"surface:{fixture}")


def mu_param(ws: NLPWorkspace, problem, a: str, b: str) -> ca.SX:
    return ws.param(mu_param_name(problem.scene.params.friction_key(a, b)))


def grasp_term(ws: NLPWorkspace, k: int, label: str, w_G, N, *, mu, r, c, round_axis,
               part_radius):
    """Grasp limit-surface term (DESIGN 3(a)); normalised margin = 1 - lhs / (2 mu N)^2."""
    m = mech.grasp_margins(w_G, N, mu=mu, r=r, c=c, round_axis=round_axis,
                           part_radius=part_radius)
    ws.ineq(label, m["ellipsoid"], k, scale=(2 * mu * N) ** 2)


def patch_terms(ws: NLPWorkspace, k: int, label: str, w_C, *, mu, r, c, push_scale):
    """Patch-contact terms (DESIGN 3(b)): unilateral, friction, centre of pressure."""
    m = mech.patch_margins(w_C, mu=mu, r=r, c=c)
    ws.ineq(f"{label}_unilateral", m["unilateral"], k, scale=push_scale)
    ws.ineq(f"{label}_friction", m["friction"], k, scale=(mu * w_C[2]) ** 2 + 1e-9)
    ws.ineq(f"{label}_cop", m["cop"], k, scale=(r * w_C[2]) ** 2 + 1e-12)


# ----------------------------------------------------------------------------- the chains
def push_twist_chain(ws: NLPWorkspace, problem, k: int, name: str, *, contact: str,
                     fixture: str, frames: dict[str, Pose], F, tau, grip: dict[str, ca.SX],
                     N_surface) -> dict[str, ca.SX]:
    """Both forceful chains of one push-twist (DESIGN section 3, paper sections 4-5).

    frames: ``C`` cap-top patch frame (z into the cap), ``O`` object frame (base centre),
    ``T`` exerting TCP, ``H`` hand patch frame (palm/fingertips), ``Tip`` tool tip and
    ``Otool`` tool frame (tool contact), ``T2`` fixture arm's TCP, ``G`` the vise's grasp
    frame. Task wrench applied TO the cap, in C axes: ``(0, 0, F, 0, 0, -tau)``.
    Returns world-axes wrenches the hands exert at their TCPs (``ee_<robot-role>``) and the
    task wrench in world axes at the cap-top point.
    """
    data = problem.data
    task = data.task
    gr = data.gripper
    obj = problem.scene.movable(task.obj)
    g_up = -GRAVITY_W  # (0, 0, 9.81)
    pC, RC = frames["C"]
    w_C = ca.vertcat(0, 0, F, 0, 0, -tau)
    w_task_W = ca.vertcat(RC @ w_C[0:3], RC @ w_C[3:6])  # about pC, world axes
    out = {"task_W": w_task_W}

    # ---- exertion chain
    if contact == "grasp":
        X_WT = frames["T"]
        w_T = in_frame(move_wrench(w_task_W, pC, X_WT[0]), X_WT)
        grasp_term(ws, k, f"{name}/grasp_ellipsoid", w_T, grip["exert"],
                   mu=mu_param(ws, problem, gr.pad_material, task.grasp.material),
                   r=gr.pad_radius, c=gr.c_disc, round_axis="z",
                   part_radius=task.grasp.round_radius)
        out["ee_exert"] = move_wrench(w_task_W, pC, X_WT[0])
    elif contact in ("palm", "fingertips"):
        patch = data.patches[contact]
        X_WH = frames["H"]
        w_H = in_frame(move_wrench(w_task_W, pC, X_WH[0]), X_WH)
        mu = mu_param(ws, problem, patch.material, task.face_material)
        r = min(patch.radius, task.face_radius)
        patch_terms(ws, k, f"{name}/{contact}", w_H, mu=mu, r=r, c=gr.c_disc,
                    push_scale=task.push_max)
        out["ee_exert"] = move_wrench(w_task_W, pC, frames["T"][0])
    elif contact == "tool":
        tool = data.tool
        tool_obj = problem.scene.movable(tool.name)
        X_WTip = frames["Tip"]
        w_tip = in_frame(move_wrench(w_task_W, pC, X_WTip[0]), X_WTip)
        mu = mu_param(ws, problem, tool.tip_material, task.face_material)
        r = min(tool.tip_radius, task.face_radius)
        patch_terms(ws, k, f"{name}/tool_tip", w_tip, mu=mu, r=r, c=gr.c_disc,
                    push_scale=task.push_max)
        # the hand exerts on the tool: the task wrench plus support of the tool's weight
        X_WO_t = frames["Otool"]
        p_com_t = X_WO_t[0] + X_WO_t[1] @ ca.DM(tool_obj.com_O)
        X_WT = frames["T"]
        w_support = ca.vertcat(ca.DM(tool_obj.mass * g_up), ca.DM.zeros(3))
        w_hand_W = move_wrench(w_task_W, pC, X_WT[0]) + move_wrench(w_support, p_com_t, X_WT[0])
        grasp_term(ws, k, f"{name}/tool_grasp_ellipsoid", in_frame(w_hand_W, X_WT),
                   grip["exert"], mu=mu_param(ws, problem, gr.pad_material, tool.grasp.material),
                   r=gr.pad_radius, c=gr.c_disc, round_axis="z",
                   part_radius=tool.grasp.round_radius)
        out["ee_exert"] = w_hand_W
    else:
        raise ValueError(f"unknown contact {contact!r}")

    # ---- fixturing chain: what the fixture must supply = -(hand's wrench + gravity)
    pO, RO = frames["O"]
    p_com = pO + RO @ ca.DM(obj.com_O)
    w_grav = ca.vertcat(ca.DM(-obj.mass * g_up), ca.DM.zeros(3))
    w_ext_O = move_wrench(w_task_W, pC, pO) + move_wrench(w_grav, p_com, pO)  # about pO
    w_fix_O = -w_ext_O
    kind = fixture_kind(problem, fixture)
    if kind == "surface":
        surf = problem.scene.surface(fixture)
        mu = mu_param(ws, problem, obj.base_material, surf.material)
        w_Cs = in_frame(w_fix_O, frames["O"])  # base patch frame = O (z up, into the object)
        patch_terms(ws, k, f"{name}/{fixture}", w_Cs, mu=mu, r=obj.base_radius, c=gr.c_disc,
                    push_scale=task.push_max)
        return out
    # the supporting surface carries the compressive normal load, the fixture the rest
    w_surf = ca.vertcat(RO @ ca.vertcat(0, 0, N_surface), ca.DM.zeros(3))
    w_rest_O = w_fix_O - w_surf
    grasp = data.grasps[obj.name]
    if kind == "second_arm":
        X_WT2 = frames["T2"]
        w_T2_W = move_wrench(w_rest_O, pO, X_WT2[0])
        grasp_term(ws, k, f"{name}/{fixture}_hold_ellipsoid", in_frame(w_T2_W, X_WT2),
                   grip["fixture"], mu=mu_param(ws, problem, gr.pad_material, grasp.material),
                   r=gr.pad_radius, c=gr.c_disc, round_axis="x",
                   part_radius=grasp.round_radius)
        out["ee_fixture"] = w_T2_W
    else:
        vise = problem.scene.vise(fixture)
        X_WG = frames["G"]
        w_G = in_frame(move_wrench(w_rest_O, pO, X_WG[0]), X_WG)
        mu = mu_param(ws, problem, vise.jaw_material, obj.base_material)
        grasp_term(ws, k, f"{name}/vise_ellipsoid", w_G, vise.jaw_force, mu=mu,
                   r=gr.pad_radius, c=gr.c_disc, round_axis="x",
                   part_radius=grasp.round_radius)
    return out


# ------------------------------------------------------------------------- the translator
class KeyframeTranslator:
    """Builds the keyframe NLP of one skeleton into a fresh ``NLPWorkspace``."""

    def __init__(self, problem, robots: dict[str, RobotModel],
                 kin: dict[str, SymbolicKinematics]):
        self.problem = problem
        self.robots = robots
        self.kin = kin

    # -- small helpers -------------------------------------------------------------
    def tcp(self, robot: str, q) -> Pose:
        p, R = self.kin[robot].fk(self.robots[robot].ee_frame)(q)
        return p, R

    def grasp_geometry(self, ws, k, name, spec: GraspSpec, X_WO: Pose, X_WT: Pose, hvar):
        """TOP: p_T = X_WF (0,0,h), z_T = -z_F. SIDE: p_T = X_WF (0,0,h), x_T = +-z_F."""
        obj = self.problem.scene.movable(spec.obj)
        X_WF = compose(X_WO, const(obj.frame(spec.frame)))
        p_target = X_WF[0] + X_WF[1][:, 2] * hvar
        ws.eq(f"{name}/grasp_position", X_WT[0] - p_target, k)
        zF = X_WF[1][:, 2]
        if spec.kind is GraspKind.TOP:
            zT = X_WT[1][:, 2]
            ws.eq(f"{name}/grasp_axis", ca.vertcat(ca.dot(zT, X_WF[1][:, 0]),
                                                   ca.dot(zT, X_WF[1][:, 1])), k)
            ws.ineq(f"{name}/grasp_axis_sign", -ca.dot(zT, zF) - 0.9, k)
        else:
            xT = X_WT[1][:, 0]
            ws.eq(f"{name}/grasp_axis", ca.vertcat(ca.dot(xT, X_WF[1][:, 0]),
                                                   ca.dot(xT, X_WF[1][:, 1])), k)
            # approach roughly horizontal and from above-ish is implied; keep the hand
            # from approaching from below the table: z_T not pointing up
            ws.ineq(f"{name}/grasp_approach", 0.2 - X_WT[1][2, 2], k)

    def seed_tcp(self, spec: GraspSpec, X_WO: pin.SE3, robot: str, rng) -> pin.SE3:
        """A nominal TCP target for IK seeding (numeric)."""
        obj = self.problem.scene.movable(spec.obj)
        X_WF = X_WO * obj.frame(spec.frame)
        h = 0.5 * (spec.h_range[0] + spec.h_range[1])
        p = X_WF.act(np.array([0.0, 0.0, h]))
        if spec.kind is GraspKind.TOP:
            yaw = rng.uniform(-np.pi, np.pi)
            R = X_WF.rotation @ pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0) @ pin.rpy.rpyToMatrix(
                0, 0, yaw)
            return pin.SE3(R, p)
        base = self.robots[robot].X_W_base.translation
        d = p - base
        d[2] = 0.0
        d /= max(np.linalg.norm(d), 1e-9)
        ang = rng.uniform(-0.6, 0.6)
        c, s = np.cos(ang), np.sin(ang)
        z_T = np.array([c * d[0] - s * d[1], s * d[0] + c * d[1], 0.0])
        # x_T = -z_F puts the wrist (link6 sits 0.088 m along -x_T) above the hand rather
        # than between the hand and the table; the other sign is tried occasionally
        x_T = X_WF.rotation[:, 2] * (1.0 if rng.uniform() < 0.15 else -1.0)
        y_T = np.cross(z_T, x_T)
        return pin.SE3(np.column_stack([x_T, y_T, z_T]), p)

    def torque_terms(self, ws, k, name, robot, q, w_ee_W):
        kin = self.kin[robot]
        g = kin.gravity(q)
        J = kin.jacobian(self.robots[robot].ee_frame)(q)
        m = mech.joint_torque_margins(g, J, w_ee_W, ca.DM(self.robots[robot].tau_max))
        tm = ca.DM(self.robots[robot].tau_max)
        ws.ineq(f"{name}/{robot}_torque_upper", m["tau_upper"], k, scale=tm)
        ws.ineq(f"{name}/{robot}_torque_lower", m["tau_lower"], k, scale=tm)
        return mech.joint_torques(g, J, w_ee_W)

    # -- collisions ----------------------------------------------------------------
    def collision_terms(self, ws, k, q_expr, objects, moving: set[str],
                        allowed: set[tuple[str, str]]):
        """Distances >= margin at keyframe k (robot sources are SX of the q variables)."""
        scene = self.problem.scene
        caps = {}
        for rname, robot in self.robots.items():
            names = []
            fk_cache = {}
            for c in robot.capsules:
                if c.frame in BASE_LINKS:
                    continue
                src = f"k{k}/{rname}/{c.frame}"
                if src not in fk_cache:
                    p, R = self.kin[rname].fk(c.frame)(q_expr[rname])
                    fk_cache[src] = symbolic_pose_vector(p, R)
                obj = CollisionObject(f"k{k}/{c.name}", c.coal_geometry(), src, c.X_FC)
                ws.add_geometry(obj, fk_cache[src])
                names.append((obj.name, c.frame))
            caps[rname] = names
        world = []
        for part in scene.collision_parts():
            obj = CollisionObject(f"world/{part.name}", part.shape, None, part.X_OP)
            ws.add_geometry(obj, None)
            world.append(obj.name)
        movables = {}
        for oname, st in objects.items():
            src = f"k{k}/{oname}"
            names = []
            for part in scene.movable(oname).parts:
                obj = CollisionObject(f"k{k}/{part.name}", part.shape, src, part.X_OP)
                ws.add_geometry(obj, symbolic_pose_vector(*st.pose))
                names.append(obj.name)
            movables[oname] = names
        rnames = list(self.robots)
        for i, ra in enumerate(rnames):
            if ra not in moving:
                continue
            for gname, _frame in caps[ra]:
                for w in world:
                    ws.distance(gname, w, COLLISION_MARGIN, k)
                for oname, parts in movables.items():
                    if (ra, oname) in allowed and _frame in HAND_LINKS:
                        continue
                    if (ra, oname) in allowed:
                        margin = 0.0
                    else:
                        margin = COLLISION_MARGIN
                    for pn in parts:
                        ws.distance(gname, pn, margin, k)
            for a, b in self_collision_link_pairs(self.robots[ra], BASE_LINKS):
                ws.distance(f"k{k}/{a.name}", f"k{k}/{b.name}", COLLISION_MARGIN, k)
            for rb in rnames[i + 1:] + [r for r in rnames[:i] if r not in moving]:
                for ga, fa in caps[ra]:
                    if fa in ("panda_link2", "panda_link3"):
                        continue
                    for gb, fb in caps[rb]:
                        if fb in ("panda_link2", "panda_link3"):
                            continue
                        ws.distance(ga, gb, COLLISION_MARGIN, k)

    # -- the walk ------------------------------------------------------------------
    def build(self, skeleton, ws: NLPWorkspace, rng) -> list[ActionRecord]:
        P = self.problem
        scene = P.scene
        data = P.data
        q_cur: dict[str, ca.SX] = {r: ca.SX(ca.DM(self.robots[r].q_home)) for r in self.robots}
        objects = {m.name: ObjState(const(m.X_W_init), m.support) for m in scene.movables}
        records: list[ActionRecord] = []
        num_pose: dict[str, pin.SE3] = {m.name: m.X_W_init for m in scene.movables}
        num_X_TO: dict[str, pin.SE3] = {}
        for k, action in enumerate(skeleton):
            rec = ActionRecord(k, action, action.robot)
            name = f"k{k}/{action.schema_name}"
            moving: set[str] = set()
            allowed: set[tuple[str, str]] = set()
            for rname, st in objects.items():
                if st.carried_by:
                    allowed.add((st.carried_by, rname))
                if st.held_by:
                    allowed.add((st.held_by, rname))
            robot = action.robot
            if robot is not None:
                rm = self.robots[robot]
                qv = ws.var(f"q_{robot}_k{k}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                            rm.q_home)
                ws.add_cost(f"{name}/{robot}_displacement", qv - q_cur[robot], 0.05)
                q_cur[robot] = qv
                moving.add(robot)
            # while another arm acts, an idle arm with an empty hand may move out of its way
            # (it holds or carries nothing, so no object moves with it)
            busy = {st.held_by for st in objects.values()} | {
                st.carried_by for st in objects.values()}
            for other, rm in self.robots.items():
                if robot is None or other == robot or other in busy:
                    continue
                qv = ws.var(f"q_{other}_k{k}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                            rm.q_home)
                ws.add_cost(f"{name}/{other}_idle_displacement", qv - q_cur[other], 0.05)
                q_cur[other] = qv
                moving.add(other)
            for mode in action.modes:
                kindm = mode.kind
                if kindm in (ModeKind.GRASP, ModeKind.HOLD):
                    oname = mode.arg("obj")
                    st = objects[oname]
                    spec = data.grasps[oname]
                    h = ws.var(f"h_{oname}_k{k}", 1, spec.h_range[0], spec.h_range[1],
                               np.mean(spec.h_range))
                    X_WT = self.tcp(robot, q_cur[robot])
                    self.grasp_geometry(ws, k, name, spec, st.pose, X_WT, h)
                    rec.seeds[robot] = [self.seed_tcp(spec, num_pose[oname], robot, rng)]
                    allowed.add((robot, oname))
                    rec.contacts.append((robot, oname))
                    if kindm is ModeKind.GRASP:
                        st.carried_by = robot
                        st.X_TO = compose(inverse(X_WT), st.pose)
                        num_X_TO[oname] = rec.seeds[robot][0].actInv(num_pose[oname])
                        self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT,
                                           st.pose, rec)
                    else:
                        st.held_by = robot
                        w0 = ca.DM.zeros(6)
                        rec.ee_wrench_W[robot] = w0
                        rec.torques[robot] = self.torque_terms(ws, k, name, robot,
                                                               q_cur[robot], w0)
                elif kindm in (ModeKind.PLACE_ON, ModeKind.PLACE_IN_VISE):
                    oname = mode.arg("obj")
                    st = objects[oname]
                    X_WT = self.tcp(robot, q_cur[robot])
                    X_WO = compose(X_WT, st.X_TO)
                    self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT, X_WO,
                                       rec)
                    zO = X_WO[1][:, 2]
                    ws.eq(f"{name}/upright", ca.vertcat(zO[0], zO[1]), k)
                    ws.ineq(f"{name}/upright_sign", zO[2] - 0.5, k)
                    obj = scene.movable(oname)
                    if kindm is ModeKind.PLACE_ON:
                        surf = scene.surface(mode.arg("surface"))
                        ws.eq(f"{name}/on_{surf.name}", X_WO[0][2] - surf.top_z, k)
                        lo = np.array(surf.center_xy) - np.array(surf.size_xy) / 2 + obj.base_radius
                        hi = np.array(surf.center_xy) + np.array(surf.size_xy) / 2 - obj.base_radius
                        ws.ineq(f"{name}/in_{surf.name}", ca.vertcat(X_WO[0][0:2] - lo,
                                                                      hi - X_WO[0][0:2]), k,
                                scale=0.05)
                        ws.add_cost(f"{name}/centre_{surf.name}",
                                    (X_WO[0][0:2] - ca.DM(surf.center_xy)) / 0.05, 0.01)
                        target = pin.SE3(num_pose[oname].rotation,
                                         np.array([*surf.center_xy, surf.top_z]))
                        st.support = surf.name
                    else:
                        vise = scene.vise(mode.arg("vise"))
                        ws.eq(f"{name}/in_vise", X_WO[0] - ca.DM([*vise.bed.center_xy,
                                                                    vise.bed.top_z]), k)
                        target = pin.SE3(num_pose[oname].rotation,
                                         np.array([*vise.bed.center_xy, vise.bed.top_z]))
                        st.support = vise.name
                    rec.seeds[robot] = [target * num_X_TO[oname].inverse()]
                    num_pose[oname] = target
                    st.pose = X_WO
                    st.carried_by = None
                    st.X_TO = None
                    rec.contacts.append((robot, oname))
                    allowed.add((robot, oname))
                elif kindm is ModeKind.CLOSE_VISE:
                    # the jaws' state is symbolic (Fixtured); the vise chain's terms enter
                    # at the forceful keyframe whose fixture is the vise
                    rec.contacts.append((mode.arg("vise"), mode.arg("obj")))
                elif kindm in (ModeKind.EXERT_WRENCH, ModeKind.TOOL_WRENCH):
                    self.forceful(ws, k, name, mode, robot, q_cur, objects, rec, num_pose,
                                  num_X_TO, rng, allowed)
            for oname, st in objects.items():
                if st.carried_by is not None and st.X_TO is not None and \
                        not any(m.kind is ModeKind.GRASP and m.arg("obj") == oname
                                for m in action.modes):
                    st.pose = compose(self.tcp(st.carried_by, q_cur[st.carried_by]), st.X_TO)
            if moving:
                self.collision_terms(ws, k, q_cur, objects, moving, allowed)
            rec.q = dict(q_cur)
            rec.poses = {o: st.pose for o, st in objects.items()}
            rec.carried = {o: st.carried_by for o, st in objects.items() if st.carried_by}
            records.append(rec)
        return records

    def payload_terms(self, ws, k, name, robot, q, oname, X_WT, X_WO, rec):
        """Carrying: the grasp holds the payload's weight; joint torques include it."""
        P = self.problem
        obj = P.scene.movable(oname)
        gr = P.data.gripper
        spec = P.data.grasps[oname]
        N = ws.var(f"grip_{robot}_k{k}", 1, gr.grip_min, gr.grip_max, 0.6 * gr.grip_max)
        p_com = X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)
        w_support_W = ca.vertcat(ca.DM(obj.mass * -GRAVITY_W), ca.DM.zeros(3))
        w_T_W = move_wrench(w_support_W, p_com, X_WT[0])
        round_axis = "z" if spec.kind is GraspKind.TOP else "x"
        grasp_term(ws, k, f"{name}/payload_ellipsoid", in_frame(w_T_W, X_WT), N,
                   mu=mu_param(ws, P, gr.pad_material, spec.material), r=gr.pad_radius,
                   c=gr.c_disc, round_axis=round_axis, part_radius=spec.round_radius)
        ws.add_cost(f"{name}/grip", (N - gr.grip_max) / gr.grip_max, 0.01)
        rec.ee_wrench_W[robot] = w_T_W
        rec.torques[robot] = self.torque_terms(ws, k, name, robot, q, w_T_W)
        rec.forces[f"grip_{robot}"] = N

    def forceful(self, ws, k, name, mode, robot, q_cur, objects, rec, num_pose, num_X_TO, rng,
                 allowed):
        P = self.problem
        data = P.data
        task = data.task
        gr = data.gripper
        oname = mode.arg("obj")
        st = objects[oname]
        fixture = mode.arg("fixture")
        contact = "tool" if mode.kind is ModeKind.TOOL_WRENCH else mode.arg("contact")
        rec.contact, rec.fixture = contact, fixture_label(P, fixture)
        obj = P.scene.movable(oname)
        X_WO = st.pose
        X_WFtop = compose(X_WO, const(obj.frame(task.frame)))
        # patch frame on the cap top: z into the cap; its yaw follows the hand (below)
        F = ws.var(f"push_k{k}", 1, task.push_min, task.push_max,
                   0.5 * (task.push_min + task.push_max))
        ws.add_cost(f"{name}/push_mid", (F - 0.5 * (task.push_min + task.push_max)) / 40.0, 0.01)
        X_WT = self.tcp(robot, q_cur[robot])
        frames: dict[str, Pose] = {"O": X_WO, "T": X_WT}
        grip: dict[str, ca.SX] = {}
        X_num_O = num_pose[oname]
        X_num_top = X_num_O * obj.frame(task.frame)
        flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
        if contact == "grasp":
            h = ws.var(f"h_cap_k{k}", 1, *task.grasp.h_range, np.mean(task.grasp.h_range))
            self.grasp_geometry(ws, k, name, task.grasp, X_WO, X_WT, h)
            grip["exert"] = ws.var(f"grip_{robot}_k{k}", 1, gr.grip_min, gr.grip_max,
                                   0.6 * gr.grip_max)
            frames["C"] = (X_WFtop[0], X_WT[1])
            rec.seeds[robot] = [self.seed_tcp(task.grasp, X_num_O, robot, rng)]
        elif contact in ("palm", "fingertips"):
            patch = data.patches[contact]
            X_WH = compose(X_WT, const(patch.X_TH))
            ws.eq(f"{name}/{contact}_on_cap", X_WH[0] - X_WFtop[0], k)
            zH, zF = X_WH[1][:, 2], X_WFtop[1][:, 2]
            ws.eq(f"{name}/{contact}_normal", ca.vertcat(ca.dot(zH, X_WFtop[1][:, 0]),
                                                         ca.dot(zH, X_WFtop[1][:, 1])), k)
            ws.ineq(f"{name}/{contact}_normal_sign", -ca.dot(zH, zF) - 0.9, k)
            frames["H"] = X_WH
            frames["C"] = (X_WFtop[0], X_WH[1])
            yaw = rng.uniform(-np.pi, np.pi)
            X_H = X_num_top * flip * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw), np.zeros(3))
            rec.seeds[robot] = [X_H * patch.X_TH.inverse()]
        else:
            tool = data.tool
            tst = objects[tool.name]
            X_WOt = compose(X_WT, tst.X_TO)
            X_WTip = compose(X_WOt, const(tool.X_OTip))
            ws.eq(f"{name}/tool_on_cap", X_WTip[0] - X_WFtop[0], k)
            zH, zF = X_WTip[1][:, 2], X_WFtop[1][:, 2]
            ws.eq(f"{name}/tool_normal", ca.vertcat(ca.dot(zH, X_WFtop[1][:, 0]),
                                                    ca.dot(zH, X_WFtop[1][:, 1])), k)
            ws.ineq(f"{name}/tool_normal_sign", -ca.dot(zH, zF) - 0.9, k)
            frames.update(Tip=X_WTip, Otool=X_WOt, C=(X_WFtop[0], X_WTip[1]))
            grip["exert"] = ws.var(f"grip_{robot}_k{k}", 1, gr.grip_min, gr.grip_max,
                                   0.6 * gr.grip_max)
            X_Ot_target = pin.SE3(np.eye(3), X_num_top.translation) * pin.SE3(
                pin.rpy.rpyToMatrix(0, 0, rng.uniform(-np.pi, np.pi)), np.zeros(3))
            rec.seeds[robot] = [X_Ot_target * num_X_TO[tool.name].inverse()]
            allowed.add((robot, tool.name))
            rec.contacts.append((tool.name, oname))
        allowed.add((robot, oname))
        rec.contacts.append((robot, oname))
        kind = fixture_kind(P, fixture)
        N_surface = 0.0
        if kind == "second_arm":
            frames["T2"] = self.tcp(fixture, q_cur[fixture])
            grip["fixture"] = ws.var(f"grip_{fixture}_k{k}", 1, gr.grip_min, gr.grip_max,
                                     0.6 * gr.grip_max)
        elif kind == "vise":
            frames["G"] = const(P.scene.vise(fixture).X_WG)
        for gname, gv in grip.items():
            ws.add_cost(f"{name}/grip_{gname}", (gv - gr.grip_max) / gr.grip_max, 0.01)
        if kind != "surface":
            N_surface = ws.var(f"normal_{oname}_k{k}", 1, 0.0, 1e3, task.push_max)
            ws.add_cost(f"{name}/normal_reg", N_surface / 100.0, 1e-4)
        tau = ca.DM(task.twist)
        out = push_twist_chain(ws, P, k, name, contact=contact, fixture=fixture, frames=frames,
                               F=F, tau=tau, grip=grip, N_surface=N_surface)
        rec.forces["push"] = F
        for kk, v in grip.items():
            rec.forces[f"grip_{kk}"] = v
        rec.task_wrench_W = out["task_W"]
        rec.task_point_W = X_WFtop
        rec.ee_wrench_W[robot] = out["ee_exert"]
        rec.torques[robot] = self.torque_terms(ws, k, name, robot, q_cur[robot],
                                               out["ee_exert"])
        if "ee_fixture" in out:
            rec.ee_wrench_W[fixture] = out["ee_fixture"]
            rec.torques[fixture] = self.torque_terms(ws, k, name, fixture, q_cur[fixture],
                                                     out["ee_fixture"])
            rec.contacts.append((fixture, oname))
