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
  inside the region (a surface of the table, or a place on a movable such as the top of
  a beam: ``scene.ObjectRegion``), or at the vise centre.
* CLOSE_VISE / OPEN_VISE: the jaws' state (open jaws stand ``vise.open_width`` apart).
* EXERT_WRENCH / TOOL_WRENCH: contact geometry (a grasp on the task's part / a hand patch
  on the task face / the tool's contact frame on it), the stage's parameters within their
  bounds, and both forceful chains of DESIGN section 3 through ``chain.py`` -- the same
  walker the statics relaxation (``relaxation.py``) runs on nominal frames. The fixture is
  resolved from the object's state (``chain.FixtureState``).
* approach / retreat (``build(..., approach=True)``): for every contact made or broken, a
  configuration with the TCP ``s in [STANDOFF, STANDOFF_MAX]`` back along the contact's
  approach axis and the keyframe's orientation (``aux_pose``), clear of everything; a
  retreat pose is the arm's configuration for the following keyframes.
* every keyframe and approach / retreat pose: the clearance rules of ``clearance.py``
  (every link of every arm, margin ``COLLISION_MARGIN``), also at the contact pose with the
  approach's gripper opening.

Friction coefficients come from one factory, ``chain.Friction`` (NLP parameters
``mu_<a>_<b>``; robust variants replace them by decision variables).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field, replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force import chain
from lgp_force import mechanics as mech
from lgp_force.chain import Body, ChainRecord, FixtureState, Friction
from lgp_force.clearance import ArmConfig, ClearanceRules, add_clearance
from lgp_force.frames import Pose, compose, const, in_frame, inverse, move_wrench
from lgp_force.kinematics import GRAVITY_W, SymbolicKinematics
from lgp_force.nlp import NLPWorkspace
from lgp_force.robot import MAX_OPENING_M, RobotModel
from lgp_force.tasks import GraspKind, GraspSpec
from skeletons import ModeKind

COLLISION_MARGIN = 0.01  # [m] at keyframes and approach/retreat poses
#: robust plans: the payload grasp holds with twice this share of the needed friction to
#: spare at the keyframes and once at the motions' waypoints, so the dense check between
#: them (with the needed friction itself) has room (measured without: 1.001-1.005)
PAYLOAD_SLACK = 0.01
#: with ``--min-success``, the weight of -log P(success) in the cost (the usual cost's
#: regularisers weigh 0.01-0.05)
MIN_SUCCESS_PULL = 0.01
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
    on: str = ""  # what it rests on: a surface, a place on a movable, or a vise
    in_vise: str | None = None  # the closed vise clamping it

    on_object: str | None = None  # the movable it was put down on
    picked_q: object = None  # the carrier's q at the pick (the object has not moved yet)
    grasp: GraspSpec | None = None  # the grasp it is carried with (None: DomainData.grasps)
    #: its last forceful action's (task frame F, contact frame, exerting arm's q), for an
    #: action that continues it (``ForcefulTask.follows``)
    last_task: tuple | None = None

    def copy(self) -> ObjState:
        return ObjState(self.pose, self.carried_by, self.X_TO, self.held_by, self.rests_on,
                        self.on, self.in_vise, self.on_object, self.picked_q, self.grasp,
                        self.last_task)


@dataclass(frozen=True)
class ContactGeometry:
    """A hand (or tool) contact at a keyframe, for the plan JSON's ``contact_geometry``:
    ``kind`` "grasp" (pads on ``part``) or "patch" (patch frame ``X_W``, z into ``part``,
    pressed by the hand or the tool part ``by``)."""

    kind: str  # "grasp" | "patch" | "rigid" (a tool's jaw: X_W on the face, ``by`` its parts)
    robot: str
    obj: str
    part: str
    by: object  # None | "hand" | a tool part | (rigid) a list of tool parts
    X_W: Pose | None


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
    axis_W: object = None  # the approach direction of its line (SX or DM, unit, world)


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


@dataclass
class _KeyframeContacts:
    """What a keyframe's modes declare about contacts (collects the clearance rules)."""

    contacts: set = field(default_factory=set)
    exempt: set = field(default_factory=set)
    exempt_parts: set = field(default_factory=set)
    touching: set = field(default_factory=set)
    aux: list = field(default_factory=list)
    released: list = field(default_factory=list)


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
    band: tuple[str, str] | None = None  # (stage parameter, unit) whose band is reported
    ee_wrench_W: dict[str, ca.SX] = field(default_factory=dict)
    torques: dict[str, ca.SX] = field(default_factory=dict)
    contacts: list[tuple[str, str]] = field(default_factory=list)
    seeds: dict[str, list[pin.SE3]] = field(default_factory=dict)  # IK targets per robot
    #: how ``seeds`` were drawn, in build order: (robot, step), ``step(rng, num_pose,
    #: num_X_TO) -> targets`` (numeric; it may update the numeric poses, as a pick or a
    #: place does), so ``KeyframeTranslator.reseed`` draws new targets without a new build
    seeders: list[tuple[str, Callable]] = field(default_factory=list)
    q: dict[str, ca.SX] = field(default_factory=dict)  # every robot's q at this keyframe
    poses: dict[str, Pose] = field(default_factory=dict)  # every object's pose at it
    carried: dict[str, str] = field(default_factory=dict)  # object -> robot after it
    opening: dict[str, float] = field(default_factory=dict)  # gripper opening [m]
    aux: list[AuxPose] = field(default_factory=list)  # approach / retreat poses
    geometry: list[ContactGeometry] = field(default_factory=list)
    band_var: str | None = None  # the variable whose feasible band the plan reports
    chain: ChainRecord = field(default_factory=ChainRecord)  # the forceful chains' joints
    closed_vises: frozenset = frozenset()


# ------------------------------------------------------------------------- the translator
@dataclass(frozen=True)
class Chance:
    """Robust planning (DESIGN section 6): the friction of every uncertain pair becomes
    the decision variable m_k it needs (``chain.Friction``), and with ``log P =
    sum_k log P(mu_k >= m_k)`` (independent pairs) either ``log P >= log min_success``
    (the usual cost) or, with ``min_success`` None, the objective ``-weight log P``
    (the most robust plan).

    ``weight`` scales ``-log P`` against the plan's regulariser. Measured over 10 seeds
    (most robust plans, one process per weight): weight 10 / 30 / 100, one-arm nut median
    1.19 / 1.08 / 0.99 s with median P 0.9915 / 0.9919 / 0.9919 (its slowest 2.28 / 1.25 /
    1.79 s); the robust bottle 0.45 / 0.38 / 0.53 s, all on the red mat at 10 and 30, at
    100 one seed on the blue mat (P 0.939, NaN rows met); the cutting board 0.39 / 0.37-0.47
    s, every grasp at +0.025 m."""

    min_success: float | None = None
    weight: float = 30.0


class KeyframeTranslator:
    """Builds the keyframe NLP of one skeleton into a fresh ``NLPWorkspace``
    (``chance``: robust planning, else the nominal friction)."""

    def __init__(self, problem, robots: dict[str, RobotModel],
                 kin: dict[str, SymbolicKinematics], *, chance: Chance | None = None):
        self.problem = problem
        self.robots = robots
        self.kin = kin
        self.chance = chance
        self._ee_memo: dict = {}  # (robot, id(q)) -> (q, its TCP and statics), per build

    def friction(self, ws: NLPWorkspace) -> Friction:
        """The one friction factory of this translator's programs."""
        return Friction(ws, self.problem.scene.params, chance=self.chance is not None)

    def chance_terms(self, ws: NLPWorkspace, k: int) -> None:
        """The chance constraint (or objective) over every needed-friction variable."""
        from lgp_force.robust import log_success_expr

        if self.chance is None or not ws.chance_pairs:
            return
        log_p = sum((log_success_expr(spec, m) for spec, m in ws.chance_pairs.values()),
                    ca.SX(0))
        if self.chance.min_success is not None:
            # a hair above the threshold, so the reported product is never below it; and
            # a light pull on log P so the needed frictions are the plan's real needs
            # (without it they sit anywhere the threshold allows: measured, the
            # Monte-Carlo estimate then exceeded the reported probability, 0.988 vs 0.952)
            with ws.statics():
                ws.ineq("chance/success", log_p - np.log(self.chance.min_success) - 1e-7, k)
            ws.add_objective("chance/log_success", -log_p, MIN_SUCCESS_PULL)
        else:
            ws.add_objective("chance/log_success", -log_p, self.chance.weight)

    # -- small helpers -------------------------------------------------------------
    def _ee(self, robot: str, q) -> tuple:
        """(p_WT, R_WT, J_WT, g) of ``robot`` at ``q``, once per configuration of a build
        (``SymbolicKinematics.ee_statics``: one chain for the TCP and the torques)."""
        hit = self._ee_memo.get((robot, id(q)))
        if hit is None or hit[0] is not q:
            hit = self._ee_memo[(robot, id(q))] = (
                q, self.kin[robot].ee_statics(self.robots[robot].ee_frame)(q))
        return hit[1]

    def tcp(self, robot: str, q) -> Pose:
        p, R, _, _ = self._ee(robot, q)
        return p, R

    def grasp_geometry(self, ws, k, name, spec: GraspSpec, X_WO: Pose, X_WT: Pose, hvar):
        """TOP: p_T = X_WF (0,0,h), z_T = -z_F. SIDE: p_T = X_WF (0,0,h) - depth z_T,
        x_T = +-z_F. BAR: p_T = X_WF (h,0,0), z_T = -z_F, x_T = +-x_F. BAR_SIDE: p_T =
        X_WF (h,0,0), z_T = +-y_F, y_T = +-z_F."""
        obj = self.problem.scene.movable(spec.obj)
        X_WF = compose(X_WO, const(obj.frame(spec.frame)))
        axis = X_WF[1][:, 0] if spec.along_x else X_WF[1][:, 2]
        p_target = X_WF[0] + axis * hvar - spec.depth * X_WT[1][:, 2]
        ws.eq(f"{name}/grasp_position", X_WT[0] - p_target, k)
        zF = X_WF[1][:, 2]
        if spec.kind is GraspKind.BAR_SIDE:  # z_T _|_ x_F, z_F; the pads across: y_T _|_ x_F
            zT = X_WT[1][:, 2]
            ws.eq(f"{name}/grasp_axis", ca.vertcat(ca.dot(zT, X_WF[1][:, 0]), ca.dot(zT, zF)),
                  k)
            ws.eq(f"{name}/grasp_across", ca.dot(X_WT[1][:, 1], X_WF[1][:, 0]), k)
        elif spec.kind in (GraspKind.TOP, GraspKind.BAR):
            zT = X_WT[1][:, 2]
            ws.eq(f"{name}/grasp_axis", ca.vertcat(ca.dot(zT, X_WF[1][:, 0]),
                                                   ca.dot(zT, X_WF[1][:, 1])), k)
            ws.ineq(f"{name}/grasp_axis_sign", -ca.dot(zT, zF) - 0.9, k)
            if spec.kind is GraspKind.BAR:  # the pads close across the bar: y_T _|_ x_F
                ws.eq(f"{name}/grasp_across", ca.dot(X_WT[1][:, 1], X_WF[1][:, 0]), k)
        else:
            xT = X_WT[1][:, 0]
            ws.eq(f"{name}/grasp_axis", ca.vertcat(ca.dot(xT, X_WF[1][:, 0]),
                                                   ca.dot(xT, X_WF[1][:, 1])), k)
            # approach roughly horizontal and from above-ish is implied; keep the hand
            # from approaching from below the table: z_T not pointing up
            ws.ineq(f"{name}/grasp_approach", 0.2 - X_WT[1][2, 2], k)

    @staticmethod
    def _seed(rec: ActionRecord, robot: str, step: Callable, rng, num_pose, num_X_TO) -> None:
        """``rec.seeds[robot]`` by ``step`` (kept in ``rec.seeders`` for ``reseed``)."""
        rec.seeders.append((robot, step))
        rec.seeds[robot] = step(rng, num_pose, num_X_TO)

    def reseed(self, records: list[ActionRecord], rng) -> list[ActionRecord]:
        """``records`` with the IK seed targets a build with ``rng`` would have drawn: every
        seed step replayed in build order from the initial numeric poses (the steps are the
        build's only use of ``rng``), nothing else rebuilt. The records returned share
        every expression with ``records``."""
        num_pose = {m.name: m.X_W_init for m in self.problem.scene.movables}
        num_X_TO: dict[str, pin.SE3] = {}
        out = []
        for rec in records:
            seeds = {}
            for robot, step in rec.seeders:
                seeds[robot] = step(rng, num_pose, num_X_TO)
            out.append(replace(rec, seeds=seeds))
        return out

    def seed_tcp(self, spec: GraspSpec, X_WO: pin.SE3, robot: str, rng) -> pin.SE3:
        """A nominal TCP target for IK seeding (numeric)."""
        obj = self.problem.scene.movable(spec.obj)
        X_WF = X_WO * obj.frame(spec.frame)
        h = _h_seed(spec)
        if spec.kind is GraspKind.BAR_SIDE:  # from the side facing the arm, either way round
            base = self.robots[robot].X_W_base.translation
            p = X_WF.act(np.array([h, 0.0, 0.0]))
            R = X_WF.rotation @ spec.nominal_X_FT().rotation
            # either side (z_T -> -z_T is a turn about x_T); near the base (< 0.45 m) mostly
            # toward it, the hand beyond the bar: a hand between bar and base folds the arm
            # onto itself (measured on the knife in its holder 0.36 m out)
            d = p - base
            toward = float(R[:, 2] @ d) < 0.0
            p_toward = 0.8 if float(np.hypot(d[0], d[1])) < 0.45 else 0.5
            if toward != (rng.uniform() < p_toward):
                R = R @ pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0)
            if rng.uniform() < 0.5:  # x_T = -x_F: turn about z_T
                R = R @ pin.rpy.rpyToMatrix(0.0, 0.0, np.pi)
            return pin.SE3(R, p)
        if spec.kind is GraspKind.BAR:  # across the bar, from above, either way round
            flip = np.pi if rng.uniform() < 0.5 else 0.0
            R = X_WF.rotation @ pin.rpy.rpyToMatrix(np.pi, 0.0, flip)
            return pin.SE3(R, X_WF.act(np.array([h, 0.0, 0.0])))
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
        _, _, J, g = self._ee(robot, q)
        m = mech.joint_torque_margins(g, J, w_ee_W, ca.DM(self.robots[robot].tau_max))
        tm = ca.DM(self.robots[robot].tau_max)
        with ws.statics():
            ws.ineq(f"{name}/{robot}_torque_upper", m["tau_upper"], k, scale=tm)
            ws.ineq(f"{name}/{robot}_torque_lower", m["tau_lower"], k, scale=tm)
        return mech.joint_torques(g, J, w_ee_W)

    # -- approach and retreat -------------------------------------------------------
    def aux_pose(self, ws, k, name, rec, *, robot, role, q_k, axis_W, opening, touch,
                 carried) -> ca.SX:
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
        rec.aux.append(AuxPose(robot, role, qa, opening, touch, carried, axis_W))
        return qa

    # -- collisions ----------------------------------------------------------------
    def clearance(self, ws, tag, k, q_cur, opening, objects, rules, *, margin):
        arms = {r: ArmConfig(q, opening[r], not q.is_constant()) for r, q in q_cur.items()}
        add_clearance(ws, tag, k, problem=self.problem, robots=self.robots, kin=self.kin,
                      arms=arms, objects={o: st.pose for o, st in objects.items()},
                      rules=rules, margin=margin)

    def _rules(self, objects, contacts, exempt=(), exempt_parts=(), touching=(),
               closed=frozenset(), q_cur=None):
        carried = {o: st.carried_by for o, st in objects.items() if st.carried_by}
        carried.update({o: st.held_by for o, st in objects.items() if st.held_by})
        # a carried object still where it was picked (its carrier has not moved since,
        # which phase 1 allows: no retreat poses) still rests on its support
        resting = {(o, b) for o, st in objects.items()
                   if not st.carried_by or (q_cur is not None and
                                            q_cur[st.carried_by] is st.picked_q)
                   for b in st.rests_on}
        # an object put down on another one touches it (no penetration)
        touching = set(touching) | {frozenset((o, st.on_object)) for o, st in
                                    objects.items() if not st.carried_by and st.on_object}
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
        self._ee_memo = {}
        q_cur: dict[str, ca.SX] = {r: ca.SX(ca.DM(self.robots[r].q_home)) for r in self.robots}
        opening = {r: MAX_OPENING_M for r in self.robots}
        objects = {m.name: ObjState(const(m.X_W_init),
                                    rests_on=frozenset({m.support, scene.table.name,
                                                        *m.rests_also}),
                                    on=m.support)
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
            # the keyframe's clearance is the same in both phases, with the fingers at their
            # grasp width (measured: with phase 1's fingers open, a closed finger went
            # 1.1 cm into the spanner's rack in phase 2, and phase 2's restarts spent 15 s
            # moving the keyframe); phase 2 adds the keyframe at the approach's opening
            # (``_aux_from_spec``)
            kf = _KeyframeContacts()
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
                    spec = st.grasp or data.grasps[oname]
                    rec.geometry.append(_grasp_geometry(holder, oname, spec))
                    kf.contacts.add((holder, oname))
                    kf.exempt.add((holder, spec.part))
            for mode in action.modes:
                kindm = mode.kind
                if kindm in (ModeKind.GRASP, ModeKind.GRASP_AS, ModeKind.HOLD):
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
                        st.in_vise = vise.name
                        rec.contacts.append((vise.name, mode.arg("obj")))
                    else:
                        closed.discard(vise.name)
                        st.rests_on = st.rests_on - jaws
                        st.in_vise = None
                elif kindm in (ModeKind.EXERT_WRENCH, ModeKind.TOOL_WRENCH):
                    self.forceful(ws, k, name, mode, robot, q_cur, objects, rec, num_pose,
                                  num_X_TO, rng, kf, opening)
            for oname, st in objects.items():
                if st.carried_by is not None and st.X_TO is not None and \
                        not any(m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and
                                m.arg("obj") == oname for m in action.modes):
                    st.pose = compose(self.tcp(st.carried_by, q_cur[st.carried_by]), st.X_TO)
            rec.opening = dict(opening)
            # sorted: a set's order is the process's string hash seed's, and the plan JSON
            # lists these contacts
            for r, o in sorted(kf.contacts):
                if (r, o) not in rec.contacts:
                    rec.contacts.append((r, o))
            rules = self._rules(objects, kf.contacts, kf.exempt, kf.exempt_parts, kf.touching,
                                frozenset(closed), q_cur)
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
        self.chance_terms(ws, len(skeleton) - 1)
        return records

    def _aux_from_spec(self, ws, k, name, rec, spec, q_cur, opening, objects, closed, *,
                       with_pose: bool):
        """With ``with_pose`` (phase 2): the keyframe pose with the approach / retreat
        segment's gripper opening (e.g. the fingers still open on arrival) must be clear,
        and the approach (pre) or retreat (post) pose itself with its clearance and payload
        terms. A post pose becomes the arm's configuration for the following keyframes."""
        robot = spec.robot
        op = dict(opening)
        op[robot] = spec.opening

        def states(q_arm):
            objs = {o: st.copy() for o, st in objects.items()}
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

        if not with_pose:
            return
        if spec.opening != rec.opening[robot]:
            objs, rules = states(None)
            self.clearance(ws, f"k{k}.{robot}.{spec.role}.at", k, rec.q, op, objs, rules,
                           margin=COLLISION_MARGIN)
        qa = self.aux_pose(ws, k, name, rec, robot=robot, role=spec.role, q_k=rec.q[robot],
                           axis_W=spec.axis_W, opening=spec.opening, touch=spec.touch,
                           carried=spec.carried)
        q_aux = dict(q_cur)
        q_aux[robot] = qa
        objs, rules = states(qa)
        self.clearance(ws, f"k{k}.{robot}.{spec.role}", k, q_aux, op, objs, rules,
                       margin=COLLISION_MARGIN)
        if spec.carried is not None:
            self.payload_terms(ws, k, f"{name}/{spec.role}", robot, qa, spec.carried,
                               self.tcp(robot, qa), objs[spec.carried].pose, rec,
                               grip=rec.forces.get(f"grip_{robot}"), record=False,
                               spec=objs[spec.carried].grasp)
        if spec.role == "post":
            q_cur[robot] = qa

    def grasp_mode(self, ws, k, name, rec, kf, mode, robot, q_cur, opening, objects,
                   num_pose, num_X_TO, rng):
        """pick (GRASP, or GRASP_AS with the named grasp) / hold (HOLD): the pads close on
        the grasp part; approach along z_T with the fingers open; a pick then lifts the
        object along +z_W."""
        P = self.problem
        kindm = mode.kind
        oname = mode.arg("obj")
        st = objects[oname]
        spec = P.data.grasp_option(oname, mode.arg("grasp")) if kindm is ModeKind.GRASP_AS \
            else P.data.grasps[oname]
        h = ws.var(f"h_{oname}_k{k}", 1, spec.h_range[0], spec.h_range[1], _h_seed(spec))
        X_WT = self.tcp(robot, q_cur[robot])
        self.grasp_geometry(ws, k, name, spec, st.pose, X_WT, h)
        pick = kindm in (ModeKind.GRASP, ModeKind.GRASP_AS)

        def step(rng, num_pose, num_X_TO, spec=spec, oname=oname, robot=robot, pick=pick):
            X = self.seed_tcp(spec, num_pose[oname], robot, rng)
            if pick:
                num_X_TO[oname] = X.actInv(num_pose[oname])
            return [X]

        self._seed(rec, robot, step, rng, num_pose, num_X_TO)
        rec.geometry.append(_grasp_geometry(robot, oname, spec))
        kf.contacts.add((robot, oname))
        kf.exempt.add((robot, spec.part))
        opening[robot] = spec.width
        kf.aux.append(_AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
        if pick:
            st.carried_by = robot
            st.picked_q = q_cur[robot]
            st.grasp = spec if kindm is ModeKind.GRASP_AS else None
            st.X_TO = compose(inverse(X_WT), st.pose)
            self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT, st.pose, rec,
                               spec=st.grasp)
            kf.aux.append(_AuxSpec(robot, "post", ca.DM(DOWN), opening[robot], None, oname))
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
        self.payload_terms(ws, k, name, robot, q_cur[robot], oname, X_WT, X_WO, rec,
                           spec=st.grasp)
        zO = X_WO[1][:, 2]
        ws.eq(f"{name}/upright", ca.vertcat(zO[0], zO[1]), k)
        ws.ineq(f"{name}/upright_sign", zO[2] - 0.5, k)
        obj = scene.movable(oname)
        on_object = None
        if kindm is ModeKind.PLACE_ON and scene.region(mode.arg("surface")) is not None:
            region = scene.region(mode.arg("surface"))
            host = objects[region.obj]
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

            support_bodies = set()
            on_object = region.obj
            kf.touching.add(frozenset((oname, region.obj)))
        elif kindm is ModeKind.PLACE_ON:
            surf = scene.surface(mode.arg("surface"))
            ws.eq(f"{name}/on_{surf.name}", X_WO[0][2] - surf.top_z, k)
            r = obj.footprint.radius
            lo = np.array(surf.center_xy) - np.array(surf.size_xy) / 2 + r
            hi = np.array(surf.center_xy) + np.array(surf.size_xy) / 2 - r
            ws.ineq(f"{name}/in_{surf.name}", ca.vertcat(X_WO[0][0:2] - lo,
                                                          hi - X_WO[0][0:2]), k, scale=0.05)
            ws.add_cost(f"{name}/centre_{surf.name}",
                        (X_WO[0][0:2] - ca.DM(surf.center_xy)) / 0.05, 0.01)
            def target(num_pose, oname=oname, surf=surf):
                return pin.SE3(num_pose[oname].rotation,
                               np.array([*surf.center_xy, surf.top_z]))

            support_bodies = {surf.name, scene.table.name}
        else:
            vise = scene.vise(mode.arg("vise"))
            ws.eq(f"{name}/in_vise", X_WO[0] - ca.DM([*vise.bed.center_xy,
                                                        vise.bed.top_z]), k)
            rect = obj.footprint.kind == "rect"
            if rect:
                # a rectangular base between the jaws: its length across the closing
                # direction y_G (x_O . y_G = 0), its width (y_O) clamped
                y_G = ca.DM(vise.X_WG.rotation[:, 1])
                ws.eq(f"{name}/in_vise_across", ca.dot(X_WO[1][:, 0], y_G), k)

            def target(num_pose, oname=oname, vise=vise, rect=rect):
                R = num_pose[oname].rotation
                if rect:
                    R = _turned_across(R, vise.X_WG.rotation[:, 1])
                return pin.SE3(R, np.array([*vise.bed.center_xy, vise.bed.top_z]))

            support_bodies = {scene.table.name, vise.bed.name}  # its bed, if a body
        def step(rng, num_pose, num_X_TO, target=target, oname=oname):
            X = num_pose[oname] = target(num_pose)
            return [X * num_X_TO[oname].inverse()]

        self._seed(rec, robot, step, None, num_pose, num_X_TO)
        # lowered onto the support: the pre-place pose is above it, object in hand
        kf.aux.append(_AuxSpec(robot, "pre", ca.DM(DOWN), opening[robot], None, oname,
                               X_TO=st.X_TO,
                               touching=((oname, on_object),) if on_object else ()))
        st.pose = X_WO
        st.rests_on = frozenset(support_bodies)
        st.on = mode.arg("surface") if kindm is ModeKind.PLACE_ON else mode.arg("vise")
        st.on_object = on_object
        st.carried_by = None
        st.X_TO = None
        kf.aux.append(_AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
        kf.released.append((robot, oname, (st.grasp or P.data.grasps[oname]).part))
        st.grasp = None

    def payload_terms(self, ws, k, name, robot, q, oname, X_WT, X_WO, rec, *, grip=None,
                      record=True, spec=None):
        """Carrying: the grasp holds the payload's weight; joint torques include it. ``grip``
        reuses a grip force variable (the same grip along a carry) instead of a new one;
        ``spec``: the grasp it is carried with (default ``DomainData.grasps``)."""
        P = self.problem
        obj = P.scene.movable(oname)
        gr = P.data.gripper
        spec = spec or P.data.grasps[oname]
        # a carried object is held at the hand's full grip: the payload terms are
        # quasi-static, and the carry's accelerations need the room (issue 25: at the
        # NLP's 54 N of 70 the 4.4 kg weight kept 5 % and slipped in simulation)
        N = grip if grip is not None else ca.SX(gr.grip_max)
        p_com = X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)
        w_support_W = ca.vertcat(ca.DM(obj.mass * -GRAVITY_W), ca.DM.zeros(3))
        w_T_W = move_wrench(w_support_W, p_com, X_WT[0])
        joint = chain.grasp_joint(self.friction(ws), gr, spec, robot, oname, X_WT,
                                  N, f"{name}/payload")
        joint = replace(joint, model=replace(joint.model, couple=False))  # as along motions
        if self.chance is not None:
            # a robust plan drives the friction it needs down to where the payload's
            # grasp is at its limit at the keyframes; the motions between them (checked
            # densely with that friction) need a little room: PAYLOAD_SLACK of it
            joint = replace(joint, model=replace(
                joint.model, mu=joint.model.mu * (1 - 2 * PAYLOAD_SLACK)))
        if record:  # the keyframe's carry as a chain of its own: the hand holds the payload
            chain.hold(ws, k, joint, w_T_W, X_WT[0], rec.chain, "payload")
            rec.chain.bodies.append(Body(oname, obj.mass, p_com))
        else:
            with ws.statics():
                joint.model.add(ws, k, joint.label, in_frame(w_T_W, X_WT))
        tau = self.torque_terms(ws, k, name, robot, q, w_T_W)
        if not record:
            return
        ws.add_cost(f"{name}/grip", (N - gr.grip_max) / gr.grip_max, 0.01)
        rec.ee_wrench_W[robot] = w_T_W
        rec.torques[robot] = tau
        rec.forces[f"grip_{robot}"] = N

    def forceful(self, ws, k, name, mode, robot, q_cur, objects, rec, num_pose, num_X_TO, rng,
                 kf, opening):
        """A forceful action: the effector's contact geometry on the task, the stage's
        wrench, and both chains (``chain.py``) with the fixture resolved from the object's
        state at this keyframe. The task is the action's schema's (``DomainData.task_for``):
        its frame may slide along the part (``offset_range``: a variable u), a tool's
        contact frame may be aligned with it (``aligned``), and an action that continues
        an earlier one (``follows``) moves the tool by its ``stroke`` along that contact
        frame's x axis: ``p_J = p_C + s x_C``, ``R_J = R_C``, the contact frame C staying on
        the face (the motion between the two keyframes is that straight TCP line)."""
        P = self.problem
        data = P.data
        task = data.task_for(rec.action.schema_name)
        gr = data.gripper
        fr = self.friction(ws)
        oname = mode.arg("obj")
        st = objects[oname]
        contact = "tool" if mode.kind is ModeKind.TOOL_WRENCH else mode.arg("contact")
        state = fixture_state(objects, oname)
        if not state.names(mode.arg("fixture")):  # the planner skips such skeletons
            raise ValueError(f"{name}: the skeleton names fixture {mode.arg('fixture')!r} "
                             f"but the object's state says {state.label}")
        rec.contact, rec.fixture = contact, state.label
        obj = P.scene.movable(oname)
        X_WO = st.pose
        X_WF = compose(X_WO, const(obj.frame(task.frame)))
        # the task frame's numeric pose (with the offset at mid range), from the numeric
        # poses of the seed walk (``reseed``)
        X_FF = obj.frame(task.frame)
        prev = st.last_task if task.follows else None
        if task.follows and (prev is None or contact != "tool"):
            raise ValueError(f"{name}: continues {task.follows!r} with a tool, but no tool "
                             f"acted on {oname} before")
        if task.offset_range is not None:
            lo, hi = task.offset_range
            axis_F = np.asarray(task.offset_axis, float)
            X_FF = X_FF * pin.SE3(np.eye(3), 0.5 * (lo + hi) * axis_F)
            if prev is None:
                u = ws.var(f"offset_{oname}_k{k}", 1, lo, hi, 0.5 * (lo + hi))
                X_WF = (X_WF[0] + X_WF[1] @ ca.DM(axis_F) * u, X_WF[1])
        if prev is not None:
            X_WF = prev[0]
        flip = pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0), np.zeros(3))
        X_WT = self.tcp(robot, q_cur[robot])
        frames: dict[str, Pose] = {"T": X_WT}
        grip = None
        tool_body, tool_grasp = None, None
        kf.contacts.add((robot, oname))
        if contact == "grasp":
            spec = task.grasp
            h = ws.var(f"h_{spec.part.replace('/', '_')}_k{k}", 1, *spec.h_range,
                       np.mean(spec.h_range))
            self.grasp_geometry(ws, k, name, spec, X_WO, X_WT, h)
            grip = grip_var(ws, gr, robot, k)

            def step(rng, num_pose, num_X_TO, spec=spec, oname=oname, robot=robot):
                return [self.seed_tcp(spec, num_pose[oname], robot, rng)]

            self._seed(rec, robot, step, rng, num_pose, num_X_TO)
            rec.geometry.append(_grasp_geometry(robot, oname, spec))
            kf.exempt.add((robot, spec.part))
            opening[robot] = spec.width
            kf.aux.append(_AuxSpec(robot, "pre", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
            kf.aux.append(_AuxSpec(robot, "post", X_WT[1][:, 2], MAX_OPENING_M, oname, None))
            kf.released.append((robot, oname, spec.part))
        elif contact in data.patches:
            patch = data.patches[contact]
            X_WH = compose(X_WT, const(patch.X_TH))
            patch_on_face(ws, k, f"{name}/{contact}", X_WH, X_WF)
            frames["H"] = X_WH
            def step(rng, num_pose, num_X_TO, oname=oname, X_FF=X_FF, patch=patch):
                yaw = rng.uniform(-np.pi, np.pi)
                X_H = num_pose[oname] * X_FF * flip * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw),
                                                              np.zeros(3))
                return [X_H * patch.X_TH.inverse()]

            self._seed(rec, robot, step, rng, num_pose, num_X_TO)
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
            X_WJ = compose(X_WOt, const(tool.X_OJ))
            X_CJ = pin.SE3.Identity()  # the tool joint's target in the contact frame
            if prev is None:
                patch_on_face(ws, k, f"{name}/tool", X_WJ, X_WF)
                if task.aligned:  # x_J along x_F (0.9 keeps the branch)
                    ws.eq(f"{name}/tool_aligned", ca.dot(X_WJ[1][:, 0], X_WF[1][:, 1]), k)
                    ws.ineq(f"{name}/tool_aligned_sign",
                            ca.dot(X_WJ[1][:, 0], X_WF[1][:, 0]) - 0.9, k)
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
            frames["J"] = X_WC
            grip = rec_grip = grip_var(ws, gr, robot, k)
            t_obj = P.scene.movable(tool.name)
            tool_body = Body(tool.name, t_obj.mass, X_WOt[0] + X_WOt[1] @ ca.DM(t_obj.com_O))
            tool_grasp = chain.grasp_joint(fr, gr, tst.grasp or tool.grasp, robot, tool.name,
                                           X_WT, rec_grip, f"{name}/tool_grasp",
                                           what=f"the grasp on the {tool.name}")
            def step(rng, num_pose, num_X_TO, oname=oname, X_FF=X_FF, X_CJ=X_CJ, tool=tool,
                     aligned=task.aligned):
                yaw = 0.0 if aligned else rng.uniform(-np.pi, np.pi)
                X_J = num_pose[oname] * X_FF * flip * pin.SE3(pin.rpy.rpyToMatrix(0, 0, yaw),
                                                              np.zeros(3)) * X_CJ
                return [X_J * tool.X_OJ.inverse() * num_X_TO[tool.name].inverse()]

            self._seed(rec, robot, step, rng, num_pose, num_X_TO)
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
            # continued contact was made by the stroke (from the earlier keyframe's q), one
            # kept for the next action is not broken here
            axis = X_WC[1] @ ca.DM(tool.approach_J)
            roles = (("pre",) if prev is None else ()) + (("post",) if task.retreat else ())
            for role in roles:
                kf.aux.append(_AuxSpec(robot, role, axis, opening[robot], None,
                                       tool.name, X_TO=tst.X_TO,
                                       touching=((tool.name, oname),)))
            if prev is not None:
                rec.aux.append(AuxPose(robot, "pre", prev[2], opening[robot], None, tool.name,
                                       axis))
            st.last_task = (X_WF, X_WC, q_cur[robot])
        if grip is not None:
            ws.add_cost(f"{name}/grip_{robot}", (grip - gr.grip_max) / gr.grip_max, 0.01)
            rec.forces[f"grip_{robot}"] = grip
        # -- the stage's wrench, applied TO the object at the task frame F
        w_F, forces = chain.stage_wrench(ws, k, task.stage)
        rec.forces.update(forces)
        if task.stage.band is not None:
            rec.band_var = f"{task.stage.band}_k{k}"
            rec.band = (task.stage.band,
                        task.stage.units[task.stage.params.index(task.stage.band)])
        w_task_W = ca.vertcat(X_WF[1] @ w_F[0:3], X_WF[1] @ w_F[3:6])
        pF = X_WF[0]
        # -- the exertion chain
        effector = chain.exertion_joint(fr, P, contact, robot, oname, frames, grip, name,
                                        task=task)
        w_ee = chain.exertion_chain(ws, k, w_task_W=w_task_W, p_task=pF, contact=effector,
                                    X_WT=X_WT, tool=tool_body, tool_grasp=tool_grasp,
                                    rec=rec.chain)
        # -- the fixturing chain
        X_WT2, grip2, N_support = None, None, 0.0
        n_max = task.stage.force_max + (obj.mass + sum(
            P.scene.movable(b).mass for b in state.loads)) * float(np.linalg.norm(GRAVITY_W))
        if state.held_by is not None:
            X_WT2 = self.tcp(state.held_by, q_cur[state.held_by])
            grip2 = grip_var(ws, gr, state.held_by, k)
            ws.add_cost(f"{name}/grip_{state.held_by}", (grip2 - gr.grip_max) / gr.grip_max,
                        0.01)
            rec.forces[f"grip_{state.held_by}"] = grip2
            kf.contacts.add((state.held_by, oname))
        elif state.vise is not None:
            X_WT2 = const(P.scene.vise(state.vise).X_WG)
        if state.held_by is not None or state.vise is not None:
            # the support pushes back at most the stage's force plus the weights (more
            # would have to be pulled down again by the fixture)
            N_support = ws.var(f"normal_{oname}_k{k}", 1, 0.0, n_max, 0.5 * n_max,
                               scale=n_max)
            ws.add_cost(f"{name}/normal_reg", N_support / 100.0, 1e-4)
        supports, closing = chain.fixture_joints(
            fr, P, state, obj, X_WO=X_WO, X_WT_holder=X_WT2, grip_holder=grip2,
            N_support=N_support, name=name, scale=max(n_max, 1.0))
        loads = [load_joint(P, objects, b, oname, name) for b in state.loads]
        w_fix = chain.fixturing_chain(
            ws, k, obj=Body(oname, obj.mass, X_WO[0] + X_WO[1] @ ca.DM(obj.com_O)),
            w_task_W=w_task_W, p_task=pF, loads=loads, supports=supports, closing=closing,
            rec=rec.chain)
        rec.task_wrench_W = w_task_W
        rec.task_point_W = X_WF
        rec.ee_wrench_W[robot] = w_ee
        rec.torques[robot] = self.torque_terms(ws, k, name, robot, q_cur[robot], w_ee)
        if state.held_by is not None:
            rec.ee_wrench_W[state.held_by] = w_fix
            rec.torques[state.held_by] = self.torque_terms(ws, k, name, state.held_by,
                                                           q_cur[state.held_by], w_fix)


