"""Skeleton -> keyframe NLP: the only place that knows how a mode becomes constraints.

One keyframe per action (DESIGN section 5). Walking the skeleton keeps, per object, its
pose as an SX expression of the decision variables (constant until an arm picks it;
``X_WO = X_WT(q_place) X_TO`` after a place, ``X_TO = X_WT(q_pick)^-1 X_WO`` fixed while it
is carried) and, per arm, its configuration: a new variable at each keyframe where the arm
acts; at another arm's keyframe, an empty-handed idle arm gets one too (role ``idle``, a
small displacement cost: it may step out of the way, ``_begin``), while an arm that holds
or carries something keeps its previous one.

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
  bounds, and both forceful chains of DESIGN section 3 through ``physics.chain`` -- the
  same walker the statics relaxation (``physics.relaxation``) runs on nominal frames. The fixture is
  resolved from the object's state (``chain.FixtureState``).
* approach / retreat (``build(..., approach=True)``): for every contact made or broken, a
  configuration with the TCP ``s in [STANDOFF, STANDOFF_MAX]`` back along the contact's
  approach axis and the keyframe's orientation (``approach.aux_pose``), clear of
  everything; a retreat pose is the arm's configuration for the following keyframes.
* every keyframe and approach / retreat pose: the clearance rules of ``clearance.py``
  (every link of every arm, margin ``COLLISION_MARGIN``), also at the contact pose with the
  approach's gripper opening.

Each mode family has its builder, taking the translator and one ``records.Step`` (the
walk's workspace, keyframe, robot states, the objects' symbolic poses, the seed stream):
``grasp.grasp_mode``, ``place.place_mode``, ``fixture.vise_mode``, ``forceful.forceful``,
``approach.aux_from_spec``; ``KeyframeTranslator`` keeps what they share (the TCP and its
statics, grasp geometry, torques and payload terms, seeds, clearance rules) and walks the
skeleton (``build``).

Friction coefficients come from one factory, ``chain.Friction`` (NLP parameters
``mu_<a>_<b>``; robust variants replace them by decision variables).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import casadi as ca
import numpy as np
import pinocchio as pin

from lgp_force.model.robot import MAX_OPENING_M, RobotModel
from lgp_force.model.tasks import GraspKind, GraspSpec
from lgp_force.nlp.clearance import COLLISION_MARGIN, ArmConfig, ClearanceRules, add_clearance
from lgp_force.nlp.kinematics import GRAVITY_W, SymbolicKinematics
from lgp_force.nlp.solver import NLPWorkspace
from lgp_force.physics import chain
from lgp_force.physics import mechanics as mech
from lgp_force.physics.chain import Body, Friction
from lgp_force.physics.frames import Pose, compose, const, in_frame, move_wrench
from lgp_force.translate.approach import aux_from_spec
from lgp_force.translate.fixture import vise_mode
from lgp_force.translate.forceful import forceful
from lgp_force.translate.grasp import grasp_mode
from lgp_force.translate.place import place_mode
from lgp_force.translate.records import (
    ActionRecord,
    KeyframeContacts,
    ObjState,
    Step,
    Walk,
    grasp_contact,
    h_seed,
)
from skeletons import ModeKind

#: robust plans: the payload grasp holds with twice this share of the needed friction to
#: spare at the keyframes and once at the motions' waypoints, so the dense check between
#: them (with the needed friction itself) has room (measured without: 1.001-1.005)
PAYLOAD_SLACK = 0.01
#: with ``--min-success``, the weight of -log P(success) in the cost (the usual cost's
#: regularisers weigh 0.01-0.05)
MIN_SUCCESS_PULL = 0.01
#: the mode families and their builders (``records.Step`` -> terms)
BUILDERS = {ModeKind.GRASP: grasp_mode, ModeKind.GRASP_AS: grasp_mode,
            ModeKind.HOLD: grasp_mode, ModeKind.PLACE_ON: place_mode,
            ModeKind.PLACE_IN_VISE: place_mode, ModeKind.CLOSE_VISE: vise_mode,
            ModeKind.OPEN_VISE: vise_mode, ModeKind.EXERT_WRENCH: forceful,
            ModeKind.TOOL_WRENCH: forceful}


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
    (``chance``: robust planning, else the nominal friction).

    ``parametric``: every movable's start pose is a parameter ``X_W_<name>``
    (``NLPWorkspace.param_pose``) instead of a constant, so the NLP built for one problem
    holds for every problem that differs from it only in those poses (a template:
    ``planners.keyframes.KeyframeTemplate``); its seeds come from ``reseed`` with that problem's
    poses."""

    def __init__(self, problem, robots: dict[str, RobotModel],
                 kin: dict[str, SymbolicKinematics], *, chance: Chance | None = None,
                 parametric: bool = False):
        self.problem = problem
        self.robots = robots
        self.kin = kin
        self.chance = chance
        self.parametric = parametric
        self._ee_memo: dict = {}  # (robot, id(q)) -> (q, its TCP and statics), per build

    def friction(self, ws: NLPWorkspace) -> Friction:
        """The one friction factory of this translator's programs."""
        return Friction(ws, self.problem.scene.params, chance=self.chance is not None)

    def chance_terms(self, ws: NLPWorkspace, k: int) -> None:
        """The chance constraint (or objective) over every needed-friction variable."""
        from lgp_force.physics.robust import log_success_expr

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

    def reseed(self, records: list[ActionRecord], rng, starts: dict | None = None
               ) -> list[ActionRecord]:
        """``records`` with the IK seed targets a build with ``rng`` would have drawn: every
        seed step replayed in build order from the initial numeric poses (the steps are the
        build's only use of ``rng``), nothing else rebuilt. The records returned share
        every expression with ``records``. ``starts``: the movables' start poses (name ->
        ``pin.SE3``) to seed from, default the translator's problem's (a parametric
        template's records seeded for another problem of its family)."""
        num_pose = dict(starts) if starts is not None else {
            m.name: m.X_W_init for m in self.problem.scene.movables}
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
        h = h_seed(spec)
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

    # -- collisions ----------------------------------------------------------------
    def clearance(self, ws, tag, k, q_cur, opening, objects, rules, *, margin):
        arms = {r: ArmConfig(q, opening[r], not q.is_constant()) for r, q in q_cur.items()}
        add_clearance(ws, tag, k, problem=self.problem, robots=self.robots, kin=self.kin,
                      arms=arms, objects={o: st.pose for o, st in objects.items()},
                      rules=rules, margin=margin)

    def rules(self, objects, contacts, exempt=(), exempt_parts=(), touching=(),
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
        (the full NLP); without them, the keyframes alone (the first phase of the solve).
        Per action: its keyframe (``_begin``), every mode's terms by its family's builder
        (``BUILDERS``), then the keyframe's clearance and approach / retreat poses
        (``_end``)."""
        scene = self.problem.scene
        self._ee_memo = {}
        walk = Walk(
            ws, rng, approach,
            q_cur={r: ca.SX(ca.DM(self.robots[r].q_home)) for r in self.robots},
            opening={r: MAX_OPENING_M for r in self.robots},
            objects={m.name: ObjState(ws.param_pose(m.name) if self.parametric
                                      else const(m.X_W_init),
                                      rests_on=frozenset({m.support, scene.table.name,
                                                          *m.rests_also}),
                                      on=m.support)
                     for m in scene.movables},
            num_pose={m.name: m.X_W_init for m in scene.movables})
        for k, action in enumerate(skeleton):
            step = self._begin(walk, k, action)
            for mode in action.modes:
                builder = BUILDERS.get(mode.kind)
                if builder is not None:
                    builder(self, step, mode)
            self._end(step)
        self.chance_terms(ws, len(skeleton) - 1)
        return walk.records

    def _begin(self, walk: Walk, k: int, action) -> Step:
        """Keyframe k: a new configuration of the acting arm and of every idle arm with an
        empty hand (it may move out of the way; it holds or carries nothing, so no object
        moves with it); the contacts that go on through it (a hand that let go in phase 1
        still touches what it released until it moves; every hold and carry keeps its
        pads on the part)."""
        ws = walk.ws
        rec = ActionRecord(k, action, action.robot)
        step = Step(walk, k, action, rec, KeyframeContacts(), dict(walk.q_cur))
        robot = action.robot
        if robot is not None:
            rm = self.robots[robot]
            qv = ws.var(f"q_{robot}_k{k}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                        rm.q_home)
            ws.add_cost(f"{step.name}/{robot}_displacement", qv - walk.q_cur[robot], 0.05)
            walk.q_cur[robot] = qv
        busy = {st.held_by for st in walk.objects.values()} | {
            st.carried_by for st in walk.objects.values()}
        for other, rm in self.robots.items():
            if robot is None or other == robot or other in busy:
                continue
            qv = ws.var(f"q_{other}_k{k}", rm.nq, rm.q_lower + 1e-3, rm.q_upper - 1e-3,
                        rm.q_home, role="idle")
            ws.add_cost(f"{step.name}/{other}_idle_displacement", qv - walk.q_cur[other],
                        0.05)
            walk.q_cur[other] = qv
        # the keyframe's clearance is the same in both phases, with the fingers at their
        # grasp width (measured: with phase 1's fingers open, a closed finger went 1.1 cm
        # into the spanner's rack in phase 2, and phase 2's restarts spent 15 s moving the
        # keyframe); the keyframe at the approach's opening is ``approach.aux_from_spec``'s
        kf = step.kf
        for r, (o, part) in list(walk.lingering.items()):
            if walk.q_cur[r] is not step.q_before[r] or robot == r:
                del walk.lingering[r]
            else:
                kf.contacts.add((r, o))
                kf.exempt.add((r, part))
        for oname, st in walk.objects.items():
            holder = st.carried_by or st.held_by
            if holder is not None:
                spec = st.grasp or self.problem.data.grasps[oname]
                rec.geometry.append(grasp_contact(holder, oname, spec))
                kf.contacts.add((holder, oname))
                kf.exempt.add((holder, spec.part))
        return step

    def _end(self, step: Step) -> None:
        """After keyframe k's modes: carried objects ride on their hands, the record takes
        the keyframe's state, the keyframe's clearance and its approach / retreat poses
        are added (after its own terms: they reuse its q), released hands open."""
        walk, rec, kf, k = step.walk, step.rec, step.kf, step.k
        for oname, st in walk.objects.items():
            if st.carried_by is not None and st.X_TO is not None and \
                    not any(m.kind in (ModeKind.GRASP, ModeKind.GRASP_AS) and
                            m.arg("obj") == oname for m in step.action.modes):
                st.pose = compose(self.tcp(st.carried_by, walk.q_cur[st.carried_by]),
                                  st.X_TO)
        rec.opening = dict(walk.opening)
        # sorted: a set's order is the process's string hash seed's, and the plan JSON
        # lists these contacts
        for r, o in sorted(kf.contacts):
            if (r, o) not in rec.contacts:
                rec.contacts.append((r, o))
        rules = self.rules(walk.objects, kf.contacts, kf.exempt, kf.exempt_parts,
                           kf.touching, frozenset(walk.closed), walk.q_cur)
        self.clearance(walk.ws, f"k{k}", k, walk.q_cur, walk.opening, walk.objects, rules,
                       margin=COLLISION_MARGIN)
        rec.closed_vises = frozenset(walk.closed)
        rec.q = dict(walk.q_cur)
        rec.poses = {o: st.pose for o, st in walk.objects.items()}
        for spec in kf.aux:
            aux_from_spec(self, step, spec)
        for r, obj, part in kf.released:
            walk.opening[r] = MAX_OPENING_M
            if not walk.approach:
                walk.lingering[r] = (obj, part)
        rec.carried = {o: st.carried_by for o, st in walk.objects.items() if st.carried_by}
        walk.records.append(rec)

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
