"""CasADi SX kinematics built from a Pinocchio model (DESIGN section 2).

``pinocchio.casadi`` is not in the PyPI ``pin`` wheel, so this module rebuilds what the
planner needs from ``model.jointPlacements``, ``model.parents``, the joint axes, the
frame placements and the link inertias:

* forward kinematics of any frame F:
  ``X_WF(q) = X_W0 * prod_j (M_{parent,j} * exp(a_j q_j)) * X_JF``
  returned as position ``p_WF`` (3) and rotation ``R_WF`` (3x3);
* frame Jacobians in ``pin.LOCAL_WORLD_ALIGNED`` convention (6 x nq, linear rows first):
  column j = ``[w_j x (p_WF - p_Wj); w_j]`` for every joint j supporting F, ``w_j`` its
  world axis, zero otherwise;
* joint gravity torques ``g(q)`` by the backward (force) pass of recursive Newton-Euler at
  zero velocity and acceleration: with subtree mass ``m_i`` and first moment
  ``h_i = sum m_k c_k`` (world), ``g_i = w_i . ((h_i - m_i p_i) x (-g_W))``,
  ``g_W = (0, 0, -9.81)``.
  This is ``pin.computeGeneralizedGravity`` (the torque that holds the arm still).

Each quantity is one ``casadi.Function`` built once per robot, with input named ``q`` and
outputs named ``p_WF``, ``R_WF``, ``J_WF``, ``g``.
Units: metres, radians, newton metres.
"""

from __future__ import annotations

from functools import cached_property

import casadi as ca
import numpy as np

from lgp_force.model.robot import RobotModel

GRAVITY_W = np.array([0.0, 0.0, -9.81])


def _rot_axis(axis: np.ndarray, angle: ca.SX) -> ca.SX:
    """Rodrigues rotation about a unit ``axis`` by symbolic ``angle``."""
    x, y, z = (float(a) for a in axis)
    c, s = ca.cos(angle), ca.sin(angle)
    C = 1 - c
    return ca.vertcat(
        ca.horzcat(c + x * x * C, x * y * C - z * s, x * z * C + y * s),
        ca.horzcat(y * x * C + z * s, c + y * y * C, y * z * C - x * s),
        ca.horzcat(z * x * C - y * s, z * y * C + x * s, c + z * z * C),
    )


def _joint_axis(jmodel) -> tuple[str, np.ndarray]:
    """(kind, unit axis in the joint frame) for the 1-DoF joints a Panda uses."""
    short = jmodel.shortname()
    table = {
        "JointModelRX": ("revolute", np.array([1.0, 0, 0])),
        "JointModelRY": ("revolute", np.array([0, 1.0, 0])),
        "JointModelRZ": ("revolute", np.array([0, 0, 1.0])),
        "JointModelPX": ("prismatic", np.array([1.0, 0, 0])),
        "JointModelPY": ("prismatic", np.array([0, 1.0, 0])),
        "JointModelPZ": ("prismatic", np.array([0, 0, 1.0])),
    }
    if short in table:
        return table[short]
    if short == "JointModelRevoluteUnaligned":
        return "revolute", np.array(jmodel.extract().axis).ravel()
    raise NotImplementedError(f"joint type {short} is not supported by the SX kinematics")