def fixture_state(objects: dict, oname: str) -> FixtureState:
    """The fixture of ``oname`` from the objects' states (``chain.FixtureState``)."""
    st = objects[oname]
    loads = tuple(sorted(o for o, s in objects.items()
                         if s.on_object == oname and s.carried_by is None))
    return FixtureState(st.on, st.held_by, st.in_vise, loads)


def load_joint(problem, objects: dict, body: str, host: str, name: str):
    """A body resting on ``host`` presses on it with its weight: a ``support`` link from
    the body at its base centre, z into the host (down)."""
    st = objects[body]
    m = problem.scene.movable(body)
    X_down = compose(st.pose, const(pin.SE3(pin.rpy.rpyToMatrix(np.pi, 0.0, 0.0),
                                            np.zeros(3))))
    joint = chain.Joint(chain.SupportModel(), (body, host), X_down, f"{name}/{body}_load",
                        f"the {body}")
    return Body(body, m.mass, st.pose[0] + st.pose[1] @ ca.DM(m.com_O)), joint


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


def _turned_across(R: np.ndarray, y_G: np.ndarray) -> np.ndarray:
    """``R`` turned about z_W by the least angle that puts its x axis across ``y_G`` (x .
    y_G = 0): the seed orientation of a rectangular base placed between vise jaws."""
    d = np.cross([0.0, 0.0, 1.0], y_G)
    d /= max(float(np.linalg.norm(d)), 1e-12)
    x = R[:, 0]
    if float(x @ d) < 0.0:
        d = -d
    ang = float(np.arctan2(np.cross(x, d)[2], x @ d))
    return pin.rpy.rpyToMatrix(0.0, 0.0, ang) @ R
