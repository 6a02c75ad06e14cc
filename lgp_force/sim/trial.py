"""One simulated execution of a plan: controllers, the task's mechanism, the monitors.

Control (every time step, torques within the Panda's limits ``TAU_MAX``):

* **Joint impedance** (franka_ros' joint_impedance_example gains): ``tau = M(q) qdd_d +
  K (q_d - q) + D (qd_d - qd) + b(q, qd) + J^T w_payload``, M qdd_d the inertial
  feed-forward of the reference's acceleration (without it the hand lagged a fast approach
  and overshot its end by more than a millimetre, closing its fingers onto a bottle's
  shoulder 2 mm below a cap grasp), b MuJoCo's gravity and Coriolis torques of the arm,
  w_payload the wrench that holds a carried object's weight (the plan's payload: mass,
  centre of mass in the TCP frame), as a Franka's configured end-effector load.
* **Cartesian impedance with feed-forward** in a forceful action, for the acting robot
  (its hand wrench ``ee_wrench_W``; an arm that holds the object as its fixture keeps its
  joint impedance at its configuration, and the reaction goes where the contacts'
  stiffness sends it -- into the table a held bottle stands on, whatever share of it the
  plan's statics gave the hold): ``tau = J^T (w_ff + sat(K_x e - D_x v)) +
  N (K_n (q_0 - q) - D_n qd) + b``, e the TCP's pose error (position; the rotation's
  axis-angle) against a set point that the effector's mechanism drive moves (turned about
  the part's joint axis through its anchor, or moved along it, by the travel plus the
  overdrive, from the TCP's pose when the action begins: its grasp made where the part
  actually stands), w_ff the planned wrench ramped in and out, N the null-space
  projector. Along the planned force (when it exceeds ``force_axis_min``) the
  translational stiffness is zero while the wrench acts: the hand pushes with the planned
  force wherever the contact puts it (hybrid force / impedance control; a spring there
  would take the push back as the hand sinks in). From the hold's end the hand holds the
  height it pushed to (a spring on every axis again, the set point along the force where
  the hand is then) while the wrench ramps out and the drive comes back -- a hand left
  free there would be lifted by a gated cap's spring and carry the bottle. The stiffness
  term is saturated at ``ControlGains.boost`` of the planned wrench (at least
  ``boost_floor``; its damping is not): the hand pushes at most that much harder than
  planned before the mechanism yields, as a force-limited Franka controller would.
* **Gripper**: each finger force-limited, ``f = clip(k (x_d - x) - d xd, -F, F)``:
  closing, x_d is shut and on the part the clip binds, so each pad presses with the
  plan's grip force F; opening, it moves to the motion's opening (at most 100 N).
  **Vise**: each jaw force-controlled to its force.

Mechanisms: a gated hinge (the childproof cap) has the dry friction ``lock_friction``
until its spring slide is pressed home, then the task's ``resist``; once the part has
moved its travel the mechanism is done and its joint is freed (the task is complete; the
effector returns to the plan's configuration with no load). A rigid tool contact is a
weld from its keyframe until the tool's retreat; a blade is welded into its cut once the
press is done, until the end.

Monitors, the first failure is the trial's cause (``FailureCause``):

* *fixture slipped*: in a forceful action, the task's object more than 5 mm or 2 degrees
  from its planned pose (the keyframe's);
* *grasp slipped*: a grasped part more than 5 mm or 5 degrees from where it sat in the
  hand when the grip was built, or the hand slid onto another part of the object it
  grasps (a cap's pads pushed down onto the bottle's shoulder);
* *task incomplete*: a forceful action ends with its mechanism short of its travel;
* *collision*: a contact the plan does not declare (an arm's shapes against anything but
  what that arm grasps, carries or is declared to touch in the current phase, another arm,
  or a carried object against anything in a transfer), deeper than ``CONTACT_DEPTH`` or
  pressing harder than ``CONTACT_FORCE``;
* *object displaced*: at a keyframe, an object at rest more than 5 mm or 5 degrees from
  its planned pose; *unstable*: the simulation diverged.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from enum import StrEnum

import mujoco
import numpy as np
import pinocchio as pin

from lgp_force.sim.model import TAU_MAX, SimModel, plan_pose
from lgp_force.sim.schedule import (
    ForcefulTiming,
    JointPath,
    Phase,
    joint_limits,
    rotation_about,
    smooth,
    timeline,
)

#: success criteria (the issue's): fixture and grasp tolerances [m, rad]
FIXTURE_POS, FIXTURE_ROT = 0.005, math.radians(2.0)
GRASP_POS, GRASP_ROT = 0.005, math.radians(5.0)
REST_POS, REST_ROT = 0.005, math.radians(5.0)
#: a contact counts when its shapes overlap by more than this [m] or press with more than
#: this [N] (a stiff contact can carry tens of newtons at a tenth of a millimetre)
CONTACT_DEPTH, CONTACT_FORCE = 2e-4, 1.0
#: monitors run every this many steps (10 ms)
MONITOR_EVERY = 5


class FailureCause(StrEnum):
    FIXTURE_SLIPPED = "fixture slipped"
    GRASP_SLIPPED = "grasp slipped"
    TASK_INCOMPLETE = "task incomplete"
    COLLISION = "collision"
    OBJECT_DISPLACED = "object displaced"
    UNSTABLE = "unstable"


@dataclass(frozen=True)
class ControlGains:
    """Joint impedance (franka_ros joint_impedance_example: stiffness 600 ... 50 N m/rad,
    damping 50 ... 15 N m s/rad), Cartesian impedance (translation [N/m], rotation [N m /
    rad], critically damped), null space, the saturation of the impedance term (share of
    the planned wrench, and a floor [N, N m]), gripper and vise drives."""

    K: tuple = (600.0, 600.0, 600.0, 600.0, 250.0, 150.0, 50.0)
    D: tuple = (50.0, 50.0, 50.0, 50.0, 30.0, 25.0, 15.0)
    K_trans: float = 1500.0
    K_rot: float = 40.0
    K_null: float = 20.0
    D_null: float = 5.0
    boost: float = 1.0
    boost_floor: tuple = (3.0, 0.15)
    force_axis_min: float = 1.0
    finger_k: float = 2.0e4
    finger_d: float = 1.0e3
    finger_open_force: float = 100.0
    jaw_k: float = 2.0e4
    jaw_d: float = 3.0e3


@dataclass(frozen=True)
class Failure:
    cause: FailureCause
    t: float
    detail: str

    def __str__(self) -> str:
        return f"{self.cause.value} at t = {self.t:.2f} s: {self.detail}"


@dataclass(frozen=True)
class TrialResult:
    """One trial: ``ok``, its first ``failure`` (None when ok), the friction it drew
    (``"a.b"`` -> mu), the mechanisms' travel reached per forceful action [rad | m], and
    the simulated time [s]."""

    ok: bool
    failure: Failure | None
    friction: dict
    travel: dict
    sim_time: float
    frames: list = field(default_factory=list, repr=False)  # replay: (t, {body: pose7})


def _pose(d, bid: int) -> pin.SE3:
    return pin.SE3(d.xmat[bid].reshape(3, 3).copy(), d.xpos[bid].copy())


def _err(A: pin.SE3, B: pin.SE3) -> tuple[float, float]:
    """Position [m] and rotation [rad] differences of two poses."""
    dR = A.rotation.T @ B.rotation
    ang = math.acos(max(-1.0, min(1.0, (np.trace(dR) - 1.0) / 2.0)))
    return float(np.linalg.norm(A.translation - B.translation)), ang


class Trial:
    """Runs one trial of ``sm``'s plan at the friction already set in ``sm`` (``run``)."""

    def __init__(self, sm: SimModel, plan: dict, *, gains: ControlGains | None = None,
                 timing: ForcefulTiming | None = None, record: bool = False):
        gains, timing = gains or ControlGains(), timing or ForcefulTiming()
        self.sm, self.plan, self.g, self.timing = sm, plan, gains, timing
        self.m = sm.model
        self.d = mujoco.MjData(self.m)
        self.d_fk = mujoco.MjData(self.m)
        self.record = record
        self.phases = timeline(plan, timing)
        v_max, a_max = joint_limits()
        self.paths = [JointPath(mo, v_max, a_max) for mo in plan["motions"]]
        self.K, self.D = np.array(gains.K), np.array(gains.D)
        self.acc, self.Macc = np.zeros(self.m.nv), np.zeros(self.m.nv)
        self.jac_p = np.zeros((3, self.m.nv))
        self.jac_r = np.zeros((3, self.m.nv))
        self.frames_kf = [plan["initial"]] + [a["keyframe"] for a in plan["actions"]]
        # contact owners as codes: robots, objects, then every world body as one
        names = list(sm.robots) + list(sm.object_body)
        self.owner_names = names + ["(world)"]
        self.owner_code = {o: i for i, o in enumerate(names)}
        world = len(names)
        self.geom_code = np.array([self.owner_code.get(o, world) for o in sm.geom_owner])
        self.patch = np.asarray(sm.patch_geom, dtype=bool)
        self.allowed = np.ones((world + 1, world + 1), dtype=bool)
        self.replay_geoms = {}  # plan body -> its geom (objects and vise jaws: they move)
        for b in plan["initial"]["bodies"]:
            for prefix in ("part:", "world:"):
                gid = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_GEOM, prefix + b["name"])
                if gid >= 0 and (b["object"] is not None or self.m.geom_bodyid[gid] != 0):
                    self.replay_geoms[b["name"]] = gid
        self._reset()

    # ------------------------------------------------------------------ setup
    def _reset(self):
        m, d, sm = self.m, self.d, self.sm
        mujoco.mj_resetData(m, d)
        ini = self.plan["initial"]
        for r in sm.robots:
            d.qpos[sm.arm_qpos[r]] = ini["q"][r]
            d.qpos[sm.finger_qpos[r]] = 0.5 * float(ini["gripper_opening"][r]) + \
                sm.params.protrude
        self.q_hold = {r: np.asarray(ini["q"][r], float) for r in sm.robots}
        self.width = {r: float(ini["gripper_opening"][r]) for r in sm.robots}
        self.grip: dict[str, float | None] = {r: None for r in sm.robots}  # closed: force
        self.grasp: dict[str, dict] = {}  # robot -> {part body, X_TP ref, object}
        self.carry: dict[str, dict] = {}  # robot -> payload
        self.vise_closed = {v: False for v in sm.vise_jaws}
        self.vise_force = {v["name"]: float(v["force"]) for v in
                           self.plan["scene"].get("vises", [])}
        self.mech_done: set[int] = set()
        self.gated = [(ai, mech) for ai, mech in sm.mechanisms.items()
                      if mech.gate_dof is not None]
        for mech in sm.mechanisms.values():  # the model's own values (a trial frees them)
            m.dof_frictionloss[mech.dof] = mech.resist
        self.mech_start: dict[int, float] = {}
        self.travel: dict[int, float] = {}
        self.failure: Failure | None = None
        self.force: dict | None = None  # the forceful action in progress
        self.slice: tuple | None = None  # a motion driving a continued contact
        mujoco.mj_forward(m, d)
        self.frames: list = []

    # ------------------------------------------------------------------ control
    def _joint(self, r: str, q_d, qd_d, w_ee=None, qdd_d=None) -> np.ndarray:
        d, sm = self.d, self.sm
        qi, vi = sm.arm_qpos[r], sm.arm_dof[r]
        tau = self.K * (q_d - d.qpos[qi]) + self.D * (qd_d - d.qvel[vi]) + d.qfrc_bias[vi]
        if qdd_d is not None:  # M(q) qdd_d: the arm's rows of the joint-space inertia
            self.acc[:] = 0.0
            self.acc[vi] = qdd_d
            mujoco.mj_mulM(self.m, d, self.Macc, self.acc)
            tau = tau + self.Macc[vi]
        if w_ee is not None:
            J = self._jac(r)
            tau = tau + J.T @ w_ee
        return tau

    def _jac(self, r: str) -> np.ndarray:
        mujoco.mj_jacSite(self.m, self.d, self.jac_p, self.jac_r, self.sm.tcp_site[r])
        vi = self.sm.arm_dof[r]
        return np.vstack([self.jac_p[:, vi], self.jac_r[:, vi]])

    def _planned_tcp(self, r: str, q) -> pin.SE3:
        """The TCP at the plan's configuration q of robot r (forward kinematics on a
        scratch copy of the state)."""
        self.d_fk.qpos[:] = self.d.qpos
        self.d_fk.qpos[self.sm.arm_qpos[r]] = q
        mujoco.mj_kinematics(self.m, self.d_fk)
        sid = self.sm.tcp_site[r]
        return pin.SE3(self.d_fk.site_xmat[sid].reshape(3, 3).copy(),
                       self.d_fk.site_xpos[sid].copy())

    def _tcp(self, r: str) -> pin.SE3:
        sid = self.sm.tcp_site[r]
        return pin.SE3(self.d.site_xmat[sid].reshape(3, 3).copy(), self.d.site_xpos[sid].copy())

    def _cartesian(self, r: str, X_d: pin.SE3, v_d: np.ndarray, w_ff: np.ndarray,
                   w_ref: np.ndarray, q_null: np.ndarray, *, free_axis: bool = True
                   ) -> np.ndarray:
        d, sm, g = self.d, self.sm, self.g
        vi = sm.arm_dof[r]
        J = self._jac(r)
        X = self._tcp(r)
        v = J @ d.qvel[vi]
        e_p = X_d.translation - X.translation
        e_r = pin.log3(X_d.rotation @ X.rotation.T)
        # damping 2 sqrt(K) (franka_ros' cartesian_impedance_example)
        f, m = g.K_trans * e_p, g.K_rot * e_r
        f_ref = float(np.linalg.norm(w_ref[:3]))
        if free_axis and f_ref > g.force_axis_min:  # along the planned force: no spring
            n = w_ref[:3] / f_ref
            f = f - n * float(n @ f)
        f_cap = max(g.boost * float(np.linalg.norm(w_ref[:3])), g.boost_floor[0])
        m_cap = max(g.boost * float(np.linalg.norm(w_ref[3:])), g.boost_floor[1])
        nf, nm = float(np.linalg.norm(f)), float(np.linalg.norm(m))
        if nf > f_cap:  # the stiffness term saturated, its damping not
            f = f * f_cap / nf
        if nm > m_cap:
            m = m * m_cap / nm
        f = f + 2.0 * math.sqrt(g.K_trans) * (v_d[:3] - v[:3])
        m = m + 2.0 * math.sqrt(g.K_rot) * (v_d[3:] - v[3:])
        w = w_ff + np.r_[f, m]
        Jp = np.linalg.pinv(J, rcond=1e-3)
        N = np.eye(7) - J.T @ Jp.T
        tau_null = N @ (g.K_null * (q_null - d.qpos[sm.arm_qpos[r]]) - g.D_null * d.qvel[vi])
        return J.T @ w + tau_null + d.qfrc_bias[vi]

    def _fingers(self, r: str):
        d, sm, g = self.d, self.sm, self.g
        qi, vi = sm.finger_qpos[r], sm.finger_dof[r]
        F = self.grip[r]
        if F is not None:  # closing: drive toward shut, each pad pressing with F
            target, limit = 0.0, F
        else:
            target, limit = 0.5 * self.width[r] + sm.params.protrude, g.finger_open_force
        f = g.finger_k * (target - d.qpos[qi]) - g.finger_d * d.qvel[vi]
        d.qfrc_applied[vi] = np.minimum(np.maximum(f, -limit), limit) + d.qfrc_bias[vi]

    def _jaws(self):
        d, g = self.d, self.g
        for v, jaws in self.sm.vise_jaws.items():
            for _j, qi, vi, _axis, travel in jaws:
                if self.vise_closed[v]:
                    target, limit = travel + 0.02, self.vise_force[v]
                else:
                    target, limit = 0.0, 200.0
                f = g.jaw_k * (target - d.qpos[qi]) - g.jaw_d * d.qvel[vi]
                d.qfrc_applied[vi] = float(np.clip(f, -limit, limit))

    # ------------------------------------------------------------------ mechanisms
    def _gates(self):
        """A gated hinge resists with the task's torque while its slide is pressed home,
        with ``lock_friction`` otherwise (every step: the lock acts at once)."""
        m, d = self.m, self.d
        for ai, mech in self.gated:
            if ai not in self.mech_done:
                pressed = d.qpos[mech.gate_qpos] >= mech.gate_home - 3e-4
                m.dof_frictionloss[mech.dof] = mech.resist if pressed else \
                    self.sm.params.lock_friction

    def _mechanisms(self, t: float):
        """Each mechanism's travel so far (the most it has moved since its action began)."""
        d = self.d
        for ai, mech in self.sm.mechanisms.items():
            if ai in self.mech_done:
                continue
            moved = float(d.qpos[mech.qpos]) - self.mech_start.get(ai, 0.0)
            if moved > self.travel.get(ai, 0.0):
                self.travel[ai] = moved

    def _finish_mechanism(self, ai: int):
        """A mechanism that has moved its travel is done: its joint freed (the task
        complete)."""
        self.mech_done.add(ai)
        self.m.dof_frictionloss[self.sm.mechanisms[ai].dof] = 0.0

    # ------------------------------------------------------------------ monitors
    def _fail(self, cause: FailureCause, t: float, detail: str):
        if self.failure is None:
            self.failure = Failure(cause, t, detail)

    def _check_grasps(self, t: float):
        """Each grasp: the TCP (the grasp's centre) in the grasped part's frame, against
        where it was when the grip was built -- the slip at the pads (a rotation about the
        grasp moves the part's far end, not the grasp)."""
        for r, gr in self.grasp.items():
            if gr.get("ref") is None or t < gr["settled"]:
                continue
            X_PT = _pose(self.d, gr["body"]).inverse() * self._tcp(r)
            dp, da = _err(gr["ref"], X_PT)
            if dp > GRASP_POS or da > GRASP_ROT:
                self._fail(FailureCause.GRASP_SLIPPED, t,
                           f"{r}'s grasp on {gr['part']}: {dp * 1e3:.1f} mm / "
                           f"{math.degrees(da):.1f} deg from where the grip held it")

    def _arm_allowed(self, r: str, phase: Phase) -> set[str]:
        """Objects robot r's shapes may touch in ``phase`` (what the plan declares): what
        it grasps or carries; at a keyframe's events, or standing still after it, that
        keyframe's contacts of r; on a motion of r, its ``touch`` and ``carried``, and on
        an approach or retreat also r's contacts at the keyframes the line joins."""
        ok = {c["object"] for rr, c in self.carry.items() if rr == r}
        if r in self.grasp:
            ok.add(self.grasp[r]["object"])
        acts = self.plan["actions"]

        def contacts(k):
            return {o for a, o in acts[k]["keyframe"]["contacts"] if a == r} \
                if 0 <= k < len(acts) else set()

        if phase.kind in ("grasp", "vise", "forceful"):
            return ok | contacts(phase.index)
        if phase.kind == "release" and phase.index >= 0:
            return ok | contacts(self.plan["motions"][phase.index]["after_action"])
        if phase.kind == "motion" and phase.index >= 0:
            mo = self.plan["motions"][phase.index]
            k = mo["after_action"]
            if mo["robot"] != r:  # standing still at keyframe k
                return ok | contacts(k)
            ok |= {x for x in (mo.get("touch"), mo.get("carried")) if x}
            if mo["phase"] in ("approach", "retreat"):  # a line out of / into a contact
                ok |= contacts(k) | contacts(k + 1)
        return ok

    def _contact_rules(self, phase: Phase):
        """The contacts ``phase`` allows, as a matrix over owner codes (robots, objects,
        then the world's bodies as one): an arm only with what it may touch
        (``_arm_allowed``), never another arm or a world body; objects with each other
        and the world, except a carried object in a transfer."""
        sm = self.sm
        codes = self.owner_code
        n = len(self.owner_names)
        ok = np.ones((n, n), dtype=bool)
        carried = {c["object"]: r for r, c in self.carry.items()}
        transfer = phase.kind == "motion" and \
            self.plan["motions"][phase.index]["phase"] == "transfer"
        for r in sm.robots:
            i = codes[r]
            ok[i, :] = ok[:, i] = False
            for o in self._arm_allowed(r, phase) | {o for o, rr in carried.items() if rr == r}:
                if o in codes:
                    ok[i, codes[o]] = ok[codes[o], i] = True
        if transfer:
            for o in carried:
                if o in codes:
                    i = codes[o]
                    row = ok[i, :].copy()
                    for r in sm.robots:  # its own hand holds it
                        row[codes[r]] = ok[i, codes[r]]
                    ok[i, :] = ok[:, i] = False
                    ok[i, [codes[r] for r in sm.robots]] = row[[codes[r] for r in sm.robots]]
                    ok[[codes[r] for r in sm.robots], i] = row[[codes[r] for r in sm.robots]]
        self.allowed = ok

    def _check_contacts(self, t: float):
        d, sm = self.d, self.sm
        n = d.ncon
        if n == 0:
            return
        dist = d.contact.dist[:n]
        geom = d.contact.geom[:n]
        deep = (dist < -CONTACT_DEPTH) & ~self.patch[geom[:, 0]] & ~self.patch[geom[:, 1]]
        for j in np.flatnonzero(deep):  # a hand on another part of what it grasps
            g1, g2 = int(geom[j, 0]), int(geom[j, 1])
            for ga, gb in ((g1, g2), (g2, g1)):
                r, o = sm.geom_owner[ga], sm.geom_owner[gb]
                gr = self.grasp.get(r)
                if gr is not None and gr["object"] == o and sm.geom_label[gb] != gr["part"]:
                    self._fail(FailureCause.GRASP_SLIPPED, t,
                               f"{r}'s grasp on {gr['part']} slid: the hand "
                               f"({sm.geom_label[ga]}) is on {sm.geom_label[gb]}")
                    return
        touch = (dist < 0.0) & ~self.patch[geom[:, 0]] & ~self.patch[geom[:, 1]]
        touch &= ~self.allowed[self.geom_code[geom[:, 0]], self.geom_code[geom[:, 1]]]
        f = np.zeros(6)
        for j in np.flatnonzero(touch & ~deep):  # shallow: does it press?
            mujoco.mj_contactForce(self.m, d, int(j), f)
            touch[j] = f[0] > CONTACT_FORCE
        if not touch.any():
            return
        j = int(np.flatnonzero(touch)[0])
        g1, g2 = int(geom[j, 0]), int(geom[j, 1])
        o1, o2 = sm.geom_owner[g1], sm.geom_owner[g2]
        what = "two arms touch" if o1 in sm.robots and o2 in sm.robots else \
            f"{o1} touches {o2}"
        self._fail(FailureCause.COLLISION, t, f"{what} ({sm.geom_label[g1]} | "
                                              f"{sm.geom_label[g2]}, depth "
                                              f"{-float(dist[j]) * 1e3:.1f} mm)")

    def _object_pose(self, obj: str) -> pin.SE3:
        return _pose(self.d, self.sm.object_body[obj])

    def _planned(self, frame: dict, obj: str) -> pin.SE3:
        o = next(x for x in self.plan["scene"]["objects"] if x["name"] == obj)
        part, X_OP = next(iter(o["parts"].items()))
        b = next(b for b in frame["bodies"] if b["name"] == part)
        return plan_pose(b["X_W"]) * plan_pose(X_OP).inverse()

    def _check_rest(self, t: float, k: int):
        """At keyframe k every object not in a hand is where the plan has it."""
        frame = self.frames_kf[k + 1]
        held = {c["object"] for c in self.carry.values()} | \
            {g["object"] for g in self.grasp.values()}
        for obj in self.sm.object_body:
            if obj in held:
                continue
            dp, da = _err(self._planned(frame, obj), self._object_pose(obj))
            if dp > REST_POS + self.sm.params.protrude or da > REST_ROT:
                self._fail(FailureCause.OBJECT_DISPLACED, t,
                           f"{obj} is {dp * 1e3:.1f} mm / {math.degrees(da):.1f} deg from its "
                           f"planned pose at keyframe {k} ({self.plan['actions'][k]['name']})")

    # ------------------------------------------------------------------ phases
    def run(self) -> TrialResult:
        m, d = self.m, self.d
        dt = m.opt.timestep
        step = 0
        for ph in self.phases:
            self._enter(ph)
            self._contact_rules(ph)
            n = max(int(round((ph.t1 - ph.t0) / dt)), 1)
            for i in range(n):
                t = ph.t0 + i * dt
                self._control(ph, t)
                if self.gated:
                    self._gates()
                mujoco.mj_step(m, d)
                step += 1
                if step % MONITOR_EVERY == 0:
                    if not np.isfinite(d.qvel).all() or np.abs(d.qvel).max() > 1e3:
                        self._fail(FailureCause.UNSTABLE, t, "the simulation diverged")
                        return self._result(t)
                    self._mechanisms(t)
                    self._check_contacts(t)
                    self._check_grasps(t)
                    if ph.kind == "forceful":
                        self._check_fixture(t, ph)
                    if self.record and step % (10 * MONITOR_EVERY) == 0:
                        self._snapshot(t)
                if self.failure is not None:
                    return self._result(t)
            self._mechanisms(ph.t1)
            self._leave(ph, ph.t1)
            if self.failure is not None:
                return self._result(ph.t1)
        return self._result(self.phases[-1].t1 if self.phases else 0.0)

    def _result(self, t: float) -> TrialResult:
        if self.record:
            self._snapshot(t)
        return TrialResult(self.failure is None, self.failure, {}, dict(self.travel), t,
                           self.frames)

    def _snapshot(self, t: float):
        """A replay sample: every moving plan body's pose (4 x 4, world), the arms' joints
        and the fingers' half openings [m]."""
        d, sm = self.d, self.sm
        bodies = {}
        for name, g in self.replay_geoms.items():
            M = np.eye(4)
            M[:3, :3] = d.geom_xmat[g].reshape(3, 3)
            M[:3, 3] = d.geom_xpos[g]
            bodies[name] = M
        q = {r: d.qpos[sm.arm_qpos[r]].copy() for r in sm.robots}
        fingers = {r: float(d.qpos[sm.finger_qpos[r][0]]) - sm.params.protrude
                   for r in sm.robots}
        self.frames.append((t, bodies, q, fingers))

    def _enter(self, ph: Phase):
        sm, d = self.sm, self.d
        if ph.kind == "grasp":
            r = ph.robot
            self.grip[r] = ph.data["grip"]
            part = ph.data["part"]
            self.grasp[r] = {"part": part, "object": ph.data["object"],
                             "body": sm.part_body.get(part, sm.object_body[ph.data["object"]]),
                             "ref": None, "settled": np.inf}
            self._check_rest(ph.t0, ph.index)
        elif ph.kind == "release":
            r = ph.robot
            self.grip[r] = None
            self.width[r] = ph.data["width"]
            self.grasp.pop(r, None)
            self.carry.pop(r, None)
            for ai, wid in sm.welds.items():  # a tool's rigid contact breaks with its retreat
                if ai >= 0 and self.plan["actions"][ai]["robot"] == r:
                    d.eq_active[wid] = 0
        elif ph.kind == "vise":
            self.vise_closed[ph.data["vise"]] = ph.data["close"]
            self._check_rest(ph.t0, ph.index)
        elif ph.kind == "forceful":
            self._enter_forceful(ph)
        elif ph.kind == "motion":
            mo = self.plan["motions"][ph.index]
            r = mo["robot"]
            for rr, gf in ph.data["grips"].items():
                if self.grip.get(rr) is not None:
                    self.grip[rr] = gf
            if mo.get("carried") and mo.get("payload"):
                pl = mo["payload"]
                self.carry[r] = {"object": mo["carried"], **pl,
                                 "com_T_arr": np.asarray(pl["com_T"], float),
                                 "weight": float(pl["mass"]) * 9.81}
            elif r in self.carry and not mo.get("carried"):
                self.carry.pop(r)
            if mo["phase"] == "retreat":
                k = mo["after_action"]
                for ai, wid in sm.welds.items():
                    if ai >= 0 and ai == k and self.plan["actions"][ai]["robot"] == r:
                        d.eq_active[wid] = 0
            if mo["after_action"] >= 0 and self._drives_motion(mo):
                self._enter_slice(ph, mo)
            else:
                self.slice = None

    def _leave(self, ph: Phase, t: float):
        d = self.d
        if ph.kind == "grasp":
            gr = self.grasp.get(ph.robot)
            if gr is not None:
                gr["ref"] = _pose(d, gr["body"]).inverse() * self._tcp(ph.robot)
                gr["settled"] = t
        elif ph.kind == "motion":
            mo = self.plan["motions"][ph.index]
            self.q_hold[mo["robot"]] = np.asarray(mo["q"][-1], float)
            if mo.get("carried") and mo["robot"] in self.carry and \
                    mo["phase"] == "approach":
                pass
        elif ph.kind == "forceful":
            self._leave_forceful(ph, t)

    # ---------------------------------------------------------------- forceful
    def _drives_motion(self, mo: dict) -> bool:
        k = mo["after_action"] + 1
        if k >= len(self.plan["actions"]):
            return False
        a = self.plan["actions"][k]
        task = a.get("task")
        return bool(task) and task.get("driven_by") == "motion" and mo["robot"] == a["robot"]

    def _enter_slice(self, ph: Phase, mo: dict):
        """The motion into a continued contact's keyframe (the blade drawn through the
        cut): followed in joint space with the next keyframe's hand wrench as
        feed-forward; its mechanism starts."""
        k = mo["after_action"] + 1
        kf = self.plan["actions"][k]["keyframe"]
        r = mo["robot"]
        self.slice = (r, np.asarray(kf["ee_wrench_W"][r], float))
        if k in self.sm.mechanisms:
            mech = self.sm.mechanisms[k]
            self.mech_start[k] = float(self.d.qpos[mech.qpos])

    def _enter_forceful(self, ph: Phase):
        sm, d = self.sm, self.d
        k = ph.index
        a = self.plan["actions"][k]
        kf = a["keyframe"]
        self._check_rest(ph.t0, k)
        self.force = {"k": k, "robot": a["robot"], "X0": {}, "w": {}, "q0": {}, "lift": {}}
        r = a["robot"]  # the effector: its planned wrench; a holding arm holds still
        # the set point: where the effector is, its grasp made (a part placed a few mm
        # off its planned pose is held where it stands, not dragged to the plan's pose)
        self.force["X0"][r] = self._tcp(r)
        self.force["w"][r] = np.asarray(kf["ee_wrench_W"][r], float)
        self.force["q0"][r] = d.qpos[sm.arm_qpos[r]].copy()
        for r, gf in ph.data["grips"].items():
            if self.grip.get(r) is not None:
                self.grip[r] = gf
        obj = self._task_object(k)
        self.force["obj_start"] = self._object_pose(obj)
        if k in sm.mechanisms:  # the drive turns (slides) about the part's own joint
            j = int(sm.model.dof_jntid[sm.mechanisms[k].dof])
            self.force["axis"] = (d.xanchor[j].copy(), d.xaxis[j].copy())
        self.force["holds"] = {rr: self._tcp(rr).inverse() * self._object_pose(obj)
                               for rr, gr in self.grasp.items()
                               if gr["object"] == obj and rr != a["robot"]}
        if k in sm.welds:  # the tool's rigid contact made
            self._weld(sm.welds[k])
        if k in sm.mechanisms and sm.mechanisms[k].driven_by == "keyframe":
            self.mech_start[k] = float(d.qpos[sm.mechanisms[k].qpos])
            self.travel[k] = 0.0

    def _task_object(self, k: int) -> str:
        """The object the forceful action k works on: its effector's contact (a tool's
        patch or jaw rather than the hand's grasp on the tool)."""
        a = self.plan["actions"][k]
        mine = [c for c in a["keyframe"]["contact_geometry"] if c["robot"] == a["robot"]]
        return next((c["object"] for c in mine if c["kind"] != "grasp"), mine[0]["object"])

    def _check_fixture(self, t: float, ph: Phase):
        """The task's object within 5 mm / 2 degrees of where its fixture held it when the
        action began (its placement was judged at rest against the keyframe's pose by
        ``_check_rest``: 5 mm / 5 degrees). When an arm holds it (its fixture is that
        grasp) and it moved in that hand -- by at least half of how far it moved -- the
        cause is the hold's grasp slipping."""
        obj = self._task_object(ph.index)
        X = self._object_pose(obj)
        dp, da = _err(self.force["obj_start"], X)
        if dp <= FIXTURE_POS and da <= FIXTURE_ROT:
            return
        what = f"{obj} moved {dp * 1e3:.1f} mm / {math.degrees(da):.1f} deg in its fixture " \
               f"in {self.plan['actions'][ph.index]['name']}"
        for r, X_TO in self.force["holds"].items():
            gp, ga = _err(X_TO, self._tcp(r).inverse() * X)
            if gp >= 0.5 * dp and ga >= 0.5 * da:
                self._fail(FailureCause.GRASP_SLIPPED, t,
                           f"{r}'s hold on {obj} (its fixture) slipped: {what}")
                return
        self._fail(FailureCause.FIXTURE_SLIPPED, t, what)

    def _judge(self, ph: Phase, t: float):
        """At the end of the hold: the mechanism has moved its travel (else the task is
        incomplete) and is done -- freed, the blade welded into its cut."""
        k = ph.index
        sm = self.sm
        self.force["judged"] = True
        if k in sm.mechanisms:
            mech = sm.mechanisms[k]
            self._mechanisms(t)
            reached = self.travel.get(k, 0.0)
            if reached < mech.travel * (1 - 1e-3):
                self._fail(FailureCause.TASK_INCOMPLETE, t, self._short(mech, reached))
                return
            self._finish_mechanism(k)
            cut = -1 - k
            if cut in sm.welds:  # the blade in its cut
                self._weld(sm.welds[cut])
            follows = (self.plan["actions"][k].get("task") or {}).get("follows")
            if follows is not None:  # the cut is through: the blade comes free
                host = next(i for i in range(k - 1, -1, -1)
                            if self.plan["actions"][i]["name"] == follows)
                if -1 - host in sm.welds:
                    self.d.eq_active[sm.welds[-1 - host]] = 0
                for ai in (host, k):  # the sliver, cut off, stays where it is
                    dof = sm.mechanisms[ai].dof
                    self.m.dof_frictionloss[dof] = self.sm.params.lock_friction
                    self.d.qvel[dof] = 0.0

    def _leave_forceful(self, ph: Phase, t: float):
        sm, k = self.sm, ph.index
        if not self.force.get("judged"):
            self._judge(ph, t)
        if k in sm.welds:  # a tool's rigid contact holds while loaded: back, it lets go
            self.d.eq_active[sm.welds[k]] = 0
        for r in self.force["q0"]:
            self.q_hold[r] = self.d.qpos[sm.arm_qpos[r]].copy()
        self.force = None

    def _short(self, mech, reached: float) -> str:
        if mech.unit == "rad":
            return (f"{mech.label} turned {math.degrees(reached):.1f} of "
                    f"{math.degrees(mech.travel):.0f} deg")
        return f"{mech.label} moved {reached * 1e3:.1f} of {mech.travel * 1e3:.1f} mm"

    def _weld(self, eq: int):
        """Activate a weld at the two bodies' current relative pose (a connect: at the
        second body's origin)."""
        m, d = self.m, self.d
        b1, b2 = int(m.eq_obj1id[eq]), int(m.eq_obj2id[eq])
        X1, X2 = _pose(d, b1), _pose(d, b2)
        X12 = X1.inverse() * X2
        if m.eq_type[eq] == mujoco.mjtEq.mjEQ_CONNECT:
            m.eq_data[eq, 0:3] = X12.translation
            m.eq_data[eq, 3:6] = 0.0
            d.eq_active[eq] = 1
            return
        q = pin.Quaternion(X12.rotation)
        m.eq_data[eq, 0:3] = 0.0
        m.eq_data[eq, 3:6] = X12.translation
        m.eq_data[eq, 6:10] = [q.w, q.x, q.y, q.z]
        m.eq_data[eq, 10] = 1.0
        d.eq_active[eq] = 1

    def _forceful_setpoint(self, ph: Phase, t: float, r: str):
        """Set point and feed-forward of robot r in the forceful action ``ph``."""
        k = ph.index
        tau = t - ph.t0
        ramp, drive, hold = ph.data["ramp"], ph.data["drive"], ph.data["hold"]
        task = self.plan["actions"][k].get("task") or {}
        # a continued contact's wrench is already in from the motion that drove it
        s_in = 1.0 if task.get("driven_by") == "motion" else smooth(tau / ramp)
        t_out = ramp + drive + hold  # the hold's end: the wrench goes, the drive comes back
        s_out = 1.0 - smooth((tau - t_out) / ramp)
        w = self.force["w"][r] * min(s_in, s_out)
        X0 = self.force["X0"][r]
        if r == self.force["robot"] and k in self.sm.mechanisms and drive > 0:
            task = self.plan["actions"][k]["task"]
            p_WA, axis_W = self.force["axis"]
            out = smooth((tau - ramp) / drive) - smooth((tau - t_out - ramp) / drive)
            amount = float(task["travel"]) * (1 + ph.data["overdrive"]) * out
            if task["joint"] == "hinge":
                R = rotation_about(axis_W, amount)
                p = p_WA + R @ (X0.translation - p_WA)
                X = pin.SE3(R @ X0.rotation, p)
            else:
                X = pin.SE3(X0.rotation, X0.translation + amount * axis_W)
        else:
            X = X0
        return X, w

    def _control(self, ph: Phase, t: float):
        d, sm = self.d, self.sm
        taus = {}
        for r in sm.robots:
            w_pl = self._payload_wrench(r)
            if ph.kind == "forceful" and self.force is not None and r in self.force["w"]:
                if not self.force.get("judged") and t - ph.t0 >= \
                        ph.data["ramp"] + ph.data["drive"] + ph.data["hold"]:
                    self._judge(ph, t)
                    if self.failure is not None:
                        return
                X, w = self._forceful_setpoint(ph, t, r)
                X2, _ = self._forceful_setpoint(ph, t + 1e-3, r)
                v_d = np.r_[(X2.translation - X.translation),
                            pin.log3(X2.rotation @ X.rotation.T)] / 1e-3
                w_ref, held = self.force["w"][r], bool(self.force.get("judged"))
                if held:  # the hold is over: the hand holds the height it pushed to
                    if r not in self.force["lift"]:
                        f = w_ref[:3]
                        n = f / max(float(np.linalg.norm(f)), 1e-12)
                        e = self._tcp(r).translation - X.translation
                        self.force["lift"][r] = n * float(n @ e) * \
                            (float(np.linalg.norm(f)) > self.g.force_axis_min)
                    X = pin.SE3(X.rotation, X.translation + self.force["lift"][r])
                taus[r] = self._cartesian(r, X, v_d, w, w_ref, self.force["q0"][r],
                                          free_axis=not held)
                continue
            if ph.kind == "motion" and ph.robot == r:
                path, tm = self.paths[ph.index], t - ph.t0
                q_d, qd_d = path.at(tm)
                h = 0.5 * self.m.opt.timestep
                qdd_d = (path.at(tm + h)[1] - path.at(tm - h)[1]) / (2.0 * h)
                if self.slice is not None and self.slice[0] == r:
                    w_s = smooth((t - ph.t0) / self.timing.ramp_s) * self.slice[1]
                    w_pl = w_s if w_pl is None else w_pl + w_s
            else:
                q_d, qd_d, qdd_d = self.q_hold[r], np.zeros(7), None
            taus[r] = self._joint(r, q_d, qd_d, w_pl, qdd_d)
        d.qfrc_applied[:] = 0.0
        for r, tau in taus.items():
            d.qfrc_applied[sm.arm_dof[r]] = np.minimum(np.maximum(tau, -TAU_MAX), TAU_MAX)
            self._fingers(r)
        if self.sm.vise_jaws:
            self._jaws()

    def _payload_wrench(self, r: str):
        """The wrench holding a carried object's weight at its centre of mass (world axes,
        about the TCP): (0, 0, m g) and r_com x that."""
        c = self.carry.get(r)
        if c is None:
            return None
        sid = self.sm.tcp_site[r]
        R = self.d.site_xmat[sid].reshape(3, 3)
        rc = R @ c["com_T_arr"]
        fz = c["weight"]
        return np.array([0.0, 0.0, fz, rc[1] * fz, -rc[0] * fz, 0.0])


__all__ = ["ControlGains", "Failure", "FailureCause", "Trial", "TrialResult"]