class SymbolicKinematics:
    """SX kinematics of one ``RobotModel`` (built lazily, each Function once).

    >>> from lgp_force.model.robot import load_panda
    >>> kin = SymbolicKinematics(load_panda("left"))
    >>> p, R = kin.fk("panda_hand_tcp")(np.zeros(7))
    """

    def __init__(self, robot: RobotModel):
        self.robot = robot
        model = robot.model
        self.q = ca.SX.sym("q", model.nq)
        nj = model.njoints
        self._R: list[ca.SX] = [ca.SX.eye(3)] * nj
        self._p: list[ca.SX] = [ca.SX.zeros(3)] * nj
        self._axis_W: list[ca.SX | None] = [None] * nj
        self._kind: list[str | None] = [None] * nj
        for j in range(1, nj):
            parent = model.parents[j]
            M = model.jointPlacements[j]
            kind, axis = _joint_axis(model.joints[j])
            qj = self.q[model.joints[j].idx_q]
            R_pj = self._R[parent] @ ca.DM(M.rotation)
            p_j = self._p[parent] + self._R[parent] @ ca.DM(M.translation)
            if kind == "revolute":
                R_j = R_pj @ _rot_axis(axis, qj)
            else:
                R_j = R_pj
                p_j = p_j + R_pj @ ca.DM(axis) * qj
            self._R[j], self._p[j] = R_j, p_j
            self._axis_W[j] = R_pj @ ca.DM(axis)
            self._kind[j] = kind
        self._cache: dict[tuple, ca.Function] = {}

    # ------------------------------------------------------------------ frames
    def frame_pose_sx(self, frame: str) -> tuple[ca.SX, ca.SX]:
        """(p_WF, R_WF) as SX expressions of ``self.q``."""
        fr = self.robot.model.frames[self.robot.frame_id(frame)]
        j = fr.parentJoint
        R = self._R[j] @ ca.DM(fr.placement.rotation)
        p = self._p[j] + self._R[j] @ ca.DM(fr.placement.translation)
        return p, R

    def frame_jacobian_sx(self, frame: str) -> ca.SX:
        """6 x nq LOCAL_WORLD_ALIGNED Jacobian of ``frame`` (linear rows first)."""
        model = self.robot.model
        fr = model.frames[self.robot.frame_id(frame)]
        p_F, _ = self.frame_pose_sx(frame)
        J = ca.SX.zeros(6, model.nq)
        support = model.supports[fr.parentJoint]
        for j in support:
            if j == 0:
                continue
            col = model.joints[j].idx_v
            w = self._axis_W[j]
            if self._kind[j] == "revolute":
                J[0:3, col] = ca.cross(w, p_F - self._p[j])
                J[3:6, col] = w
            else:
                J[0:3, col] = w
        return J

    def fk(self, frame: str) -> ca.Function:
        """``Function('fk_<frame>', [q], [p_WF, R_WF])``."""
        key = ("fk", frame)
        if key not in self._cache:
            p, R = self.frame_pose_sx(frame)
            self._cache[key] = ca.Function(
                f"fk_{frame}", [self.q], [p, R], ["q"], ["p_WF", "R_WF"]
            )
        return self._cache[key]

    def frames_fk(self, frames: tuple[str, ...]) -> ca.Function:
        """``Function('fk_frames', [q], [poses])``: ``vertcat(p_WF, vec(R_WF))`` of every
        frame of ``frames``, stacked (12 rows each): one kinematic chain for all of them
        (``fk`` per frame would repeat the chain's shared joints in every expression)."""
        key = ("frames", frames)
        if key not in self._cache:
            out = []
            for f in frames:
                p, R = self.frame_pose_sx(f)
                out += [p, ca.vec(R)]
            self._cache[key] = ca.Function("fk_frames", [self.q], [ca.vertcat(*out)], ["q"],
                                           ["poses"])
        return self._cache[key]

    def ee_statics(self, frame: str) -> ca.Function:
        """``Function('ee_statics', [q], [p_WF, R_WF, J_WF, g])``: the pose and Jacobian of
        ``frame`` and the gravity torques from one kinematic chain (a keyframe's TCP
        constraints and its torque limits share it)."""
        key = ("ee_statics", frame)
        if key not in self._cache:
            p, R = self.frame_pose_sx(frame)
            self._cache[key] = ca.Function(
                "ee_statics", [self.q], [p, R, self.frame_jacobian_sx(frame), self.gravity_sx()],
                ["q"], ["p_WF", "R_WF", "J_WF", "g"])
        return self._cache[key]

    def function(self, key: tuple, build):
        """``build(q)`` (a Function of the configuration symbol ``self.q``, or what is
        made of one, e.g. its ``BufferedFunction``), built once and kept under ``key``
        (hashable): callers' functions of q, such as a carried payload's terms, are built
        once per robot like this module's own."""
        key = ("user", key)
        if key not in self._cache:
            self._cache[key] = build(self.q)
        return self._cache[key]

    def jacobian(self, frame: str) -> ca.Function:
        """``Function('jac_<frame>', [q], [J_WF])``, LOCAL_WORLD_ALIGNED, 6 x nq."""
        key = ("jac", frame)
        if key not in self._cache:
            self._cache[key] = ca.Function(
                f"jac_{frame}", [self.q], [self.frame_jacobian_sx(frame)], ["q"], ["J_WF"]
            )
        return self._cache[key]

    # ----------------------------------------------------------------- gravity
    def gravity_sx(self) -> ca.SX:
        """Generalised gravity g(q) (nq), backward Newton-Euler pass at zero velocity."""
        model = self.robot.model
        nj = model.njoints
        mass = [0.0] * nj
        moment: list[ca.SX] = [ca.SX.zeros(3)] * nj
        for j in range(1, nj):
            inert = model.inertias[j]
            mass[j] = float(inert.mass)
            moment[j] = inert.mass * (self._p[j] + self._R[j] @ ca.DM(inert.lever))
        g = ca.SX.zeros(model.nv)
        for j in range(nj - 1, 0, -1):
            w = self._axis_W[j]
            if self._kind[j] == "revolute":
                lever = moment[j] - mass[j] * self._p[j]
                g[model.joints[j].idx_v] = ca.dot(w, ca.cross(lever, ca.DM(-GRAVITY_W)))
            else:
                g[model.joints[j].idx_v] = ca.dot(w, ca.DM(-GRAVITY_W)) * mass[j]
            parent = model.parents[j]
            if parent > 0:
                mass[parent] += mass[j]
                moment[parent] = moment[parent] + moment[j]
        return g

    @cached_property
    def gravity(self) -> ca.Function:
        """``Function('gravity', [q], [g])``: joint torques [N m] that hold the arm still."""
        return ca.Function("gravity", [self.q], [self.gravity_sx()], ["q"], ["g"])

