"""Skeleton -> keyframe NLP: the only place that knows how a mode becomes constraints.

One keyframe per action (DESIGN section 5). Walking the skeleton keeps, per object, its
pose as an SX expression of the decision variables (constant until an arm picks it;
``X_WO = X_WT(q_place) X_TO`` after a place, ``X_TO = X_WT(q_pick)^-1 X_WO`` fixed while it
is carried) and, per arm, its configuration (a new variable at each keyframe where the arm
acts, else the previous one: idle arms do not move).

Modes -> terms (names ``k<i>/<action>/<term>``):

* GRASP / HOLD: grasp geometry of the object's ``GraspSpec`` (TOP: TCP on the axis at
  height h, approach along -z_F; SIDE: the axis ``depth`` beyond the TCP, fingers across
  it, x_T parallel to z_F); the fingers closed on the part (``GraspSpec.width``); joint
  torques and the payload's grasp limit surface while carrying.
* PLACE_ON / PLACE_IN_VISE: the carried object upright, its base on the region's top face,
  inside the region (or at the vise centre).
* CLOSE_VISE / OPEN_VISE: the jaws' state (open jaws stand ``vise.open_width`` apart).
* EXERT_WRENCH / TOOL_WRENCH: contact geometry (grasp of the cap / patch frame on the cap
  top / tool tip on the cap top), the push force ``F`` in ``[push_min, push_max]``, and both
  forceful chains of DESIGN section 3 via ``push_twist_chain`` -- the same function the
  statics relaxation (``relaxation.py``) evaluates on nominal frames.
* approach / retreat (``build(..., approach=True)``): for every contact made or broken, a
  configuration with the TCP ``s in [STANDOFF, STANDOFF_MAX]`` back along the contact's
  approach axis and the keyframe's orientation (``aux_pose``), clear of everything; a
  retreat pose is the arm's configuration for the following keyframes.
* every keyframe and approach / retreat pose: the clearance rules of ``clearance.py``
  (every link of every arm, margin ``COLLISION_MARGIN``), also at the contact pose with the
  approach's gripper opening.

Friction coefficients are NLP *parameters* ``mu_<a>_<b>`` (robust variants replace them by
decision variables).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force import mechanics as mech
from lgp_force.clearance import ArmConfig, ClearanceRules, add_clearance
from lgp_force.frames import Pose, compose, const, in_frame, inverse, move_wrench
from lgp_force.kinematics import GRAVITY_W, SymbolicKinematics
from lgp_force.nlp import NLPWorkspace
from lgp_force.params import mu_param_name
from lgp_force.robot import MAX_OPENING_M, RobotModel
from lgp_force.tasks import GraspKind, GraspSpec
from skeletons import ModeKind

COLLISION_MARGIN = 0.01  # [m] at keyframes and approach/retreat poses
#: least and largest TCP travel of an approach / retreat segment [m]
STANDOFF = 0.05
STANDOFF_MAX = 0.12
#: a carried object is lowered onto (lifted off) its support along -z_W (+z_W)
DOWN = np.array([0.0, 0.0, -1.0])


@dataclass
class ObjState:
    pose: Pose
    carried_by: str | None = None
    X_TO: Pose | None = None
    held_by: str | None = None
    rests_on: frozenset = frozenset()  # world bodies it stands on while not carried


@dataclass(frozen=True)
class ContactGeometry:
    """A hand (or tool) contact at a keyframe, for the plan JSON's ``contact_geometry``:
    ``kind`` "grasp" (pads on ``part``) or "patch" (patch frame ``X_W``, z into ``part``,
    pressed by the hand or the tool part ``by``)."""

    kind: str
    robot: str
    obj: str
    part: str
    by: str | None
    X_W: Pose | None


@dataclass(frozen=True)
class ChainLink:
    """One joint of a forceful chain for the plan JSON (``keyframe.chains``): ``a`` exerts
    the wrench ``w`` on ``b``, in the axes of frame ``X_W`` and about its origin; ``model``
    says which limit holds it (grasp limit surface, patch contact, unilateral support) and
    ``params`` its numbers (SX or float), so the checker can recompute the margin."""

    chain: str  # "exertion" | "fixturing"
    model: str  # "grasp" | "patch" | "support"
    between: tuple[str, str]
    X_W: Pose
    w: ca.SX
    params: dict


@dataclass(frozen=True)
class AuxPose:
    """An approach (``role`` "pre") or retreat ("post") configuration of one arm at one
    keyframe: the motion between it and the keyframe is a straight TCP line."""

    robot: str
    role: str
    q: ca.SX
    opening: float
    touch: str | None  # object the hand shapes may touch on that segment
    carried: str | None  # object riding on the hand on that segment
    seed_axis: np.ndarray | None = None  # world approach direction for the IK seed; None: z_T


@dataclass(frozen=True)
class _AuxSpec:
    robot: str
    role: str
    axis_W: object  # approach direction (unit, world): the TCP moves along +axis to contact
    opening: float
    touch: str | None
    carried: str | None
    X_TO: Pose | None = None
    touching: tuple = ()
    seed_axis: np.ndarray | None = None  # numeric approach direction for seeding (None: z_T)


@dataclass
class _KeyframeContacts:
    """What a keyframe's modes declare about contacts (collects the clearance rules)."""

    contacts: set = field(default_factory=set)
    exempt: set = field(default_factory=set)
    exempt_parts: set = field(default_factory=set)
    touching: set = field(default_factory=set)
    aux: list = field(default_factory=list)
    released: list = field(default_factory=list)
    #: phase 1 (no approach poses): the fingers stay as open as on the approach, which is
    #: phase 2's clearance at the contact pose with the approach's opening
    open_grasps: bool = False

    def width(self, width: float) -> float:
        return MAX_OPENING_M if self.open_grasps else width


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
    opening: dict[str, float] = field(default_factory=dict)  # gripper opening [m]
    aux: list[AuxPose] = field(default_factory=list)  # approach / retreat poses
    geometry: list[ContactGeometry] = field(default_factory=list)
    band_var: str | None = None  # the variable whose feasible band the plan reports
    chains: list[ChainLink] = field(default_factory=list)  # the forceful chains' joints
    chain_bodies: list = field(default_factory=list)  # (body, mass, com_W SX) they balance
    closed_vises: frozenset = frozenset()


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
                     N_surface, links: list | None = None, exerter: str = "hand"
                     ) -> dict[str, ca.SX]:
    """Both forceful chains of one push-twist (DESIGN section 3, paper sections 4-5).

    frames: ``C`` cap-top patch frame (z into the cap), ``O`` object frame (base centre),
    ``T`` exerting TCP, ``H`` hand patch frame (palm/fingertips), ``Tip`` tool tip and
    ``Otool`` tool frame (tool contact), ``T2`` fixture arm's TCP, ``G`` the vise's grasp
    frame. Task wrench applied TO the cap, in C axes: ``(0, 0, F, 0, 0, -tau)``.
    Returns world-axes wrenches the hands exert at their TCPs (``ee_<robot-role>``) and the
    task wrench in world axes at the cap-top point. ``links``: when given, every joint of
    both chains is appended as a ``ChainLink`` (``exerter`` names the pushing arm).
    """
    def record(chain, model, between, X, w, **params):
        if links is not None:
            links.append(ChainLink(chain, model, between, X, w, params))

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
        mu = mu_param(ws, problem, gr.pad_material, task.grasp.material)
        grasp_term(ws, k, f"{name}/grasp_ellipsoid", w_T, grip["exert"], mu=mu,
                   r=gr.pad_radius, c=gr.c_disc, round_axis="z",
                   part_radius=task.grasp.round_radius)
        record("exertion", "grasp", (exerter, obj.name), X_WT, w_T, mu=mu, N=grip["exert"],
               r=gr.pad_radius, c=gr.c_disc, round_axis="z", R=task.grasp.round_radius,
               pair=[gr.pad_material, task.grasp.material])
        out["ee_exert"] = move_wrench(w_task_W, pC, X_WT[0])
    elif contact in ("palm", "fingertips"):
        patch = data.patches[contact]
        X_WH = frames["H"]
        w_H = in_frame(move_wrench(w_task_W, pC, X_WH[0]), X_WH)
        mu = mu_param(ws, problem, patch.material, task.face_material)
        r = min(patch.radius, task.face_radius)
        patch_terms(ws, k, f"{name}/{contact}", w_H, mu=mu, r=r, c=gr.c_disc,
                    push_scale=task.push_max)
        record("exertion", "patch", (exerter, obj.name), X_WH, w_H, mu=mu, r=r, c=gr.c_disc,
               pair=[patch.material, task.face_material])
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
        record("exertion", "patch", (tool.name, obj.name), X_WTip, w_tip, mu=mu, r=r,
               c=gr.c_disc, pair=[tool.tip_material, task.face_material])
        # the hand exerts on the tool: the task wrench plus support of the tool's weight
        X_WO_t = frames["Otool"]
        p_com_t = X_WO_t[0] + X_WO_t[1] @ ca.DM(tool_obj.com_O)
        X_WT = frames["T"]
        w_support = ca.vertcat(ca.DM(tool_obj.mass * g_up), ca.DM.zeros(3))
        w_hand_W = move_wrench(w_task_W, pC, X_WT[0]) + move_wrench(w_support, p_com_t, X_WT[0])
        mu_g = mu_param(ws, problem, gr.pad_material, tool.grasp.material)
        grasp_term(ws, k, f"{name}/tool_grasp_ellipsoid", in_frame(w_hand_W, X_WT),
                   grip["exert"], mu=mu_g, r=gr.pad_radius, c=gr.c_disc, round_axis="z",
                   part_radius=tool.grasp.round_radius)
        record("exertion", "grasp", (exerter, tool.name), X_WT, in_frame(w_hand_W, X_WT),
               mu=mu_g, N=grip["exert"], r=gr.pad_radius, c=gr.c_disc, round_axis="z",
               R=tool.grasp.round_radius, pair=[gr.pad_material, tool.grasp.material])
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
        record("fixturing", "patch", (fixture, obj.name), frames["O"], w_Cs, mu=mu,
               r=obj.base_radius, c=gr.c_disc, pair=[obj.base_material, surf.material])
        return out
    # the supporting surface carries the compressive normal load, the fixture the rest
    w_surf = ca.vertcat(RO @ ca.vertcat(0, 0, N_surface), ca.DM.zeros(3))
    w_rest_O = w_fix_O - w_surf
    record("fixturing", "support", (problem.scene.table.name, obj.name), frames["O"],
           in_frame(w_surf, frames["O"]))
    grasp = data.grasps[obj.name]
    if kind == "second_arm":
        X_WT2 = frames["T2"]
        w_T2_W = move_wrench(w_rest_O, pO, X_WT2[0])
        mu = mu_param(ws, problem, gr.pad_material, grasp.material)
        grasp_term(ws, k, f"{name}/{fixture}_hold_ellipsoid", in_frame(w_T2_W, X_WT2),
                   grip["fixture"], mu=mu, r=gr.pad_radius, c=gr.c_disc, round_axis="x",
                   part_radius=grasp.round_radius)
        record("fixturing", "grasp", (fixture, obj.name), X_WT2, in_frame(w_T2_W, X_WT2),
               mu=mu, N=grip["fixture"], r=gr.pad_radius, c=gr.c_disc, round_axis="x",
               R=grasp.round_radius, pair=[gr.pad_material, grasp.material])
        out["ee_fixture"] = w_T2_W
    else:
        vise = problem.scene.vise(fixture)
        X_WG = frames["G"]
        w_G = in_frame(move_wrench(w_rest_O, pO, X_WG[0]), X_WG)
        mu = mu_param(ws, problem, vise.jaw_material, obj.base_material)
        grasp_term(ws, k, f"{name}/vise_ellipsoid", w_G, vise.jaw_force, mu=mu,
                   r=gr.pad_radius, c=gr.c_disc, round_axis="x",
                   part_radius=grasp.round_radius)
        record("fixturing", "grasp", (vise.name, obj.name), X_WG, w_G, mu=mu,
               N=vise.jaw_force, r=gr.pad_radius, c=gr.c_disc, round_axis="x",
               R=grasp.round_radius, pair=[vise.jaw_material, obj.base_material])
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
        """TOP: p_T = X_WF (0,0,h), z_T = -z_F. SIDE: p_T = X_WF (0,0,h) - depth z_T,
        x_T = +-z_F."""
        obj = self.problem.scene.movable(spec.obj)
        X_WF = compose(X_WO, const(obj.frame(spec.frame)))
        p_target = X_WF[0] + X_WF[1][:, 2] * hvar - spec.depth * X_WT[1][:, 2]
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
        h = _h_seed(spec)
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
        return pin.SE3(np.column_stack([x_T, y_T, z_T]), p - spec.depth * z_T)

    def torque_terms(self, ws, k, name, robot, q, w_ee_W):
        kin = self.kin[robot]
        g = kin.gravity(q)
        J = kin.jacobian(self.robots[robot].ee_frame)(q)
        m = mech.joint_torque_margins(g, J, w_ee_W, ca.DM(self.robots[robot].tau_max))
        tm = ca.DM(self.robots[robot].tau_max)
        ws.ineq(f"{name}/{robot}_torque_upper", m["tau_upper"], k, scale=tm)
        ws.ineq(f"{name}/{robot}_torque_lower", m["tau_lower"], k, scale=tm)
        return mech.joint_torques(g, J, w_ee_W)

    # -- approach and retreat -------------------------------------------------------
    def aux_pose(self, ws, k, name, rec, *, robot, role, q_k, axis_W, opening, touch,
                 carried, seed_axis=None) -> ca.SX:
        """A configuration with the TCP ``s`` (>= ``STANDOFF``) back along the contact's
        approach direction ``axis_W`` (unit, world; the TCP moves along +axis to make the
        contact) and the keyframe's orientation: ``p_T(q_a) = p_T(q_k) - s axis_W``,
        ``R_T(q_a) = R_T(q_k)`` (the skew part of ``R_a^T R_k`` zero, its trace >= 2).
        The motion between it and the keyframe is a straight TCP line (motion NLP)."""
        rm = self.robots[robot]
        qa = ws.var(f"q_{robot}_k{k}_{role}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                    rm.q_home)
        s = ws.var(f"standoff_{robot}_k{k}_{role}", 1, STANDOFF, STANDOFF_MAX, STANDOFF)
        pk, Rk = self.tcp(robot, q_k)
        pa, Ra = self.tcp(robot, qa)
        ws.eq(f"{name}/{robot}_{role}_line", pa - (pk - s * axis_W), k)
        E = Ra.T @ Rk
        ws.eq(f"{name}/{robot}_{role}_orientation",
              ca.vertcat(E[2, 1] - E[1, 2], E[0, 2] - E[2, 0], E[1, 0] - E[0, 1]), k)
        ws.ineq(f"{name}/{robot}_{role}_orientation_sign", ca.trace(E) - 2.0, k)
        ws.add_cost(f"{name}/{robot}_{role}_standoff", (s - STANDOFF) / STANDOFF, 0.01)
        ws.add_cost(f"{name}/{robot}_{role}_displacement", qa - q_k, 0.05)
        rec.aux.append(AuxPose(robot, role, qa, opening, touch, carried, seed_axis))
        return qa

    # -- collisions ----------------------------------------------------------------
    def clearance(self, ws, tag, k, q_cur, opening, objects, rules, *, margin):
        arms = {r: ArmConfig(q, opening[r], not q.is_constant()) for r, q in q_cur.items()}
        add_clearance(ws, tag, k, problem=self.problem, robots=self.robots, kin=self.kin,
                      arms=arms, objects={o: st.pose for o, st in objects.items()},
                      rules=rules, margin=margin)

    def _rules(self, objects, contacts, exempt=(), exempt_parts=(), touching=(),
               closed=frozenset()):
        carried = {o: st.carried_by for o, st in objects.items() if st.carried_by}
        carried.update({o: st.held_by for o, st in objects.items() if st.held_by})
        resting = {(o, b) for o, st in objects.items() if not st.carried_by
                   for b in st.rests_on}
        return ClearanceRules(carried=carried, touch=frozenset(contacts),
                              exempt=frozenset(exempt), resting=frozenset(resting),
                              exempt_parts=frozenset(exempt_parts),
                              touching_objects=frozenset(touching), closed_vises=closed)

    # -- the walk ------------------------------------------------------------------
    def build(self, skeleton, ws: NLPWorkspace, rng, *, approach: bool = True
              ) -> list[ActionRecord]:
        """Walk ``skeleton`` into ``ws``. ``approach``: with the approach / retreat poses
        (the full NLP); without them, the keyframes alone (the first phase of the solve)."""
        P = self.problem
        scene = P.scene
        data = P.data
        q_cur: dict[str, ca.SX] = {r: ca.SX(ca.DM(self.robots[r].q_home)) for r in self.robots}
        opening = {r: MAX_OPENING_M for r in self.robots}
        objects = {m.name: ObjState(const(m.X_W_init),
                                    rests_on=frozenset({m.support, scene.table.name}))
                   for m in scene.movables}
        closed: set[str] = set()
        lingering: dict[str, tuple[str, str]] = {}
        records: list[ActionRecord] = []
        num_pose: dict[str, pin.SE3] = {m.name: m.X_W_init for m in scene.movables}
        num_X_TO: dict[str, pin.SE3] = {}
        for k, action in enumerate(skeleton):
            rec = ActionRecord(k, action, action.robot)
            name = f"k{k}/{action.schema_name}"
            robot = action.robot
            q_before = dict(q_cur)
            if robot is not None:
                rm = self.robots[robot]
                qv = ws.var(f"q_{robot}_k{k}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                            rm.q_home)
                ws.add_cost(f"{name}/{robot}_displacement", qv - q_cur[robot], 0.05)
                q_cur[robot] = qv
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
            kf = _KeyframeContacts(open_grasps=not approach)
            # without approach poses (phase 1), a hand that let go stays where it let go
            # until it moves again: it still touches what it released
            for r, (o, part) in list(lingering.items()):
                if q_cur[r] is not q_before[r] or (robot == r):
                    del lingering[r]
                else:
                    kf.contacts.add((r, o))
                    kf.exempt.add((r, part))
            # every hold / carry that goes on through this keyframe keeps its pads on the part
            for oname, st in objects.items():
                holder = st.carried_by or st.held_by
                if holder is not None:
                    spec = data.grasps[oname]
                    rec.geometry.append(_grasp_geometry(holder, oname, spec))
                    kf.contacts.add((holder, oname))
                    kf.exempt.add((holder, spec.part))
            for mode in action.modes:
                kindm = mode.kind
                if kindm in (ModeKind.GRASP, ModeKind.HOLD):
                    self.grasp_mode(ws, k, name, rec, kf, mode, robot, q_cur, opening, objects,
                                    num_pose, num_X_TO, rng)
                elif kindm in (ModeKind.PLACE_ON, ModeKind.PLACE_IN_VISE):
                    self.place_mode(ws, k, name, rec, kf, mode, robot, q_cur, opening, objects,
                                    num_pose, num_X_TO)
                elif kindm in (ModeKind.CLOSE_VISE, ModeKind.OPEN_VISE):
                    # the jaws close on (open off) the object: they touch it while closed
                    vise = scene.vise(mode.arg("vise"))
                    st = objects[mode.arg("obj")]
                    jaws = frozenset(part.name for part in vise.closed_parts)
                    if kindm is ModeKind.CLOSE_VISE:
                        closed.add(vise.name)
                        st.rests_on = st.rests_on | jaws
                        rec.contacts.append((vise.name, mode.arg("obj")))
                    else:
                        closed.discard(vise.name)
                        st.rests_on = st.rests_on - jaws
                elif kindm in (ModeKind.EXERT_WRENCH, ModeKind.TOOL_WRENCH):
                    self.forceful(ws, k, name, mode, robot, q_cur, objects, rec, num_pose,
                                  num_X_TO, rng, kf, opening)
            for oname, st in objects.items():
                if st.carried_by is not None and st.X_TO is not None and \
                        not any(m.kind is ModeKind.GRASP and m.arg("obj") == oname
                                for m in action.modes):
                    st.pose = compose(self.tcp(st.carried_by, q_cur[st.carried_by]), st.X_TO)
            rec.opening = dict(opening)
            for r, o in kf.contacts:
                if (r, o) not in rec.contacts:
                    rec.contacts.append((r, o))
            rules = self._rules(objects, kf.contacts, kf.exempt, kf.exempt_parts, kf.touching,
                                frozenset(closed))
            self.clearance(ws, f"k{k}", k, q_cur, opening, objects, rules,
                           margin=COLLISION_MARGIN)
            rec.closed_vises = frozenset(closed)
            rec.q = dict(q_cur)
            rec.poses = {o: st.pose for o, st in objects.items()}
            # approach / retreat poses (after the keyframe's own terms: they reuse its q)
            for spec in kf.aux:
                self._aux_from_spec(ws, k, name, rec, spec, q_cur, opening, objects, closed,
                                    with_pose=approach)
            for r, obj, part in kf.released:
                opening[r] = MAX_OPENING_M
                if not approach:
                    lingering[r] = (obj, part)
            rec.carried = {o: st.carried_by for o, st in objects.items() if st.carried_by}
            records.append(rec)
        return records

    def _aux_from_spec(self, ws, k, name, rec, spec, q_cur, opening, objects, closed, *,
                       with_pose: bool):
        """The keyframe pose with the approach / retreat segment's gripper opening (e.g.
        the fingers still open on arrival) must be clear; with ``with_pose`` also build the
        approach (pre) or retreat (post) pose itself and its clearance and payload terms. A
        post pose becomes the arm's configuration for the following keyframes."""
        robot = spec.robot
        op = dict(opening)
        op[robot] = spec.opening

        def states(q_arm):
            objs = {o: ObjState(st.pose, st.carried_by, st.X_TO, st.held_by, st.rests_on)
                    for o, st in objects.items()}
            if spec.carried is not None and q_arm is not None:
                st = objs[spec.carried]
                st.X_TO = spec.X_TO if spec.X_TO is not None else st.X_TO
                st.pose = compose(self.tcp(robot, q_arm), st.X_TO)
                st.carried_by = robot
            contacts = {(robot, spec.touch)} if spec.touch else set()
            for o, st in objs.items():
                holder = st.carried_by or st.held_by
                if holder is not None:
                    contacts.add((holder, o))
            touching = {frozenset(p) for p in spec.touching}
            return objs, self._rules(objs, contacts, touching=touching,
                                     closed=frozenset(closed))

        if spec.opening != rec.opening[robot]:
            objs, rules = states(None)
            self.clearance(ws, f"k{k}.{robot}.{spec.role}.at", k, rec.q, op, objs, rules,
                           margin=COLLISION_MARGIN)
        if not with_pose:
            return
        qa = self.aux_pose(ws, k, name, rec, robot=robot, role=spec.role, q_k=rec.q[robot],
                           axis_W=spec.axis_W, opening=spec.opening, touch=spec.touch,
                           carried=spec.carried, seed_axis=spec.seed_axis)
        q_aux = dict(q_cur)
        q_aux[robot] = qa
        objs, rules = states(qa)
        self.clearance(ws, f"k{k}.{robot}.{spec.role}", k, q_aux, op, objs, rules,
                       margin=COLLISION_MARGIN)
        if spec.carried is not None:
            self.payload_terms(ws, k, f"{name}/{spec.role}", robot, qa, spec.carried,
                               self.tcp(robot, qa), objs[spec.carried].pose, rec,
                               grip=rec.forces.get(f"grip_{robot}"), record=False)
        if spec.role == "post":
            q_cur[robot] = qa

    def grasp_mode(self, ws, k, name, rec, kf, mode, robot, q_cur, opening, objects,
                   num_pose, num_X_TO, rng):
        """pick (GRASP) / hold (HOLD): the pads close on the grasp part; approach along
        z_T with the fingers open; a pick then lifts the object along +z_W."""
        P = self.problem
        kindm = mode.kind
        oname = mode.arg("obj")
        st = objects[oname]
        spec = P.data.grasps[oname]
        h = ws.var(f"h_{oname}_k{k}", 1, spec.h_range[0], spec.h_range[1], _h_seed(spec))
        X_WT = self.tcp(robot, q_cur[robot])
        self.grasp_geometry(ws, k, name, spec, st.pose, X_WT, h)
        rec.seeds[robot] = [self.seed_tcp(spec, num_pose[oname], robot, rng)]
        rec.geometry.append(_grasp_geometry(robot, oname, spec))
        kf.contacts.add((robot, oname))
        kf.exempt.add((robot, spec.part))
        opening[robot] = kf.width(spec.width)
        kf.aux.append(_AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
        if kindm is ModeKind.GRASP:
            st.carried_by = robot
            st.X_TO = compose(inverse(X_WT), st.pose)
            num_X_TO[oname] = rec.seeds[robot][0].actInv(num_pose[oname])
            self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT, st.pose, rec)
            kf.aux.append(_AuxSpec(robot, "post", ca.DM(DOWN), opening[robot], None, oname,
                                   seed_axis=DOWN))
        else:
            st.held_by = robot
            w0 = ca.DM.zeros(6)
            rec.ee_wrench_W[robot] = w0
            rec.torques[robot] = self.torque_terms(ws, k, name, robot, q_cur[robot], w0)

    def place_mode(self, ws, k, name, rec, kf, mode, robot, q_cur, opening, objects,
                   num_pose, num_X_TO):
        """place / place_in_vise: lowered along -z_W onto the support, upright; then the
        hand opens and retreats along -z_T."""
        P = self.problem
        scene = P.scene
        kindm = mode.kind
        oname = mode.arg("obj")
        st = objects[oname]
        X_WT = self.tcp(robot, q_cur[robot])
        X_WO = compose(X_WT, st.X_TO)
        self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT, X_WO, rec)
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
                                                          hi - X_WO[0][0:2]), k, scale=0.05)
            ws.add_cost(f"{name}/centre_{surf.name}",
                        (X_WO[0][0:2] - ca.DM(surf.center_xy)) / 0.05, 0.01)
            target = pin.SE3(num_pose[oname].rotation, np.array([*surf.center_xy, surf.top_z]))
            support_bodies = {surf.name, scene.table.name}
        else:
            vise = scene.vise(mode.arg("vise"))
            ws.eq(f"{name}/in_vise", X_WO[0] - ca.DM([*vise.bed.center_xy,
                                                        vise.bed.top_z]), k)
            target = pin.SE3(num_pose[oname].rotation,
                             np.array([*vise.bed.center_xy, vise.bed.top_z]))
            support_bodies = {scene.table.name}
        rec.seeds[robot] = [target * num_X_TO[oname].inverse()]
        num_pose[oname] = target
        # lowered onto the support: the pre-place pose is above it, object in hand
        kf.aux.append(_AuxSpec(robot, "pre", ca.DM(DOWN), opening[robot], None, oname,
                               X_TO=st.X_TO, seed_axis=DOWN))
        st.pose = X_WO
        st.rests_on = frozenset(support_bodies)
        st.carried_by = None
        st.X_TO = None
        kf.aux.append(_AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
        kf.released.append((robot, oname, P.data.grasps[oname].part))

    def payload_terms(self, ws, k, name, robot, q, oname, X_WT, X_WO, rec, *, grip=None,
                      record=True):
        """Carrying: the grasp holds the payload's weight; joint torques include it. ``grip``
        reuses a grip force variable (the same grip along a carry) instead of a new one."""
        P = self.problem
        obj = P.scene.movable(oname)
        gr = P.data.gripper
        spec = P.data.grasps[oname]
        N = grip if grip is not None else grip_var(ws, gr, robot, k)
        p_com = X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)
        w_support_W = ca.vertcat(ca.DM(obj.mass * -GRAVITY_W), ca.DM.zeros(3))
        w_T_W = move_wrench(w_support_W, p_com, X_WT[0])
        round_axis = "z" if spec.kind is GraspKind.TOP else "x"
        grasp_term(ws, k, f"{name}/payload_ellipsoid", in_frame(w_T_W, X_WT), N,
                   mu=mu_param(ws, P, gr.pad_material, spec.material), r=gr.pad_radius,
                   c=gr.c_disc, round_axis=round_axis, part_radius=spec.round_radius)
        tau = self.torque_terms(ws, k, name, robot, q, w_T_W)
        if not record:
            return
        ws.add_cost(f"{name}/grip", (N - gr.grip_max) / gr.grip_max, 0.01)
        rec.ee_wrench_W[robot] = w_T_W
        rec.torques[robot] = tau
        rec.forces[f"grip_{robot}"] = N

    def forceful(self, ws, k, name, mode, robot, q_cur, objects, rec, num_pose, num_X_TO, rng,
                 kf, opening):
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
                   0.5 * (task.push_min + task.push_max), scale=max(task.push_max, 1.0),
                   role="push")
        rec.band_var = f"push_k{k}"
        ws.add_cost(f"{name}/push_mid", (F - 0.5 * (task.push_min + task.push_max)) / 40.0, 0.01)
        X_WT = self.tcp(robot, q_cur[robot])
        frames: dict[str, Pose] = {"O": X_WO, "T": X_WT}
        grip: dict[str, ca.SX] = {}
        X_num_O = num_pose[oname]
        X_num_top = X_num_O * obj.frame(task.frame)
        flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
        kf.contacts.add((robot, oname))
        if contact == "grasp":
            h = ws.var(f"h_cap_k{k}", 1, *task.grasp.h_range, np.mean(task.grasp.h_range))
            self.grasp_geometry(ws, k, name, task.grasp, X_WO, X_WT, h)
            grip["exert"] = grip_var(ws, gr, robot, k)
            frames["C"] = (X_WFtop[0], X_WT[1])
            rec.seeds[robot] = [self.seed_tcp(task.grasp, X_num_O, robot, rng)]
            rec.geometry.append(_grasp_geometry(robot, oname, task.grasp))
            kf.exempt.add((robot, task.grasp.part))
            opening[robot] = kf.width(task.grasp.width)
            kf.aux.append(_AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
            kf.aux.append(_AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
            kf.released.append((robot, oname, task.grasp.part))
        elif contact in ("palm", "fingertips"):
            patch = data.patches[contact]
            X_WH = compose(X_WT, const(patch.X_TH))
            patch_on_face(ws, k, f"{name}/{contact}", X_WH, X_WFtop)
            frames["H"] = X_WH
            frames["C"] = (X_WFtop[0], X_WH[1])
            yaw = rng.uniform(-np.pi, np.pi)
            X_H = X_num_top * flip * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw), np.zeros(3))
            rec.seeds[robot] = [X_H * patch.X_TH.inverse()]
            rec.geometry.append(ContactGeometry("patch", robot, oname, task.face_part, "hand",
                                                X_WH))
            kf.exempt.add((robot, task.face_part))
            opening[robot] = patch.opening
            kf.aux.append(_AuxSpec(robot, "pre", X_WT[1][:, 2], patch.opening, oname, None))
            kf.aux.append(_AuxSpec(robot, "post", X_WT[1][:, 2], patch.opening, oname, None))
        else:
            tool = data.tool
            tst = objects[tool.name]
            X_WOt = compose(X_WT, tst.X_TO)
            X_WTip = compose(X_WOt, const(tool.X_OTip))
            patch_on_face(ws, k, f"{name}/tool", X_WTip, X_WFtop)
            frames.update(Tip=X_WTip, Otool=X_WOt, C=(X_WFtop[0], X_WTip[1]))
            grip["exert"] = grip_var(ws, gr, robot, k)
            X_Ot_target = pin.SE3(np.eye(3), X_num_top.translation) * pin.SE3(
                pin.rpy.rpyToMatrix(0, 0, rng.uniform(-np.pi, np.pi)), np.zeros(3))
            rec.seeds[robot] = [X_Ot_target * num_X_TO[tool.name].inverse()]
            rec.contacts.append((tool.name, oname))
            rec.geometry.append(ContactGeometry("patch", robot, oname, task.face_part,
                                                tool.tip_part, X_WTip))
            kf.exempt_parts.add(frozenset((tool.tip_part, task.face_part)))
            kf.touching.add(frozenset((tool.name, oname)))
            # the tool tip approaches along its own axis (into the cap), the tool in hand
            for role in ("pre", "post"):
                kf.aux.append(_AuxSpec(robot, role, X_WTip[1][:, 2], opening[robot], None,
                                       tool.name, X_TO=tst.X_TO,
                                       touching=((tool.name, oname),),
                                       seed_axis=-np.asarray(X_num_top.rotation[:, 2])))
        kind = fixture_kind(P, fixture)
        N_surface = 0.0
        if kind == "second_arm":
            frames["T2"] = self.tcp(fixture, q_cur[fixture])
            grip["fixture"] = grip_var(ws, gr, fixture, k)
        elif kind == "vise":
            frames["G"] = const(P.scene.vise(fixture).X_WG)
        for gname, gv in grip.items():
            ws.add_cost(f"{name}/grip_{gname}", (gv - gr.grip_max) / gr.grip_max, 0.01)
        if kind != "surface":
            # the support pushes back at most the push plus the object's weight (more
            # would have to be pulled down again by the fixture)
            n_max = task.push_max + obj.mass * float(np.linalg.norm(GRAVITY_W))
            N_surface = ws.var(f"normal_{oname}_k{k}", 1, 0.0, n_max, 0.5 * n_max,
                               scale=n_max)
            ws.add_cost(f"{name}/normal_reg", N_surface / 100.0, 1e-4)
        tau = ca.DM(task.twist)
        out = push_twist_chain(ws, P, k, name, contact=contact, fixture=fixture, frames=frames,
                               F=F, tau=tau, grip=grip, N_surface=N_surface, links=rec.chains,
                               exerter=robot)
        # the bodies whose balance the chains close, with their weight at the centre of mass
        rec.chain_bodies.append((oname, obj.mass, X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)))
        if contact == "tool":
            t_obj = P.scene.movable(data.tool.name)
            X_t = frames["Otool"]
            rec.chain_bodies.append((t_obj.name, t_obj.mass, X_t[0] + X_t[1] @ ca.DM(t_obj.com_O)))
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
            kf.contacts.add((fixture, oname))


def grip_var(ws: NLPWorkspace, gr, robot: str, k: int) -> ca.SX:
    """The grip force per pad [N] of ``robot``'s hand at keyframe k (scaled, role grip)."""
    return ws.var(f"grip_{robot}_k{k}", 1, gr.grip_min, gr.grip_max, 0.6 * gr.grip_max,
                  scale=gr.grip_max, role="grip")


def patch_on_face(ws: NLPWorkspace, k: int, label: str, X_WP: Pose, X_WF: Pose) -> None:
    """A patch frame P pressed on face F (z_F out of the face): centres coincide, z_P =
    -z_F (the patch normal points into the face; 0.9 keeps the branch)."""
    ws.eq(f"{label}_on_face", X_WP[0] - X_WF[0], k)
    zP, zF = X_WP[1][:, 2], X_WF[1][:, 2]
    ws.eq(f"{label}_normal", ca.vertcat(ca.dot(zP, X_WF[1][:, 0]), ca.dot(zP, X_WF[1][:, 1])),
          k)
    ws.ineq(f"{label}_normal_sign", -ca.dot(zP, zF) - 0.9, k)


def _h_seed(spec: GraspSpec) -> float:
    """Seed of the grasp height: the middle for TOP grasps; for SIDE grasps three quarters
    up, where the fingers and the palm clear what the object stands on or in (vise jaws)."""
    lo, hi = spec.h_range
    return lo + (0.75 if spec.kind is GraspKind.SIDE else 0.5) * (hi - lo)


def _grasp_geometry(robot: str, oname: str, spec: GraspSpec) -> ContactGeometry:
    return ContactGeometry("grasp", robot, oname, spec.part, None, None)
